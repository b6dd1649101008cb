"""The planner node's decisions, without ROS: when to plan, what to publish, how to answer.

:class:`PlannerService` is everything ``planner_node`` decides; the node is a shell that
turns topics, services and parameters into its calls and hands it a :class:`Port` (the
publishers, ``/diagnostics``, the logger, the clock). The rules, each in one method:

- the initial plan: from the configured ``initial_q`` at once, or from the first
  measured state (``initial_state_source``); taken from the harness's plan folder where
  its key matches (``plan_cache_dir``, :meth:`PlannerService.cached_plan`);
- ``~/replan``: from the latest measured state, with the parameters accepted since
  (:meth:`PlannerService.replan`); one plan at a time;
- the fault response: every availability change is answered once with a continuation
  of the published plan (:mod:`uvms_planner.replan`), one at a time, the latest first
  answered after a running plan ends (:meth:`PlannerService.on_availability`);
- idle: with a plan and a measured state, and no replan for ``idle.after_s``, the node
  needs no state subscription (:meth:`PlannerService.wants_state`);
- the lifecycle: nothing is planned or published while inactive (:attr:`active`).

Tested without ROS in ``test/planner/test_planner_service.py``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
import threading
import time
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from uvms_model import UvmsModel
from uvms_msgs_py import names
from uvms_planner import plan_cache, replan
from uvms_planner.bands import derive_bands
from uvms_planner.config import PlannerConfig, PlannerConfigError
from uvms_planner.planner import Plan, plan_when_ready

FloatArray = NDArray[np.float64]
OK, WARN, ERROR = 'ok', 'warn', 'error'  # status levels (the node maps them to ROS's)
NO_STATE = 'no measured state'
_STATE_TOPICS = f'{names.STATE_ODOMETRY_TOPIC} and {names.STATE_JOINTS_TOPIC}'


class Port(Protocol):
    """What the service needs of its node (ROS publishers, diagnostics, logger, clock)."""

    def publish(self, plan: Plan) -> None:
        """Publish the plan's messages (latched)."""

    def report(self, level: str, message: str, values: dict[str, Any]) -> None:
        """Set the node's ``/diagnostics`` status."""

    def log(self, level: str, message: str) -> None:
        """Log a line (``info``, ``warning`` or ``error``)."""

    def now(self) -> float:
        """Return the node's clock (s; sim time where ``use_sim_time``)."""


@dataclass(frozen=True)
class NodeSettings:
    """The node-only parameters (``idle.*``, ``plan_cache_dir``; ``parameters.NODE_SPECS``)."""

    idle_after_s: float = 5.0
    replan_state_wait_s: float = 2.0
    plan_cache_dir: str = ''

    @classmethod
    def from_parameters(cls, values: Mapping[str, Any]) -> NodeSettings:
        """Build from the node's parameter values (missing: the defaults)."""
        d = cls()
        return cls(float(values.get('idle.after_s', d.idle_after_s)),
                   float(values.get('idle.replan_state_wait_s', d.replan_state_wait_s)),
                   str(values.get('plan_cache_dir', d.plan_cache_dir)))


def check_against_model(config: PlannerConfig, model: UvmsModel) -> None:
    """Raise :class:`PlannerConfigError` where ``config`` does not fit ``model``."""
    if len(config.initial_q) != model.dof:
        raise PlannerConfigError(
            f'initial_q: the model has {model.dof} coordinates '
            f'({", ".join(model.coordinate_names)}), got {len(config.initial_q)}')
    derive_bands(config, tuple(model.coordinate_names), config.path_period)


def plan_status(plan: Plan) -> tuple[str, str, dict[str, Any]]:
    """Return ``(level, message, values)`` of the status of a published plan."""
    summary = plan.summary()
    worst, peak = plan.feasibility.worst
    msg = (f'{plan.method}: {plan.duration:.1f} s, period {plan.period:.2f} s, '
           f'{int(summary["trajectory_points"])} points; '
           + ('feasible' if plan.feasibility.feasible else
              f'INFEASIBLE: {worst} needs {peak:.2f} x its limit'))
    if plan.level_warning:
        msg += f'; {plan.level_warning}'
    level = OK if plan.feasibility.feasible and not plan.level_warning else WARN
    return level, msg, {'plan': 'published', **summary}


