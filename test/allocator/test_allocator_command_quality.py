"""Commands an actuator can take (issue 24 items 1 and 2, issue 23 item 3).

Closed loops against the plant's own kernel (``allocator_support.run_loop``: Yoerger
thrusters, first-order joints, as ``uvms_sim``); allocations against SciPy.
"""

import allocator_support as s
import numpy as np
import pytest
from scipy.optimize import lsq_linear

from uvms_allocator import Allocator, AllocatorConfig, kernels
from uvms_allocator.command_metrics import command_metrics

MODEL = s.load_model()
N, P = MODEL.dof, MODEL.n_actuators
LO, HI = np.array(MODEL.actuator_min), np.array(MODEL.actuator_max)
LIMIT = np.maximum(np.abs(LO), np.abs(HI))
NT = P - (N - 6)


def paper_noise(seed):
    """Sensor noise of config/sim.yaml (sd 1 mm, 1 mm/s, 0.05 deg, 0.05 deg/s)."""
    rng = np.random.default_rng(seed)
    sd_q = np.r_[np.full(3, 1e-3), np.full(3, np.radians(0.05)), np.full(N - 6, 1e-4)]
    sd_w = np.r_[np.full(3, 1e-3), np.full(3, np.radians(0.05)), np.full(N - 6, 1e-3)]

    def noise(q, w):
        return q + sd_q * rng.standard_normal(N), w + sd_w * rng.standard_normal(N)

    return noise


def arm_loop(config):
    """8 s of a moving arm on a hovering vehicle, with noise (the thrusters near 0 N)."""
    q0 = s.rest_pose(MODEL)
    times, Q, QD, QDD = s.smooth_joint_plan(q0, 10.0, np.r_[np.zeros(6), 0.3, -0.3, 0.2],
                                            period=5.0)
    alloc = Allocator(MODEL, config)
    alloc.set_trajectory(0.0, times, Q, QD, QDD)
    return s.run_loop(MODEL, alloc, q0, 8.0, noise=paper_noise(3))


def thruster_steps(log):
    m = command_metrics(log.t, log.command, log.t, log.command, LIMIT)
    return np.array([[m[k]['step_median_pct'], m[k]['step_p99_pct']] for k in m])[:NT]


def test_commands_do_not_chatter_under_sensor_noise():
    """Every thruster's median |command change| <= 2 % of its limit, p99 <= 10 %; the
    one-period-ahead inverse (``lead_filter_s: 0``, the previous design) on the same
    loop amplifies the noise beyond that (the loop does excite the chatter)."""
    steps = thruster_steps(arm_loop(AllocatorConfig()))
    print('median / p99 % of the limit per thruster', steps.round(2).tolist())
    assert steps[:, 0].max() <= 2.0 and steps[:, 1].max() <= 10.0
    old = thruster_steps(arm_loop(AllocatorConfig(lead_filter_s=0.0)))
    print('previous design', old.round(2).tolist())
    assert old[:, 1].max() > 10.0 or old[:, 0].max() > 2.0


def test_command_metrics_definitions():
    """Closed forms of the metrics on a hand-made series."""
    t = np.arange(7) * 0.01
    u = np.array([0.0, 150.0, -150.0, 150.0, 150.0, 10.0, 10.0])[:, None]
    applied = np.array([0.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0])[:, None]
    m = command_metrics(t, u, t, applied, [400.0], lag_s=0.0)['actuator_0']
    # |changes| 150, 300, 300, 0, 140, 0: median 145 N = 36.25 % of 400 N
    assert m['step_median_pct'] == pytest.approx(36.25)
    minutes = 0.06 / 60
    assert m['flips_per_min'] == pytest.approx(2 / minutes)  # + -> - -> +
    assert m['own_flips_per_min'] == pytest.approx(2 / minutes)  # applied never flips
    assert m['tv_ratio'] == pytest.approx(890.0 / 1.0)  # command TV 890 N, applied 1 N
    crossing = np.array([0.0, 1.0, -1.0, 1.0, 1.0, 1.0, 1.0])[:, None]
    m = command_metrics(t, u, t, crossing, [400.0], lag_s=0.0)['actuator_0']
    assert m['own_flips_per_min'] == 0.0


