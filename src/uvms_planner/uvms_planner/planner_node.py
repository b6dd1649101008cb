"""ROS node of the motion planner (``ros2 run uvms_planner planner_node``).

In this build the node starts, declares ``use_sim_time`` (rclpy does) and reports its
status on ``/diagnostics``; it plans nothing yet and publishes no reference.
"""

from __future__ import annotations

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from uvms_msgs_py import diagnostics, names
from uvms_msgs_py.env import apply_ros_env_defaults

ROLE = (
    f'plans the whole-body reference: {names.REFERENCE_TRAJECTORY_TOPIC}, '
    f'{names.REFERENCE_TASK_PATH_TOPIC}, {names.REFERENCE_SETPOINT_TOPIC}'
)


class PlannerNode(Node):
    """Motion planner node: status reporting only in this build."""

    def __init__(self) -> None:
        super().__init__(names.PLANNER_NODE)
        self.status = diagnostics.StatusReporter(self, ROLE)
        self.status.set(
            diagnostics.OK, 'idle', {'publishes': names.DIAGNOSTICS_TOPIC, 'plan': 'none'}
        )


def main(args: list[str] | None = None) -> None:
    """Run the node until shutdown (Ctrl-C or SIGINT/SIGTERM)."""
    apply_ros_env_defaults()
    rclpy.init(args=args)
    node = PlannerNode()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
