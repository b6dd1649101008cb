"""ROS node of the controller and allocator (``ros2 run uvms_allocator allocator_node``).

A managed (lifecycle) node, the shell of :class:`uvms_allocator.loop.AllocatorLoop`
(every decision: stamp pairing, rate gate, watchdog, fault-response hold, efficiency
merge) and :class:`uvms_allocator.Allocator`. ``configure`` validates the parameters
(``uvms_allocator.parameters``) and builds the core (a bad parameter: unconfigured, the
field in the log and on ``/diagnostics``); ``activate`` tracks (each state answered on
the four command streams, stamped as the state); ``deactivate`` answers each state with
the safe output (``deactivate_output``); ``cleanup``/``shutdown`` release it all;
``autostart`` (default) configures and activates at start. SIGINT/SIGTERM: exit 0.
"""

from __future__ import annotations

from collections.abc import Callable
import sys
import time
from typing import Any

from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
import numpy as np
import rcl_interfaces.msg as rcl
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from uvms_allocator import parameters
from uvms_allocator.config import AllocatorConfigError
from uvms_allocator.core import StepOutput
from uvms_allocator.loop import AllocatorLoop, build, OUTPUTS
from uvms_model import ModelConfigError, UvmsModel
from uvms_msgs_py import convert, diagnostics, names, paths, qos, ros_parameters
from uvms_msgs_py.faults import FaultServices
from uvms_msgs_py.managed import spin_managed
from uvms_msgs_py.streams import StreamEncoders

ROLE = (
    'tracks the plan (third-order model-based law) and allocates thrusts and joint '
    f'torques: {names.ACTUATORS_COMMAND_TOPIC}, {names.WRENCH_TOPIC}, '
    f'{names.REFERENCE_SETPOINT_TOPIC}, {names.ACTUATORS_DEMAND_TOPIC}; acts on fault '
    'reports'
)
PARAMETERS = parameters.PARAMETERS  # bringup reads the declarations here
AWAIT_PLAN_PARAMETER = 'fault_response.await_plan_s'  # the node's own (not the core's)
DIAGNOSTICS_PERIOD_S = 1.0  # status values (cond, saturation) refresh at most this often
INPUT_WARN_PERIOD_S = 1.0  # throttle of the warnings about refused input messages
SUCCESS, FAILURE = TransitionCallbackReturn.SUCCESS, TransitionCallbackReturn.FAILURE
_CONFIG_ERRORS = (AllocatorConfigError, ModelConfigError, paths.ConfigNotFoundError,
                  ValueError)


def load_model(name: str) -> UvmsModel:
    """Load the allocator's model file (:func:`uvms_msgs_py.paths.model_file`)."""
    return UvmsModel.from_yaml(paths.model_file(name))