def test_a_swing_the_applied_thrust_follows_is_its_own_crossing():
    """Issue 24 item 1: a command that swings + -> - -> + with the applied thrust
    following each swing 3 periods later (a thrust that reverses and reverses back, the
    command leading it) has no flip that is not the applied thrust's own; a command that
    swings while the applied thrust stays positive has two. Before, the applied
    thrust's side was read at the previous swing, before it had followed that one: the
    second swing of the first series counted as chatter (1 of 2)."""
    t = np.arange(40) * 0.01
    u = np.full(40, 150.0)
    u[10:20] = -150.0
    applied = np.full(40, 20.0)
    applied[13:23] = -20.0  # follows each swing of u 3 periods later
    minutes = float(t[-1]) / 60.0
    m = command_metrics(t, u[:, None], t, applied[:, None], [400.0], lag_s=0.05)
    assert m['actuator_0']['flips_per_min'] == pytest.approx(2 / minutes)
    assert m['actuator_0']['own_flips_per_min'] == 0.0
    m = command_metrics(t, u[:, None], t, np.full((40, 1), 20.0), [400.0], lag_s=0.05)
    assert m['actuator_0']['own_flips_per_min'] == pytest.approx(2 / minutes)
    late = np.full(40, 20.0)
    late[26:] = -20.0  # crosses only after the window of the first swing: chatter
    m = command_metrics(t, u[:, None], t, late[:, None], [400.0], lag_s=0.05)
    assert m['actuator_0']['own_flips_per_min'] == pytest.approx(2 / minutes)


def _hold_loop(q_t, duration, jump=None, noise=None):
    """Hold ``q_t`` (a constant plan) on the plant kernel; ``jump = (t, coordinate, d)``
    moves the plant's coordinate by ``d`` at ``t`` (a position fix). Returns the
    errors ``q - q_t``, the commands and the allocator."""
    times, Z = np.array([0.0, 1000.0]), np.zeros((2, N))
    alloc = Allocator(MODEL, AllocatorConfig())
    alloc.set_trajectory(0.0, times, np.vstack([q_t, q_t]), Z, Z)
    T = alloc.config.period
    stepper = s.plant_stepper(MODEL)
    q, w, xa, eff = q_t.copy(), np.zeros(N), np.zeros(P), np.ones(P)
    errors, commands, applied = [], [], []
    for k in range(int(round(duration / T)) + 1):
        if jump is not None and k == int(round(jump[0] / T)):
            q = q.copy()
            q[jump[1]] += jump[2]
        qm, wm = (q, w) if noise is None else noise(k, q, w)
        out = alloc.step(k * T, qm, wm)
        errors.append(q - q_t)
        commands.append(out.command.copy())
        q, w, xa, y = stepper(q, w, xa, out.command, T / 5, 5, eff)
        applied.append(np.array(y, dtype=np.float64).copy())
    return np.array(errors), np.array(commands), np.array(applied), alloc


@pytest.mark.parametrize('coordinate', [0, 1, 2])
@pytest.mark.parametrize('d', [2.0, 5.0, -5.0])
def test_catch_up_after_a_large_step_overshoots_at_most_5_mm(coordinate, d):
    """Issue 24 item 2: after the plant's x, y or z jumps by 2 or 5 m (a position fix),
    the nested-saturation catch-up (the plant kernel, Yoerger thrusters) ends within
    5 mm beyond the target, the error then within 1 cm (measured: 3.5-3.6 mm beyond).
    Before, the integral built up during the catch-up (clamped at ``|K0 z| = K1
    max_bias``) and its discharge overshot by 6.7 cm, whatever the step's size."""
    q_t = s.rest_pose(MODEL)
    e, _, _, _ = _hold_loop(q_t, 40.0, jump=(1.0, coordinate, d))
    x = e[:, coordinate]
    overshoot = float(np.max(-np.sign(d) * x))
    print(f'coordinate {coordinate}, step {d} m: overshoot {100 * overshoot:.3f} cm')
    assert overshoot <= 5e-3
    assert np.abs(x[-200:]).max() <= 1e-2


@pytest.fixture(scope='module')
def saturated():
    """The literal L = 5 s square (several times the limits), faults of 1 and 5 at 6 s."""
    q0 = s.rest_pose(MODEL)
    times, Q, QD, QDD, _ = s.clik_square(MODEL, q0, 5.0, 10.0, dt=0.005, every=4)
    alloc = Allocator(MODEL, AllocatorConfig(model_error_scale=0.1, model_error_seed=7))
    alloc.set_trajectory(0.0, times, Q, QD, QDD)

    def fail(a, eff):
        a.report_fault('thruster_1', 0.0)
        a.report_fault('thruster_5', 0.0)
        eff[[0, 4]] = 0.0

    return alloc, s.run_loop(MODEL, alloc, q0, 12.0, events={600: fail},
                             noise=paper_noise(1), keep_outputs=True)


