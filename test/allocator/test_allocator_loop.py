"""The node's period rules in ``uvms_allocator.loop.AllocatorLoop``, without ROS: a fake
port records what the node would publish, a fake steady clock drives the watchdog and
the fault-response hold. Each rule against its statement in docs/allocator.md
("allocator_node"), on the real core."""

from __future__ import annotations

import allocator_support as s
import numpy as np
import pytest

from uvms_allocator import Allocator, AllocatorConfig
from uvms_allocator.loop import AllocatorLoop, LoopConfig

MODEL = s.load_model()
N, P = MODEL.dof, MODEL.n_actuators
Q0 = s.rest_pose(MODEL)
T = 0.01


class Port:
    """What the node would do: every output and availability recorded."""

    def __init__(self):
        self.outs, self.availability, self.logs, self.now = [], [], [], 0.0

    def publish(self, out):
        self.outs.append(out)

    def publish_availability(self, eff, t):
        self.availability.append((eff.copy(), t))

    def report(self, out, force=False):
        pass

    def log(self, level, message):
        self.logs.append((level, message))

    def clock_now(self):
        return self.now


class Steady:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def make(own=None, **config):
    clock = Steady()
    loop = AllocatorLoop(Allocator(MODEL, AllocatorConfig(**config)), own or LoopConfig(),
                         monotonic=clock)
    loop.port = port = Port()
    loop.activate()
    return loop, port, clock


def state(loop, t, t_joints=None, q=Q0):
    loop.on_odometry(t, q[:6], np.zeros(6))
    loop.on_joints(t if t_joints is None else t_joints, list(MODEL.coordinate_names[6:]),
                   q[6:], np.zeros(N - 6))


def plan(loop, dx=0.2):
    target = Q0.copy()
    target[0] += dx
    loop.on_plan((0.0, list(MODEL.coordinate_names), np.array([0.0, 1.0]),
                  np.stack([Q0, target]), np.zeros((2, N)), np.zeros((2, N))))


def test_a_state_is_answered_once_both_halves_carry_its_stamp():
    loop, port, _ = make()
    loop.on_odometry(T, Q0[:6], np.zeros(6))
    assert port.outs == []  # the joint half is on its way
    state(loop, 2 * T, t_joints=T)  # within max_state_age: still waiting for the pair
    assert port.outs == []
    state(loop, 2 * T)
    assert [o.t for o in port.outs] == [2 * T]


def test_rate_gate_answers_at_most_one_state_a_period_resends_again():
    loop, port, _ = make()
    state(loop, T)
    state(loop, T + 0.85 * T)  # less than 0.9 of a period later: not answered
    assert [o.t for o in port.outs] == [T]
    state(loop, T)  # the same stamp (a lockstep resend): answered again, same command
    np.testing.assert_array_equal(port.outs[-1].command, port.outs[0].command)
    state(loop, T + 0.95 * T)
    assert [o.t for o in port.outs][-1] == pytest.approx(1.95 * T)


def test_watchdog_gives_the_safe_output_after_state_timeout_then_resumes():
    loop, port, clock = make()
    state(loop, T)
    clock.t += 0.5  # state_timeout 0.5 s: not yet
    loop.watchdog()
    assert len(port.outs) == 1 and not loop.stale
    clock.t += 0.01
    port.now = 7.0
    loop.watchdog()
    out = port.outs[-1]
    assert out.status.safe_output and 'watchdog' in out.status.reason and out.t == 7.0
    assert loop.stale and port.logs[-1][0] == 'error'
    port.now = 0.0  # a restarted simulator: no clock yet, stamps from 0 again
    state(loop, 0.5 * T)  # any stamp resumes after the watchdog
    assert not port.outs[-1].status.safe_output and not loop.stale


def test_availability_change_holds_the_state_for_the_plan_or_the_wait():
    loop, port, clock = make(LoopConfig(await_plan_s=5.0))
    plan(loop)
    state(loop, T)
    loop.on_fault('thruster_1', True)
    state(loop, 2 * T)  # the first state of the new availability: held
    assert [o.t for o in port.outs] == [T] and loop.replan_waits == 1
    eff, stamp = port.availability[-1]
    assert eff[0] == 0.0 and stamp == 2 * T
    plan(loop, dx=0.1)  # the planner's answer: the held state is answered now
    assert [o.t for o in port.outs] == [T, 2 * T] and port.outs[-1].command[0] == 0.0
    loop.on_fault('thruster_2', True)
    state(loop, 3 * T)
    clock.t += 5.0
    loop.watchdog()  # within the wait: still held, no safe output
    assert [o.t for o in port.outs][-1] == 2 * T
    clock.t += 0.01
    loop.watchdog()  # the wait is over: answered with the plan held
    assert port.outs[-1].t == 3 * T and loop.replan_timeouts == 1
    assert not port.outs[-1].status.safe_output


