"""ROS node of the simulator (``ros2 run uvms_sim sim_node``): the plant on sim time.

The node owns simulation time: it publishes ``/clock``, the measured and the exact state,
the end-effector poses, the applied efforts, markers and ``/diagnostics``, all stamped
with the plant's time ``t_k = k T``. Every decision is in the core (``uvms_sim.Plant``,
``uvms_sim.CommandValidator``); this node converts messages and runs the lockstep
protocol of ``docs/architecture.md`` ("One control period") or a wall-clock timer.

Shutdown: rclpy's own signal handlers are off; SIGINT and SIGTERM set a flag that ends the
spin loop, and the context is shut down only after that loop, so no callback can run
(and publish) on an invalid context.
"""

from __future__ import annotations

import collections
from collections.abc import Callable
import math
import signal
import sys
import threading
import time
from typing import Any

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, PoseStamped
from nav_msgs.msg import Odometry
import numpy as np
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
import rclpy
from rclpy.clock import Clock as RclpyClock
from rclpy.clock import ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool, Trigger
from visualization_msgs.msg import Marker, MarkerArray

from uvms_model import ModelConfigError, UvmsModel
from uvms_msgs_py import diagnostics, frames, names, paths
from uvms_msgs_py.env import apply_ros_env_defaults
from uvms_msgs_py.faults import FaultServices
from uvms_msgs_py.qos import QOS_CLOCK_WRITER, QOS_STREAM, QOS_STREAM_WRITER
from uvms_msgs_py.shutdown import freeze_startup_heap, make_executor
from uvms_msgs_py.streams import StreamEncoders
from uvms_sim import markers
from uvms_sim.command import CommandValidator
from uvms_sim.config import (
    INTEGRATORS,
    JOINT_MODELS,
    MODEL_ERROR_MODES,
    SimConfig,
    SimConfigError,
    THRUSTER_MODELS,
    TIMING_MODES,
)
from uvms_sim.plant import Plant, plant_model

ROLE = (
    'simulates the plant: /clock, measured and ground-truth state, applied actuator '
    f'efforts ({names.ACTUATORS_APPLIED_TOPIC}); injects actuator faults'
)
STATE_TOPICS = (
    names.CLOCK_TOPIC, names.STATE_ODOMETRY_TOPIC, names.STATE_JOINTS_TOPIC,
    names.STATE_END_EFFECTOR_TOPIC, names.GROUND_TRUTH_ODOMETRY_TOPIC,
    names.GROUND_TRUTH_JOINTS_TOPIC, names.GROUND_TRUTH_END_EFFECTOR_TOPIC,
    names.ACTUATORS_APPLIED_TOPIC,
)
_PAPER_ACTUATORS = list(names.actuator_names(names.PAPER_NUM_JOINTS))

