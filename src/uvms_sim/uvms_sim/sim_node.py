"""ROS node of the simulator (``ros2 run uvms_sim sim_node``): the plant on sim time.

It publishes ``/clock``, the measured and exact state, end-effector poses, applied
efforts, markers and ``/diagnostics``, stamped with the plant's time ``t_k = k T``. Every
decision is in the core: ``uvms_sim.SimLoop`` (the lockstep protocol, real-time deadlines,
command checks, fault reports; ``docs/sim.md``) and ``uvms_sim.Plant``; the parameters are
declared from ``uvms_sim.parameters``. This node converts messages and runs the timers.
Shutdown: rclpy's signal handlers are off; SIGINT and SIGTERM end the spin loop, and the
context is shut down only after it, so no callback can publish on an invalid context.
"""

from __future__ import annotations

from collections.abc import Callable
import signal
import sys
import threading
from typing import Any

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, PoseStamped
from nav_msgs.msg import Odometry
import numpy as np
import rcl_interfaces.msg as rcl
import rclpy
from rclpy.clock import Clock as RclpyClock
from rclpy.clock import ClockType
from rclpy.exceptions import InvalidParameterValueException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool, Trigger
from visualization_msgs.msg import Marker, MarkerArray

from uvms_model import ModelConfigError, UvmsModel
from uvms_msgs_py import diagnostics, names, paths
from uvms_msgs_py.env import apply_ros_env_defaults
from uvms_msgs_py.faults import FaultServices
from uvms_msgs_py.qos import QOS_CLOCK_WRITER, QOS_STREAM, QOS_STREAM_WRITER
from uvms_msgs_py.shutdown import freeze_startup_heap, make_executor
from uvms_msgs_py.streams import StreamEncoders
from uvms_sim import markers, parameters
from uvms_sim.config import SimConfig, SimConfigError
from uvms_sim.loop import SimLoop
from uvms_sim.plant import Plant, plant_model

ROLE = ('simulates the plant: /clock, measured and ground-truth state, applied actuator '
        f'efforts ({names.ACTUATORS_APPLIED_TOPIC}); injects actuator faults')
PARAMETERS = parameters.PARAMETERS  # bringup reads the declarations here
_STREAMS = {Odometry: (names.STATE_ODOMETRY_TOPIC, names.GROUND_TRUTH_ODOMETRY_TOPIC),
            JointState: (names.STATE_JOINTS_TOPIC, names.GROUND_TRUTH_JOINTS_TOPIC,
                         names.ACTUATORS_APPLIED_TOPIC),
            PoseStamped: (names.STATE_END_EFFECTOR_TOPIC, names.GROUND_TRUTH_END_EFFECTOR_TOPIC),
            MarkerArray: (names.VISUALIZATION_MARKERS_TOPIC,)}
_MARKER_KINDS = {'ellipsoid': Marker.SPHERE, 'cylinder': Marker.CYLINDER, 'arrow': Marker.ARROW}


def _descriptor(spec: parameters.ParameterSpec) -> rcl.ParameterDescriptor:
    """Return the ROS descriptor of one declaration (its range where ROS holds one)."""
    desc = rcl.ParameterDescriptor(description=spec.ros_description(),
                                   read_only=spec.read_only, dynamic_typing=spec.dynamic)
    lo, hi = spec.range[:2] if spec.range is not None else (None, None)
    if lo is not None and spec.type == parameters.INTEGER:
        desc.integer_range = [rcl.IntegerRange(from_value=int(lo), to_value=int(hi))]
    elif lo is not None and spec.type == parameters.DOUBLE:
        desc.floating_point_range = [rcl.FloatingPointRange(from_value=float(lo),
                                                            to_value=float(hi))]
    return desc


def _ns_time(ns: int) -> Time:
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _succeeded(future: Any) -> bool:
    """Whether a report call was answered with success (a failed call: not)."""
    try:
        return bool(future.result().success)
    except Exception:  # noqa: BLE001 - a failed call is an unanswered report
        return False


