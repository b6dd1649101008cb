"""ROS node of the motion planner (``ros2 run uvms_planner planner_node``).

The node declares every :class:`~uvms_planner.config.PlannerConfig` parameter (dotted
names, descriptions, ranges), validates them at start (an invalid value stops the node
with a message naming the field), plans with :func:`uvms_planner.plan` in a worker
thread, and publishes the whole plan on ``/uvms/reference/joint_trajectory``, the
planner's own target path on ``/uvms/reference/task_path`` and the scenario's exact path
on ``/uvms/reference/exact_task_path`` (all latched). ``~/replan`` (std_srvs/Trigger)
plans again from the latest measured state with the current parameters, stamped now.
A ``ros2 param set`` is validated (refused with the reason) and takes effect at the next
replan. ``/diagnostics`` carries :meth:`~uvms_planner.planner.Plan.summary`.
"""

from __future__ import annotations

import signal
import sys
import threading
import time
from typing import Any

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry, Path
import numpy as np
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
import rclpy
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from uvms_model import ModelConfigError, UvmsModel
from uvms_msgs_py import convert, diagnostics, names, paths, qos
from uvms_msgs_py.env import apply_ros_env_defaults
from uvms_msgs_py.shutdown import freeze_startup_heap, make_executor
import uvms_planner as up
from uvms_planner import plan_cache, replan
from uvms_planner.bands import derive_bands

ROLE = (
    f'plans the whole-body reference: {names.REFERENCE_TRAJECTORY_TOPIC}, '
    f'{names.REFERENCE_TASK_PATH_TOPIC}, {names.REFERENCE_EXACT_TASK_PATH_TOPIC} (latched)'
)
READ_ONLY = ('model_config', 'subsystems.names')

