"""The simulator's timing core (``uvms_sim.SimLoop``) without ROS: lockstep protocol,
real-time deadlines, refused commands, fault reports, reset, efficiency merge.

A fake port records what the node would publish or call; a fake wall clock moves only
when a test moves it (no timed assertions). The plant is the real one with ideal
actuators and no noise, so the oracle of "which command reached the actuators" is the
plant's own applied efforts (equal to the command held) and its time.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from sim_support import make_config

from uvms_sim import Plant, SimLoop
from uvms_sim.loop import PAUSED, REPORTING, WAITING

T_NS = 10_000_000  # the control period (ns)
N = 11


class FakePort:
    """Records the loop's calls; ``server``: whether the allocator's report service is up."""

    def __init__(self) -> None:
        self.states: list[int] = []
        self.resent = 0
        self.reports: list[tuple[str, bool, object]] = []
        self.logs: list[tuple[str, str]] = []
        self.server = True

    def publish_loop(self, stamp_ns, q_m, w_m):
        self.states.append(stamp_ns)

    def publish_record(self, stamp_ns, q_m):
        pass

    def republish(self):
        self.resent += 1

    def publish_markers(self, stamp_ns):
        pass

    def send_report(self, actuator, faulty, on_answer):
        if not self.server:
            return False
        self.reports.append((actuator, faulty, on_answer))
        return True

    def log(self, level, message):
        self.logs.append((level, message))

    def status_changed(self):
        pass


class WallClock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def make_loop(model, sim_params, **over):
    cfg = make_config(sim_params, **{'noise.enabled': False, 'thrusters.model': 'ideal',
                                     'joints.model': 'ideal', 'marker_rate_hz': 0.0,
                                     **over})
    port, clock = FakePort(), WallClock()
    loop = SimLoop(Plant(model, cfg), cfg, port, clock=clock)
    loop.start()
    return loop, port, clock


def names(loop):
    return list(loop.config.actuator_names)


def command(value):
    return [float(value)] * N


def values(loop):
    return loop.status()[2]


# ---------------------------------------------------------------- real time
def test_realtime_future_stamp_is_refused_and_locks_nothing_out(model, sim_params):
    """Issue 24: one command stamped in the future was held and every later, correct
    command was then older than it (stale): 100 of them, the controller declared silent,
    the actuators zeroed. Now it is refused and the correct ones are taken."""
    loop, port, _ = make_loop(model, sim_params, timing_mode='realtime',
                              **{'command_timeout.action': 'zero'})
    loop.on_command(names(loop), command(10.0), 0)
    loop.tick()
    loop.on_command(names(loop), command(999.0), 10**15)  # far future
    assert loop.stale_commands == 1
    for k in range(1, 101):  # 100 correct answers, each before its deadline (the tick)
        loop.on_command(names(loop), command(0.1 * k), k * T_NS)  # inside every limit
        loop.tick()
        np.testing.assert_array_equal(loop.plant.applied_efforts(), command(0.1 * k))
    assert loop.stale_commands == 1 and loop.missed_deadlines == 0
    assert loop.answered_in_period == 101 and values(loop)['controller_silent'] == 'no'


def test_realtime_answer_to_a_state_not_yet_published_is_refused(model, sim_params):
    loop, port, _ = make_loop(model, sim_params, timing_mode='realtime')
    assert port.states == [0]
    loop.on_command(names(loop), command(5.0), T_NS)  # the next state is not out yet
    assert loop.stale_commands == 1 and not loop.got_first_command
    loop.tick()
    np.testing.assert_array_equal(loop.plant.applied_efforts(), np.zeros(N))


@pytest.mark.parametrize('mode', ['lockstep', 'realtime'])
def test_nan_and_stale_commands_never_reach_an_actuator(model, sim_params, mode):
    loop, port, clock = make_loop(model, sim_params, timing_mode=mode)
    loop.on_command(names(loop), command(7.0), 0)
    if mode == 'realtime':
        loop.tick()
        loop.on_command(names(loop), command(7.0), loop.now_ns)  # held: the newest stamp
    t_ns = loop.now_ns
    loop.on_command(names(loop), [math.nan] + command(0.0)[1:], t_ns)
    loop.on_command(names(loop), command(-3.0), t_ns - T_NS)  # an older state's
    loop.on_command(names(loop), command(-4.0), t_ns + 5 * T_NS)  # a future one
    if mode == 'realtime':
        loop.tick()
    else:
        assert loop.now_ns == t_ns  # nothing integrated, still waiting
        clock.t += 10.0
        loop.watchdog()  # the deadline: the last valid command held
    np.testing.assert_array_equal(loop.plant.applied_efforts(), command(7.0))
    assert loop.rejected_commands == 1 and loop.stale_commands == 2
    assert loop.now_ns == t_ns + T_NS  # and the loop went on


# ---------------------------------------------------------------- lockstep deadlines
def test_lockstep_missed_deadline_sets_controller_silent(model, sim_params):
    """Issue 24: lockstep never set ``controller_silent``."""
    loop, port, clock = make_loop(model, sim_params, **{'command_timeout.action': 'zero'})
    loop.on_command(names(loop), command(20.0), 0)
    assert values(loop)['controller_silent'] == 'no'
    clock.t += 1.5  # past lockstep.timeout_s (1 s)
    loop.watchdog()
    assert loop.missed_deadlines == 1 and loop.now_ns == 2 * T_NS
    np.testing.assert_array_equal(loop.plant.applied_efforts(), np.zeros(N))  # zeroed
    assert values(loop)['controller_silent'] == 'yes'
    assert 'controller silent (zero)' in loop.state_message()
    loop.on_command(names(loop), command(30.0), 2 * T_NS)  # it answers again
    assert values(loop)['controller_silent'] == 'no'
    np.testing.assert_array_equal(loop.plant.applied_efforts(), command(30.0))


def test_lockstep_first_state_never_answered_does_not_wait_forever(model, sim_params):
    """Issue 24: a first state the controller always refuses left lockstep waiting for
    ever (the first command had no deadline). It has a long one now."""
    loop, port, clock = make_loop(model, sim_params,
                                  **{'lockstep.first_command_timeout_s': 30.0})
    clock.t += 29.0  # re-sent, still waiting (the controller may be starting)
    loop.watchdog()
    assert loop.now_ns == 0 and port.resent == 1 and loop.missed_deadlines == 0
    assert 'first command: deadline 30 s' in loop.state_message()
    clock.t += 2.0
    loop.watchdog()
    assert loop.now_ns == T_NS and loop.missed_deadlines == 1
    assert values(loop)['controller_silent'] == 'yes'
    clock.t += 1.5  # from now on lockstep.timeout_s (1 s)
    loop.watchdog()
    assert loop.now_ns == 2 * T_NS and loop.missed_deadlines == 2


# ---------------------------------------------------------------- plant refusals
def test_a_plant_value_error_is_caught_in_every_path(model, sim_params, monkeypatch):
    """Issue 24: a ValueError of the plant escaped the callbacks (and stopped the node)."""
    loop, port, clock = make_loop(model, sim_params)
    advance = loop.plant.advance

    def picky(u, duration=None):
        if np.any(np.asarray(u) == 13.0):
            raise ValueError('command: refused')
        advance(u, duration)

    monkeypatch.setattr(loop.plant, 'advance', picky)
    loop.on_command(names(loop), command(13.0), 0)  # lockstep: refused, the period waits
    assert loop.now_ns == 0 and loop.rejected_commands == 1
    assert 'refused by the plant' in loop.last_rejection
    loop.on_command(names(loop), command(13.0 + 1.0), 0)
    assert loop.now_ns == T_NS
    loop.held = np.array(command(13.0))  # a held command the plant refuses: zeros instead
    clock.t += 2.0
    loop.watchdog()
    assert loop.now_ns == 2 * T_NS
    np.testing.assert_array_equal(loop.plant.applied_efforts(), np.zeros(N))
    monkeypatch.setattr(loop.plant, 'set_actuator_efficiency',
                        lambda a, e: (_ for _ in ()).throw(ValueError('no')))
    reason = loop.set_base_efficiency([0.5] + [1.0] * (N - 1))
    assert reason is not None and 'actuator_efficiency' in reason


def test_realtime_tick_survives_a_plant_value_error(model, sim_params, monkeypatch):
    loop, port, _ = make_loop(model, sim_params, timing_mode='realtime')
    advance = loop.plant.advance
    monkeypatch.setattr(loop.plant, 'advance', lambda u, d=None: advance(u, d) if not np.any(
        np.asarray(u) == 13.0) else (_ for _ in ()).throw(ValueError('refused')))
    loop.on_command(names(loop), command(13.0), 0)
    loop.tick()
    assert loop.now_ns == T_NS and loop.rejected_commands == 1
    np.testing.assert_array_equal(loop.plant.applied_efforts(), np.zeros(N))


# ---------------------------------------------------------------- fault reports
def test_report_answers_are_matched_to_their_requests(model, sim_params):
    """Issue 24: any answer counted for the reports of the present period, so a late
    answer to a report given up on released the period before its own answers."""
    loop, port, clock = make_loop(model, sim_params)
    loop.set_failed('thruster_1', True)
    loop.on_command(names(loop), command(0.0), 0)  # next period: the report goes out
    assert loop.phase == REPORTING and len(port.reports) == 1
    clock.t += 2.0  # unanswered past lockstep.timeout_s: given up, the state goes out
    loop.watchdog()
    assert loop.phase == WAITING and port.states[-1] == T_NS
    assert loop.undelivered_reports == 1
    loop.set_failed('thruster_2', True)
    loop.set_failed('thruster_3', True)
    loop.on_command(names(loop), command(0.0), T_NS)
    assert loop.phase == REPORTING and len(port.reports) == 3
    port.reports[0][2](True)  # the late answer to the first report: not this period's
    assert loop.phase == REPORTING and port.states[-1] == T_NS
    port.reports[1][2](True)
    assert loop.phase == REPORTING
    port.reports[2][2](False)  # answered, refused: counted, the period goes on
    assert loop.phase == WAITING and port.states[-1] == 2 * T_NS
    assert loop.undelivered_reports == 2


def test_a_report_without_a_server_is_sent_when_one_is_up(model, sim_params):
    """Issue 24: a report with no server was dropped for good."""
    loop, port, clock = make_loop(model, sim_params)
    port.server = False
    loop.set_failed('thruster_4', True)
    loop.on_command(names(loop), command(0.0), 0)
    assert loop.phase == WAITING and loop.undelivered_reports == 1
    assert values(loop)['queued_fault_reports'] == 1
    loop.on_command(names(loop), command(0.0), T_NS)  # still none: kept, counted once
    assert loop.undelivered_reports == 1 and values(loop)['queued_fault_reports'] == 1
    port.server = True
    loop.on_command(names(loop), command(0.0), 2 * T_NS)
    assert [(a, f) for a, f, _ in port.reports] == [('thruster_4', True)]
    assert loop.phase == REPORTING and values(loop)['queued_fault_reports'] == 0
    port.reports[0][2](True)
    assert loop.phase == WAITING


def test_a_newer_report_replaces_a_queued_one(model, sim_params):
    loop, port, _ = make_loop(model, sim_params, timing_mode='realtime')
    port.server = False
    loop.set_failed('thruster_4', True)
    loop.tick()
    loop.set_failed('thruster_4', False)
    loop.tick()
    port.server = True
    loop.tick()
    assert [(a, f) for a, f, _ in port.reports] == [('thruster_4', False)]


# ---------------------------------------------------------------- reset, pause, faults
def test_reset_gives_the_restored_state_a_stamp_of_its_own(model, sim_params):
    """Issue 24: a reset re-published the same stamp, which the allocator answered with
    its cached pre-reset command."""
    loop, port, _ = make_loop(model, sim_params)
    initial = loop.plant.true_state()
    for k in range(5):
        loop.on_command(names(loop), command(100.0), k * T_NS)
    t_k = loop.now_ns
    assert port.states[-1] == t_k
    ok, message = loop.reset()
    assert ok and 'time and faults kept' in message
    assert port.states[-1] == t_k + T_NS and loop.now_ns == t_k + T_NS
    for got, want in zip(loop.plant.true_state(), initial, strict=True):
        np.testing.assert_array_equal(got, want)
    loop.on_command(names(loop), command(100.0), t_k)  # the cached answer: stale
    assert loop.stale_commands == 1 and loop.now_ns == t_k + T_NS
    loop.on_command(names(loop), command(1.0), t_k + T_NS)
    assert loop.now_ns == t_k + 2 * T_NS


def test_reset_while_paused_keeps_the_stamp_not_yet_published(model, sim_params):
    loop, port, _ = make_loop(model, sim_params, **{'lockstep.pause_times_s': [0.0]})
    assert loop.phase == PAUSED and port.states == []
    loop.reset()
    assert loop.now_ns == 0 and port.states == []
    assert loop.resume() == (True, 'resumed at t = 0.000000 s')
    assert port.states == [0] and loop.resume()[0] is False


def test_efficiency_is_the_parameters_and_zero_where_a_fault_is_injected(model, sim_params):
    loop, _, _ = make_loop(model, sim_params)
    assert loop.set_base_efficiency([1.0, 0.5] + [1.0] * (N - 2)) is None
    loop.set_failed('thruster_2', True)
    assert loop.plant.efficiency()[1] == 0.0 and values(loop)['failed_actuators'] == \
        'thruster_2'
    loop.set_failed('thruster_2', False)
    assert loop.plant.efficiency()[1] == 0.5
    for bad in ([1.0] * 3, None, [math.nan] + [1.0] * (N - 1), [1.5] + [1.0] * (N - 1)):
        assert 'actuator_efficiency' in loop.set_base_efficiency(bad)
    assert loop.plant.efficiency()[1] == 0.5


# ---------------------------------------------------------------- lifecycle
def test_reactivation_restarts_the_deadline_clock(model, sim_params):
    """Issue 26: time spent deactivated (the simulator paused) is no missed deadline."""
    cfg = make_config(sim_params, **{'noise.enabled': False, 'marker_rate_hz': 0.0})
    port, clock = FakePort(), WallClock()
    loop = SimLoop(Plant(model, cfg), cfg, port, clock=clock)
    loop.activate()  # the first activation starts: the state of t = 0 out
    assert port.states == [0]
    loop.on_command(names(loop), command(1.0), 0)
    clock.t += 50.0  # deactivated for 50 s (no timer ran), then activated again
    loop.activate()
    loop.watchdog()
    assert loop.missed_deadlines == 0 and loop.now_ns == T_NS and port.states == [0, T_NS]
    clock.t += 1.5  # a deadline counts from the activation
    loop.watchdog()
    assert loop.missed_deadlines == 1
