"""ROS node of the run recorder (``ros2 run uvms_bringup recorder_node``).

In this build the node starts, declares ``use_sim_time`` (rclpy does) and reports its
status on ``/diagnostics``; it records nothing yet.
"""

from __future__ import annotations

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from uvms_msgs_py import diagnostics, names
from uvms_msgs_py.env import apply_ros_env_defaults

ROLE = 'records the contract topics of a run into a bag (rosbags) for analysis'


class RecorderNode(Node):
    """Recorder node: status reporting only in this build."""

    def __init__(self) -> None:
        super().__init__(names.RECORDER_NODE)
        self.status = diagnostics.StatusReporter(self, ROLE)
        self.status.set(
            diagnostics.OK, 'idle', {'publishes': names.DIAGNOSTICS_TOPIC, 'recording': 'no'}
        )


def main(args: list[str] | None = None) -> None:
    """Run the node until shutdown (Ctrl-C or SIGINT/SIGTERM)."""
    apply_ros_env_defaults()
    rclpy.init(args=args)
    node = RecorderNode()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
