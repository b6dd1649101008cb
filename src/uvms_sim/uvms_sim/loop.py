"""The simulator's timing rules without ROS: the lockstep protocol and real time.

:class:`SimLoop` holds every decision of ``sim_node`` (``docs/sim.md``, "sim_node"): when
the plant advances and with which command, which commands are refused (bad, stale,
future-stamped, refused by the plant), the lockstep phases (pause, fault reports, waiting
for the command of ``t_k``), the deadlines of both timing modes and the silent
controller, the fault-report queue, the efficiency merge (parameter and injected
faults), the marker rate and the figures of ``/diagnostics``. What needs ROS (messages,
publishers, service clients, the logger) is the node's, behind :class:`LoopPort`.

Time: sim time is the plant's (``t_k = k T``, stamps in integer nanoseconds); wall time
comes from ``clock`` (``time.monotonic``; a test passes its own).
"""

from __future__ import annotations

import collections
from collections.abc import Callable, Sequence
import functools
import itertools
import math
import time
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from uvms_sim.command import CommandValidator
from uvms_sim.config import SimConfig
from uvms_sim.plant import Plant

FloatArray = NDArray[np.float64]

# lockstep phases
PAUSED, REPORTING, WAITING = 'paused', 'reporting faults', 'waiting for command'
LATENCY_WINDOW = 10_000  # control latencies kept for the p50/p99 of /diagnostics
STATE_WALL_KEPT = 64  # states whose publication time is kept: answers older are not timed
LOG_THROTTLE_S = 1.0  # s wall: repeated warnings of one kind at most this often


class LoopPort(Protocol):
    """What :class:`SimLoop` asks of its node (ROS side)."""

    def publish_loop(self, stamp_ns: int, q_m: FloatArray, w_m: FloatArray) -> None:
        """Publish ``/clock`` and the measured odometry and joints of ``stamp_ns``."""

    def publish_record(self, stamp_ns: int, q_m: FloatArray) -> None:
        """Publish the rest of the state (end effector, ground truth, applied efforts)."""

    def republish(self) -> None:
        """Re-send the messages of the last state, unchanged."""

    def publish_markers(self, stamp_ns: int) -> None:
        """Publish the markers of the present state."""

    def send_report(self, actuator: str, faulty: bool,
                    on_answer: Callable[[bool], None] | None) -> bool:
        """Call the allocator's report service; False: no server (nothing sent).

        ``on_answer(success)`` is called with the answer (not at all when None).
        """

    def log(self, level: str, message: str) -> None:
        """Log ``message`` at ``level`` (``info``, ``warning``)."""

    def status_changed(self) -> None:
        """Publish the status now (a pause, a fault, a resume)."""


