"""The allocator node's period rules, without ROS (``allocator_node`` is its shell).

:class:`AllocatorLoop` holds every decision the node used to hold: the stamp pairing of
odometry and joints, the rate gate (0.9 of a period), the availability hold of the
fault response (``fault_response.await_plan_s``, the lockstep rule), the steady-clock
state watchdog, the live efficiency merge of ``reported_efficiency``, and the
lifecycle's inactive output (``deactivate_output``). The node hands it converted
messages and gives it a :class:`LoopPort` (publish, report, log, the node clock).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
import time
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from uvms_allocator import parameters
from uvms_allocator.config import AllocatorConfig, AllocatorConfigError, FieldReader
from uvms_allocator.core import Allocator, AllocatorStatus, StepOutput
from uvms_allocator.trajectory import TrajectoryError
from uvms_msgs_py import names

FloatArray = NDArray[np.float64]
#: What the 0.9 of the rate gate keeps: a flood at 10x the rate to one answer a period
#: (0.5 let every second one through).
RATE_GATE = 0.9
# diagnostic_msgs/DiagnosticStatus levels (bytes, as uvms_msgs_py.diagnostics gives them)
OK, WARN, ERROR = b'\x00', b'\x01', b'\x02'
#: the four command streams, in the order they are published
OUTPUTS = (names.ACTUATORS_COMMAND_TOPIC, names.REFERENCE_SETPOINT_TOPIC, names.WRENCH_TOPIC,
           names.ACTUATORS_DEMAND_TOPIC)


class LoopPort(Protocol):
    """What the loop needs of its node."""

    def publish(self, out: StepOutput) -> None:
        """Publish the command streams of ``out``."""

    def publish_availability(self, efficiency: FloatArray, t: float) -> None:
        """Publish the availability (stamped ``t``, s)."""

    def report(self, out: StepOutput | None, force: bool = False) -> None:
        """Report the status (``/diagnostics``)."""

    def log(self, level: str, message: str) -> None:
        """Log ``message`` (``info``, ``warning``, ``error``)."""

    def clock_now(self) -> float:
        """Return the node clock (s); 0 while sim time has no ``/clock`` yet."""


def _level_message(st: AllocatorStatus | None, has_plan: bool) -> tuple[bytes, str]:
    """Return the diagnostics level and message of a step's status (None: no step yet)."""
    if st is None:
        return OK, 'plan received' if has_plan else 'waiting for plan'
    if st.waiting_for_plan:
        message = 'waiting for plan (holding the measured state)' if st.has_command \
            else 'waiting for plan'
        # the hold can saturate or lose rank too: not hidden while waiting (issue 24)
        if st.lost_directions:
            return WARN, f'{message}; rank lost: ' + '; '.join(st.lost_directions)
        return (WARN, f'{message}; saturated') if st.saturated else (OK, message)
    if st.safe_output:
        return ERROR, f'safe output: {st.reason}'
    if st.lost_directions:
        return WARN, 'rank lost: ' + '; '.join(st.lost_directions)
    return (WARN, 'tracking (saturated)') if st.saturated else (OK, 'tracking')


@dataclass(frozen=True)
class LoopConfig:
    """The node's own parameters (``parameters.NODE``)."""

    await_plan_s: float = 0.0  # s wall; 0: never hold
    deactivate_output: str = 'zero'  # or 'safe_output'
    autostart: bool = True

    @classmethod
    def from_parameters(cls, params: Mapping[str, Any]) -> LoopConfig:
        """Validate the node's own keys of ``params`` (others ignored); names the field."""
        r = FieldReader(dict(params), parameters.SPECS, '', AllocatorConfigError)
        return cls(r.number('fault_response.await_plan_s'), r.choice('deactivate_output'),
                   r.flag('autostart'))


def build(values: Mapping[str, Any], load_model: Callable[[str], Any]
          ) -> AllocatorLoop:
    """Validate the node's parameter ``values`` and build the loop (raises naming a field)."""
    config = AllocatorConfig.from_parameters(values)
    own = LoopConfig.from_parameters(values)
    return AllocatorLoop(Allocator(load_model(config.model_config), config), own)