DESCRIPTIONS: dict[str, str] = {
    'method': 'udmp_partial (Case I), udmp_total (Case II) or cmp (baseline)',
    'model_config': 'model YAML: bare name in share/uvms_model/config, or a path',
    'initial_state_source': 'configured (initial_q) or measured (first /uvms/state/*)',
    'initial_q': 'initial generalized coordinates [x y z roll pitch yaw joints] (m, rad)',
    'start_time': 'sim time of the first point of the plan (s); -1: when it is ready',
    'periods': 'number of path periods planned',
    'internal_rate_hz': 'integration rate of the dense plan (Hz)',
    'output_rate_hz': 'rate of the JointTrajectory points (Hz)',
    'harmonics': 'Fourier truncation order p1',
    'path.preset': 'square, rectangle, circle, figure_eight, depth_square or waypoints',
    'path.size': 'k: half side / radius (m)',
    'path.aspect': 'rectangle / figure-eight aspect ratio (-)',
    'path.depth_amplitude': 'depth_square: z half side (m)',
    'path.period': 'path period 2L (s)',
    'path.anchor': 'start (first point at the initial end effector) or center',
    'path.offset': 'path centre offset from the initial end effector, anchor center (m)',
    'path.coordinates': 'task coordinates the path constrains (x y z roll pitch yaw)',
    'weights.damping_exponent': 'h_i = (2 zeta_i)^e (0: unity weights)',
    'weights.rotation_length': 'length (m) that weighs rotations as speeds: h_rot = h l^2',
    'drag.enabled': 'null-space drag minimization (Sec. 2.4)',
    'drag.position_gradient_time': 'weight of dp/dq in grad p (s)',
    'drag.gradient_rate_hz': 'drag gradient evaluation rate (Hz)',
    'posture.stiffness': 'null-space pull to the initial configuration (1/s^2)',
    'posture.damping': 'null-space damping of each band (1/s)',
    'clik.frequency': 'closed-loop inverse kinematics bandwidth (Hz)',
    'clik.band_exchange_frequency': 'band-share feedback bandwidth (Hz)',
    'realizability.policy': 'reassign (to the next slower band) or filter (remove)',
    'realizability.rank_tolerance': 'relative singular-value threshold (-)',
    'singularity.damping_threshold': 'singular value below which a band is damped (m/rad)',
    'singularity.max_damping': 'damping factor lambda at the singularity (m/rad)',
    'singularity.avoidance_threshold': 'singular value below which the arm is pushed away (m/rad)',
    'singularity.avoidance_gain': 'gain of the singularity-avoidance null-space term (rad^2/s^2)',
    'singularity.gradient_rate_hz': 'avoidance gradient evaluation rate (Hz)',
    'time_scaling.mode': 'none or auto (stretch the period until feasible)',
    'time_scaling.limit_fraction': 'allowed fraction of every actuator limit (-)',
    'time_scaling.max_scale': 'longest period tried, x path.period (-)',
    'time_scaling.tolerance': 'relative accuracy of the chosen period (-)',
    'time_scaling.scan_step': 'relative step of the period scan (-)',
    'feasibility.rate_hz': 'sample rate of the feasibility report (Hz)',
    'feasibility.faults.times': 'availability schedule: sim time of each change (s)',
    'feasibility.faults.actuators': 'availability schedule: actuator of each change',
    'feasibility.faults.efficiencies': 'availability schedule: efficiency from then (0..1)',
    'feasibility.availability': 'scheduled (the faults above) or worst_bracket',
    'feasibility.ensemble.size': 'perturbed models in the demand ensemble',
    'feasibility.ensemble.scale': 'model error of the ensemble (-)',
    'feasibility.ensemble.seed': 'seed of the first perturbed model',
    'feasibility.lag.thruster_time_constant': 'thruster lag compensated by the law (s)',
    'feasibility.lag.joint_time_constant': 'joint actuator lag compensated by the law (s)',
    'feasibility.bound_lp': 'evaluate the min-max LP bound on the final plan',
    'lead.in_periods': 'lead-in from rest, in path periods',
    'lead.out_periods': 'lead-out to rest, in path periods',
    'level.max_roll_pitch': 'bound on the plan roll and pitch (rad)',
    'level.policy': 'warn or refuse a plan beyond level.max_roll_pitch',
    'cmp.blend_fraction': 'CMP parabolic blend time / shortest segment (-)',
    'cmp.vertices': 'CMP polygon vertices of a smooth path',
    'subsystems.names': 'subsystems from the slowest to the fastest',
}
# Node-only parameters (not the planner core's): the state subscription while idle.
NODE_PARAMETERS: dict[str, tuple[float, str]] = {
    'idle.after_s': (5.0, 'with a plan and a measured state, and no replan for this long '
                     '(s, wall), the node drops its state subscriptions (the 100 Hz state '
                     'is then not delivered to it: off the control loop); -1: never'),
    'idle.replan_state_wait_s': (2.0, 'an idle ~/replan subscribes again and waits this '
                                 'long (s, wall) for a measured state'),
}
# The onboard fault response (uvms_planner.replan, docs/planner.md "Fault response"):
# (default, description, (lo, hi) or None); validated by FaultResponseConfig.
_FR = replan.FaultResponseConfig()
RESPONSE_PARAMETERS: dict[str, tuple[Any, str, tuple[float, float] | None]] = {
    'fault_response.mode': (_FR.mode, 'replan (answer every availability change on '
                            f'{names.ACTUATORS_AVAILABILITY_TOPIC} with a continuation of '
                            'the plan) or none', None),
    'fault_response.delay_s': (_FR.delay_s, 'splice time after the change (s of sim time)',
                               (0.0, 60.0)),
    'fault_response.ramp_s': (_FR.ramp_s, 'phase-rate ramp of a re-timing (s)', (1e-3, 600.0)),
    'fault_response.stop_s': (_FR.stop_s, 'ramp to rest of a controlled stop (s)',
                              (1e-3, 600.0)),
    'fault_response.min_rate': (_FR.min_rate, 'slowest phase rate tried before a stop (-)',
                                (1e-3, 1.0)),
    'fault_response.rate_tolerance': (_FR.rate_tolerance, 'relative accuracy of the rate (-)',
                                      (1e-6, 0.5)),
    'fault_response.search_rate_hz': (_FR.search_rate_hz, 'demand sample rate of the rate '
                                      'search (Hz)', (1.0, 1000.0)),
    'fault_response.rank_tolerance': (_FR.rank_tolerance, 'relative singular value below '
                                      'which a wrench direction is lost (-)', (0.0, 1.0)),
}
RANGES: dict[str, tuple[float, float]] = {
    'path.size': (0.0, 100.0), 'path.period': (0.1, 1e5), 'internal_rate_hz': (50.0, 20000.0),
    'output_rate_hz': (1.0, 1000.0), 'time_scaling.limit_fraction': (0.0, 1.0),
    'time_scaling.max_scale': (1.0, 100.0), 'start_time': (-1.0, 1e9),
    'weights.rotation_length': (1e-3, 100.0),
}