# (name, default, description, (lo, hi) or None, read_only, dynamic type)
_D = float
PARAMETERS: tuple[tuple[str, Any, str, tuple[float, float] | None, bool, bool], ...] = (
    ('model_config', 'uvms.yaml', "the plant's model file (share/uvms_model/config/ or a path)",
     None, True, False),
    ('actuator_names', _PAPER_ACTUATORS, 'actuators, model order (thruster_1..8, joint_1..n)',
     None, True, False),
    ('plant_rate_hz', 1000.0, 'plant integration rate (Hz)', (1.0, 1e6), True, False),
    ('control_rate_hz', 100.0, 'state publication and command hold rate (Hz); must equal '
     "the allocator's and divide plant_rate_hz", (0.1, 1e6), True, False),
    ('integrator', 'rk4', f'explicit integrator: {" | ".join(INTEGRATORS)}', None, True, False),
    ('thrusters.model', 'yoerger', f'thruster dynamics: {" | ".join(THRUSTER_MODELS)}', None,
     True, False),
    ('thrusters.yoerger.alpha', 0.064, 'Yoerger et al. 1990 alpha (1/rad), one or per '
     'thruster', None, True, True),
    ('thrusters.yoerger.thrust_coefficient', 0.0162, 'Yoerger et al. 1990 C_t '
     '(N s^2/rad^2), one or per thruster', None, True, True),
    ('thrusters.first_order.time_constant_s', 0.1, 'first-order thruster time constant (s), '
     'one or per thruster', None, True, True),
    ('joints.model', 'first_order', f'joint actuator dynamics: {" | ".join(JOINT_MODELS)}',
     None, True, False),
    ('joints.time_constant_s', 0.02, 'joint actuator time constant (s), one or per joint',
     None, True, True),
    ('noise.enabled', True, 'add Gaussian sensor noise to the measured state', None, True,
     False),
    ('noise.seed', 0, 'seed of the sensor noise', (0, 2**31 - 1), True, False),
    ('noise.position_mean_m', 1e-3, 'position noise mean (m)', None, True, False),
    ('noise.position_sd_m', 1e-3, 'position noise sd (m)', (0.0, 1e3), True, False),
    ('noise.angle_mean_rad', math.radians(0.01), 'angle noise mean (rad)', None, True, False),
    ('noise.angle_sd_rad', math.radians(0.05), 'angle noise sd (rad)', (0.0, 10.0), True,
     False),
    ('noise.linear_velocity_mean_mps', 1e-3, 'linear velocity noise mean (m/s)', None, True,
     False),
    ('noise.linear_velocity_sd_mps', 1e-3, 'linear velocity noise sd (m/s)', (0.0, 1e3), True,
     False),
    ('noise.angular_velocity_mean_radps', math.radians(0.01), 'angular rate noise mean '
     '(rad/s)', None, True, False),
    ('noise.angular_velocity_sd_radps', math.radians(0.05), 'angular rate noise sd (rad/s)',
     (0.0, 10.0), True, False),
    ('model_error.mode', 'nominal', f'plant model: {" | ".join(MODEL_ERROR_MODES)}', None, True,
     False),
    ('model_error.scale', 0.1, 'perturbation scale of the plant model (-)', (0.0, 0.99), True,
     False),
    ('model_error.seed', 1, 'seed of the model perturbation', (0, 2**31 - 1), True, False),
    ('current.velocity_ned', [0.0, 0.0, 0.0], 'water current, world_ned (m/s)', None, True,
     False),
    ('current.amplitude_ned', [0.0, 0.0, 0.0], 'sinusoidal current amplitude, world_ned '
     '(m/s)', None, True, False),
    ('current.period_s', 600.0, 'period of the current variation (s)', (1e-3, 1e9), True,
     False),
    ('initial_q', [0.0] * 6 + [1.0, -1.6, -0.4], 'initial coordinates (m, rad; world_ned)',
     None, True, False),
    ('initial_w', [0.0] * 9, 'initial body velocities (m/s, rad/s; FRD)', None, True, False),
    ('actuator_efficiency', [1.0] * 11, 'partial faults: thrust fraction per actuator '
     '(1 healthy, 0 failed); settable at run time', None, False, False),
    ('timing_mode', 'lockstep', f'{" | ".join(TIMING_MODES)}', None, True, False),
    ('realtime_factor', 1.0, 'realtime mode: sim seconds per wall second', (1e-3, 1e3), True,
     False),
    ('lockstep.timeout_s', 1.0, 'lockstep: wall seconds without a command before the '
     'period runs on command_timeout.action (a missed deadline)', (1e-3, 1e6), True, False),
    ('command_timeout.action', 'hold', 'when the controller falls silent (lockstep: '
     'lockstep.timeout_s; realtime: command_timeout.realtime_s): hold the last command or '
     'zero every actuator', None, True, False),
    ('command_timeout.realtime_s', 0.2, 'realtime: seconds (sim) without a new command '
     'before command_timeout.action applies', (1e-3, 1e6), True, False),
    ('realtime.start_paused', False, 'realtime: hold sim time at 0 (no state out) until '
     '/sim_node/resume, so a run starts when its controller holds the plan', None, True,
     False),
    ('lockstep.resend_interval_s', 0.1, 'lockstep: wall seconds between state re-sends',
     (1e-3, 1e6), True, False),
    ('fault_report', True, 'health monitor reports faults to the allocator', None, True, False),
    ('fault_detection_delay_s', 0.0, "health monitor delay (s sim; 'off': never)", None, True,
     True),
    ('fault_flag_below', 0.5, 'efficiency below which a fault is flagged', (0.0, 1.0), True,
     False),
    ('marker_rate_hz', 10.0, 'marker rate in sim time (Hz, 0: off)', (0.0, 1e6), True, False),
)
PAUSE_PARAMETER = 'lockstep.pause_times_s'
# Node-only parameters (display and diagnostics; the plant core never sees them).
MARKER_WALL_PARAMETER = 'marker_wall_rate_hz'
MARKER_WALL_DEFAULT = 10.0
LATENCY_WINDOW = 10_000  # control latencies kept for the p50/p99 of /diagnostics