def test_saturation_without_a_mode_limit_cycle(saturated):
    """Mode switches <= 5 % of the steps, effort jumps beyond 25 % of the range <= 1 %,
    roll/pitch < 10 deg, every command inside its limits and its rate limit."""
    alloc, log = saturated
    modes = np.array(log.modes)
    assert 'priority' in modes
    switches = np.mean(modes[1:] != modes[:-1])
    effort = np.array([o.status.effort for o in log.outputs])
    jumps = np.mean((np.abs(np.diff(effort, axis=0)) > 0.25 * (HI - LO)).any(axis=1))
    print(f'mode switches {switches:.3%}, effort jumps {jumps:.3%}')
    assert switches <= 0.05
    assert jumps <= 0.01
    assert np.degrees(np.abs(log.q[:, 3:5])).max() < 10.0
    assert np.all(log.command >= LO - 1e-9) and np.all(log.command <= HI + 1e-9)
    rate = np.r_[np.broadcast_to(alloc.config.thruster_command_rate, NT),
                 np.broadcast_to(alloc.config.joint_command_rate, P - NT)]
    assert np.all(rate < 1e5)  # the default rate limits bind
    step = np.abs(np.diff(log.command, axis=0))
    step[599, [0, 4]] = 0.0  # thrusters 1 and 5 fail at step 600: commanded 0 at once
    assert np.all(step <= rate * alloc.config.period + 1e-9)


def test_effort_is_what_the_actuators_produce(saturated):
    """The law's effort (``status.effort``) is the plant's actuator output one period
    later, also on the saturated square: the law never integrates an unreachable
    effort (anti-windup against the one-period reach)."""
    _, log = saturated
    stepper = s.plant_stepper(MODEL)
    healthy = np.ones(P, dtype=bool)
    healthy[[0, 4]] = False  # failed at step 600: their states decay, their effort is 0
    xa = np.zeros(P)
    worst = 0.0
    for k in range(len(log.outputs) - 1):
        # the plant's actuator states, advanced with the commands the loop sent
        _, _, xa, _ = stepper(log.q[k], log.w[k], xa, log.command[k], 0.002, 5, np.ones(P))
        y = xa.copy()
        y[:NT] = s.SIM_YOERGER[1] * xa[:NT] * np.abs(xa[:NT])
        worst = max(worst, float(np.max(np.abs(y - log.outputs[k].status.effort)[healthy])))
    assert worst < 1e-3, worst


def test_baseline_integral_does_not_wind_up():
    """``allocation: baseline``: while the demand is clipped the integral stands still."""
    q0 = s.rest_pose(MODEL)
    times, Q, QD, QDD, _ = s.clik_square(MODEL, q0, 5.0, 10.0, dt=0.005, every=4)
    alloc = Allocator(MODEL, AllocatorConfig(allocation='baseline'))
    alloc.set_trajectory(0.0, times, Q, QD, QDD)
    stepper = s.plant_stepper(MODEL)
    q, w, xa = q0.copy(), np.zeros(N), np.zeros(P)
    clipped = moved = 0
    for k in range(600):
        z0 = alloc._z.copy()
        out = alloc.step(k * 0.01, q, w)
        if np.any(np.abs(out.demand - out.command) > 1e-6):
            clipped += 1
            moved += int(np.any(alloc._z != z0))
        q, w, xa, _ = stepper(q, w, xa, out.command, 0.002, 5, np.ones(P))
    assert clipped > 50  # the square is beyond the limits
    assert moved == 0, f'integral moved in {moved} of {clipped} clipped steps'


def attitude_problem():
    """Thrusters 1, 2, 5 failed; a pitch acceleration (a catch-up) that the remaining
    thrusters give only with the joints' help, the joints asked for their own motion."""
    q = s.rest_pose(MODEL)
    eta = MODEL.eta(q)
    e = np.ones(P)
    e[[0, 1, 4]] = 0.0
    eta_e = eta * e
    scale = 1.0 / np.linalg.norm(eta, axis=1)
    b = np.zeros(N)
    b[4] = 1.5  # rad/s^2 of pitch
    b[6:] = [40.0, -60.0, 80.0]  # rad/s^2, near the joint motors' limits
    lo, hi = np.where(e > 0, LO, 0.0), np.where(e > 0, HI, 0.0)
    return eta_e, b, scale, lo, hi