# Arrays that may be empty: declared by type (an empty default has none).
_ARRAY_TYPES = {
    'feasibility.faults.times': Parameter.Type.DOUBLE_ARRAY,
    'feasibility.faults.actuators': Parameter.Type.STRING_ARRAY,
    'feasibility.faults.efficiencies': Parameter.Type.DOUBLE_ARRAY,
}


def _descriptor(name: str, value: Any) -> ParameterDescriptor:
    base = name.split('.')[-1] if name.startswith('subsystems.') else name
    desc = DESCRIPTIONS.get(name) or {
        'coordinates': 'generalized coordinates of this subsystem (or joints)',
        'natural_frequency_hz': 'natural frequency (Hz)',
        'damping_ratio': 'damping ratio zeta (-)',
        'kappa': 'drag null-space gain of its band (1/kg)',
    }.get(base, name)
    d = ParameterDescriptor(description=desc, read_only=name in READ_ONLY
                            or name.endswith('.coordinates') and name.startswith('subsystems.'))
    if name in RANGES and isinstance(value, float):
        lo, hi = RANGES[name]
        d.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi)]
    if name == 'periods':
        d.integer_range = [IntegerRange(from_value=1, to_value=1000)]
    return d


def base_names(defaults: dict[str, Any], sub_names: list[str]) -> set[str]:
    """Return every parameter name the planner declares."""
    out = {k for k in defaults if not k.startswith('subsystems.')}
    for n in sub_names:
        out |= {f'subsystems.{n}.{key}' for key in ('coordinates', 'natural_frequency_hz',
                                                     'damping_ratio', 'kappa')}
    return out


def model_path(value: str) -> Any:
    """Resolve the planner's model file (``share/uvms_model/config/`` or ``uvms_planner``'s)."""
    try:
        return paths.resolve_config(value, 'uvms_model')
    except paths.ConfigNotFoundError:
        return paths.resolve_config(value, 'uvms_planner')


def _load_model(value: str) -> UvmsModel:
    return UvmsModel.from_yaml(model_path(value))


def plan_messages(plan: up.Plan, model: UvmsModel) -> tuple[JointTrajectory, Path]:
    """Return the plan's ``JointTrajectory`` and task ``Path`` (what the node publishes).

    Module-level so that the in-process run (``uvms_bringup``) publishes exactly the
    node's messages.
    """
    times, q, qd, qdd = plan.trajectory_points()
    stamp = convert.time_to_msg(plan.start_time)
    trajectory = convert.trajectory_to_msg(list(plan.coordinate_names), times, q, qd, qdd,
                                           stamp)
    pos = np.empty((times.size, 3))
    rot = np.empty((times.size, 3, 3))
    target = plan.task_sample(times)
    for i in range(times.size):
        pos[i], rot[i] = model.end_effector_pose(q[i])
        for j, c in enumerate(plan.task_coordinates):
            if c in ('x', 'y', 'z'):
                pos[i, ('x', 'y', 'z').index(c)] = target[i, j]
    return trajectory, convert.path_to_msg(times, pos, rot, stamp)


def exact_path_message(plan: up.Plan, model: UvmsModel) -> Path:
    """Return the exact task path ``Plan.raw_task_path`` as a ``Path`` (same times, stamp).

    The scenario's literal path ``f(s(t)) + offset`` (the square itself, not its series
    or the CMP blends) at the plan's path phase, lead-in/out included; coordinates the
    path does not constrain, and the orientation, from FK of the plan.
    """
    times, q, _, _ = plan.trajectory_points()
    stamp = convert.time_to_msg(plan.start_time)
    pos = np.empty((times.size, 3))
    rot = np.empty((times.size, 3, 3))
    exact = np.stack([np.interp(times, plan.times, plan.raw_task_path[:, i])
                      for i in range(plan.raw_task_path.shape[1])], axis=-1)
    for i in range(times.size):
        pos[i], rot[i] = model.end_effector_pose(q[i])
        for j, c in enumerate(plan.task_coordinates):
            if c in ('x', 'y', 'z'):
                pos[i, ('x', 'y', 'z').index(c)] = exact[i, j]
    return convert.path_to_msg(times, pos, rot, stamp)


