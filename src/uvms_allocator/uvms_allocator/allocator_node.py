"""ROS node of the controller and allocator (``ros2 run uvms_allocator allocator_node``).

State-triggered (``docs/architecture.md``, "one control period"): it keeps the latest
``/uvms/state/odometry`` and ``/uvms/state/joints``; when both carry the same stamp
``t_k`` it calls :meth:`uvms_allocator.Allocator.step` once and publishes
``/uvms/actuators/command`` (stamped ``t_k``), ``/uvms/reference/setpoint`` and
``/uvms/wrench``, ``/uvms/actuators/demand``. The plan comes from the latched
``/uvms/reference/joint_trajectory``. Every decision (validity, age, safe output,
faults) is the core's; this file converts messages and reports. Serves
``/uvms/allocator/faults/<actuator>/report`` (SetBool); partial faults: the
``reported_efficiency`` parameter. A watchdog on the steady clock publishes the core's
safe output while no valid state arrives (``state_timeout``): a dead simulator also
stops ``/clock``, so a timer on sim time would never fire.
"""

from __future__ import annotations

import math
import time
from typing import Any

from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
import numpy as np
from rcl_interfaces.msg import (
    FloatingPointRange,
    ParameterDescriptor,
    SetParametersResult,
)
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from uvms_allocator.config import AllocatorConfig, AllocatorConfigError
from uvms_allocator.core import Allocator, StepOutput
from uvms_allocator.trajectory import TrajectoryError
from uvms_model import UvmsModel
from uvms_msgs_py import convert, diagnostics, names, paths, qos
from uvms_msgs_py.env import apply_ros_env_defaults
from uvms_msgs_py.faults import FaultServices
from uvms_msgs_py.streams import StreamEncoders

ROLE = (
    'tracks the plan (third-order model-based law) and allocates thrusts and joint '
    f'torques: {names.ACTUATORS_COMMAND_TOPIC}, {names.WRENCH_TOPIC}, '
    f'{names.REFERENCE_SETPOINT_TOPIC}, {names.ACTUATORS_DEMAND_TOPIC}; acts on fault '
    'reports'
)
DIAGNOSTICS_PERIOD_S = 1.0  # status values (cond, saturation) refresh at most this often
INPUT_WARN_PERIOD_S = 1.0  # throttle of the warnings about refused input messages