class PlannerService:
    """The planner node's state and rules (thread-safe: callbacks run on several threads).

    Parameters
    ----------
    config, model : PlannerConfig, UvmsModel
        The validated planner configuration and its model.
    response : replan.FaultResponseConfig
        The fault response's parameters.
    settings : NodeSettings
        The node-only parameters.
    port : Port
        The node's publishers, status, logger and clock.
    model_file : callable
        Resolves ``config.model_config`` to its file (the plan cache keys its bytes).
    """

    def __init__(self, config: PlannerConfig, model: UvmsModel,
                 response: replan.FaultResponseConfig, settings: NodeSettings, port: Port,
                 model_file: Callable[[str], Path]) -> None:
        self.config, self.model, self.response = config, model, response
        self.settings, self.port, self._model_file = settings, port, model_file
        self.plan: Plan | None = None
        self.active = False  # lifecycle: nothing planned or published while inactive
        self.closed = False
        self._lock = threading.Lock()
        self._busy = False
        self.measured_q: FloatArray | None = None
        self._odom: FloatArray | None = None
        self._joints: FloatArray | None = None
        self.state_count = 0  # measured states received (odometry and joints paired)
        self._last_replan_wall = time.monotonic()
        self.want_state = False  # a replan waits for a state: subscribe
        self.pending: PlannerConfig | None = None  # accepted parameters, next replan
        self._answered = np.ones(model.n_actuators)  # the availability planned for
        self._availability: tuple[float, FloatArray] | None = None  # latest, unanswered
        self.decisions: list[replan.Decision] = []

    # ------------------------------------------------------------------ lifecycle
    def activate(self) -> None:
        """Start: the initial plan (once), or answer what came in while inactive."""
        self.active = True
        if self.plan is not None:
            self._answer_availability()
        elif self.config.initial_state_source == 'configured':
            self._start_worker(None, self.config.start_time, 'initial plan (configured q0)')
        elif self.measured_q is not None:
            self._start_worker(self.measured_q, self.config.start_time,
                               'initial plan (measured q0)')
        else:
            self.port.report(OK, 'waiting for the first measured state', {'plan': 'none'})

    def deactivate(self) -> None:
        """Stop publishing and re-planning (a plan being computed is not published)."""
        self.active = False

    # ------------------------------------------------------------------ parameters
    def accept(self, params: Mapping[str, Any]) -> str | None:
        """Validate a changed parameter set; None: accepted for the next replan, else why."""
        try:
            cfg = PlannerConfig.from_parameters(params)
            check_against_model(cfg, self.model)
        except ValueError as exc:
            return str(exc)
        self.pending = cfg
        return None

    # ------------------------------------------------------------------ state
    def wants_state(self) -> bool:
        """Whether the node needs its state subscriptions (not idle)."""
        with self._lock:
            idle = (not self.want_state and self.settings.idle_after_s >= 0.0
                    and self.plan is not None and self.measured_q is not None
                    and not self._busy
                    and time.monotonic() - self._last_replan_wall >= self.settings.idle_after_s)
        return not idle

    def unsubscribed(self) -> None:
        """Forget the half states: after idle, a fresh state needs both halves."""
        self._odom = self._joints = None  # odometry must not join older joint angles

    def on_odometry(self, eta: FloatArray) -> None:
        """Take the measured vehicle pose ``[x y z roll pitch yaw]`` (m, rad)."""
        self._odom = eta
        self._update_measured()

    def on_joints(self, pos: FloatArray) -> None:
        """Take the measured joint angles (rad, model order)."""
        self._joints = pos
        self._update_measured()

    def _update_measured(self) -> None:
        if self._odom is None or self._joints is None:
            return
        q = np.concatenate([self._odom, self._joints])
        if not np.all(np.isfinite(q)):
            self.port.log('warning', 'ignoring a non-finite joint state (NaN or Inf)')
            return  # NaN never becomes a plan's initial state
        first = self.measured_q is None
        self.measured_q = q
        self.state_count += 1
        if first and self.plan is None and self.config.initial_state_source == 'measured' \
                and self.active:
            self._start_worker(q, self.config.start_time, 'initial plan (measured q0)')

    # ------------------------------------------------------------------ planning
    def _start_worker(self, q0: FloatArray | None, start_time: float, why: str) -> None:
        with self._lock:
            if self._busy:
                return
            self._busy = True
        threading.Thread(target=self.plan_and_publish, args=(self.config, q0, start_time, why),
                         daemon=True).start()

    def plan_and_publish(self, config: PlannerConfig, q0: FloatArray | None,
                         start_time: float, why: str) -> tuple[bool, str]:
        """Plan, publish and report (the caller holds the busy flag; it is released)."""
        try:
            return self._plan_and_publish_now(config, q0, start_time, why)
        except Exception:
            if self.closed:  # SIGINT or SIGTERM while planning: the plan goes nowhere
                return False, 'shut down while planning'
            raise
        finally:
            with self._lock:
                self._busy = False

    def _plan_and_publish_now(self, config: PlannerConfig, q0: FloatArray | None,
                              start_time: float, why: str) -> tuple[bool, str]:
        try:
            self.port.report(OK, f'planning: {why}', {'plan': 'computing'})
            plan = self.cached_plan(config, q0, start_time)
            if plan is None:
                # start_time -1 (the installed default for the by-hand, real-time path):
                # the plan starts when it is ready, the schedule placed in sim time
                plan = plan_when_ready(self.model, config, q0, start_time, self.port.now)
            if not self.active:
                return False, 'inactive: the plan is not published'
            self.port.publish(plan)
            self.plan = plan
            level, msg, values = plan_status(plan)
            self.port.report(level, msg, values)
            self.port.log('info', msg)
            threading.Thread(target=self._after_plan, daemon=True).start()
            return True, msg
        except (ValueError, FloatingPointError) as exc:
            msg = f'planning failed: {exc}'
            self.port.log('error', msg)
            self.port.report(ERROR, msg, {'plan': 'failed'})
            return False, msg

    def cached_plan(self, config: PlannerConfig, q0: FloatArray | None,
                    start_time: float) -> Plan | None:
        """Return the harness's plan of this very configuration (``plan_cache_dir``), else None."""
        folder = self.settings.plan_cache_dir
        if (not folder or q0 is not None or start_time != config.start_time
                or not plan_cache.cacheable(config)):
            return None
        key = plan_cache.plan_key(config, self._model_file(config.model_config).read_bytes())
        plan = plan_cache.load(folder, key)
        if plan is not None:
            self.port.log('info', f'plan {key[:12]} from {folder} (not planned again)')
        return plan

    def _after_plan(self) -> None:
        """Answer an availability that came before the plan (once ``_busy`` is cleared)."""
        for _ in range(200):
            with self._lock:
                if not self._busy:
                    break
            time.sleep(0.005)
        self._answer_availability()

    def replan(self, subscribed: bool) -> tuple[bool, str]:
        """``~/replan``: plan from the latest measured state, stamped now (blocks).

        ``subscribed``: whether the node holds its state subscriptions; idle, it is asked
        for them (:attr:`want_state`) and the next state is awaited.
        """
        self._last_replan_wall = time.monotonic()
        if not self.active:
            return False, 'inactive: activate the node first (lifecycle)'
        if not subscribed:
            why = self._wait_for_state()
            if why is not None:
                return False, why
        q = self.measured_q
        if q is None:
            return False, f'{NO_STATE} yet on {_STATE_TOPICS}'
        with self._lock:
            if self._busy:
                return False, 'a plan is being computed; try again when it is published'
            self._busy = True
        if self.pending is not None:
            self.config, self.pending = self.pending, None
        return self.plan_and_publish(self.config, q.copy(), self.port.now(),
                                     'replan (measured q0)')

    def _wait_for_state(self) -> str | None:
        """Ask for the subscriptions and wait for a measured state; None, or why not."""
        count = self.state_count
        self.want_state = True
        deadline = time.monotonic() + self.settings.replan_state_wait_s
        while self.state_count == count and time.monotonic() < deadline:
            time.sleep(0.005)
        self.want_state = False
        self._last_replan_wall = time.monotonic()
        if self.state_count == count:
            return (f'{NO_STATE} within {self.settings.replan_state_wait_s:g} s on '
                    f'{_STATE_TOPICS} (simulator stopped or paused?)')
        return None

    # ------------------------------------------------------------------ faults
    def on_availability(self, t: float, efficiency: FloatArray) -> None:
        """Take a new availability (sim time ``t``, per actuator); answer it (thread)."""
        self._availability = (t, efficiency)
        self._answer_availability()

    def _answer_availability(self) -> None:
        if (self.response.mode != 'replan' or self._availability is None
                or self.plan is None or not self.active):
            return  # answered once a plan exists (_plan_and_publish_now calls again)
        t, eff = self._availability
        if np.array_equal(eff, self._answered):
            return
        with self._lock:
            if self._busy:
                return  # the running plan's end calls again
            self._busy = True
        threading.Thread(target=self._respond, args=(t, eff), daemon=True).start()

    def _respond(self, t: float, eff: FloatArray) -> None:
        try:
            assert self.plan is not None
            plan, decision = replan.respond(self.model, self.plan, eff, t, self.response)
            self._answered = eff
            self._availability = None if self._availability is not None and np.array_equal(
                self._availability[1], eff) else self._availability
            self.port.publish(plan)
            self.plan = plan
            self.decisions.append(decision)
            level = OK if decision.action == 'keep' else WARN
            summary = {**plan.summary(), **decision.summary(),
                       'fault_response.answers': len(self.decisions)}
            self.port.report(level, f'fault response: {decision.reason}',
                             {'plan': 'published', **summary})
            self.port.log('info', f'fault response at t = {t:.3f} s ({decision.wall_s:.3f} s '
                          f'wall): {decision.reason}')
        except (ValueError, FloatingPointError) as exc:
            self.port.log('error', f'fault response failed: {exc}')
            self.port.report(ERROR, f'fault response failed: {exc}', {'plan': 'published'})
        finally:
            with self._lock:
                self._busy = False
        self._answer_availability()  # a change that came in meanwhile