def decision_diagnostics(decision: replan.Decision, stamp: Time) -> DiagnosticArray:
    """Return the planner's ``/diagnostics`` status of a fault response (twin: in its bag)."""
    from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

    level = diagnostics.OK if decision.action == 'keep' else diagnostics.WARN
    msg = DiagnosticArray()
    msg.header.stamp = stamp
    values = [KeyValue(key='role', value=ROLE)] + [
        KeyValue(key=k, value=str(v)) for k, v in decision.summary().items()]
    msg.status = [DiagnosticStatus(level=level, name=f'/{names.PLANNER_NODE}',
                                   message=f'fault response: {decision.reason}',
                                   hardware_id=diagnostics.HARDWARE_ID, values=values)]
    return msg


def load_model(value: str) -> UvmsModel:
    """Load the planner's model file (``share/uvms_model/config/`` or ``uvms_planner``'s)."""
    return _load_model(value)


class PlannerNode(Node):
    """Plans on start (or on the first measured state) and on ``~/replan``."""

    def __init__(self) -> None:
        super().__init__(names.PLANNER_NODE)
        self._state_subs: list[Any] = []
        self.plan: up.Plan | None = None
        self.status = diagnostics.StatusReporter(self, ROLE)
        self._set_status(diagnostics.OK, 'starting', {'plan': 'none'})
        self._lock = threading.Lock()
        self._busy = False
        self._measured_q: np.ndarray | None = None
        self._odom: np.ndarray | None = None
        self._joints: np.ndarray | None = None
        self._closed = False
        self._publish_lock = threading.Lock()
        self.config, self.model = self._declare_and_validate()
        self.response = self._declare_response()
        self._answered = np.ones(self.model.n_actuators)  # the availability planned for
        self._availability: tuple[float, np.ndarray] | None = None  # latest, unanswered
        self._decisions: list[replan.Decision] = []
        self._pending: up.PlannerConfig | None = None
        self._idle_after_s, self._replan_wait_s = (
            float(self.declare_parameter(name, default, ParameterDescriptor(
                description=text, read_only=True, floating_point_range=[
                    FloatingPointRange(from_value=-1.0, to_value=1e6)])).value)
            for name, (default, text) in NODE_PARAMETERS.items())
        self._plan_cache_dir = str(self.declare_parameter(
            'plan_cache_dir', '', ParameterDescriptor(
                description='folder of plans the harness computed (uvms_planner.plan_cache): '
                'the initial plan is taken from it when the key of this configuration '
                "matches; '': always plan", read_only=True)).value)
        self._state_count = 0  # measured states received (odometry and joints paired)
        self._last_replan_wall = time.monotonic()
        self._want_state = False  # a replan waits for a state: subscribe (main loop)
        group = ReentrantCallbackGroup()
        self._group = group
        # ~/replan blocks until it has planned (its answer says how it went) and waits
        # for a measured state meanwhile, so it and the state subscriptions live on a
        # node of their own, spun by a multi-threaded executor (main); this node (plan
        # topics, parameters, /diagnostics, /clock) spins the single-threaded events
        # executor every node spins: rclpy's MultiThreadedExecutor cost about 1 ms of
        # CPU per /clock message, about half a core in a lockstep run (issue 17).
        self.worker = Node(f'{self.get_name()}_replan', namespace=self.get_namespace(),
                           context=self.context, start_parameter_services=False,
                           parameter_overrides=[Parameter('use_sim_time', value=False)])
        self.traj_pub = self.create_publisher(JointTrajectory, names.REFERENCE_TRAJECTORY_TOPIC,
                                              qos.QOS_LATCHED)
        self.path_pub = self.create_publisher(Path, names.REFERENCE_TASK_PATH_TOPIC,
                                              qos.QOS_LATCHED)
        self.exact_pub = self.create_publisher(Path, names.REFERENCE_EXACT_TASK_PATH_TOPIC,
                                               qos.QOS_LATCHED)
        self.create_subscription(JointState, names.ACTUATORS_AVAILABILITY_TOPIC,
                                 self._on_availability, qos.QOS_LATCHED)
        self.update_subscriptions()
        self.worker.create_service(Trigger, f'{self.get_fully_qualified_name()}/replan',
                                   self._on_replan, callback_group=group)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        if self.config.initial_state_source == 'configured':
            self._start_worker(None, self.config.start_time, 'initial plan (configured q0)')
        else:
            self._set_status(diagnostics.OK, 'waiting for the first measured state',
                            {'plan': 'none'})

    # ------------------------------------------------------------------ parameters
    def _declare_and_validate(self) -> tuple[up.PlannerConfig, UvmsModel]:
        defaults = up.PlannerConfig().to_parameters()
        sub_names = self.declare_parameter(
            'subsystems.names', defaults['subsystems.names'],
            _descriptor('subsystems.names', defaults['subsystems.names'])).value
        params: dict[str, Any] = {'subsystems.names': list(sub_names)}
        self._declared = {'subsystems.names', *base_names(defaults, sub_names)}
        base = {k: v for k, v in defaults.items() if not k.startswith('subsystems.')}
        for n in sub_names:
            for key in ('coordinates', 'natural_frequency_hz', 'damping_ratio', 'kappa'):
                name = f'subsystems.{n}.{key}'
                base[name] = defaults.get(name, Parameter.Type.STRING_ARRAY
                                          if key == 'coordinates' else Parameter.Type.DOUBLE)
        for name, value in base.items():
            if name in _ARRAY_TYPES:
                p = self.declare_parameter(name, _ARRAY_TYPES[name],
                                           _descriptor(name, value))
                if p.type_ != Parameter.Type.NOT_SET and p.value is not None:
                    params[name] = list(p.value)
                continue
            if name.startswith('path.waypoints.'):
                p = self.declare_parameter(name, Parameter.Type.DOUBLE_ARRAY,
                                           ParameterDescriptor(description=(
                                               'waypoint times (s)' if name.endswith('.t')
                                               else 'waypoint values (m, rad)')))
                if p.type_ != Parameter.Type.NOT_SET and p.value is not None:
                    params[name] = list(p.value)
                continue
            p = self.declare_parameter(name, value, _descriptor(name, value))
            if p.type_ != Parameter.Type.NOT_SET:
                params[name] = p.value if not isinstance(p.value, tuple | list) else list(
                    p.value)
        config = up.PlannerConfig.from_parameters(params)
        model = _load_model(config.model_config)
        self._check_against_model(config, model)
        return config, model

    def _declare_response(self) -> replan.FaultResponseConfig:
        values = {}
        for name, (default, text, bounds) in RESPONSE_PARAMETERS.items():
            desc = ParameterDescriptor(description=text, read_only=True)
            if bounds is not None:
                desc.floating_point_range = [FloatingPointRange(from_value=bounds[0],
                                                                to_value=bounds[1])]
            values[name] = self.declare_parameter(name, default, desc).value
        return replan.FaultResponseConfig.from_parameters(values)

    # ------------------------------------------------------------------ faults
    def _on_availability(self, msg: JointState) -> None:
        """Take a new availability from the allocator; answer it with a continuation (thread)."""
        try:
            t, _, eff = convert.availability_from_msg(msg, self.model.actuator_names)
        except (KeyError, ValueError) as exc:
            self.get_logger().warning(f'ignoring availability: {exc}')
            return
        self._availability = (t, eff)
        self._answer_availability()

    def _answer_availability(self) -> None:
        if (self.response.mode != 'replan' or self._availability is None
                or self.plan is None):
            return  # answered once a plan exists (_plan_and_publish_now calls again)
        t, eff = self._availability
        if np.array_equal(eff, self._answered):
            return
        with self._lock:
            if self._busy:
                return  # the running plan's end calls again
            self._busy = True
        threading.Thread(target=self._respond, args=(t, eff), daemon=True).start()

    def _respond(self, t: float, eff: np.ndarray) -> None:
        try:
            assert self.plan is not None
            plan, decision = replan.respond(self.model, self.plan, eff, t, self.response)
            self._answered = eff
            self._availability = None if self._availability is not None and np.array_equal(
                self._availability[1], eff) else self._availability
            self._publish(plan)
            self.plan = plan
            self._decisions.append(decision)
            level = diagnostics.OK if decision.action == 'keep' else diagnostics.WARN
            summary = {**plan.summary(), **decision.summary(),
                       'fault_response.answers': len(self._decisions)}
            self._set_status(level, f'fault response: {decision.reason}',
                             {'plan': 'published', **summary})
            self.get_logger().info(f'fault response at t = {t:.3f} s ({decision.wall_s:.3f} s '
                                   f'wall): {decision.reason}')
        except (ValueError, FloatingPointError) as exc:
            self.get_logger().error(f'fault response failed: {exc}')
            self._set_status(diagnostics.ERROR, f'fault response failed: {exc}',
                             {'plan': 'published'})
        finally:
            with self._lock:
                self._busy = False
        self._answer_availability()  # a change that came in meanwhile

    @staticmethod
    def _check_against_model(config: up.PlannerConfig, model: UvmsModel) -> None:
        if len(config.initial_q) != model.dof:
            raise up.PlannerConfigError(
                f'initial_q: the model has {model.dof} coordinates '
                f'({", ".join(model.coordinate_names)}), got {len(config.initial_q)}')
        derive_bands(config, tuple(model.coordinate_names), config.path_period)

    def _current_parameters(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for name, p in self._parameters.items():
            if name not in self._declared or p.type_ == Parameter.Type.NOT_SET:
                continue  # rclpy's own parameters (use_sim_time, ...) are not the planner's
            out[name] = list(p.value) if isinstance(p.value, tuple | list) else p.value
        return out

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        candidate = self._current_parameters()
        for p in params:
            if p.name not in self._declared:
                continue
            candidate[p.name] = list(p.value) if isinstance(p.value, tuple | list) else p.value
        try:
            cfg = up.PlannerConfig.from_parameters(candidate)
            self._check_against_model(cfg, self.model)
        except ValueError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self._pending = cfg
        return SetParametersResult(successful=True,
                                   reason='accepted; takes effect at the next replan')

    # ------------------------------------------------------------------ state
    @property
    def idle(self) -> bool:
        """Whether the node holds no state subscription (planned, nothing to wait for)."""
        return not self._state_subs

    def update_subscriptions(self) -> None:
        """Drop the state subscriptions when idle, make them when a state is wanted.

        The subscriptions are the worker node's (``self.worker``). Called from the
        worker's spinning thread between ``spin_once`` calls only (creating or
        destroying entities from a callback thread while the executor waits is not
        safe in rclpy). Idle: a plan is published, a measured state is held, no plan is
        being computed, no replan for ``idle.after_s``: the simulator's 100 Hz state is
        then not delivered to this process at all.
        """
        with self._lock:
            idle = (not self._want_state and self._idle_after_s >= 0.0
                    and self.plan is not None and self._measured_q is not None
                    and not self._busy
                    and time.monotonic() - self._last_replan_wall >= self._idle_after_s)
        if idle and self._state_subs:
            for sub in self._state_subs:
                self.worker.destroy_subscription(sub)
            self._state_subs = []
            # a fresh state after idle needs both halves: odometry arriving first must
            # not be joined with the joint angles of before the idle time
            self._odom = self._joints = None
            self._set_status(*self._status)
        elif not idle and not self._state_subs:
            self._state_subs = [
                self.worker.create_subscription(Odometry, names.STATE_ODOMETRY_TOPIC,
                                                self._on_odom, qos.QOS_STREAM,
                                                callback_group=self._group),
                self.worker.create_subscription(JointState, names.STATE_JOINTS_TOPIC,
                                                self._on_joints, qos.QOS_STREAM,
                                                callback_group=self._group)]
            self._set_status(*self._status)

    def _set_status(self, level: Any, message: str, values: dict[str, Any]) -> None:
        """Set the status; every report says whether the state subscription is on."""
        self._status = (level, message, dict(values))
        self.status.set(level, message, {
            **values, 'state_subscription': 'on' if self._state_subs else 'off'})

    def _on_odom(self, msg: Odometry) -> None:
        try:  # a zero-norm quaternion raised here and killed the node (issue 14)
            eta, _ = convert.odometry_from_msg_checked(msg)
        except (ValueError, TypeError) as exc:
            self.get_logger().warning(f'ignoring odometry: {exc}', throttle_duration_sec=5.0)
            return
        self._odom = eta
        self._update_measured()

    def _on_joints(self, msg: JointState) -> None:
        try:
            _, pos, _, _ = convert.joint_state_from_msg(msg, self.model.coordinate_names[6:])
        except (KeyError, ValueError) as exc:
            self.get_logger().warning(f'ignoring joint state: {exc}', throttle_duration_sec=5.0)
            return
        self._joints = pos
        self._update_measured()

    def _update_measured(self) -> None:
        if self._odom is None or self._joints is None:
            return
        q = np.concatenate([self._odom, self._joints])
        if not np.all(np.isfinite(q)):
            self.get_logger().warning('ignoring a non-finite joint state (NaN or Inf)',
                                      throttle_duration_sec=5.0)
            return  # NaN never becomes a plan's initial state
        first = self._measured_q is None
        self._measured_q = q
        self._state_count += 1
        if first and self.plan is None and self.config.initial_state_source == 'measured':
            self._start_worker(q, self.config.start_time, 'initial plan (measured q0)')

    # ------------------------------------------------------------------ planning
    def _start_worker(self, q0: np.ndarray | None, start_time: float, why: str) -> None:
        with self._lock:
            if self._busy:
                return
            self._busy = True
        threading.Thread(target=self._plan_and_publish, args=(self.config, q0, start_time, why),
                         daemon=True).start()

    def _plan_and_publish(self, config: up.PlannerConfig, q0: np.ndarray | None,
                          start_time: float, why: str) -> tuple[bool, str]:
        try:
            return self._plan_and_publish_now(config, q0, start_time, why)
        except Exception:
            if self._closed:  # SIGINT or SIGTERM while planning: the plan goes nowhere
                return False, 'shut down while planning'
            raise
        finally:
            with self._lock:
                self._busy = False

    def _plan_and_publish_now(self, config: up.PlannerConfig, q0: np.ndarray | None,
                              start_time: float, why: str) -> tuple[bool, str]:
        try:
            self._set_status(diagnostics.OK, f'planning: {why}', {'plan': 'computing'})
            plan = self._cached_plan(config, q0, start_time)
            if plan is None:
                # start_time -1 (the installed default for the by-hand, real-time path):
                # the plan starts when it is ready, the schedule placed in sim time
                plan = up.plan_when_ready(self.model, config, q0, start_time,
                                          lambda: self.get_clock().now().nanoseconds * 1e-9)
            self._publish(plan)
            self.plan = plan
            summary = plan.summary()
            worst, peak = plan.feasibility.worst
            msg = (f'{plan.method}: {plan.duration:.1f} s, period {plan.period:.2f} s, '
                   f'{int(summary["trajectory_points"])} points; '
                   + ('feasible' if plan.feasibility.feasible else
                      f'INFEASIBLE: {worst} needs {peak:.2f} x its limit'))
            if plan.level_warning:
                msg += f'; {plan.level_warning}'
            level = (diagnostics.OK if plan.feasibility.feasible and not plan.level_warning
                     else diagnostics.WARN)
            self._set_status(level, msg, {'plan': 'published', **summary})
            self.get_logger().info(msg)
            threading.Thread(target=self._after_plan, daemon=True).start()
            return True, msg
        except (ValueError, FloatingPointError) as exc:
            msg = f'planning failed: {exc}'
            self.get_logger().error(msg)
            self._set_status(diagnostics.ERROR, msg, {'plan': 'failed'})
            return False, msg

    def _cached_plan(self, config: up.PlannerConfig, q0: np.ndarray | None,
                     start_time: float) -> up.Plan | None:
        """Return the harness's plan of this very configuration (``plan_cache_dir``), else None."""
        if (not self._plan_cache_dir or q0 is not None or start_time != config.start_time
                or not plan_cache.cacheable(config)):
            return None
        key = plan_cache.plan_key(config, model_path(config.model_config).read_bytes())
        plan = plan_cache.load(self._plan_cache_dir, key)
        if plan is not None:
            self.get_logger().info(f'plan {key[:12]} from {self._plan_cache_dir} (not planned '
                                   'again)')
        return plan

    def _after_plan(self) -> None:
        """Answer an availability that came before the plan (once ``_busy`` is cleared)."""
        for _ in range(200):
            with self._lock:
                if not self._busy:
                    break
            time.sleep(0.005)
        self._answer_availability()

    def _publish(self, plan: up.Plan) -> None:
        trajectory, path = plan_messages(plan, self.model)
        exact = exact_path_message(plan, self.model)
        with self._publish_lock:  # close() cannot run between the check and the publish
            if self._closed or not rclpy.ok(context=self.context):
                return  # no publish after shutdown
            self.traj_pub.publish(trajectory)
            self.path_pub.publish(path)
            self.exact_pub.publish(exact)

    def _on_replan(self, request: Trigger.Request, response: Trigger.Response
                   ) -> Trigger.Response:
        self._last_replan_wall = time.monotonic()
        if self.idle:
            # idle: subscribe again (the spinning thread does it) and take the next state
            count = self._state_count
            self._want_state = True
            deadline = time.monotonic() + self._replan_wait_s
            while self._state_count == count and time.monotonic() < deadline:
                time.sleep(0.005)
            self._want_state = False
            self._last_replan_wall = time.monotonic()
            if self._state_count == count:
                response.success = False
                response.message = (f'no measured state within {self._replan_wait_s:g} s on '
                                    f'{names.STATE_ODOMETRY_TOPIC} and '
                                    f'{names.STATE_JOINTS_TOPIC} (simulator stopped or '
                                    'paused?)')
                return response
        q = self._measured_q
        if q is None:
            response.success = False
            response.message = (f'no measured state yet on {names.STATE_ODOMETRY_TOPIC} and '
                                f'{names.STATE_JOINTS_TOPIC}')
            return response
        with self._lock:
            if self._busy:
                response.success = False
                response.message = 'a plan is being computed; try again when it is published'
                return response
            self._busy = True
        if self._pending is not None:
            self.config, self._pending = self._pending, None
        now = self.get_clock().now().nanoseconds * 1e-9
        ok, msg = self._plan_and_publish(self.config, q.copy(), now, 'replan (measured q0)')
        response.success = ok
        response.message = msg
        return response

    def close(self) -> None:
        """Stop publishing (called before the node is destroyed; waits for a publish)."""
        with self._publish_lock:
            self._closed = True


def main(args: list[str] | None = None) -> None:
    """Run the node until SIGINT or SIGTERM (exit 0); exit 1 on invalid config.

    rclpy's own signal handlers are off: SIGINT and SIGTERM only end the spin loop, and the
    context is shut down after it, so no callback runs on a dead context (the pattern of
    sim_node).
    """
    apply_ros_env_defaults()
    stop = threading.Event()

    def request_stop(_signum: int, _frame: Any) -> None:
        stop.set()

    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:  # noqa: BLE001 - rcl's RCLError: unreadable arguments or file
        print(f'planner_node: invalid arguments or parameter file: {exc}', file=sys.stderr)
        sys.exit(1)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, request_stop)
    try:
        node = PlannerNode()
    except (up.PlannerConfigError, ModelConfigError, paths.ConfigNotFoundError,
            ValueError) as exc:
        print(f'planner_node: invalid configuration: {exc}', file=sys.stderr)
        rclpy.try_shutdown()
        sys.exit(1)
    # The node on the events executor (main thread); its worker (~/replan, the state
    # subscriptions) on a multi-threaded one: ~/replan plans inside its service callback
    # (the answer says how it went) and, while it waits for a measured state, the state
    # callbacks must run. The worker is off the control loop once the node is idle.
    executor = make_executor(node.context)
    executor.add_node(node)
    worker_executor = MultiThreadedExecutor(num_threads=3, context=node.context)
    worker_executor.add_node(node.worker)

    def spin_worker() -> None:
        try:
            while not stop.is_set() and rclpy.ok(context=node.context):
                worker_executor.spin_once(timeout_sec=0.05)
                node.update_subscriptions()
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        finally:
            stop.set()  # a dead worker stops the node, never leaves it half up

    freeze_startup_heap()  # no full collection over the start-up heap in the loop
    worker = threading.Thread(target=spin_worker, name='planner-replan', daemon=True)
    worker.start()
    try:
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.05)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for sig in (signal.SIGINT, signal.SIGTERM):  # a second signal must not kill the stop
            signal.signal(sig, signal.SIG_IGN)
        stop.set()
        worker.join(timeout=10.0)
        node.close()
        worker_executor.shutdown()
        executor.shutdown()
        node.worker.destroy_node()
        node.destroy_node()
        rclpy.try_shutdown()

if __name__ == '__main__':
    main()
