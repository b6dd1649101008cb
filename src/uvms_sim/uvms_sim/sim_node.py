"""ROS node of the simulator (``ros2 run uvms_sim sim_node``).

In this build the node is the system's clock source: it publishes ``/clock`` at
``clock_rate_hz`` (wall-clock rate), advancing simulation time by one period per tick
(real-time factor 1, no plant is integrated yet). It serves the fault-injection
services (one ``std_srvs/SetBool`` per actuator, ``/uvms/sim/faults/<actuator>/inject``),
keeps the set of failed actuators and reports both on ``/diagnostics``.
"""

from __future__ import annotations

from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
import rclpy
from rclpy.clock import Clock as RclpyClock
from rclpy.clock import ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from uvms_msgs_py import convert, diagnostics, names
from uvms_msgs_py.env import apply_ros_env_defaults
from uvms_msgs_py.faults import FaultServices
from uvms_msgs_py.qos import QOS_CLOCK

ROLE = (
    'simulates the plant: /clock, measured and ground-truth state, applied actuator '
    f'efforts ({names.ACTUATORS_APPLIED_TOPIC}); injects actuator faults'
)


class SimNode(Node):
    """Simulator node: /clock, fault-injection services and status in this build."""

    def __init__(self) -> None:
        super().__init__(names.SIM_NODE)
        rate = self.declare_parameter(
            'clock_rate_hz',
            100.0,
            ParameterDescriptor(
                description='rate of /clock ticks (Hz, wall clock); each tick advances '
                'simulation time by 1/clock_rate_hz s',
                floating_point_range=[FloatingPointRange(from_value=1.0, to_value=1000.0)],
                read_only=True,
            ),
        ).value
        actuators = self.declare_parameter(
            'actuator_names',
            list(names.actuator_names(names.PAPER_NUM_JOINTS)),
            ParameterDescriptor(
                description='actuators whose faults this node injects '
                '(thruster_1..8, joint_1..n)',
                read_only=True,
            ),
        ).value
        self._period_ns = round(1e9 / float(rate))
        self._ticks = 0
        self._clock_pub = self.create_publisher(Clock, names.CLOCK_TOPIC, QOS_CLOCK)
        self.status = diagnostics.StatusReporter(self, ROLE)
        self.faults = FaultServices(
            self,
            list(actuators),
            names.sim_fault_inject_service,
            'failed',
            on_change=lambda _name, _faulty: self._report(),
        )
        self._timer = self.create_timer(
            self._period_ns * 1e-9, self._tick, clock=RclpyClock(clock_type=ClockType.STEADY_TIME)
        )
        self._report()

    @property
    def sim_time(self) -> float:
        """Simulation time published last (s)."""
        return self._ticks * self._period_ns * 1e-9

    def _tick(self) -> None:
        self._ticks += 1
        self._clock_pub.publish(convert.clock_to_msg(self.sim_time))

    def _report(self) -> None:
        self.status.set(
            diagnostics.OK,
            'clock running, no plant model loaded',
            {
                'publishes': f'{names.CLOCK_TOPIC}, {names.DIAGNOSTICS_TOPIC}',
                'serves': names.SIM_FAULT_INJECT_PATTERN,
                'failed_actuators': ', '.join(self.faults.faulty) or 'none',
            },
        )


def main(args: list[str] | None = None) -> None:
    """Run the node until shutdown (Ctrl-C or SIGINT/SIGTERM)."""
    apply_ros_env_defaults()
    rclpy.init(args=args)
    node = SimNode()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