_DESCRIPTIONS = {
    'model_config': 'model file: a bare name is looked up in share/uvms_model/config',
    'actuator_names': 'actuators (thruster_1..8, joint_1..n); must match the model',
    'control_rate_hz': 'control rate (Hz): states are answered at this rate (sim time)',
    'allocation': 'weighted (fault-saturation, priority layer) or baseline (pinv + clip)',
    'gains.k1': 'acceleration-error gain K1 per coordinate (1/s)',
    'gains.k2': 'velocity-error gain K2 per coordinate (1/s^2)',
    'gains.k3': 'position-error gain K3 per coordinate (1/s^3)',
    'error_limits.position': 'nested saturation of the position error (m, rad)',
    'error_limits.velocity': 'nested saturation of the catch-up velocity (m/s, rad/s)',
    'saturation.c': 'C_i of Eq. 18 per actuator (N, N m)',
    'gains.k0': 'integral gain K0 per coordinate (1/s^4), 0: none; quartic Hurwitz',
    'integral.max_bias': 'largest acceleration bias the integral cancels (m/s^2, rad/s^2)',
    'arm_assist': 'how far (N m) each joint may leave its own torque to help roll/pitch',
    'blend_tolerance': 'a plan starting within this of the held reference is not blended '
                       '(m, rad; m/s, rad/s)',
    'blend_acceleration': 'peak acceleration of a blend per coordinate (m/s^2, rad/s^2)',
    'future_tolerance': 'a state stamped more than this after the node clock is refused (s)',
    'state_timeout': 'watchdog: no valid state for this long (s, steady clock) gives the '
                     'safe output',
    'min_efficiency': 'a reported efficiency below this counts as failed (command 0)',
    'actuator_dynamics.compensate': 'predict and invert the actuator dynamics',
    'actuator_dynamics.max_lead': 'largest |command - aimed effort|, fraction of the half '
                                  'range',
    'actuator_dynamics.lead_filter_s': 'low-pass time constant of the effort rate whose '
                                       'lead the command carries (s); 0: one-period inverse',
    'actuator_dynamics.thrusters.command_rate': 'thruster command-rate limit (N/s), one or '
                                                'per thruster',
    'actuator_dynamics.joints.command_rate': 'joint command-rate limit (N m/s), one or per '
                                             'joint',
    'actuator_dynamics.thrusters.model': 'thruster dynamics: yoerger | first_order | ideal '
                                         '(the plant\'s, config/sim.yaml)',
    'actuator_dynamics.thrusters.yoerger.alpha': 'Yoerger et al. 1990 alpha (1/rad), one or '
                                                 'per thruster',
    'actuator_dynamics.thrusters.yoerger.thrust_coefficient': 'Yoerger C_t (N s^2/rad^2)',
    'actuator_dynamics.thrusters.first_order.time_constant_s': 'thruster time constant (s)',
    'actuator_dynamics.joints.model': 'joint actuator dynamics: first_order | ideal',
    'actuator_dynamics.joints.time_constant_s': 'joint actuator time constant (s)',
    'rank_tolerance': 'relative eigenvalue below which a direction is damped and lost',
    'regularization': 'relative weight of the thrust change in the priority allocation',
    'blend_time': 'shortest blend into a plan that does not start at the held state (s)',
    'safe_output': 'zero_rate (hold the last command) or zero_command',
    'before_plan': 'before the first plan: hold (regulate the first measured state at rest, '
                   'gravity/buoyancy compensated) or wait (command nothing)',
    'max_state_age': 'a state older than this is refused (s)',
    'reported_efficiency': 'reported efficiency per actuator: 1 healthy, 0 failed, '
                           'partial in between (live)',
    'model_error.scale': "controller's model = model.perturbed(scale, seed) if > 0",
    'model_error.seed': 'seed of the model error',
}


# Ranges of the scalar float parameters (the config validates the same, naming the field).
_RANGES = {
    'control_rate_hz': (10.0, 2000.0),
    'blend_time': (0.0, 60.0),
    'blend_tolerance': (0.0, 10.0),
    'max_state_age': (0.0, 60.0),
    'future_tolerance': (0.0, 60.0),
    'state_timeout': (0.0, 60.0),
    'min_efficiency': (0.0, 0.5),
    'actuator_dynamics.max_lead': (0.0, 2.0),
    'model_error.scale': (0.0, 1.0),
}


#: Node-only parameter (not the core's): the lockstep rule of the fault response.
AWAIT_PLAN_PARAMETER = 'fault_response.await_plan_s'
AWAIT_PLAN_DESCRIPTION = (
    'lockstep with the planner\'s fault response: the first state of a new availability is '
    f'answered only once a new plan arrived on {names.REFERENCE_TRAJECTORY_TOPIC}, or after '
    'this long (s, wall; then with the plan held); 0: never wait (real time)')