class SimNode(Node):
    """Simulator node: plant, sim time, state streams, faults, lockstep or real time."""

    def __init__(self) -> None:
        super().__init__(names.SIM_NODE)
        self.config = SimConfig.from_parameters(self._declare())  # names a bad field
        # publishers first: the node's topics are on the graph while numba loads or,
        # on a fresh install, compiles the kernels (minutes)
        self._pubs: dict[str, Any] = {
            names.CLOCK_TOPIC: self.create_publisher(Clock, names.CLOCK_TOPIC, QOS_CLOCK_WRITER)}
        self._pubs.update({topic: self.create_publisher(kind, topic, QOS_STREAM_WRITER)
                           for kind, topics in _STREAMS.items() for topic in topics})
        self.published = dict.fromkeys(self._pubs, 0)
        # stamped on sim time (this node's own clock is the wall clock: the /clock source)
        self.status = diagnostics.StatusReporter(self, ROLE, stamp=self._status_stamp)
        cfg = self.config
        model = plant_model(UvmsModel.from_yaml(
            paths.resolve_config(cfg.model_config, 'uvms_model')), cfg)
        model.warm_up()  # numba cache load now, not in the first period
        self.model, self.plant = model, Plant(model, cfg)
        joints = [n for n in cfg.actuator_names if not n.startswith('thruster_')]
        self._streams = StreamEncoders(cfg.actuator_names, joints)
        self._cached: list[tuple[str, Any]] = []
        self._stopping = False
        self._lock = threading.RLock()  # a done callback may run inside a locked call
        self.loop = SimLoop(self.plant, cfg, self)
        self.create_subscription(JointState, names.ACTUATORS_COMMAND_TOPIC, self._on_command,
                                 QOS_STREAM)
        self.faults = FaultServices(self, list(cfg.actuator_names),
                                    names.sim_fault_inject_service, 'failed',
                                    on_change=self._locked(self.loop.set_failed))
        self._report_clients = {
            a: self.create_client(SetBool, names.allocator_fault_report_service(a))
            for a in cfg.actuator_names}
        self.create_service(Trigger, '~/reset', self._trigger(self.loop.reset))
        self.create_service(Trigger, '~/resume', self._trigger(self.loop.resume))
        self.add_on_set_parameters_callback(self._on_set_parameters)
        steady = RclpyClock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(self.loop.timer_period_s, self._locked(self.loop.on_timer),
                          clock=steady)
        self.create_timer(1.0, self.status_changed, clock=steady)
        with self._lock:
            self.loop.start()

    def _declare(self) -> dict[str, Any]:
        """Declare every parameter of :data:`PARAMETERS`; return the values set."""
        params: dict[str, Any] = {}
        empty = {parameters.DOUBLE_ARRAY: Parameter.Type.DOUBLE_ARRAY,
                 parameters.STRING_ARRAY: Parameter.Type.STRING_ARRAY}
        for spec in PARAMETERS:  # ROS infers no type from an empty array: given here
            default = empty[spec.type] if spec.default == [] else spec.default
            value = self.declare_parameter(spec.name, default, _descriptor(spec)).value
            if value is not None:
                params[spec.name] = list(value) if isinstance(value, list | tuple) else value
        return params

    def _locked(self, call: Callable[..., Any]) -> Callable[..., Any]:
        def run(*args: Any) -> Any:
            with self._lock:
                return call(*args)
        return run

    def _trigger(self, call: Callable[[], tuple[bool, str]]) -> Callable[..., Any]:
        def handle(_request: Trigger.Request, response: Trigger.Response) -> Any:
            with self._lock:
                response.success, response.message = call()
            self.get_logger().info(response.message)
            return response
        return handle

    def _status_stamp(self) -> Time:
        # sim time; t = 0 while the plant is still being built (numba loading)
        return _ns_time(self.loop.now_ns) if hasattr(self, 'loop') else Time()

    def _publish(self, topic: str, msg: Any) -> None:
        if self._stopping or not self.context.ok():  # never publish on a dying context
            return
        self._pubs[topic].publish(msg)
        self.published[topic] += 1

    # ------------------------------------------------------------------ the loop's port
    def publish_loop(self, stamp_ns: int, q_m: np.ndarray, w_m: np.ndarray) -> None:
        """Publish ``/clock`` and the measured odometry and joints (pre-built CDR)."""
        enc = self._streams
        self._cached = [(names.CLOCK_TOPIC, enc.clock(stamp_ns)),
                        (names.STATE_ODOMETRY_TOPIC, enc.odometry(stamp_ns, q_m[:6], w_m[:6])),
                        (names.STATE_JOINTS_TOPIC, enc.joints(stamp_ns, q_m[6:], w_m[6:]))]
        for topic, msg in self._cached:
            self._publish(topic, msg)

    def publish_record(self, stamp_ns: int, q_m: np.ndarray) -> None:
        """Publish the measured end effector, the ground truth and the applied efforts."""
        enc, ns = self._streams, stamp_ns
        q, w = self.plant.true_state()
        rest = [
            (names.STATE_END_EFFECTOR_TOPIC, enc.ee_pose(ns, *self.model.end_effector_pose(q_m))),
            (names.GROUND_TRUTH_ODOMETRY_TOPIC, enc.odometry(ns, q[:6], w[:6])),
            (names.GROUND_TRUTH_JOINTS_TOPIC, enc.joints(ns, q[6:], w[6:])),
            (names.GROUND_TRUTH_END_EFFECTOR_TOPIC,
             enc.ee_pose(ns, *self.model.end_effector_pose(q))),
            (names.ACTUATORS_APPLIED_TOPIC, enc.actuators(ns, self.plant.applied_efforts()))]
        for topic, msg in rest:
            self._publish(topic, msg)
        self._cached = self._cached + rest

    def republish(self) -> None:
        """Re-send the last state's messages."""
        for topic, msg in self._cached:
            self._publish(topic, msg)

    def publish_markers(self, stamp_ns: int) -> None:
        """Publish hull, links and thrusters of the true state (``world`` frame, ENU)."""
        q, _ = self.plant.true_state()
        arr = MarkerArray()
        for i, shape in enumerate(markers.shapes(self.model, q, self.plant.applied_efforts(),
                                                 self.plant.efficiency())):
            points, position, quat = markers.in_enu(shape)
            m = Marker(ns=shape.name, id=i, type=_MARKER_KINDS[shape.kind], action=Marker.ADD,
                       points=[Point(x=float(e[0]), y=float(e[1]), z=float(e[2]))
                               for e in points])
            m.header.stamp, m.header.frame_id = _ns_time(stamp_ns), names.WORLD_FRAME
            m.scale.x, m.scale.y, m.scale.z = (float(v) for v in shape.scale)
            m.color.r, m.color.g, m.color.b, m.color.a = shape.color
            m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(v) for v in position)
            o = m.pose.orientation
            o.x, o.y, o.z, o.w = quat
            arr.markers.append(m)
        self._publish(names.VISUALIZATION_MARKERS_TOPIC, arr)

    def send_report(self, actuator: str, faulty: bool,
                    on_answer: Callable[[bool], None] | None) -> bool:
        """Call the allocator's report service of ``actuator``; False: no server."""
        client = self._report_clients[actuator]
        if not client.service_is_ready():
            return False
        future = client.call_async(SetBool.Request(data=faulty))
        if on_answer is not None:
            answer = self._locked(on_answer)
            future.add_done_callback(lambda f: answer(_succeeded(f)))
        return True

    def log(self, level: str, message: str) -> None:
        """Log through the node's logger (the loop throttles its repeated warnings)."""
        if level == 'info':  # one call site per severity: rclpy refuses a change
            self.get_logger().info(message)
        else:
            self.get_logger().warning(message)

    def status_changed(self) -> None:
        """Publish ``/diagnostics`` now (also the 1 Hz timer)."""
        if self._stopping or not self.context.ok():
            return
        with self._lock:
            warn, message, values = self.loop.status()
        for topic, count in self.published.items():
            values[f'published.{topic}'] = count
        self.status.set(diagnostics.WARN if warn else diagnostics.OK, message, values)

    # ------------------------------------------------------------------ callbacks
    def _on_command(self, msg: JointState) -> None:
        stamp_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        with self._lock:
            self.loop.on_command(list(msg.name), list(msg.effort), stamp_ns)

    def _on_set_parameters(self, params: list[Parameter]) -> rcl.SetParametersResult:
        for p in params:
            if p.name != 'actuator_efficiency':
                continue
            value = list(p.value) if p.type_ == Parameter.Type.DOUBLE_ARRAY \
                and p.value is not None else None
            with self._lock:
                reason = self.loop.set_base_efficiency(value)
            if reason is not None:
                return rcl.SetParametersResult(successful=False, reason=reason)
        return rcl.SetParametersResult(successful=True)


def main(args: list[str] | None = None) -> None:
    """Run the node until SIGINT or SIGTERM; exit status 0 after a clean stop."""
    apply_ros_env_defaults()
    stop = threading.Event()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda _signum, _frame: stop.set())
    node: SimNode | None = None
    executor = make_executor()  # the EventsExecutor (uvms_msgs_py.shutdown)
    code = 0
    try:
        node = SimNode()
        executor.add_node(node)
        freeze_startup_heap()  # no full collection over the start-up heap in the loop
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.05)
    except (SimConfigError, ModelConfigError, InvalidParameterValueException,
            paths.ConfigNotFoundError) as exc:
        what = '' if isinstance(exc, paths.ConfigNotFoundError) else 'invalid configuration: '
        print(f'sim_node: {what}{exc}', file=sys.stderr)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for sig in (signal.SIGINT, signal.SIGTERM):  # a second signal must not kill the stop
            signal.signal(sig, signal.SIG_IGN)
        if node is not None:
            node._stopping = True  # no publish from here on
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown()
    if code:
        sys.exit(code)


if __name__ == '__main__':
    main()