# lockstep phases
_PAUSED, _REPORTING, _WAITING = 'paused', 'reporting faults', 'waiting for command'


def _descriptor(description: str, bounds: tuple[float, float] | None, read_only: bool,
                dynamic: bool, integer: bool) -> ParameterDescriptor:
    desc = ParameterDescriptor(description=description, read_only=read_only,
                               dynamic_typing=dynamic)
    if bounds is not None and integer:
        desc.integer_range = [IntegerRange(from_value=int(bounds[0]), to_value=int(bounds[1]))]
    elif bounds is not None:
        desc.floating_point_range = [FloatingPointRange(from_value=bounds[0],
                                                        to_value=bounds[1])]
    return desc


class SimNode(Node):
    """Simulator node: plant, sim time, state streams, faults, lockstep or real time."""

    def __init__(self) -> None:
        super().__init__(names.SIM_NODE)
        params: dict[str, Any] = {}
        for name, default, description, bounds, read_only, dynamic in PARAMETERS:
            value = self.declare_parameter(
                name, default, _descriptor(description, bounds, read_only, dynamic,
                                           isinstance(default, int)
                                           and not isinstance(default, bool))).value
            params[name] = list(value) if isinstance(value, list | tuple) else value
        pauses = self.declare_parameter(
            PAUSE_PARAMETER, Parameter.Type.DOUBLE_ARRAY,
            ParameterDescriptor(description='lockstep: sim times (s) to pause at until '
                                f'{names.SIM_RESUME_SERVICE} is called', read_only=True)).value
        if pauses is not None:
            params[PAUSE_PARAMETER] = list(pauses)
        self._marker_wall_rate = float(self.declare_parameter(
            MARKER_WALL_PARAMETER, MARKER_WALL_DEFAULT,
            _descriptor('markers at most this often in wall time (Hz, 0: no limit): a '
                        'display rate; lockstep at 5x real time would otherwise draw '
                        'marker_rate_hz x 5', (0.0, 1e6), True, False, False)).value)
        self.config = SimConfig.from_parameters(params)  # SimConfigError names the field
        # publishers first: the node's topics are on the graph while numba loads or,
        # on a fresh install, compiles the kernels (minutes)
        self._pubs: dict[str, Any] = {
            names.CLOCK_TOPIC: self.create_publisher(Clock, names.CLOCK_TOPIC, QOS_CLOCK_WRITER)}
        for topic, kind in ((names.STATE_ODOMETRY_TOPIC, Odometry),
                            (names.STATE_JOINTS_TOPIC, JointState),
                            (names.STATE_END_EFFECTOR_TOPIC, PoseStamped),
                            (names.GROUND_TRUTH_ODOMETRY_TOPIC, Odometry),
                            (names.GROUND_TRUTH_JOINTS_TOPIC, JointState),
                            (names.GROUND_TRUTH_END_EFFECTOR_TOPIC, PoseStamped),
                            (names.ACTUATORS_APPLIED_TOPIC, JointState),
                            (names.VISUALIZATION_MARKERS_TOPIC, MarkerArray)):
            self._pubs[topic] = self.create_publisher(kind, topic, QOS_STREAM_WRITER)
        self.published = dict.fromkeys(self._pubs, 0)
        # stamped on sim time, as every other node's status (this node's own clock is the
        # wall clock: it is the /clock source)
        self.status = diagnostics.StatusReporter(self, ROLE, stamp=self._status_stamp)

        model_path = paths.resolve_config(self.config.model_config, 'uvms_model')
        model = plant_model(UvmsModel.from_yaml(model_path), self.config)
        model.warm_up()  # numba cache load now, not in the first period
        self.plant = Plant(model, self.config)
        self.model = model
        self.validator = CommandValidator(self.config.actuator_names)
        cfg = self.config
        self._dt_ns = round(1e9 / cfg.plant_rate_hz)
        self._joint_names = [n for n in cfg.actuator_names if not n.startswith('thruster_')]
        self._streams = StreamEncoders(cfg.actuator_names, self._joint_names)
        self._base_efficiency = np.array(cfg.actuator_efficiency)

        # counters and lockstep state
        self.missed_deadlines = 0
        self.rejected_commands = 0
        self.stale_commands = 0
        self.undelivered_reports = 0
        self.last_rejection = 'none'
        self._held = np.zeros(self.model.n_actuators)
        self._got_first_command = False
        self._t_last_command = 0.0  # sim time of the last valid command (realtime)
        self._silent = False  # realtime: the controller is past its timeout
        self._phase = _WAITING
        self._pending_reports = 0
        self._report_deadline = 0.0
        self._cached: list[tuple[str, Any]] = []
        self._t_first_publish = 0.0
        self._t_last_publish = 0.0
        self._pauses = list(cfg.pause_times_s)
        self._paused_at: float | None = None
        self._first_state_due = False  # realtime: resumed, the state of t = 0 not yet out
        self._wall_start: float | None = None
        self._sim_start = 0.0
        self._next_marker_ns = 0
        self._next_marker_wall = 0.0
        # control latency: wall time from the state of t_k out to the command of t_k in
        self._state_wall: dict[int, float] = {}  # stamp (ns) -> monotonic time published
        self._latencies: collections.deque[float] = collections.deque(maxlen=LATENCY_WINDOW)
        self._held_stamp_ns = -1  # realtime: stamp of the command held for the next tick
        self.answered_in_period = 0  # realtime: states whose command came before the tick
        self.periods_after_first_command = 0  # realtime: ticks since the first command
        self._stopping = False
        self._lock = threading.RLock()  # a done callback may run inside a locked call

        # interfaces
        self.create_subscription(JointState, names.ACTUATORS_COMMAND_TOPIC, self._on_command,
                                 QOS_STREAM)
        self.faults = FaultServices(self, list(cfg.actuator_names),
                                    names.sim_fault_inject_service, 'failed',
                                    on_change=self._on_inject)
        self._report_clients = {
            a: self.create_client(SetBool, names.allocator_fault_report_service(a))
            for a in cfg.actuator_names}
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.create_service(Trigger, '~/resume', self._on_resume)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        steady = RclpyClock(clock_type=ClockType.STEADY_TIME)
        if cfg.timing_mode == 'realtime':
            self.create_timer(cfg.control_period / cfg.realtime_factor, self._realtime_tick,
                              clock=steady)
        else:
            self.create_timer(min(0.01, cfg.lockstep_resend_interval_s / 2.0),
                              self._lockstep_watchdog, clock=steady)
        self.create_timer(1.0, self._report, clock=steady)
        if cfg.timing_mode == 'realtime' and cfg.realtime_start_paused:
            # sim time stays at 0 until ~/resume: a harness resumes once the controller
            # holds the plan, so the plan's t = 0 is the run's (planning takes seconds)
            self._phase, self._paused_at = _PAUSED, self.plant.time
            self.get_logger().info(f'paused at t = {self.plant.time:.6f} s; call '
                                   f'{names.SIM_RESUME_SERVICE}')
        elif cfg.timing_mode == 'realtime':
            self._publish_state(fresh=True)
        else:
            self._start_period()
        self._report()

    # ------------------------------------------------------------------ helpers
    @property
    def _now_ns(self) -> int:
        return self.plant.step_count * self._dt_ns

    def _stamp(self) -> Time:
        ns = self._now_ns
        return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)

    def _status_stamp(self) -> Time:
        # sim time; t = 0 while the plant is still being built (numba loading)
        return self._stamp() if hasattr(self, 'plant') else Time()

    def _publish(self, topic: str, msg: Any) -> None:
        if self._stopping or not self.context.ok():  # never publish on a dying context
            return
        self._pubs[topic].publish(msg)
        self.published[topic] += 1

    def _effective_efficiency(self) -> np.ndarray:
        eff = self._base_efficiency.copy()
        for a in self.faults.faulty:
            eff[self.config.actuator_names.index(a)] = 0.0
        return eff

    def _apply_efficiency(self) -> None:
        eff = self._effective_efficiency()
        now = self.plant.efficiency()
        for i, a in enumerate(self.config.actuator_names):
            if eff[i] != now[i]:
                self.plant.set_actuator_efficiency(a, float(eff[i]))

    # ------------------------------------------------------------------ state streams
    def _publish_state(self, fresh: bool) -> None:
        """Publish the state at ``t_k`` (fresh: measure now; else re-send the same messages).

        The controller's inputs go out first (``/clock``, measured odometry and joints):
        the allocator computes while this node builds and sends the rest (end effector,
        ground truth, applied efforts, markers), which no one in the loop waits for.
        """
        if fresh:
            q_m, w_m = self.plant.measure()  # one noise draw per control instant
            loop = self._loop_messages(q_m, w_m)
            for topic, msg in loop:
                self._publish(topic, msg)
            now = time.monotonic()
            self._state_wall[self._now_ns] = now
            while len(self._state_wall) > 64:  # answers older than 64 periods: never
                del self._state_wall[next(iter(self._state_wall))]
            self._t_first_publish = now
            if self._wall_start is None and self._got_first_command:
                self._wall_start, self._sim_start = now, self.plant.time
            rest = self._record_messages(q_m)
            for topic, msg in rest:
                self._publish(topic, msg)
            self._cached = loop + rest
        else:
            for topic, msg in self._cached:
                self._publish(topic, msg)
        self._t_last_publish = time.monotonic()
        if fresh and self.config.marker_rate_hz > 0.0 and self._now_ns >= self._next_marker_ns \
                and self._t_last_publish >= self._next_marker_wall:
            self._publish(names.VISUALIZATION_MARKERS_TOPIC, self._markers())
            self._next_marker_ns = self._now_ns + round(1e9 / self.config.marker_rate_hz)
            if self._marker_wall_rate > 0.0:
                self._next_marker_wall = self._t_last_publish + 1.0 / self._marker_wall_rate

    def _loop_messages(self, q_m: np.ndarray, w_m: np.ndarray) -> list[tuple[str, bytes]]:
        """``/clock`` and the measured odometry and joints of ``t_k``: what the loop needs.

        Pre-built CDR (:class:`uvms_msgs_py.streams.StreamEncoders`): the bytes the
        in-process twin records, without rclpy's message conversion.
        """
        enc, ns = self._streams, self._now_ns
        return [(names.CLOCK_TOPIC, enc.clock(ns)),
                (names.STATE_ODOMETRY_TOPIC, enc.odometry(ns, q_m[:6], w_m[:6])),
                (names.STATE_JOINTS_TOPIC, enc.joints(ns, q_m[6:], w_m[6:]))]

    def _record_messages(self, q_m: np.ndarray) -> list[tuple[str, bytes]]:
        """Return the measured end effector, the ground truth and the applied efforts."""
        enc, ns = self._streams, self._now_ns
        q, w = self.plant.true_state()
        return [
            (names.STATE_END_EFFECTOR_TOPIC, enc.ee_pose(ns, *self.model.end_effector_pose(q_m))),
            (names.GROUND_TRUTH_ODOMETRY_TOPIC, enc.odometry(ns, q[:6], w[:6])),
            (names.GROUND_TRUTH_JOINTS_TOPIC, enc.joints(ns, q[6:], w[6:])),
            (names.GROUND_TRUTH_END_EFFECTOR_TOPIC,
             enc.ee_pose(ns, *self.model.end_effector_pose(q))),
            (names.ACTUATORS_APPLIED_TOPIC, enc.actuators(ns, self.plant.applied_efforts()))]

    def _note_latency(self, stamp_ns: int) -> None:
        """Record the control latency of a command stamped ``stamp_ns`` (received now)."""
        sent = self._state_wall.pop(stamp_ns, None)
        if sent is not None:
            self._latencies.append(time.monotonic() - sent)

    def latency_percentiles(self) -> tuple[float, float] | None:
        """Control latency p50 and p99 (s) over the last :data:`LATENCY_WINDOW` commands."""
        if not self._latencies:
            return None
        p50, p99 = np.percentile(np.fromiter(self._latencies, float), (50.0, 99.0))
        return float(p50), float(p99)

    def _markers(self) -> MarkerArray:
        stamp = self._stamp()
        q, _ = self.plant.true_state()
        arr = MarkerArray()
        kinds = {'ellipsoid': Marker.SPHERE, 'cylinder': Marker.CYLINDER, 'arrow': Marker.ARROW}
        for i, shape in enumerate(markers.shapes(self.model, q, self.plant.applied_efforts(),
                                                 self.plant.efficiency())):
            m = Marker()
            m.header.stamp = stamp
            m.header.frame_id = names.WORLD_FRAME
            m.ns = shape.name
            m.id = i
            m.type = kinds[shape.kind]
            m.action = Marker.ADD
            m.scale.x, m.scale.y, m.scale.z = (float(v) for v in shape.scale)
            m.color.r, m.color.g, m.color.b, m.color.a = shape.color
            if shape.end is not None:
                m.pose.orientation.w = 1.0
                for p in (shape.position, shape.end):
                    e = frames.ned_to_enu(p)
                    m.points.append(Point(x=float(e[0]), y=float(e[1]), z=float(e[2])))
            else:
                e = frames.ned_to_enu(shape.position)
                m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(v) for v in e)
                qx, qy, qz, qw = frames.quaternion_from_rotation(
                    frames.rotation_ned_to_enu(shape.rotation))
                o = m.pose.orientation
                o.x, o.y, o.z, o.w = float(qx), float(qy), float(qz), float(qw)
            arr.markers.append(m)
        return arr

    # ------------------------------------------------------------------ lockstep
    def _start_period(self) -> None:
        """Run steps 1-3 of one control period at ``t_k``: pause, fault reports, state out."""
        t = self.plant.time
        half = 0.5 * self.config.control_period
        while self._pauses and self._pauses[0] < t - half:  # a pause time already passed
            self._pauses.pop(0)
        if self._pauses and abs(self._pauses[0] - t) <= half:
            self._pauses.pop(0)
            self._phase, self._paused_at = _PAUSED, t
            self.get_logger().info(f'paused at t = {t:.6f} s; call {names.SIM_RESUME_SERVICE}')
            self._report()
            return
        self._deliver_reports(wait=True)
        if self._pending_reports:
            self._phase = _REPORTING
            return
        self._phase = _WAITING
        self._publish_state(fresh=True)

    def _deliver_reports(self, wait: bool) -> None:
        for actuator, efficiency in self.plant.due_fault_reports():
            client = self._report_clients[actuator]
            if not client.service_is_ready():
                self.undelivered_reports += 1
                self.get_logger().warning(
                    f'fault report of {actuator} not delivered: no '
                    f'{names.allocator_fault_report_service(actuator)} server')
                continue
            future = client.call_async(SetBool.Request(data=bool(efficiency < 1.0)))
            if wait:
                self._pending_reports += 1
                future.add_done_callback(self._on_report_answer)
        self._report_deadline = time.monotonic() + self.config.lockstep_timeout_s

    def _on_report_answer(self, _future: Any) -> None:
        with self._lock:
            if self._pending_reports == 0 or self._phase != _REPORTING:
                return
            self._pending_reports -= 1
            if self._pending_reports == 0:
                self._phase = _WAITING
                self._publish_state(fresh=True)

    def _silent_controller(self) -> str:
        """Apply ``command_timeout.action`` to the held command; return what was done."""
        if self.config.command_timeout_action == 'zero':
            self._held = np.zeros(self.model.n_actuators)
            return 'every actuator commanded to zero'
        return 'last command held'

    def _finish_period(self, command: np.ndarray) -> None:
        """Step 5: integrate ``[t_k, t_k+1]`` with ``command`` held, then the next period."""
        self._held = command
        self.plant.advance(command, self.config.control_period)
        self._start_period()

    def _on_command(self, msg: JointState) -> None:
        with self._lock:
            check = self.validator.check(list(msg.name), list(msg.effort))
            if not check.accepted or check.command is None:
                self.rejected_commands += 1
                self.last_rejection = f't = {self.plant.time:.3f} s: {check.reason}'
                self.get_logger().warning(f'command rejected ({check.reason}); last valid '
                                          'command held', throttle_duration_sec=1.0)
                return
            stamp_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            self._note_latency(stamp_ns)
            if self.config.timing_mode == 'realtime':
                if stamp_ns < self._held_stamp_ns:
                    # an answer to an older state after a newer one: never replaces it
                    self.stale_commands += 1
                    return
                self._held = check.command  # latest valid command, used at the next tick
                self._held_stamp_ns = stamp_ns
                self._got_first_command = True
                self._t_last_command = self.plant.time
                if self._silent:
                    self.get_logger().info(f'commands again at t = {self.plant.time:.3f} s')
                self._silent = False
                return
            if self._phase != _WAITING or stamp_ns != self._now_ns:
                self.stale_commands += 1
                return
            self._got_first_command = True
            self._finish_period(check.command)

    def _lockstep_watchdog(self) -> None:
        with self._lock:
            now = time.monotonic()
            cfg = self.config
            if self._phase == _REPORTING and now > self._report_deadline:
                self.undelivered_reports += self._pending_reports
                self.get_logger().warning('fault report unanswered: going on')
                self._pending_reports = 0
                self._phase = _WAITING
                self._publish_state(fresh=True)
            elif self._phase == _WAITING:
                if self._got_first_command and now - self._t_first_publish > \
                        cfg.lockstep_timeout_s:
                    self.missed_deadlines += 1
                    action = self._silent_controller()
                    self.get_logger().warning(
                        f'no command for t = {self.plant.time:.3f} s within '
                        f'{cfg.lockstep_timeout_s} s: {action} (missed deadline '
                        f'{self.missed_deadlines})', throttle_duration_sec=1.0)
                    self._finish_period(self._held)
                elif now - self._t_last_publish > cfg.lockstep_resend_interval_s:
                    self._publish_state(fresh=False)

    # ------------------------------------------------------------------ real time
    def _realtime_tick(self) -> None:
        with self._lock:
            if self._phase == _PAUSED:  # realtime.start_paused, until ~/resume
                return
            if self._first_state_due:  # resumed: the state of t = 0 gets a whole period
                self._first_state_due = False
                self._publish_state(fresh=True)
                return
            if self._wall_start is None:
                self._wall_start, self._sim_start = time.monotonic(), self.plant.time
            self._deliver_reports(wait=False)
            if self._got_first_command:
                # The deadline of the state of t_k is this tick: a held command with
                # another stamp means the period to t_k+1 runs on a stale command.
                self.periods_after_first_command += 1
                if self._held_stamp_ns == self._now_ns:
                    self.answered_in_period += 1
                else:
                    self.missed_deadlines += 1
            silent = self.plant.time - self._t_last_command
            if self._got_first_command and silent > self.config.realtime_command_timeout_s:
                if not self._silent:
                    action = self._silent_controller()
                    self.get_logger().warning(
                        f'no command for {silent:.3f} s at t = {self.plant.time:.3f} s: '
                        f'{action}', throttle_duration_sec=1.0)
                    self._silent = True
            self.plant.advance(self._held, self.config.control_period)
            self._publish_state(fresh=True)

    # ------------------------------------------------------------------ services
    def _on_inject(self, _actuator: str, _faulty: bool) -> None:
        with self._lock:
            self._apply_efficiency()
            self._report()

    def _on_reset(self, _request: Trigger.Request, response: Trigger.Response
                  ) -> Trigger.Response:
        with self._lock:
            self.plant.reset()
            self._held = np.zeros(self.model.n_actuators)
            if self._phase == _WAITING:
                self._publish_state(fresh=True)
            response.success = True
            response.message = (f'initial state restored at t = {self.plant.time:.6f} s '
                                '(time and faults kept)')
            self.get_logger().info(response.message)
            return response

    def _on_resume(self, _request: Trigger.Request, response: Trigger.Response
                   ) -> Trigger.Response:
        with self._lock:
            if self._phase != _PAUSED:
                response.success = False
                response.message = 'not paused'
                return response
            response.success = True
            response.message = f'resumed at t = {self.plant.time:.6f} s'
            self._paused_at = None
            if self.config.timing_mode == 'realtime':  # the next tick sends t = 0
                self._phase, self._first_state_due = _WAITING, True
                self._report()
                return response
            self._deliver_reports(wait=True)
            if self._pending_reports:
                self._phase = _REPORTING
            else:
                self._phase = _WAITING
                self._publish_state(fresh=True)
            return response

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        for p in params:
            if p.name != 'actuator_efficiency':
                continue
            value = p.value
            n = self.config.n_actuators
            if p.type_ != Parameter.Type.DOUBLE_ARRAY or value is None or len(value) != n:
                return SetParametersResult(
                    successful=False, reason=f'actuator_efficiency: {n} doubles needed, '
                    'one per actuator_names entry')
            bad = [v for v in value if not (math.isfinite(v) and 0.0 <= v <= 1.0)]
            if bad:
                return SetParametersResult(
                    successful=False,
                    reason=f'actuator_efficiency: entries must be in [0, 1] (got {bad})')
            with self._lock:
                self._base_efficiency = np.array(value, dtype=np.float64)
                self._apply_efficiency()
        return SetParametersResult(successful=True)

    # ------------------------------------------------------------------ diagnostics
    def _report(self) -> None:
        if self._stopping or not self.context.ok():
            return
        cfg = self.config
        # The pause comes first: the harness waits for 'paused at t = <t> s' (and the
        # `paused_at_s` key) before it plays the events of that instant.
        if self._phase == _PAUSED:
            state = f'{cfg.timing_mode}: paused at t = {self._paused_at} s'
        elif cfg.timing_mode == 'lockstep' and not self._got_first_command:
            state = f'lockstep: {self._phase} (first command: no deadline)'
        elif self._silent:
            state = (f'{cfg.timing_mode}: running, controller silent '
                     f'({cfg.command_timeout_action})')
        else:
            state = f'{cfg.timing_mode}: running'
        level = diagnostics.WARN if (self.missed_deadlines or self.rejected_commands) \
            else diagnostics.OK
        rtf = 'n/a'
        if self._wall_start is not None:
            wall = time.monotonic() - self._wall_start
            if wall > 0:
                rtf = f'{(self.plant.time - self._sim_start) / wall:.2f}'
        eff = self.plant.efficiency()
        latency = self.latency_percentiles()
        values: dict[str, object] = {
            'timing_mode': cfg.timing_mode,
            'sim_time_s': f'{self.plant.time:.3f}',
            'paused_at_s': 'none' if self._paused_at is None or self._phase != _PAUSED
            else repr(self._paused_at),
            'real_time_factor': rtf,
            'missed_deadlines': self.missed_deadlines,
            'rejected_commands': self.rejected_commands,
            'last_rejection': self.last_rejection,
            'stale_commands': self.stale_commands,
            'states_answered_in_period': self.answered_in_period,
            'periods_after_first_command': self.periods_after_first_command,
            'control_latency_p50_ms': 'n/a' if latency is None else f'{latency[0] * 1e3:.3f}',
            'control_latency_p99_ms': 'n/a' if latency is None else f'{latency[1] * 1e3:.3f}',
            'control_latencies': len(self._latencies),
            'command_timeout_action': cfg.command_timeout_action,
            'controller_silent': 'yes' if self._silent else 'no',
            'undelivered_fault_reports': self.undelivered_reports,
            'failed_actuators': ', '.join(self.faults.faulty) or 'none',
            'actuator_efficiency': ', '.join(f'{v:g}' for v in eff),
            'thruster_model': cfg.thrusters.model,
            'current_ned_mps': ', '.join(f'{v:g}' for v in self.plant.current_velocity()),
        }
        for topic, count in self.published.items():
            values[f'published.{topic}'] = count
        self.status.set(level, state, values)


def main(args: list[str] | None = None) -> None:
    """Run the node until SIGINT or SIGTERM; exit status 0 after a clean stop."""
    apply_ros_env_defaults()
    stop = threading.Event()

    def request_stop(_signum: int, _frame: Any) -> None:
        stop.set()

    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    previous: dict[int, Callable[..., Any] | int | None] = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        previous[sig] = signal.signal(sig, request_stop)
    node: SimNode | None = None
    executor = make_executor()  # the EventsExecutor (uvms_msgs_py.shutdown)
    code = 0
    try:
        node = SimNode()
        executor.add_node(node)
        freeze_startup_heap()  # no full collection over the start-up heap in the loop
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.05)
    except (SimConfigError, ModelConfigError) as exc:
        print(f'sim_node: invalid configuration: {exc}', file=sys.stderr)
        code = 2
    except paths.ConfigNotFoundError as exc:
        print(f'sim_node: {exc}', file=sys.stderr)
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
