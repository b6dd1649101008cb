"""The plan through a centred box filter (issue 24 item 1, docs/allocator.md "Reference
box filter"): ``kernels.plan_box_sample`` against closed forms and SciPy quadrature of
the plan itself, and its effect on the commands in a closed loop on the plant kernel."""

import allocator_support as s
import numpy as np
import pytest
from scipy.integrate import quad

from uvms_allocator import Allocator, AllocatorConfig, kernels
from uvms_allocator.trajectory import PlanSampler

MODEL = s.load_model()
N, P = MODEL.dof, MODEL.n_actuators
LIMIT = np.maximum(np.abs(np.array(MODEL.actuator_min)), np.abs(np.array(MODEL.actuator_max)))
H = 0.02  # the planners' knot interval (s)


def cubic_plan(c):
    """Knots every ``H`` of ``q(t) = c0 + c1 t + c2 t^2 + c3 t^3`` in every coordinate
    (the quintic Hermite reproduces a cubic exactly)."""
    t = np.arange(0.0, 2.0 + H / 2, H)
    q = c[0] + c[1] * t + c[2] * t ** 2 + c[3] * t ** 3
    qd = c[1] + 2 * c[2] * t + 3 * c[3] * t ** 2
    qdd = 2 * c[2] + 6 * c[3] * t
    rep = np.ones(N)
    return PlanSampler(0.0, t, np.outer(q, rep), np.outer(qd, rep), np.outer(qdd, rep), N)


def test_box_filter_of_a_cubic_is_its_closed_form():
    """The box mean of a cubic over ``[t - w/2, t + w/2]`` is ``q + w^2/24 q''`` and its
    derivatives ``q' + w^2/24 q'''``, ``q''``, ``q'''`` (closed forms); width 0 is the plan."""
    c = (0.3, -0.5, 0.8, 1.7)
    plan = cubic_plan(c)
    for w in (0.02, 0.04, 0.1):
        for tau in (0.3, 0.71, 1.5):
            q, qd, qdd, qddd = kernels.plan_box_sample(plan.segments, tau, w)
            d2 = 2 * c[2] + 6 * c[3] * tau
            exact = (c[0] + c[1] * tau + c[2] * tau ** 2 + c[3] * tau ** 3 + w * w / 24 * d2,
                     c[1] + 2 * c[2] * tau + 3 * c[3] * tau ** 2 + w * w / 24 * 6 * c[3],
                     d2, 6 * c[3])
            for got, want in zip((q, qd, qdd, qddd), exact, strict=True):
                np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
    for got, want in zip(kernels.plan_box_sample(plan.segments, 0.71, 0.0),
                         plan.sample(0.71), strict=True):
        np.testing.assert_array_equal(got, want)


def step_plan(da=0.13, at=1.0):
    """Knots every ``H`` of a motion whose acceleration steps by ``da`` between the
    knots at ``at`` and ``at + H`` (as CMP's plan at the square's corners): the knots'
    velocity and position those of a step at ``at + H/2``."""
    t = np.arange(0.0, 2.0 + H / 2, H)
    after = t > at + H / 2
    a = np.where(after, da, 0.0)
    v = np.where(after, da * (t - at - H / 2), 0.0)
    x = np.where(after, 0.5 * da * (t - at - H / 2) ** 2, 0.0)
    Z = np.zeros((t.size, N))
    Q, QD, QDD = Z.copy(), Z.copy(), Z.copy()
    Q[:, 0], QD[:, 0], QDD[:, 0] = x, v, a
    return PlanSampler(0.0, t, Q, QD, QDD, N)


@pytest.mark.parametrize('w', [0.02, 0.04])
def test_an_acceleration_step_becomes_a_jerk_of_at_most_da_over_the_width(w):
    """Across the step, the filtered acceleration is SciPy's quadrature of the plan's
    acceleration over the window (divided by ``w``), the filtered velocity that of the
    plan's velocity, and the filtered jerk at most the plan's acceleration range over
    ``w`` (``da / w`` up to the quintic's overshoot), well below the plan's own jerk
    peak (the quintic Hermite across the step)."""
    da = 0.13
    plan = step_plan(da)
    taus = np.arange(0.9, 1.15, 0.001)
    raw = max(abs(plan.sample(tau)[3][0]) for tau in taus)
    acc = [plan.sample(tau)[2][0] for tau in taus]
    span = max(acc) - min(acc)
    assert raw > 1.5 * da / H  # the plan's jerk impulse
    peak = 0.0
    for tau in taus:
        q, qd, qdd, qddd = kernels.plan_box_sample(plan.segments, tau, w)
        lo, hi = tau - w / 2, tau + w / 2
        knots = [x for x in (1.0, 1.0 + H) if lo < x < hi] or None
        mean_a = quad(lambda x: plan.sample(x)[2][0], lo, hi, points=knots,
                      epsabs=1e-13)[0] / w
        mean_v = quad(lambda x: plan.sample(x)[1][0], lo, hi, points=knots,
                      epsabs=1e-13)[0] / w
        assert qdd[0] == pytest.approx(mean_a, abs=1e-9)
        assert qd[0] == pytest.approx(mean_v, abs=1e-9)
        peak = max(peak, abs(qddd[0]))
        assert np.all(qddd[1:] == 0.0)
    print(f'width {w}: jerk peak {peak:.3f} m/s^3, plan {raw:.3f}, da/w {da / w:.3f}, '
          f'acceleration range {span:.4f}')
    assert peak <= span / w * (1 + 1e-9)
    assert peak < 0.75 * raw