class SimLoop:
    """Steps the plant by the lockstep protocol or a real-time tick (``docs/sim.md``).

    Parameters
    ----------
    plant : Plant
        The plant (its config is ``config``).
    config : SimConfig
        Validated configuration.
    port : LoopPort
        The node's side: publication, report calls, log, status.
    clock : callable, optional
        Wall clock (s), monotonic.
    """

    def __init__(self, plant: Plant, config: SimConfig, port: LoopPort,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.plant, self.config, self._port, self._clock = plant, config, port, clock
        self.validator = CommandValidator(config.actuator_names)
        self._dt_ns = round(1e9 / config.plant_rate_hz)
        self._n = config.n_actuators
        self._base_efficiency = np.array(config.actuator_efficiency, dtype=np.float64)
        self._failed: set[str] = set()
        # counters (diagnostics)
        self.missed_deadlines = self.rejected_commands = self.stale_commands = 0
        self.undelivered_reports = self.answered_in_period = 0
        self.periods_after_first_command = 0
        self.last_rejection = 'none'
        # commands
        self.held: FloatArray = np.zeros(self._n)
        self._held_stamp_ns = -1  # realtime: stamp of the command held for the next tick
        self._published_ns = -1  # stamp of the newest state out
        self.got_first_command = False
        self._deadlines_armed = False  # lockstep: lockstep.timeout_s applies (not the first)
        self._t_last_command = 0.0  # sim time of the last valid command (realtime)
        self.silent = False  # the controller is past its timeout
        # lockstep phases, fault reports, pauses
        self.phase = WAITING
        self._awaiting: set[int] = set()  # tokens of the reports this period waits for
        self._queued: list[tuple[str, bool]] = []  # no server yet: sent at the next period
        self._tokens = itertools.count()
        self._report_deadline = 0.0
        self._pauses = list(config.pause_times_s)
        self.paused_at: float | None = None
        self._first_state_due = False  # realtime: resumed, the state of t = 0 not yet out
        self._started = False
        # wall-clock bookkeeping
        self._t_first_publish = self._t_last_publish = 0.0
        self._wall_start: float | None = None
        self._sim_start = 0.0
        self._next_marker_ns = 0
        self._next_marker_wall = 0.0
        self._state_wall: dict[int, float] = {}  # stamp (ns) -> wall time published
        self._latencies: collections.deque[float] = collections.deque(maxlen=LATENCY_WINDOW)
        self._logged: dict[str, float] = {}  # throttled warning kind -> wall time logged

    # ------------------------------------------------------------------ helpers
    @property
    def now_ns(self) -> int:
        """Sim time of the present state (ns)."""
        return self.plant.step_count * self._dt_ns

    @property
    def failed(self) -> tuple[str, ...]:
        """Injected faults, in actuator order."""
        return tuple(a for a in self.config.actuator_names if a in self._failed)

    def _log(self, message: str, throttle: str = '') -> None:
        """Log a warning; ``throttle``: at most one a second of that kind (wall time)."""
        if throttle:
            now = self._clock()
            if now - self._logged.get(throttle, -math.inf) < LOG_THROTTLE_S:
                return
            self._logged[throttle] = now
        self._port.log('warning', message)

    def activate(self) -> None:
        """Start (the first activation), or go on after the node was inactive (lifecycle).

        The time spent inactive is no controller's fault: the lockstep deadline and the
        re-send count from now, the real-time factor from the next tick.
        """
        if not self._started:
            self.start()
            return
        self._t_first_publish = self._t_last_publish = self._clock()
        self._wall_start = None
        self._port.status_changed()

    def start(self) -> None:
        """Begin: pause at t = 0 (realtime.start_paused), or the state of t = 0 out."""
        self._started = True
        if self.config.timing_mode == 'realtime' and self.config.realtime_start_paused:
            # sim time stays at 0 until resume: a harness resumes once the controller
            # holds the plan, so the plan's t = 0 is the run's (planning takes seconds)
            self._pause()
        elif self.config.timing_mode == 'realtime':
            self._publish_state(fresh=True)
        else:
            self._start_period()
        self._port.status_changed()

    def _pause(self) -> None:
        self.phase, self.paused_at = PAUSED, self.plant.time
        self._port.log('info', f'paused at t = {self.plant.time:.6f} s; call '
                       '/sim_node/resume')

    # ------------------------------------------------------------------ state out
    def _publish_state(self, fresh: bool) -> None:
        """Publish the state of ``t_k`` (fresh: measured now; else the same messages).

        The controller's inputs go out first; the rest (no one in the loop waits for it)
        while the controller computes.
        """
        ns = self.now_ns
        if fresh:
            q_m, w_m = self.plant.measure()  # one noise draw per control instant
            self._port.publish_loop(ns, q_m, w_m)
            now = self._clock()
            self._state_wall[ns] = now
            while len(self._state_wall) > STATE_WALL_KEPT:
                del self._state_wall[next(iter(self._state_wall))]
            self._t_first_publish = now
            self._published_ns = ns
            if self._wall_start is None and self.got_first_command:
                self._wall_start, self._sim_start = now, self.plant.time
            self._port.publish_record(ns, q_m)
        else:
            self._port.republish()
        self._t_last_publish = self._clock()
        if fresh and self._markers_due(ns):
            self._port.publish_markers(ns)

    def _markers_due(self, ns: int) -> bool:
        """``marker_rate_hz`` in sim time, at most ``marker_wall_rate_hz`` in wall time."""
        cfg = self.config
        if cfg.marker_rate_hz <= 0.0 or ns < self._next_marker_ns \
                or self._t_last_publish < self._next_marker_wall:
            return False
        self._next_marker_ns = ns + round(1e9 / cfg.marker_rate_hz)
        if cfg.marker_wall_rate_hz > 0.0:
            self._next_marker_wall = self._t_last_publish + 1.0 / cfg.marker_wall_rate_hz
        return True

    # ------------------------------------------------------------------ commands
    def on_command(self, names: Sequence[str], efforts: ArrayLike, stamp_ns: int) -> None:
        """Take a command for the state stamped ``stamp_ns`` (ns), or refuse it."""
        check = self.validator.check(names, efforts)
        if not check.accepted or check.command is None:
            self._reject(check.reason, 'last valid command held')
            return
        self._note_latency(stamp_ns)
        if self.config.timing_mode == 'realtime':
            self._take_realtime(check.command, stamp_ns)
            return
        if self.phase != WAITING or stamp_ns != self.now_ns:
            self.stale_commands += 1
            return
        if not self._advance(check.command, fallback=False):
            return  # refused by the plant: the period waits on
        self.got_first_command = self._deadlines_armed = True
        self._commands_again()
        self._start_period()

    def _take_realtime(self, command: FloatArray, stamp_ns: int) -> None:
        """Hold ``command`` for the next tick unless it is stale or from the future.

        An answer to an older state than the held command's never replaces it; one
        stamped after the newest state published answers no state (a wrong clock):
        never held, and it cannot lock out the correct commands after it.
        """
        if stamp_ns < self._held_stamp_ns or stamp_ns > self._published_ns:
            self.stale_commands += 1
            return
        self.held = command
        self._held_stamp_ns = stamp_ns
        self.got_first_command = True
        self._t_last_command = self.plant.time
        self._commands_again()

    def _commands_again(self) -> None:
        if self.silent:
            self._port.log('info', f'commands again at t = {self.plant.time:.3f} s')
        self.silent = False

    def _reject(self, reason: str, then: str) -> None:
        self.rejected_commands += 1
        self.last_rejection = f't = {self.plant.time:.3f} s: {reason}'
        self._log(f'command rejected ({reason}); {then}', throttle='rejected')

    def _advance(self, command: FloatArray, fallback: bool) -> bool:
        """Integrate one period with ``command`` held; False if the plant refused it.

        ``fallback``: a refused command is replaced by zero efforts (the period runs).
        """
        try:
            self.plant.advance(command, self.config.control_period)
        except ValueError as exc:  # the plant is all or nothing: nothing changed
            self._reject(f'refused by the plant: {exc}',
                         'every actuator zeroed' if fallback else 'last valid command held')
            if not fallback:
                return False
            command = np.zeros(self._n)
            self.plant.advance(command, self.config.control_period)
        self.held = command
        return True

    def _silent_controller(self) -> str:
        """Apply ``command_timeout.action`` to the held command; return what was done."""
        self.silent = True
        if self.config.command_timeout_action == 'zero':
            self.held = np.zeros(self._n)
            return 'every actuator commanded to zero'
        return 'last command held'

    def _note_latency(self, stamp_ns: int) -> None:
        """Record the control latency of a command stamped ``stamp_ns`` (received now)."""
        sent = self._state_wall.pop(stamp_ns, None)
        if sent is not None:
            self._latencies.append(self._clock() - sent)

    def latency_percentiles(self) -> tuple[float, float] | None:
        """Control latency p50 and p99 (s) over the last :data:`LATENCY_WINDOW` commands."""
        if not self._latencies:
            return None
        p50, p99 = np.percentile(np.fromiter(self._latencies, float), (50.0, 99.0))
        return float(p50), float(p99)

    # ------------------------------------------------------------------ lockstep
    def _start_period(self) -> None:
        """Run steps 1-3 of one control period at ``t_k``: pause, fault reports, state out."""
        t = self.plant.time
        half = 0.5 * self.config.control_period
        while self._pauses and self._pauses[0] < t - half:  # a pause time already passed
            self._pauses.pop(0)
        if self._pauses and abs(self._pauses[0] - t) <= half:
            self._pauses.pop(0)
            self._pause()
            self._port.status_changed()
            return
        self._report_or_publish()

    def _report_or_publish(self) -> None:
        self._deliver_reports(wait=True)
        if self._awaiting:
            self.phase = REPORTING
            return
        self.phase = WAITING
        self._publish_state(fresh=True)

    def _deliver_reports(self, wait: bool) -> None:
        """Send the due fault reports and those that found no server before.

        A report without a server stays queued (the newest per actuator) and is sent at
        the next period; ``wait``: the period waits for the answers (lockstep).
        """
        due = [(a, e < 1.0) for a, e in self.plant.due_fault_reports()]
        retries = [r for r in self._queued if r[0] not in {a for a, _ in due}]
        self._queued = []
        for actuator, faulty in retries + due:
            token = next(self._tokens)
            answer = functools.partial(self._on_report_answer, token, actuator) \
                if wait else None
            if self._port.send_report(actuator, faulty, answer):
                if wait:
                    self._awaiting.add(token)
                continue
            if (actuator, faulty) not in retries:
                self.undelivered_reports += 1
                self._log(f'fault report of {actuator} not delivered: no server; sent '
                          'again at the next period')
            self._queued = [r for r in self._queued if r[0] != actuator] + [(actuator, faulty)]
        self._report_deadline = self._clock() + self.config.lockstep_timeout_s

    def _on_report_answer(self, token: int, actuator: str, success: bool) -> None:
        """Take the answer to report ``token``; one to a request given up on is ignored."""
        if token not in self._awaiting:
            return
        self._awaiting.discard(token)
        if not success:
            self.undelivered_reports += 1
            self._log(f'fault report of {actuator} refused by the allocator')
        if not self._awaiting and self.phase == REPORTING:
            self.phase = WAITING
            self._publish_state(fresh=True)

    def watchdog(self) -> None:
        """Lockstep timer: give up unanswered reports, re-send, or miss a deadline."""
        now = self._clock()
        cfg = self.config
        if self.phase == REPORTING and now > self._report_deadline:
            self.undelivered_reports += len(self._awaiting)
            self._log('fault report unanswered: going on')
            self._awaiting.clear()
            self.phase = WAITING
            self._publish_state(fresh=True)
        elif self.phase == WAITING:
            timeout = cfg.lockstep_timeout_s if self._deadlines_armed \
                else cfg.lockstep_first_command_timeout_s
            if now - self._t_first_publish > timeout:
                self._miss_lockstep_deadline(timeout)
            elif now - self._t_last_publish > cfg.lockstep_resend_interval_s:
                self._publish_state(fresh=False)

    def _miss_lockstep_deadline(self, timeout: float) -> None:
        self.missed_deadlines += 1
        action = self._silent_controller()
        first = '' if self._deadlines_armed else ' (the first command)'
        self._log(f'no command for t = {self.plant.time:.3f} s within {timeout} s{first}: '
                  f'{action} (missed deadline {self.missed_deadlines})', throttle='deadline')
        self._deadlines_armed = True
        self._advance(self.held, fallback=True)
        self._start_period()

    # ------------------------------------------------------------------ timers
    @property
    def timer_period_s(self) -> float:
        """Wall period (s) of :meth:`on_timer`: the tick, or the lockstep watchdog's."""
        cfg = self.config
        if cfg.timing_mode == 'realtime':
            return cfg.control_period / cfg.realtime_factor
        return min(0.01, cfg.lockstep_resend_interval_s / 2.0)

    def on_timer(self) -> None:
        """Run the timer of the timing mode: :meth:`tick` or :meth:`watchdog`."""
        if self.config.timing_mode == 'realtime':
            self.tick()
        else:
            self.watchdog()

    def tick(self) -> None:
        """Real-time timer: count the deadline of ``t_k``, advance, publish ``t_k+1``."""
        if self.phase == PAUSED:  # realtime.start_paused, until resume
            return
        if self._first_state_due:  # resumed: the state of t = 0 gets a whole period
            self._first_state_due = False
            self._publish_state(fresh=True)
            return
        if self._wall_start is None:
            self._wall_start, self._sim_start = self._clock(), self.plant.time
        self._deliver_reports(wait=False)
        if self.got_first_command:
            # The deadline of the state of t_k is this tick: a held command with another
            # stamp means the period to t_k+1 runs on a stale command.
            self.periods_after_first_command += 1
            if self._held_stamp_ns == self.now_ns:
                self.answered_in_period += 1
            else:
                self.missed_deadlines += 1
        silent = self.plant.time - self._t_last_command
        if self.got_first_command and silent > self.config.realtime_command_timeout_s \
                and not self.silent:
            action = self._silent_controller()
            self._log(f'no command for {silent:.3f} s at t = {self.plant.time:.3f} s: '
                      f'{action}', throttle='silent')
        self._advance(self.held, fallback=True)
        self._publish_state(fresh=True)

    # ------------------------------------------------------------------ services
    def resume(self) -> tuple[bool, str]:
        """Leave a pause; return ``(success, message)``."""
        if self.phase != PAUSED:
            return False, 'not paused'
        message = f'resumed at t = {self.plant.time:.6f} s'
        self.paused_at = None
        if self.config.timing_mode == 'realtime':  # the next tick sends t = 0
            self.phase, self._first_state_due = WAITING, True
            self._port.status_changed()
            return True, message
        self._report_or_publish()
        return True, message

    def reset(self) -> tuple[bool, str]:
        """Restore the plant's initial state; return ``(True, message)``.

        When the state of the present stamp is already out, the restored state gets the
        next stamp (time moves on one period, nothing integrated): a controller answers
        a stamp it has answered with its cached command.
        """
        new_instant = self._published_ns == self.now_ns
        self.plant.reset(new_instant=new_instant)
        self.held = np.zeros(self._n)
        if new_instant and self.config.timing_mode == 'realtime':
            self._publish_state(fresh=True)
        elif new_instant:
            self._start_period()
        return True, (f'initial state restored at t = {self.plant.time:.6f} s (time and '
                      'faults kept' + ('; one period on, a new stamp)' if new_instant else ')'))

    def set_failed(self, actuator: str, failed: bool) -> None:
        """Inject a fault (``failed``) or end it; the plant's efficiency follows."""
        if failed:
            self._failed.add(actuator)
        else:
            self._failed.discard(actuator)
        self._apply_efficiency()
        self._port.status_changed()

    def set_base_efficiency(self, values: Sequence[float] | None) -> str | None:
        """Set ``actuator_efficiency``; return why not (None: done)."""
        if values is None or len(values) != self._n:
            return (f'actuator_efficiency: {self._n} doubles needed, one per '
                    'actuator_names entry')
        bad = [v for v in values if not (math.isfinite(v) and 0.0 <= v <= 1.0)]
        if bad:
            return f'actuator_efficiency: entries must be in [0, 1] (got {bad})'
        self._base_efficiency = np.array(values, dtype=np.float64)
        return self._apply_efficiency()

    def _apply_efficiency(self) -> str | None:
        """Plant efficiency = the parameter's, 0 where a fault is injected."""
        eff = self._base_efficiency.copy()
        for a in self._failed:
            eff[self.config.actuator_names.index(a)] = 0.0
        now = self.plant.efficiency()
        for i, a in enumerate(self.config.actuator_names):
            if eff[i] != now[i]:
                try:
                    self.plant.set_actuator_efficiency(a, float(eff[i]))
                except ValueError as exc:
                    self._log(f'efficiency of {a} refused by the plant: {exc}')
                    return f'actuator_efficiency: {exc}'
        return None

    # ------------------------------------------------------------------ diagnostics
    def state_message(self) -> str:
        """Return the status line (the harness reads ``paused at t = <t> s``)."""
        mode = self.config.timing_mode
        if self.phase == PAUSED:
            return f'{mode}: paused at t = {self.paused_at} s'
        if mode == 'lockstep' and not self._deadlines_armed:
            return (f'lockstep: {self.phase} (first command: deadline '
                    f'{self.config.lockstep_first_command_timeout_s:g} s)')
        if self.silent:
            return f'{mode}: running, controller silent ({self.config.command_timeout_action})'
        return f'{mode}: running'

    def status(self) -> tuple[bool, str, dict[str, object]]:
        """Return ``(warn, message, values)`` of ``/diagnostics`` (counts per topic aside)."""
        cfg = self.config
        rtf = 'n/a'
        if self._wall_start is not None:
            wall = self._clock() - self._wall_start
            if wall > 0:
                rtf = f'{(self.plant.time - self._sim_start) / wall:.2f}'
        latency = self.latency_percentiles()
        values: dict[str, object] = {
            'timing_mode': cfg.timing_mode,
            'sim_time_s': f'{self.plant.time:.3f}',
            'paused_at_s': 'none' if self.paused_at is None or self.phase != PAUSED
            else repr(self.paused_at),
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
            'controller_silent': 'yes' if self.silent else 'no',
            'undelivered_fault_reports': self.undelivered_reports,
            'queued_fault_reports': len(self._queued),
            'failed_actuators': ', '.join(self.failed) or 'none',
            'actuator_efficiency': ', '.join(f'{v:g}' for v in self.plant.efficiency()),
            'thruster_model': cfg.thrusters.model,
            'current_ned_mps': ', '.join(f'{v:g}' for v in self.plant.current_velocity()),
        }
        warn = bool(self.missed_deadlines or self.rejected_commands)
        return warn, self.state_message(), values