class AllocatorLoop:
    """One control period per paired state, the watchdog and the fault-response hold."""

    def __init__(self, alloc: Allocator, own: LoopConfig,
                 monotonic: Callable[[], float] = time.monotonic) -> None:
        self.alloc, self.own, self.config = alloc, own, alloc.config
        self.port: LoopPort | None = None
        self._monotonic = monotonic
        self.active = False
        self._odom: tuple[float, Any, Any] | None = None
        self._joints: tuple[float, Sequence[str], Any, Any] | None = None
        self._last_answered = float('-inf')
        self.overruns = 0
        self.refused_inputs = 0
        self._last_state_wall: float | None = None  # monotonic time of the last state
        self.stale = False
        self.published_eff = alloc.efficiency  # what /uvms/actuators/availability says
        self.plan_info = 'none'
        self._plans_received = 0
        self._awaiting: tuple[int, float] | None = None  # (plans received, wall deadline)
        self.replan_waits = 0
        self.replan_timeouts = 0

    @property
    def watchdog_period(self) -> float:
        """Period (s, steady clock) of :meth:`watchdog`."""
        return min(0.1, 0.5 * self.config.state_timeout)

    # ------------------------------------------------------------------ lifecycle
    def activate(self) -> None:
        """Command again; a plan is re-entered from the next measured state (a blend)."""
        if not self.active and self.alloc.commanding:
            self.alloc.resume()
        self.active = True

    def deactivate(self) -> None:
        """From the next state on, answer with the inactive output (``deactivate_output``)."""
        self.active = False

    # ------------------------------------------------------------------ inputs
    def on_fault(self, actuator: str, faulty: bool) -> None:
        """Take a fault report (service): efficiency 0 or 1 from the next step."""
        self.alloc.report_fault(actuator, 0.0 if faulty else 1.0)
        self._report(None, force=True)

    def merge_efficiency(self, old: Sequence[float], new: Sequence[float]) -> str | None:
        """Apply the entries of a ``reported_efficiency`` write that change; None or why not.

        Only the changed entries: the fault-report services set single actuators too, and
        a parameter write must not undo their reports.
        """
        old, new = list(old), list(new)
        try:
            if len(new) != len(old):
                raise ValueError(f'reported_efficiency: needs {len(old)} values (one '
                                 f'per actuator), got {len(new)}')
            check = self.alloc.efficiency.copy()
            for i, (a, b) in enumerate(zip(old, new, strict=True)):
                if a != b:
                    check[i] = b
            self.alloc.set_efficiencies(check)  # validates all, then applies
        except (ValueError, TypeError) as exc:
            return f'reported_efficiency: {exc}'
        return None

    def on_plan(self, plan: tuple[Any, ...] | Exception) -> None:
        """Take a plan ``(stamp, names, times, q, qd, qdd)``, or the conversion's error."""
        try:
            if isinstance(plan, Exception):
                raise plan
            stamp, coord_names, times, q, qd, qdd = plan
            self.alloc.set_trajectory(stamp, times, q, qd, qdd, names=coord_names)
        except (TrajectoryError, ValueError) as exc:
            self._log('error', f'plan refused: {exc}')
            self.plan_info = f'refused: {exc}'
        else:
            self.plan_info = f'{len(times)} points, {times[-1]:.2f} s'
            self._log('info', f'plan received: {self.plan_info}')
        self._plans_received += 1
        self._report(None, force=True)
        if self._awaiting is not None:  # the planner's answer: the held state goes on
            self._awaiting = None
            self.try_step()

    def on_odometry(self, t: float, eta: ArrayLike, nu: ArrayLike) -> None:
        """Take the odometry half of the state of ``t`` (non-finite: refused in the core)."""
        self._odom = (t, eta, nu)
        self.try_step()

    def on_joints(self, t: float, joint_names: Sequence[str], pos: ArrayLike,
                  vel: ArrayLike) -> None:
        """Take the joint half of the state stamped ``t``."""
        self._joints = (t, joint_names, pos, vel)
        self.try_step()

    # ------------------------------------------------------------------ the period
    def try_step(self) -> None:
        """Answer the paired state once (at most one a period, unless held)."""
        if self._odom is None or self._joints is None:
            return
        t_o, eta, nu = self._odom
        t_j, jn, pos, vel = self._joints
        t = max(t_o, t_j)
        if t_o != t_j and abs(t_o - t_j) <= self.config.max_state_age:
            return  # the other half of this state is on its way
        if t < self._last_answered + RATE_GATE * self.config.period \
                and t != self._last_answered:
            return  # faster than the control rate (states come on the sim's grid)
        if self._availability_changed(t):
            return  # held for the planner's answer (lockstep rule)
        if not self.active:
            self._answer_inactive(t)
            return
        q = np.concatenate((eta, np.asarray(pos, dtype=float)))
        w = np.concatenate((nu, np.asarray(vel, dtype=float)))
        now = self.clock_now()
        t0 = time.perf_counter()
        out = self.alloc.step(t, q, w, state_time=min(t_o, t_j), now=now, joint_names=jn)
        if time.perf_counter() - t0 > self.config.period:
            self.overruns += 1
        if not out.status.safe_output:
            self._last_state_wall = self._monotonic()
            if self.stale:
                self.stale = False
                self._log('info', 'state returned: tracking resumed')
        # Only accepted stamps pace the loop: a refused (future, stale) stamp never blocks
        # the correct states after it.
        self._last_answered = self.alloc.last_time
        self._emit(out)

    def _answer_inactive(self, t: float) -> None:
        """Inactive: the state of ``t`` gets the core's safe output (or zero), no tracking."""
        zero = self.own.deactivate_output == 'zero'
        out = self.alloc.stale_output(t, 'inactive (deactivated)', zero=zero)
        self._last_state_wall = self._monotonic()  # states arrive: not a silent simulator
        self._emit(out)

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
        if np.array_equal(eff, self.published_eff):
            return False
        self.published_eff = eff
        if self.port is not None:
            self.port.publish_availability(eff, t)
        if self.own.await_plan_s <= 0.0 or not self.alloc.has_plan:
            return False
        self.replan_waits += 1
        self._awaiting = (self._plans_received, self._monotonic() + self.own.await_plan_s)
        return True

    def clock_now(self) -> float | None:
        """Return the node clock (s), None while sim time has no /clock yet.

        With no clock (it reads 0) no future-stamp check is possible; the watchdog still
        recovers from a bad stamp.
        """
        now = self.port.clock_now() if self.port is not None else 0.0
        return now if now > 0 else None

    def watchdog(self) -> None:
        """Steady-clock watchdog: no valid state for ``state_timeout`` gives the safe output."""
        if self._awaiting is not None:
            if self._monotonic() <= self._awaiting[1]:
                return  # holding a state for the planner's answer: not a silent simulator
            self._awaiting = None
            self.replan_timeouts += 1
            self._log('warning', f'no new plan within {self.own.await_plan_s:g} s of the '
                                 'availability change: going on with the plan held')
            self.try_step()
            return
        if self._last_state_wall is None or not self.alloc.commanding:
            return  # nothing answered yet: the graph is starting
        age = self._monotonic() - self._last_state_wall
        if age <= self.config.state_timeout:
            return
        if not self.stale:
            self.stale = True
            self._log('error', f'no valid state for {age:.2f} s (state_timeout '
                               f'{self.config.state_timeout} s): safe output '
                               f'({self.config.safe_output})')
        now = self.port.clock_now() if self.port is not None else 0.0
        out = self.alloc.stale_output(now, f'no valid state for {age:.2f} s (watchdog)')
        self._last_answered = float('-inf')  # any stamp is answered when states return
        self._emit(out)

    # ------------------------------------------------------------------ status
    def status(self, out: StepOutput | None, faulty: Sequence[str] = ()
               ) -> tuple[bytes, str, dict[str, Any]]:
        """Return ``(level, message, values)`` of ``/diagnostics`` after ``out``.

        ``level``: :data:`OK`, :data:`WARN`, :data:`ERROR` (the values of
        ``diagnostic_msgs/DiagnosticStatus``); ``faulty``: the actuators reported faulty.
        """
        st = out.status if out is not None else None
        level, message = _level_message(st, self.alloc.has_plan)
        if not self.active:
            message = f'inactive ({message})'
        faults = {n: e for n, e in zip(self.alloc.actuator_names, self.alloc.efficiency,
                                       strict=True) if e < 1.0}
        values: dict[str, Any] = {
            'publishes': ', '.join(OUTPUTS),
            'serves': names.ALLOCATOR_FAULT_REPORT_PATTERN,
            'allocation': self.config.allocation,
            'control_rate_hz': self.config.control_rate_hz,
            'plan': self.plan_info,
            'reported_faults': ', '.join(faulty) or 'none',
            'efficiency': ', '.join(f'{n} {e:g}' for n, e in faults.items()) or 'all 1',
            'mode': st.mode if st else 'waiting',
            'saturated': ', '.join(st.saturated) if st and st.saturated else 'none',
            'cond_eta_gamma_eta_t': f'{st.cond:.3g}' if st else 'n/a',
            'lost_directions': '; '.join(st.lost_directions) if st and st.lost_directions
            else 'none',
            'safe_output': st.reason if st and st.safe_output else 'no',
            # issue 24 item 3: a strict-priority step whose lexicographic solve stopped at
            # its iteration cap claims no optimum (the step's flag, and the count so far)
            'allocation_converged': 'no' if st and not st.converged else 'yes',
            'non_converged_steps': self.alloc.non_converged_steps,
            'loop_overruns': self.overruns,
            'refused_inputs': self.refused_inputs,
            'state_stale': 'yes' if self.stale else 'no',
            'replan_waits': self.replan_waits,
            'replan_timeouts': self.replan_timeouts,
        }
        return level, message, values

    # ------------------------------------------------------------------ the port
    def _emit(self, out: StepOutput) -> None:
        if self.port is not None:
            self.port.publish(out)
            self.port.report(out)

    def _report(self, out: StepOutput | None, force: bool = False) -> None:
        if self.port is not None:
            self.port.report(out, force=force)

    def _log(self, level: str, message: str) -> None:
        if self.port is not None:
            self.port.log(level, message)