class AllocatorNode(Node):
    """Thin ROS wrapper of :class:`uvms_allocator.Allocator`."""

    def __init__(self) -> None:
        super().__init__(names.ALLOCATOR_NODE)
        defaults = AllocatorConfig().parameters()
        values: dict[str, Any] = {}
        for name, default in defaults.items():
            desc = ParameterDescriptor(description=_DESCRIPTIONS[name],
                                       read_only=name != 'reported_efficiency')
            if name in _RANGES:
                lo, hi = _RANGES[name]
                desc.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi)]
            if name == 'actuator_names':
                default = list(names.actuator_names(names.PAPER_NUM_JOINTS))
            values[name] = self.declare_parameter(name, default, desc).value
        self.config = AllocatorConfig.from_parameters(values)
        self._await_plan_s = float(self.declare_parameter(
            AWAIT_PLAN_PARAMETER, 0.0, ParameterDescriptor(
                description=AWAIT_PLAN_DESCRIPTION, read_only=True,
                floating_point_range=[FloatingPointRange(from_value=0.0, to_value=60.0)])
        ).value)
        model = UvmsModel.from_yaml(paths.resolve_config(self.config.model_config,
                                                         'uvms_model'))
        self.alloc = Allocator(model, self.config)
        self.joint_names = list(self.alloc.joint_names)
        self._odom: tuple[float, Any, Any] | None = None
        self._joints: tuple[float, list[str], Any, Any] | None = None
        self._last_answered = float('-inf')
        self._overruns = 0
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._last_state_wall: float | None = None  # monotonic time of the last state
        self._stale = False
        self._refused_inputs = 0
        self.published = dict.fromkeys(
            (names.ACTUATORS_COMMAND_TOPIC, names.REFERENCE_SETPOINT_TOPIC,
             names.WRENCH_TOPIC, names.ACTUATORS_DEMAND_TOPIC), 0)
        self._last_diag = 0.0
        self._last_level_message: tuple[Any, str] = (None, '')
        self._plan_info = 'none'
        self._streams = StreamEncoders(self.alloc.actuator_names,
                                       coordinate_names=self.alloc.coordinate_names)
        self.pub_cmd = self.create_publisher(JointState, names.ACTUATORS_COMMAND_TOPIC,
                                             qos.QOS_STREAM_WRITER)
        self.pub_sp = self.create_publisher(JointTrajectory, names.REFERENCE_SETPOINT_TOPIC,
                                            qos.QOS_STREAM_WRITER)
        self.pub_wrench = self.create_publisher(WrenchStamped, names.WRENCH_TOPIC,
                                                qos.QOS_STREAM_WRITER)
        self.pub_demand = self.create_publisher(JointState, names.ACTUATORS_DEMAND_TOPIC,
                                                qos.QOS_STREAM_WRITER)
        self.create_subscription(Odometry, names.STATE_ODOMETRY_TOPIC, self._on_odom,
                                 qos.QOS_STREAM)
        self.create_subscription(JointState, names.STATE_JOINTS_TOPIC, self._on_joints,
                                 qos.QOS_STREAM)
        self.create_subscription(JointTrajectory, names.REFERENCE_TRAJECTORY_TOPIC,
                                 self._on_plan, qos.QOS_LATCHED)
        self.pub_availability = self.create_publisher(
            JointState, names.ACTUATORS_AVAILABILITY_TOPIC, qos.QOS_LATCHED)
        self._published_eff = self.alloc.efficiency  # what /uvms/actuators/availability says
        # the availability at start (stamp 0), for late joiners (latched)
        self.pub_availability.publish(convert.availability_to_msg(
            self.alloc.actuator_names, self._published_eff, convert.time_to_msg(0.0)))
        self._plans_received = 0
        self._awaiting: tuple[int, float] | None = None  # (plans received, wall deadline)
        self.replan_waits = 0
        self.replan_timeouts = 0
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.status = diagnostics.StatusReporter(self, ROLE)
        self.faults = FaultServices(self, list(self.alloc.actuator_names),
                                    names.allocator_fault_report_service, 'reported faulty',
                                    on_change=self._on_fault)
        watchdog_period = min(0.1, 0.5 * self.config.state_timeout)
        self.create_timer(watchdog_period, self._watchdog, clock=self._steady)
        self._report(None, force=True)

    # ------------------------------------------------------------------ inputs
    def _on_fault(self, actuator: str, faulty: bool) -> None:
        self.alloc.report_fault(actuator, 0.0 if faulty else 1.0)
        self._report(None, force=True)

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        for p in params:
            if p.name == 'reported_efficiency':
                # Only the entries that change are applied: the fault-report services set
                # single actuators too, and a parameter write must not undo their reports.
                old = list(self.get_parameter('reported_efficiency').value)
                new = list(p.value)
                try:
                    if len(new) != len(old):
                        raise ValueError(f'reported_efficiency: needs {len(old)} values (one '
                                         f'per actuator), got {len(new)}')
                    check = self.alloc.efficiency.copy()
                    changed = [i for i, (a, b) in enumerate(zip(old, new, strict=True))
                               if a != b]
                    for i in changed:
                        check[i] = new[i]
                    self.alloc.set_efficiencies(check)  # validates all, then applies
                except (ValueError, TypeError) as exc:
                    return SetParametersResult(successful=False,
                                               reason=f'reported_efficiency: {exc}')
        return SetParametersResult(successful=True)

    def _on_plan(self, msg: JointTrajectory) -> None:
        try:
            coord_names, times, q, qd, qdd = convert.trajectory_from_msg(msg)
            self.alloc.set_trajectory(convert.time_from_msg(msg.header.stamp), times, q,
                                      qd, qdd, names=coord_names)
        except (TrajectoryError, ValueError) as exc:
            self.get_logger().error(f'plan refused: {exc}')
            self._plan_info = f'refused: {exc}'
        else:
            self._plan_info = f'{len(times)} points, {times[-1]:.2f} s'
            self.get_logger().info(f'plan received: {self._plan_info}')
        self._plans_received += 1
        self._report(None, force=True)
        if self._awaiting is not None:  # the planner's answer: the held state goes on
            self._awaiting = None
            self._try_step()

    def _on_odom(self, msg: Odometry) -> None:
        try:
            eta, nu = convert.odometry_from_msg_checked(msg)
        except Exception as exc:  # noqa: BLE001 - any malformed message is refused
            # Handed to the core as a non-finite state: refused there (safe output).
            eta, nu = np.full(6, np.nan), np.full(6, np.nan)
            self._refused_inputs += 1
            self.get_logger().warning(f'odometry refused: {exc}',
                                      throttle_duration_sec=INPUT_WARN_PERIOD_S)
        try:
            t = convert.time_from_msg(msg.header.stamp)
        except Exception:  # noqa: BLE001
            return
        self._odom = (t, eta, nu)
        self._try_step()

    def _on_joints(self, msg: JointState) -> None:
        try:
            jn, pos, vel, _ = convert.joint_state_from_msg(msg)
        except Exception as exc:  # noqa: BLE001 - any malformed message is refused
            # A malformed message: handed to the core as a wrongly sized state.
            jn, pos, vel = list(msg.name), [float('nan')], [float('nan')]
            self._refused_inputs += 1
            self.get_logger().warning(f'joint state refused: {exc}',
                                      throttle_duration_sec=INPUT_WARN_PERIOD_S)
        try:
            t = convert.time_from_msg(msg.header.stamp)
        except Exception:  # noqa: BLE001
            return
        self._joints = (t, jn, pos, vel)
        self._try_step()

    # ------------------------------------------------------------------ the period
    def _try_step(self) -> None:
        if self._odom is None or self._joints is None:
            return
        t_o, eta, nu = self._odom
        t_j, jn, pos, vel = self._joints
        t = max(t_o, t_j)
        if t_o != t_j and abs(t_o - t_j) <= self.config.max_state_age:
            return  # the other half of this state is on its way
        # faster than the control rate: answered at control_rate_hz (states come on the
        # simulator's grid of one period; 0.9 keeps a flood at 10x to one answer a period,
        # where 0.5 let every second one through)
        if t < self._last_answered + 0.9 * self.config.period and t != self._last_answered:
            return
        if self._availability_changed(t):
            return  # held for the planner's answer (lockstep rule)
        q = np.concatenate((eta, np.asarray(pos, dtype=float)))
        w = np.concatenate((nu, np.asarray(vel, dtype=float)))
        now = self._clock_now()
        t0 = time.perf_counter()
        out = self.alloc.step(t, q, w, state_time=min(t_o, t_j), now=now, joint_names=jn)
        if time.perf_counter() - t0 > self.config.period:
            self._overruns += 1
        if not out.status.safe_output:
            self._last_state_wall = time.monotonic()
            if self._stale:
                self._stale = False
                self.get_logger().info('state returned: tracking resumed')
        # Only accepted stamps pace the loop: a refused (future, stale) stamp never blocks
        # the correct states after it.
        self._last_answered = self.alloc.last_time
        self._publish(out)
        self._report(out)

    def _availability_changed(self, t: float) -> bool:
        """Publish a changed availability (stamped ``t``); True: hold the state of ``t``.

        The first state a new availability applies to is held (with
        ``fault_response.await_plan_s > 0``, lockstep) until a new plan arrives or the
        wait ends (watchdog), so that the planner's continuation is in force from that
        state on, in the graph as in the twin (docs/planner.md, "Fault response").
        """
        if self._awaiting is not None:
            return True
        eff = self.alloc.efficiency
        if np.array_equal(eff, self._published_eff):
            return False
        self._published_eff = eff
        self.pub_availability.publish(convert.availability_to_msg(
            self.alloc.actuator_names, eff, convert.time_to_msg(t)))
        if self._await_plan_s <= 0.0 or not self.alloc.has_plan:
            return False
        self.replan_waits += 1
        self._awaiting = (self._plans_received, time.monotonic() + self._await_plan_s)
        return True

    def _clock_now(self) -> float | None:
        """Return the node clock (s), None while sim time has no /clock yet.

        With no clock (it reads 0) no future-stamp check is possible; the watchdog still
        recovers from a bad stamp.
        """
        ns = self.get_clock().now().nanoseconds
        return ns * 1e-9 if ns > 0 else None

    def _watchdog(self) -> None:
        """Steady-clock watchdog: no valid state for ``state_timeout`` gives the safe output."""
        if self._awaiting is not None:
            if time.monotonic() <= self._awaiting[1]:
                return  # holding a state for the planner's answer: not a silent simulator
            self._awaiting = None
            self.replan_timeouts += 1
            self.get_logger().warning(f'no new plan within {self._await_plan_s:g} s of the '
                                      'availability change: going on with the plan held')
            self._try_step()
            return
        if self._last_state_wall is None or not self.alloc.commanding:
            return  # nothing answered yet: the graph is starting
        age = time.monotonic() - self._last_state_wall
        if age <= self.config.state_timeout:
            return
        if not self._stale:
            self._stale = True
            self.get_logger().error(f'no valid state for {age:.2f} s (state_timeout '
                                    f'{self.config.state_timeout} s): safe output '
                                    f'({self.config.safe_output})')
        now = self.get_clock().now().nanoseconds * 1e-9
        out = self.alloc.stale_output(now, f'no valid state for {age:.2f} s (watchdog)')
        self._last_answered = float('-inf')  # any stamp is answered when states return
        self._publish(out)
        self._report(out)

    def _publish(self, out: StepOutput) -> None:
        if not out.status.has_command or not rclpy.ok(context=self.context):
            return
        if not math.isfinite(out.t):
            return
        # pre-built CDR: the twin's bytes, without rclpy's message conversion (issue 17)
        if out.t < 0.0:
            return
        ns = convert.time_to_ns(out.t)
        enc = self._streams
        self.pub_cmd.publish(enc.actuators(ns, out.command))
        self.published[names.ACTUATORS_COMMAND_TOPIC] += 1
        q_d, qd_d, qdd_d, _ = out.setpoint
        self.pub_sp.publish(enc.setpoint(ns, q_d, qd_d, qdd_d))
        self.published[names.REFERENCE_SETPOINT_TOPIC] += 1
        self.pub_wrench.publish(enc.wrench(ns, out.wrench))
        self.published[names.WRENCH_TOPIC] += 1
        self.pub_demand.publish(enc.actuators(ns, out.demand))
        self.published[names.ACTUATORS_DEMAND_TOPIC] += 1
        if out.status.safe_output:
            self.get_logger().warning(f'safe output: {out.status.reason}',
                                      throttle_duration_sec=1.0)

    def _report(self, out: StepOutput | None, force: bool = False) -> None:
        if not rclpy.ok(context=self.context):
            return
        now = time.monotonic()
        st = out.status if out is not None else None
        if st is None:
            level, message = diagnostics.OK, ('waiting for plan' if not self.alloc.has_plan
                                              else 'plan received')
        elif st.waiting_for_plan:
            level, message = diagnostics.OK, ('waiting for plan' if not st.has_command else
                                              'waiting for plan (holding the measured state)')
            # the hold can saturate or lose rank too: not hidden while waiting (issue 24)
            if st.lost_directions:
                level, message = diagnostics.WARN, (
                    f'{message}; rank lost: ' + '; '.join(st.lost_directions))
            elif st.saturated:
                level, message = diagnostics.WARN, f'{message}; saturated'
        elif st.safe_output:
            level, message = diagnostics.ERROR, f'safe output: {st.reason}'
        elif st.lost_directions:
            level, message = diagnostics.WARN, 'rank lost: ' + '; '.join(st.lost_directions)
        elif st.saturated:
            level, message = diagnostics.WARN, 'tracking (saturated)'
        else:
            level, message = diagnostics.OK, 'tracking'
        same = (level, message) == self._last_level_message
        if same and not force and now - self._last_diag < DIAGNOSTICS_PERIOD_S:
            return
        self._last_diag = now
        self._last_level_message = (level, message)
        faults = {n: e for n, e in zip(self.alloc.actuator_names, self.alloc.efficiency,
                                       strict=True) if e < 1.0}
        values = {
            'publishes': f'{names.ACTUATORS_COMMAND_TOPIC}, {names.REFERENCE_SETPOINT_TOPIC}, '
                         f'{names.WRENCH_TOPIC}, {names.ACTUATORS_DEMAND_TOPIC}',
            'serves': names.ALLOCATOR_FAULT_REPORT_PATTERN,
            'allocation': self.config.allocation,
            'control_rate_hz': self.config.control_rate_hz,
            'plan': self._plan_info,
            'reported_faults': ', '.join(self.faults.faulty) or 'none',
            'efficiency': ', '.join(f'{n} {e:g}' for n, e in faults.items()) or 'all 1',
            'mode': st.mode if st else 'waiting',
            'saturated': ', '.join(st.saturated) if st and st.saturated else 'none',
            'cond_eta_gamma_eta_t': f'{st.cond:.3g}' if st else 'n/a',
            'lost_directions': '; '.join(st.lost_directions) if st and st.lost_directions
            else 'none',
            'safe_output': st.reason if st and st.safe_output else 'no',
            'loop_overruns': self._overruns,
            'refused_inputs': self._refused_inputs,
            'state_stale': 'yes' if self._stale else 'no',
            'replan_waits': self.replan_waits,
            'replan_timeouts': self.replan_timeouts,
        }
        for topic, count in self.published.items():
            values[f'published.{topic}'] = count
        self.status.set(level, message, values)


def main(args: list[str] | None = None) -> None:
    """Run the node until shutdown (Ctrl-C, SIGINT or SIGTERM: exit status 0)."""
    from uvms_msgs_py.shutdown import make_executor, StopSignal

    apply_ros_env_defaults()
    stop = StopSignal()
    stop.init(args)
    try:
        node = AllocatorNode()
    except (AllocatorConfigError, paths.ConfigNotFoundError, ValueError) as exc:
        print(f'allocator_node: invalid configuration: {exc}', flush=True)
        rclpy.try_shutdown()
        raise SystemExit(1) from None
    except (KeyboardInterrupt, ExternalShutdownException):
        rclpy.try_shutdown()
        return
    executor = make_executor()  # the EventsExecutor (uvms_msgs_py.shutdown)
    executor.add_node(node)
    try:
        stop.spin(executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        stop.ignore()  # a second signal must not kill the stop
        executor.remove_node(node)
        node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