class AllocatorNode(LifecycleNode):
    """Thin managed-node shell of :class:`AllocatorLoop` (the loop's port)."""

    def __init__(self) -> None:
        super().__init__(names.ALLOCATOR_NODE)
        # ROS refuses a value outside a declared range here (the caller exits with 2)
        self.autostart = bool(ros_parameters.declare(self, PARAMETERS).get('autostart', True))
        self.loop: AllocatorLoop | None = None
        self.refusal = ''  # why configure failed
        self._stopping = False
        self._entities: list[tuple[Callable[[Any], Any], Any]] = []  # (destroy, entity)
        self.published = dict.fromkeys(OUTPUTS, 0)
        self._last_diag, self._last_level_message = 0.0, (None, '')
        self.status = diagnostics.StatusReporter(self, ROLE)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.report(None, force=True)

    def _keep(self, destroy: Callable[[Any], Any], entity: Any) -> Any:
        self._entities.append((destroy, entity))
        return entity

    # ------------------------------------------------------------------ lifecycle
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Validate the parameters, build the core, its publishers and services."""
        try:
            loop = build(ros_parameters.values(self, PARAMETERS), load_model)
        except _CONFIG_ERRORS as exc:
            self.refusal = str(exc)
            self.get_logger().error(f'configure refused: {exc}')
            self.report(None, force=True)
            return FAILURE
        self.refusal, self.loop, alloc = '', loop, loop.alloc
        self._streams = StreamEncoders(alloc.actuator_names,
                                       coordinate_names=alloc.coordinate_names)
        self._pubs = {t: self._keep(self.destroy_publisher, self.create_publisher(
            JointTrajectory if t == names.REFERENCE_SETPOINT_TOPIC else WrenchStamped
            if t == names.WRENCH_TOPIC else JointState, t, qos.QOS_STREAM_WRITER))
            for t in OUTPUTS}
        for msg, topic, call, profile in (
                (Odometry, names.STATE_ODOMETRY_TOPIC, self._on_odom, qos.QOS_STREAM),
                (JointState, names.STATE_JOINTS_TOPIC, self._on_joints, qos.QOS_STREAM),
                (JointTrajectory, names.REFERENCE_TRAJECTORY_TOPIC, self._on_plan,
                 qos.QOS_LATCHED)):
            self._keep(self.destroy_subscription,
                       self.create_subscription(msg, topic, call, profile))
        self._pub_availability = self._keep(self.destroy_publisher, self.create_publisher(
            JointState, names.ACTUATORS_AVAILABILITY_TOPIC, qos.QOS_LATCHED))
        # the availability at start (stamp 0), for late joiners (latched)
        self.publish_availability(loop.published_eff, 0.0)
        known = list(self.services)
        self.faults = FaultServices(self, list(alloc.actuator_names),
                                    names.allocator_fault_report_service, 'reported faulty',
                                    on_change=loop.on_fault)
        for service in [s for s in self.services if s not in known]:
            self._keep(self.destroy_service, service)
        self._keep(self.destroy_timer, self.create_timer(
            loop.watchdog_period, loop.watchdog,
            clock=Clock(clock_type=ClockType.STEADY_TIME)))
        loop.port = self
        self.report(None, force=True)
        return SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Track: states are answered with the law's command from the next one on."""
        self.loop.activate()
        self.report(None, force=True)
        return SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop tracking: each state is answered with the inactive (safe) output."""
        if self.loop is not None:
            self.loop.deactivate()
        self.report(None, force=True)
        return SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Release the core, the streams and the services (back to unconfigured)."""
        if self.loop is not None:
            self.loop.deactivate()
            self.loop.port = None
        for destroy, entity in reversed(self._entities):
            destroy(entity)
        self._entities, self.loop = [], None
        self.report(None, force=True)
        return SUCCESS

    on_shutdown = on_cleanup  # release everything, from any state

    # ------------------------------------------------------------------ inputs
    def _on_set_parameters(self, params: list[Parameter]) -> rcl.SetParametersResult:
        for p in params:
            if p.name == 'reported_efficiency' and self.loop is not None:
                reason = self.loop.merge_efficiency(
                    self.get_parameter('reported_efficiency').value, p.value)
                if reason is not None:
                    return rcl.SetParametersResult(successful=False, reason=reason)
        return rcl.SetParametersResult(successful=True)

    def _on_plan(self, msg: JointTrajectory) -> None:
        try:
            coord_names, times, q, qd, qdd = convert.trajectory_from_msg(msg)
            plan: Any = (convert.time_from_msg(msg.header.stamp), coord_names, times, q, qd,
                         qdd)
        except ValueError as exc:
            plan = exc
        self.loop.on_plan(plan)

    def _refused(self, what: str, exc: Exception) -> None:
        self.loop.refused_inputs += 1
        self.get_logger().warning(f'{what} refused: {exc}',
                                  throttle_duration_sec=INPUT_WARN_PERIOD_S)

    def _on_odom(self, msg: Odometry) -> None:
        try:
            eta, nu = convert.odometry_from_msg_checked(msg)
        except Exception as exc:  # noqa: BLE001 - any malformed message is refused
            # Handed to the core as a non-finite state: refused there (safe output).
            eta, nu = np.full(6, np.nan), np.full(6, np.nan)
            self._refused('odometry', exc)
        try:
            t = convert.time_from_msg(msg.header.stamp)
        except Exception:  # noqa: BLE001
            return
        self.loop.on_odometry(t, eta, nu)

    def _on_joints(self, msg: JointState) -> None:
        try:
            jn, pos, vel, _ = convert.joint_state_from_msg(msg)
        except Exception as exc:  # noqa: BLE001 - any malformed message is refused
            # A malformed message: handed to the core as a wrongly sized state.
            jn, pos, vel = list(msg.name), [float('nan')], [float('nan')]
            self._refused('joint state', exc)
        try:
            t = convert.time_from_msg(msg.header.stamp)
        except Exception:  # noqa: BLE001
            return
        self.loop.on_joints(t, jn, pos, vel)

    # ------------------------------------------------------------------ the loop's port
    def clock_now(self) -> float:
        """Return the node clock (s; 0 while sim time has no /clock yet)."""
        return self.get_clock().now().nanoseconds * 1e-9

    def log(self, level: str, message: str) -> None:
        """Log through the node's logger (one call site per severity: rclpy's rule)."""
        if level == 'info':
            self.get_logger().info(message)
        elif level == 'warning':
            self.get_logger().warning(message)
        else:
            self.get_logger().error(message)

    def publish_availability(self, efficiency: Any, t: float) -> None:
        """Publish the availability (latched), stamped ``t`` (s)."""
        self._pub_availability.publish(convert.availability_to_msg(
            self.loop.alloc.actuator_names, efficiency, convert.time_to_msg(t)))

    def publish(self, out: StepOutput) -> None:
        """Publish the four command streams of ``out`` (pre-built CDR: the twin's bytes)."""
        if not out.status.has_command or not rclpy.ok(context=self.context) \
                or self._stopping or not out.t >= 0.0:  # NaN and negative stamps: never
            return
        ns, enc = convert.time_to_ns(out.t), self._streams
        q_d, qd_d, qdd_d, _ = out.setpoint
        for topic, data in ((names.ACTUATORS_COMMAND_TOPIC, enc.actuators(ns, out.command)),
                            (names.REFERENCE_SETPOINT_TOPIC, enc.setpoint(ns, q_d, qd_d,
                                                                          qdd_d)),
                            (names.WRENCH_TOPIC, enc.wrench(ns, out.wrench)),
                            (names.ACTUATORS_DEMAND_TOPIC, enc.actuators(ns, out.demand))):
            self._pubs[topic].publish(data)
            self.published[topic] += 1
        if out.status.safe_output:
            self.get_logger().warning(f'safe output: {out.status.reason}',
                                      throttle_duration_sec=1.0)

    def report(self, out: StepOutput | None, force: bool = False) -> None:
        """Publish ``/diagnostics`` (a change at once, the values at most once a second)."""
        if self._stopping or not rclpy.ok(context=self.context):
            return
        # not 'starting': the harness would take an unconfigured node for one holding a plan
        level, message, values = diagnostics.OK, 'unconfigured (starting)', {}
        if self.loop is None and self.refusal:
            level, message = diagnostics.ERROR, f'unconfigured: {self.refusal}'
        elif self.loop is not None:
            level, message, values = self.loop.status(out, self.faults.faulty)
            values.update({f'published.{t}': n for t, n in self.published.items()})
        now = time.monotonic()
        same = (level, message) == self._last_level_message
        if same and not force and now - self._last_diag < DIAGNOSTICS_PERIOD_S:
            return
        self._last_diag, self._last_level_message = now, (level, message)
        self.status.set(level, message, values)


def main(args: list[str] | None = None) -> None:
    """Run the node until SIGINT or SIGTERM; exit status 0 after a clean stop."""
    def release(node: AllocatorNode) -> None:
        node._stopping = True  # no publish from here on

    spin_managed('allocator_node', lambda _stop: AllocatorNode(), release, invalid_exit=1,
                 args=args, out=sys.stdout)


if __name__ == '__main__':
    main()
