"""ROS node of the controller and thrust allocator (``ros2 run uvms_allocator allocator_node``).

In this build the node serves the fault-report services (one ``std_srvs/SetBool`` per
actuator, ``/uvms/allocator/faults/<actuator>/report``), keeps the set of reported
faults and reports it on ``/diagnostics``. It computes and publishes no command yet.
"""

from __future__ import annotations

from rcl_interfaces.msg import ParameterDescriptor
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from uvms_msgs_py import diagnostics, names
from uvms_msgs_py.env import apply_ros_env_defaults
from uvms_msgs_py.faults import FaultServices

ROLE = (
    'tracks the setpoint and allocates thrusts and joint torques: '
    f'{names.ACTUATORS_COMMAND_TOPIC}, {names.WRENCH_TOPIC}; acts on fault reports'
)


class AllocatorNode(Node):
    """Allocator node: fault-report services and status reporting in this build."""

    def __init__(self) -> None:
        super().__init__(names.ALLOCATOR_NODE)
        actuators = self.declare_parameter(
            'actuator_names',
            list(names.actuator_names(names.PAPER_NUM_JOINTS)),
            ParameterDescriptor(
                description='actuators whose fault reports this node accepts '
                '(thruster_1..8, joint_1..n)',
                read_only=True,
            ),
        ).value
        self.status = diagnostics.StatusReporter(self, ROLE)
        self.faults = FaultServices(
            self,
            list(actuators),
            names.allocator_fault_report_service,
            'reported faulty',
            on_change=lambda _name, _faulty: self._report(),
        )
        self._report()

    def _report(self) -> None:
        self.status.set(
            diagnostics.OK,
            'idle',
            {
                'publishes': names.DIAGNOSTICS_TOPIC,
                'serves': names.ALLOCATOR_FAULT_REPORT_PATTERN,
                'reported_faults': ', '.join(self.faults.faulty) or 'none',
            },
        )


def main(args: list[str] | None = None) -> None:
    """Run the node until shutdown (Ctrl-C or SIGINT/SIGTERM)."""
    apply_ros_env_defaults()
    rclpy.init(args=args)
    node = AllocatorNode()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