def test_no_hold_without_await_plan():
    loop, port, _ = make()
    plan(loop)
    state(loop, T)
    loop.on_fault('thruster_1', True)
    state(loop, 2 * T)
    assert [o.t for o in port.outs] == [T, 2 * T] and loop.replan_waits == 0


def test_efficiency_write_applies_only_the_changed_entries():
    loop, _, _ = make()
    loop.on_fault('thruster_2', True)  # a report through the service
    old = [1.0] * P  # the parameter as it was (the report does not change it)
    assert loop.merge_efficiency(old, [0.5] + [1.0] * (P - 1)) is None
    np.testing.assert_array_equal(loop.alloc.efficiency[:3], [0.5, 0.0, 1.0])
    why = loop.merge_efficiency(old, [2.0] + [1.0] * (P - 1))
    assert 'reported_efficiency' in why and '[0, 1]' in why
    assert 'reported_efficiency' in loop.merge_efficiency(old, [1.0] * (P - 1))
    np.testing.assert_array_equal(loop.alloc.efficiency[:3], [0.5, 0.0, 1.0])


@pytest.mark.parametrize('output', ['safe_output', 'zero'])
def test_inactive_answers_the_safe_output_and_resumes_from_the_measured_state(output):
    loop, port, _ = make(LoopConfig(deactivate_output=output))
    plan(loop)
    for k in range(1, 21):
        state(loop, k * T)
    tracked = port.outs[-1]
    loop.deactivate()
    state(loop, 21 * T)
    out = port.outs[-1]
    assert out.t == 21 * T and out.status.safe_output
    np.testing.assert_array_equal(out.setpoint[0], tracked.setpoint[0])
    if output == 'zero':
        assert np.all(out.command == 0.0)
    else:  # zero_rate: the law's effort held
        np.testing.assert_array_equal(out.command, loop.alloc._F)
    loop.activate()
    state(loop, 40 * T)
    resumed = port.outs[-1]
    assert not resumed.status.safe_output
    np.testing.assert_allclose(resumed.setpoint[0], Q0, atol=1e-12)  # the blend starts here
    assert loop.alloc.last_blend is not None and loop.alloc.last_blend[0] == 40 * T


def test_status_levels_are_the_diagnostic_levels():
    """The status (level, message) the node publishes: levels of DiagnosticStatus."""
    from diagnostic_msgs.msg import DiagnosticStatus

    loop, port, clock = make()
    assert loop.status(None)[:2] == (DiagnosticStatus.OK, 'waiting for plan')
    plan(loop)
    state(loop, T)
    assert loop.status(port.outs[-1])[:2] == (DiagnosticStatus.OK, 'tracking')
    clock.t += 1.0
    loop.watchdog()
    level, message, values = loop.status(port.outs[-1])
    assert level == DiagnosticStatus.ERROR and message.startswith('safe output: no valid')
    assert values['state_stale'] == 'yes'
    loop.deactivate()
    assert loop.status(None)[1] == 'inactive (plan received)'


def _closed_loop_with_pause(pause, output='zero', duration=10.0):
    """The loop on the plant's kernel: a moving vehicle (x 0.3 m/s at most), the
    allocator deactivated over ``pause = (t_off, t_on)`` (or never); returns the
    coordinate errors |q - q_plan| (m, rad) per period and the outputs."""
    loop, port, _ = make(LoopConfig(deactivate_output=output))
    amplitude = np.r_[2.0, 0.5, 0.0, 0.0, 0.0, 0.3, 0.2, -0.2, 0.1]
    times, Q, QD, QDD = s.smooth_joint_plan(Q0, duration + 1.0, amplitude, period=20.0,
                                            dt=0.01)
    loop.on_plan((0.0, list(MODEL.coordinate_names), times, Q, QD, QDD))
    stepper = s.plant_stepper(MODEL)
    q, w, xa = Q0.copy(), np.zeros(N), np.zeros(P)
    eff = np.ones(P)
    errors = []
    for k in range(int(round(duration / T))):
        t = k * T
        if pause is not None and abs(t - pause[0]) < T / 2:
            loop.deactivate()
        if pause is not None and abs(t - pause[1]) < T / 2:
            loop.activate()
        loop.on_odometry(t, q[:6], w[:6])
        loop.on_joints(t, list(MODEL.coordinate_names[6:]), q[6:], w[6:])
        out = port.outs[-1]
        assert out.t == t
        errors.append(np.abs(q - Q[k]))
        q, w, xa, _ = stepper(q, w, xa, out.command, T / 5, 5, eff)
    return np.array(errors), port.outs