def _largest_steps(box_s):
    """Largest |command change| per period (% of the limit) per thruster and the x error
    |x - x_plan| (m) on the plant kernel (no command-rate limit: the filter alone): x
    accelerates by 0.13 m/s^2 (a step between two knots, as CMP's plan at the square's
    corners) and stops accelerating 3 s later."""
    t = np.arange(0.0, 8.0 + H / 2, H)
    t_on, t_off, da = 1.0 + H / 2, 4.0 + H / 2, 0.13  # steps between knots
    s_on = np.clip(t - t_on, 0.0, None)
    s_off = np.clip(t - t_off, 0.0, None)
    a = np.where((t > t_on) & (t < t_off), da, 0.0)
    v = da * (s_on - s_off)  # the knots' exact velocity and position
    x = 0.5 * da * (s_on ** 2 - s_off ** 2)
    q0 = s.rest_pose(MODEL)
    Q = np.tile(q0, (t.size, 1))
    QD, QDD = np.zeros_like(Q), np.zeros_like(Q)
    Q[:, 0] += x
    QD[:, 0], QDD[:, 0] = v, a
    alloc = Allocator(MODEL, AllocatorConfig(reference_box_s=box_s,
                                             thruster_command_rate=(1e6,),
                                             joint_command_rate=(1e6,)))
    alloc.set_trajectory(0.0, t, Q, QD, QDD)
    log = s.run_loop(MODEL, alloc, q0, 6.0)
    steps = np.abs(np.diff(log.command[:, :8], axis=0)) / LIMIT[:8] * 100.0
    return steps.max(axis=0), np.abs(log.q[:, 0] - q0[0] - np.interp(log.t, t, x))


def test_the_box_filter_takes_the_jerk_impulse_out_of_the_commands():
    """Issue 24 item 1: with the default 0.04 s box the thrusters' largest command
    change across the plan's acceleration steps is at most a quarter of the unfiltered
    one (measured 15.2 % against 91.6 % of the limit in one period), and x follows the
    plan better, not worse (measured at most 3.3 mm off, 9.2 mm without: the jerk
    impulse is beyond what the thrusters follow)."""
    with_box, err_box = _largest_steps(AllocatorConfig().reference_box_s)
    without, err = _largest_steps(0.0)
    print('largest step % per thruster with the box', np.round(with_box, 2), 'without',
          np.round(without, 2), 'max x error', err_box.max(), err.max())
    assert AllocatorConfig().reference_box_s == 0.04
    assert with_box.max() <= 0.25 * without.max()
    assert err_box.max() <= err.max()


def test_the_step_tracks_the_box_filtered_plan_on_both_sampling_paths():
    """``Allocator.step``'s setpoint is the plan's box mean (velocity, acceleration) by
    SciPy quadrature of the unfiltered plan, both while the plan is blended in (sampled
    in Python, ``PlanSampler.sample``) and after (sampled in the compiled step), so that
    the reference is the same filter throughout."""
    plan0 = step_plan(0.13, at=0.6)  # unfiltered: the oracle's plan
    q0 = s.rest_pose(MODEL)
    times = plan0.times
    Q = plan0.q + q0
    alloc = Allocator(MODEL, AllocatorConfig())
    w = alloc.config.reference_box_s
    alloc.set_trajectory(0.0, times, Q + 0.05, plan0.qd, plan0.qdd)  # off: a blend
    T = alloc.config.period
    log = s.run_loop(MODEL, alloc, q0, 0.1)
    assert alloc.last_blend is not None  # the Python path was taken
    alloc.set_trajectory(0.1, times, Q, plan0.qd, plan0.qdd)
    outs = [alloc.step(0.1 + k * T, q0, np.zeros(N)) for k in range(1, 80)]
    assert alloc.last_blend is None  # the plan starts at the held reference: no blend
    for k, out in enumerate(outs, start=1):
        tau = k * T
        lo, hi = tau - w / 2, tau + w / 2
        knots = [x for x in (0.6, 0.62) if lo < x < hi] or None
        for d in (1, 2):
            want = quad(lambda x, d=d: plan0.sample(x)[d][0], lo, hi, points=knots,
                        epsabs=1e-13)[0] / w
            assert out.setpoint[d][0] == pytest.approx(want, abs=1e-9), (k, d)
    del log
