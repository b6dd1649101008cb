"""Process environment defaults for every process the project starts."""

from __future__ import annotations

import os

#: Discovery stays on the loopback interface: no multicast on the machine's network.
DISCOVERY_RANGE_VAR = 'ROS_AUTOMATIC_DISCOVERY_RANGE'
DISCOVERY_RANGE_DEFAULT = 'LOCALHOST'


def apply_ros_env_defaults() -> None:
    """Set ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` unless the caller chose a range.

    Call before ``rclpy.init()`` (the middleware reads the variable at init).
    """
    os.environ.setdefault(DISCOVERY_RANGE_VAR, DISCOVERY_RANGE_DEFAULT)