@pytest.mark.parametrize('output', ['zero', 'safe_output'])
def test_activate_after_a_short_pause_has_no_transient(output):
    """Issue 26: deactivated for 0.1 s while the vehicle moves, then activated: from the
    activation on, no coordinate's error exceeds by more than 1 cm (or 0.01 rad) the
    larger of the undisturbed run's worst and its own at the activation (what the pause
    let drift). The plant is the simulator's kernel. Re-entering from the
    measured state at rest (the previous rule) brakes the vehicle first (the same
    pause: several cm)."""
    base, _ = _closed_loop_with_pause(None)
    errors, outs = _closed_loop_with_pause((5.0, 5.1), output)
    k_on = 510
    assert all(o.status.safe_output for o in outs[500:k_on])
    assert not any(o.status.safe_output for o in outs[k_on:])
    excess = errors[k_on:].max(axis=0) - np.maximum(base[k_on:].max(axis=0), errors[k_on])
    print('worst error after activation beyond the undisturbed run and the error at the '
          'activation', excess.round(4))
    assert np.all(excess <= 0.01)


def test_status_reports_a_strict_priority_step_that_did_not_converge():
    """Issue 24 item 3: ``/diagnostics`` says ``allocation_converged: no`` for a
    strict-priority step whose lexicographic solve stopped at its iteration cap, and
    ``non_converged_steps`` counts them: a real one, from the literal L = 5 s square
    (beyond the limits, thrusters 1 and 5 failed at 6 s, the plan unfiltered and no
    command-rate limit: ``reference_box_s: 0``, rates 1e6; measured: 1 of 1077
    strict-priority steps; none with the default box filter, 627 strict-priority
    steps), counted here from the outputs' own flags."""
    q0 = s.rest_pose(MODEL)
    times, Q, QD, QDD, _ = s.clik_square(MODEL, q0, 5.0, 10.0, dt=0.005, every=4)
    alloc = Allocator(MODEL, AllocatorConfig(model_error_scale=0.1, model_error_seed=7,
                                             reference_box_s=0.0,
                                             thruster_command_rate=(1e6,),
                                             joint_command_rate=(1e6,)))
    alloc.set_trajectory(0.0, times, Q, QD, QDD)

    def fail(a, eff):
        a.report_fault('thruster_1', 0.0)
        a.report_fault('thruster_5', 0.0)
        eff[[0, 4]] = 0.0

    rng = np.random.default_rng(1)
    sd_q = np.r_[np.full(3, 1e-3), np.full(3, np.radians(0.05)), np.full(N - 6, 1e-4)]
    sd_w = np.r_[np.full(3, 1e-3), np.full(3, np.radians(0.05)), np.full(N - 6, 1e-3)]
    log = s.run_loop(MODEL, alloc, q0, 12.0, events={600: fail}, keep_outputs=True,
                     noise=lambda q, w: (q + sd_q * rng.standard_normal(N),
                                         w + sd_w * rng.standard_normal(N)))
    flags = [o.status.converged for o in log.outputs]
    bad = [o for o in log.outputs if not o.status.converged]
    assert bad, 'no non-converged step on this loop: the case is not exercised'
    assert all(o.status.mode == 'priority' for o in bad)
    loop = AllocatorLoop(alloc, LoopConfig(), monotonic=Steady())
    loop.activate()
    values = loop.status(bad[0])[2]
    assert values['allocation_converged'] == 'no'
    assert values['non_converged_steps'] == flags.count(False)
    good = next(o for o in log.outputs if o.status.mode == 'priority' and o.status.converged)
    assert loop.status(good)[2]['allocation_converged'] == 'yes'
    assert loop.status(None)[2]['allocation_converged'] == 'yes'