def test_attitude_first_beyond_redundancy_against_scipy():
    """Roll and pitch first whatever fails: the allocation's roll/pitch residual is
    SciPy's optimum of that level over the whole box, strictly less than what the
    thrusters give with the joints at their own torques (the previous design)."""
    eta_e, b, scale, lo, hi = attitude_problem()
    level = np.full(N, 2, dtype=np.int64)
    level[3:5] = 0
    level[6:] = -1
    F = kernels.priority_allocation(eta_e, b, scale, 0.5 * (HI - LO), 1e-6, np.ones(P),
                                    np.zeros(P), lo, hi, np.zeros(3), level, NT, 3)
    A = eta_e * scale[:, None]
    y = b * scale
    rp = A[3:5]
    free = hi > lo
    best = lsq_linear(rp[:, free], y[3:5], bounds=(lo[free], hi[free]), tol=1e-12)
    r_best = np.linalg.norm(rp[:, free] @ best.x - y[3:5])
    # the joints at their own tracking torques (joint rows, joint columns), thrusters free
    own = lsq_linear(A[6:, NT:], y[6:], bounds=(lo[NT:], hi[NT:]), tol=1e-12).x
    th = free.copy()
    th[NT:] = False
    fixed = lsq_linear(rp[:, th], y[3:5] - rp[:, NT:] @ own, bounds=(lo[th], hi[th]),
                       tol=1e-12)
    r_fixed = np.linalg.norm(rp[:, th] @ fixed.x + rp[:, NT:] @ own - y[3:5])
    r = np.linalg.norm(rp @ F - y[3:5])
    print('roll/pitch residual', r, 'scipy optimum', r_best, 'joints held', r_fixed)
    assert r_fixed > r_best + 1e-3  # the case needs the joints to give way
    # the optimum up to the levels' regularization (relative weight 1e-6)
    assert r <= r_best + 1e-5 * (1.0 + np.linalg.norm(y[3:5]))
    assert r < 1e-4 * r_fixed
    assert np.all(F >= lo - 1e-9) and np.all(F <= hi + 1e-9)


def test_attitude_first_in_closed_loop_beyond_redundancy():
    """Thrusters 1, 2 and 5 fail (a direction of x, y, yaw lost) while the square is
    followed: roll and pitch stay within 8 deg (measured 0.4 deg with the default
    reference box filter, 6.4 deg with the plan unfiltered; the previous code 12.8
    deg on this loop, mixing the weighted and priority modes; the twin's scenario 0.4
    deg, 16/24 deg before)."""
    log = beyond_redundancy_loop(AllocatorConfig())
    tilt = np.degrees(np.abs(log.q[:, 3:5])).max()
    print('max roll/pitch', tilt, 'deg; modes after the fault', set(log.modes[300:]))
    assert tilt < 8.0
    assert set(log.modes[301:]) == {'priority'}  # a lost direction: strict priority


def beyond_redundancy_loop(config):
    """The square followed with noise; thrusters 1, 2 and 5 fail at step 300 (3 s)."""
    q0 = s.rest_pose(MODEL)
    times, Q, QD, QDD, _ = s.clik_square(MODEL, q0, 15.0, 20.0, dt=0.005, every=4)
    alloc = Allocator(MODEL, config)
    alloc.set_trajectory(0.0, times, Q, QD, QDD)

    def fail(a, eff):
        for i in (0, 1, 4):
            a.report_fault(i, 0.0)
        eff[[0, 1, 4]] = 0.0

    return s.run_loop(MODEL, alloc, q0, 16.0, events={300: fail}, noise=paper_noise(2))


def test_commands_beyond_redundancy_do_not_chatter():
    """Beyond redundancy the strict priority is there for the lost direction, not for
    the limits: the working thrusters' commands are the lead of the smooth rate
    (``kernels.LOST_DIRECTION_LEAD_MARGIN``) while every effort is inside its range by
    10 %: median |change| <= 2 % of the limit per period from 1 s after the fault
    (measured 0.7-1.2 %; p99 5.9-10.1 %, and 28 % on thruster 8, the rate limit, where
    this square's vertical effort comes within 10 % of a limit and the inverse is
    used; the twin's stop scenario: median 1.2-1.8 %, p99 5-12 %). The one-period
    inverse on the same loop (``lead_filter_s: 0``, what the strict priority commanded
    before) chatters beyond that (median up to 11 %): the loop does excite it."""
    def steps(log):
        k = log.t >= log.t[300] + 1.0
        m = command_metrics(log.t[k], log.command[k], log.t[k], log.command[k], LIMIT)
        return np.array([[m[a]['step_median_pct'], m[a]['step_p99_pct']]
                         for a in m])[[2, 3, 5, 6, 7]]  # the working thrusters

    now = steps(beyond_redundancy_loop(AllocatorConfig()))
    print('median / p99 % of the limit per working thruster', now.round(2).tolist())
    assert now[:, 0].max() <= 2.0
    old = steps(beyond_redundancy_loop(AllocatorConfig(lead_filter_s=0.0)))
    print('one-period inverse', old.round(2).tolist())
    assert old[:, 0].max() > 2.0


# ---------------------------------------------------------------- issue 24 item 5
def moving_alloc(**kw):
    q0 = s.rest_pose(MODEL)
    times, Q, QD, QDD = s.smooth_joint_plan(q0, 10.0, np.r_[0.5, 0.3, 0.0, 0.0, 0.0, 0.0,
                                                            0.3, -0.3, 0.2], period=4.0)
    alloc = Allocator(MODEL, AllocatorConfig(**kw))
    alloc.set_trajectory(0.0, times, Q, QD, QDD)
    return alloc, q0


def test_a_resend_is_a_copy_the_caller_cannot_change():
    """Writing into a returned output never changes a later resend (was: 1e6 N returned
    against a 400 N limit)."""
    alloc, q0 = moving_alloc()
    log = s.run_loop(MODEL, alloc, q0, 0.5, keep_outputs=True)
    last = log.outputs[-1]
    t, q, w = log.t[-1], log.q[-1], log.w[-1]
    keep = last.command.copy()
    for out in (last, alloc.step(t, q, w)):
        out.command[:] = 1e6
        out.demand[:] = 1e6
        out.wrench[:] = 1e6
        out.status.effort[:] = 1e6
    again = alloc.step(t, q, w)
    np.testing.assert_array_equal(again.command, keep)
    assert np.all(np.abs(again.demand) < 1e5) and np.all(np.abs(again.status.effort) < 1e5)
    alloc.report_fault('thruster_3', 0.0)  # the resend path that rebuilds the output
    out = alloc.step(t, q, w)
    out.command[:] = 1e6
    assert alloc.step(t, q, w).command[2] == 0.0
    assert np.all(np.abs(alloc.step(t, q, w).command) <= LIMIT)


def test_zero_rate_holds_the_effort_not_the_lead():
    """``safe_output: zero_rate`` commands the effort the law had reached (the command
    that keeps the actuators' output there), not the last command with its lead."""
    alloc, q0 = moving_alloc(lead_filter_s=0.0)  # the one-period inverse: large leads
    log = s.run_loop(MODEL, alloc, q0, 1.0, keep_outputs=True)
    last = log.outputs[-1]
    lead = np.abs(last.command - last.status.effort)
    assert lead.max() > 1.0  # the case is meaningful: command and effort differ
    safe = alloc.stale_output(log.t[-1] + 0.01, 'test')
    assert safe.status.safe_output
    np.testing.assert_allclose(safe.command, np.clip(last.status.effort, LO, HI), atol=1e-12)


def test_holding_before_a_plan_reports_rank_loss_and_saturation():
    """The status while holding the first state names rank loss and saturation."""
    alloc = Allocator(MODEL, AllocatorConfig())
    for i in range(4):
        alloc.report_fault(i, 0.0)  # thrusters 1-4: x, y, yaw directions lost
    q0 = s.rest_pose(MODEL)
    w = np.zeros(N)
    w[2] = 2.0  # m/s heave: the vertical thrusters saturate to hold the state
    # Beyond redundancy the command is the smooth lead while the efforts are inside by
    # 10 % (kernels.LOST_DIRECTION_LEAD_MARGIN): the vertical thrusters reach their
    # limits within a few periods, not in the first.
    for k in range(50):
        out = alloc.step(0.01 * k, q0, w)
        assert out.status.waiting_for_plan
        assert out.status.lost_directions and 'rank lost' in out.status.reason
        if out.status.saturated:
            break
    assert out.status.saturated and 'saturated: ' in out.status.reason
