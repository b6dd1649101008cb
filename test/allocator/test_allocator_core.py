"""Allocator core: config, trajectory sampling, law, allocation, guarantees (no ROS graph)."""

import math

import allocator_support as s
from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import lsq_linear

from uvms_allocator import (
    Allocator,
    AllocatorConfig,
    AllocatorConfigError,
    kernels,
    TrajectoryError,
)
from uvms_allocator.trajectory import BlendSampler, HoldSampler, PlanSampler
from uvms_msgs_py import paths

MODEL = s.load_model()
N, P = MODEL.dof, MODEL.n_actuators


IDEAL = {'thruster_model': 'ideal', 'joint_model': 'ideal'}  # controller: no actuator lag
NO_INTEGRAL = {'k0': (0.0,) * 9}


def hold_plan(alloc, q):
    alloc.set_trajectory(0.0, [0.0], np.asarray(q)[None], np.zeros((1, N)), np.zeros((1, N)))


# ---------------------------------------------------------------- config
def test_installed_yaml_is_the_default_config():
    cfg = AllocatorConfig.from_yaml(paths.package_config_path('uvms_allocator',
                                                              'allocator.yaml'))
    assert cfg.parameters() | {'actuator_names': []} == AllocatorConfig().parameters()
    assert cfg.actuator_names == MODEL.actuator_names
    assert AllocatorConfig.from_parameters(cfg.parameters()) == cfg


@pytest.mark.parametrize(('params', 'field'), [
    ({'gains.k1': [1.0] * 9, 'gains.k2': [1.0] * 9, 'gains.k3': [2.0] * 9}, 'gains'),
    ({'control_rate_hz': 5.0}, 'control_rate_hz'),
    ({'allocation': 'magic'}, 'allocation'),
    ({'safe_output': 'explode'}, 'safe_output'),
    ({'before_plan': 'sag'}, 'before_plan'),
    ({'reported_efficiency': [1.5] * 11}, 'reported_efficiency'),
    ({'no_such': 1}, 'no_such'),
    ({'gains': {'k1': 'x'}}, 'gains.k1'),
    ({'max_state_age': -1.0}, 'max_state_age'),
])
def test_invalid_config_names_the_field(params, field):
    with pytest.raises(AllocatorConfigError, match=field.replace('.', r'\.')):
        AllocatorConfig.from_parameters(params)


def test_config_sizes_checked_against_model():
    with pytest.raises(AllocatorConfigError, match='saturation.c'):
        Allocator(MODEL, AllocatorConfig(saturation_c=(1.0,) * 5))
    with pytest.raises(AllocatorConfigError, match='actuator_names'):
        Allocator(MODEL, AllocatorConfig(actuator_names=('a', 'b')))


# ---------------------------------------------------------------- trajectory
def random_plan(rng, n_pts=6, n=N):
    times = np.cumsum(rng.uniform(0.2, 1.0, n_pts)) - 0.2
    return times, rng.normal(size=(n_pts, n)), rng.normal(size=(n_pts, n)), rng.normal(
        size=(n_pts, n))


def test_quintic_hermite_matches_points_and_derivatives():
    rng = np.random.default_rng(1)
    times, q, qd, qdd = random_plan(rng)
    plan = PlanSampler(2.0, times, q, qd, qdd, N)
    for i in range(1, len(times) - 1):  # interior points, from both sides
        for eps in (-1e-9, 1e-9):
            sq, sqd, sqdd, _ = plan.sample(2.0 + times[i] + eps)
            np.testing.assert_allclose(sq, q[i], atol=1e-6)
            np.testing.assert_allclose(sqd, qd[i], atol=1e-6)
            np.testing.assert_allclose(sqdd, qdd[i], atol=1e-5)
    # derivatives are consistent: central differences of q, qd, qdd
    t, h = 2.0 + 0.5 * (times[2] + times[3]), 1e-5
    a, b = plan.sample(t - h), plan.sample(t + h)
    mid = plan.sample(t)
    for k in range(3):
        np.testing.assert_allclose((b[k] - a[k]) / (2 * h), mid[k + 1], rtol=1e-5, atol=1e-5)


def test_first_point_is_sampled_with_its_derivatives():
    rng = np.random.default_rng(4)
    times, q, qd, qdd = random_plan(rng)
    times = times - times[0]
    plan = PlanSampler(3.0, times, q, qd, qdd, N)
    sq, sqd, sqdd, _ = plan.sample(3.0)  # exactly at the start: the point, not the hold
    np.testing.assert_array_equal(sq, q[0])
    np.testing.assert_allclose(sqd, qd[0], atol=1e-12)
    np.testing.assert_allclose(sqdd, qdd[0], atol=1e-12)


def test_hold_before_start_and_after_end():
    rng = np.random.default_rng(2)
    times, q, qd, qdd = random_plan(rng)
    plan = PlanSampler(5.0, times + 0.5, q, qd, qdd, N)
    before, after = plan.sample(1.0), plan.sample(100.0)
    np.testing.assert_array_equal(before[0], q[0])
    np.testing.assert_array_equal(after[0], q[-1])
    for k in (1, 2, 3):
        assert not before[k].any() and not after[k].any()


@pytest.mark.parametrize(('bad', 'why'), [
    ({'times': [0.0, 0.0]}, 'strictly increasing'),
    ({'q': np.full((2, N), np.nan)}, 'non-finite'),
    ({'q': np.zeros((2, 4))}, 'shape'),
])
def test_bad_plans_are_refused_with_reason(bad, why):
    args = {'times': [0.0, 1.0], 'q': np.zeros((2, N)), 'qd': np.zeros((2, N)),
                'qdd': np.zeros((2, N))}
    args.update(bad)
    alloc = Allocator(MODEL, AllocatorConfig())
    with pytest.raises(TrajectoryError, match=why):
        alloc.set_trajectory(0.0, **args)
    assert not alloc.has_plan


def test_blend_is_c3_continuous():
    rng = np.random.default_rng(3)
    times, q, qd, qdd = random_plan(rng)
    old = PlanSampler(0.0, times, q, qd, qdd, N)
    new = HoldSampler(rng.normal(size=N))
    mask = np.zeros(N, bool)
    blend = BlendSampler(old, new, 1.0, 2.0, mask)
    h = 1e-7
    for t_edge, ref in ((1.0, old), (3.0, new)):
        inside = blend.sample(t_edge + (h if t_edge == 1.0 else -h))
        outside = ref.sample(t_edge + (h if t_edge == 1.0 else -h))
        for k in range(4):
            np.testing.assert_allclose(inside[k], outside[k], atol=1e-4)
    # derivatives of the blend are its finite differences
    t, dh = 2.1, 1e-5
    a, b, mid = blend.sample(t - dh), blend.sample(t + dh), blend.sample(t)
    for k in range(3):
        np.testing.assert_allclose((b[k] - a[k]) / (2 * dh), mid[k + 1], rtol=1e-4, atol=1e-4)


# ---------------------------------------------------------------- allocation math
def test_saturation_weight_grows_toward_a_limit_and_rule():
    lo, hi, c = np.array([-400.0]), np.array([400.0]), np.array([1.0])
    F = np.linspace(0.0, 399.0, 50)
    grads = np.array([kernels.saturation_gradient(np.array([f]), lo, hi, c)[0] for f in F])
    assert grads[0] == 0.0 and np.all(np.diff(grads) > 0)
    # Eq. 19 against a central difference of the corrected Eq. 18
    H = lambda f: (hi - lo) ** 2 / ((hi - f) * (f - lo))  # noqa: E731
    f0 = 250.0
    np.testing.assert_allclose(kernels.saturation_gradient(np.array([f0]), lo, hi, c),
                               (H(f0 + 1e-3) - H(f0 - 1e-3)) / 2e-3, rtol=1e-6)
    g = kernels.saturation_gradient(np.array([390.0, -390.0]), np.array([-400.0] * 2),
                                    np.array([400.0] * 2), np.ones(2))
    approaching = kernels.saturation_weights(g, np.array([+1.0, -1.0]))
    departing = kernels.saturation_weights(g, np.array([-1.0, +1.0]))
    assert np.all(approaching > 5.0) and np.all(departing == 1.0)


def test_weighted_pinv_is_exact_and_damps_lost_directions():
    q = s.rest_pose(MODEL)
    eta = MODEL.eta(q)
    scale = 1 / np.linalg.norm(eta, axis=1)
    gamma = np.random.default_rng(0).uniform(0.2, 1.0, P)
    mat, cond, _, _ = kernels.weighted_pinv(eta, gamma, scale, 1e-6)
    np.testing.assert_allclose(eta @ mat, np.eye(N), atol=1e-9)
    ref = np.diag(gamma) @ eta.T @ np.linalg.inv(eta @ np.diag(gamma) @ eta.T)
    np.testing.assert_allclose(mat, ref, rtol=1e-6, atol=1e-9 * np.abs(ref).max())
    gamma[:4] = 0.0  # all horizontal thrusters failed
    mat, cond, _, _ = kernels.weighted_pinv(eta, gamma, scale, 1e-6)
    assert np.all(np.isfinite(mat)) and cond > 1e12


def test_box_lsq_matches_scipy_bvls():
    rng = np.random.default_rng(5)
    for _ in range(50):
        A = rng.normal(size=(14, P))
        c = 5 * rng.normal(size=14)
        lo, hi = -rng.uniform(0.1, 1, P), rng.uniform(0.1, 1, P)
        lo[0] = hi[0] = 0.0  # a failed actuator is fixed at 0
        x, _, conv = kernels.box_lsq_kernel(A.T @ A, A.T @ c, np.zeros((0, P)), lo, hi,
                                            np.zeros(P), 60)
        ref = lsq_linear(A, c, bounds=(lo - 1e-15, hi + 1e-15), method='bvls', tol=1e-12)
        assert conv
        assert np.sum((A @ x - c) ** 2) <= np.sum((A @ ref.x - c) ** 2) + 1e-9
        assert np.all(x >= lo) and np.all(x <= hi) and x[0] == 0.0


def test_lexicographic_lsq_is_strict_priority_against_scipy():
    """Each level at the optimum of scipy (BVLS for level 0, SLSQP under the kept
    equality for level 1): a lower level never costs a higher one anything."""
    from scipy.optimize import minimize

    rng = np.random.default_rng(6)
    for _ in range(20):
        A = rng.normal(size=(6, 8))
        y = rng.normal(0.0, 3.0, 6)
        level = np.array([0, 0, 1, 1, 1, 1], dtype=np.int64)
        reg, xref = 1e-6 * np.ones(8), np.zeros(8)
        lo, hi = -np.ones(8), np.ones(8)
        x, _, conv = kernels.lexicographic_lsq(A, y, level, 2, reg, xref, lo, hi, 60)
        assert conv and np.all(x >= lo) and np.all(x <= hi)
        A0 = np.vstack([A[:2], np.diag(np.sqrt(reg))])
        x0 = lsq_linear(A0, np.concatenate([y[:2], np.zeros(8)]), bounds=(lo, hi),
                        method='bvls', tol=1e-14).x
        r0 = np.linalg.norm(A[:2] @ x0 - y[:2])
        assert np.linalg.norm(A[:2] @ x - y[:2]) <= r0 + 1e-7  # level 0 kept

        A1, y1, A2, c = A[2:], y[2:], A[:2], A[:2] @ x0

        def f(z, A1=A1, y1=y1, reg=reg):
            return np.sum((A1 @ z - y1) ** 2) + np.sum(reg * z * z)

        def jac(z, A1=A1, y1=y1, reg=reg):
            return 2 * A1.T @ (A1 @ z - y1) + 2 * reg * z

        ref = minimize(f, x0, jac=jac, bounds=list(zip(lo, hi, strict=True)), method='SLSQP',
                       constraints=[{'type': 'eq', 'fun': lambda z, A2=A2, c=c: A2 @ z - c,
                                     'jac': lambda z, A2=A2: A2}],
                       options={'ftol': 1e-15, 'maxiter': 500})
        assert f(x) <= ref.fun + 1e-6 * (1.0 + ref.fun)  # level 1 optimal under level 0


# ---------------------------------------------------------------- closed loop
def test_tracking_error_obeys_the_third_order_error_equation():
    """Plant = controller model, no noise: e''' + K1 e'' + K2 e' + K3 e = 0 per coordinate."""
    cfg = AllocatorConfig(blend_time=0.0, blend_tolerance=1.0, control_rate_hz=200.0,
                          **IDEAL, **NO_INTEGRAL)
    alloc = Allocator(MODEL, cfg)
    q0 = s.rest_pose(MODEL)
    amp = np.array([0.3, 0.2, 0.1, 0, 0, 0.1, 0.1, -0.1, 0.1])
    times, q, qd, qdd = s.smooth_joint_plan(q0, 20.0, amp, 20.0)
    alloc.set_trajectory(0.0, times, q, qd, qdd)
    e0 = np.array([0.04, -0.03, 0.02, 0.01, -0.01, 0.02, 0.03, -0.02, 0.02])
    log = s.run_loop(MODEL, alloc, q0 - e0, 6.0, actuators='ideal')
    assert set(log.modes) == {'weighted'}
    K1, K2, K3, _ = cfg.gains()
    for j in range(N):
        A = np.array([[0, 1, 0], [0, 0, 1], [-K3[j], -K2[j], -K1[j]]])
        # e(0) = e0, e'(0) = 0 (plant at rest, plan at rest), e''(0) = 0 (bumpless start)
        sol = solve_ivp(lambda _t, x, A=A: A @ x, (0, log.t[-1]), [e0[j], 0.0, 0.0],
                        t_eval=log.t, rtol=1e-10, atol=1e-12)
        e = log.q_d[:, j] - log.q[:, j]
        # measured: at most 0.8 % of e0 at 200 Hz (1.6 % at 100 Hz, 0.2 % at 1 kHz: the
        # first-order discretization of the thrust integral)
        assert np.max(np.abs(e - sol.y[0])) < 0.03 * abs(e0[j]), MODEL.coordinate_names[j]
        assert np.max(np.abs(sol.y[0])) > 0.5 * abs(e0[j])  # the oracle decays from e0


def test_bumpless_start_holds_still_and_allocation_is_exact():
    alloc = Allocator(MODEL, AllocatorConfig(**IDEAL))
    q = s.rest_pose(MODEL)
    hold_plan(alloc, q)
    out = alloc.step(0.0, q, np.zeros(N))
    assert out.status.mode == 'weighted' and not out.status.saturated
    # oracle: the model's forward dynamics with that command is (nearly) at rest
    wdot = MODEL.forward_dynamics(q, np.zeros(N), out.command)
    # the 1e-6 regularization biases it by ~3e-6 m/s^2 (measured)
    assert np.abs(wdot).max() < 1e-5
    np.testing.assert_allclose(out.wrench, MODEL.actuator_matrix()[:6] @ out.command)


def test_failed_actuators_get_exactly_zero_and_others_compensate():
    alloc = Allocator(MODEL, AllocatorConfig())
    q0 = s.rest_pose(MODEL)
    amp = np.array([0.5, 0.3, 0.2, 0, 0, 0.2, 0.1, -0.1, 0.1])
    times, q, qd, qdd = s.smooth_joint_plan(q0, 20.0, amp, 20.0)
    alloc.set_trajectory(0.0, times, q, qd, qdd)

    def fail(a, eff):
        a.report_fault('thruster_1', 0.0)
        a.report_fault('thruster_5', 0.0)
        eff[[0, 4]] = 0.0

    log = s.run_loop(MODEL, alloc, q0, 15.0, events={600: fail}, keep_outputs=True)
    assert np.all(log.command[600:, [0, 4]] == 0.0)
    assert all(np.all(o.demand[[0, 4]] == 0.0) for o in log.outputs[600:])
    assert np.any(log.command[:600, 0] != 0.0)
    err = np.abs(log.q_d[650:] - log.q[650:]).max(axis=0)
    # measured (Yoerger thrusters, first-order joints in the plant): see docs/allocator.md
    assert np.all(err[:3] < 0.02) and np.all(err[3:] < 0.02), err


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2 ** 31), st.sampled_from(['weighted', 'baseline']))
def test_no_command_ever_leaves_its_limits(seed, allocation):
    rng = np.random.default_rng(seed)
    alloc = Allocator(MODEL, AllocatorConfig(allocation=allocation))
    eff = rng.choice([0.0, 0.3, 1.0, 1.0, 1.0], P)
    alloc.set_efficiencies(eff)
    q = s.rest_pose(MODEL) + rng.normal(scale=0.3, size=N)
    target = q + rng.normal(scale=20.0, size=N)  # far beyond anything feasible
    hold_plan(alloc, target)
    w = rng.normal(scale=2.0, size=N)
    lo = np.where(eff == 0.0, 0.0, MODEL.actuator_min)  # partial faults keep the limits
    hi = np.where(eff == 0.0, 0.0, MODEL.actuator_max)
    for k in range(20):
        out = alloc.step(k * 0.01, q, w)
        assert np.all(np.isfinite(out.command))
        assert np.all(out.command >= lo) and np.all(out.command <= hi)
        assert np.all(out.command[eff == 0.0] == 0.0)


def test_hbar_grows_as_a_limit_approaches():
    alloc = Allocator(MODEL, AllocatorConfig(blend_time=0.0, blend_tolerance=10.0, **IDEAL))
    q0 = s.rest_pose(MODEL)
    target = q0.copy()
    target[8] += 1.5  # joint_3 (50 N m) driven toward its limit
    hold_plan(alloc, target)
    log = s.run_loop(MODEL, alloc, q0, 0.5, keep_outputs=True, actuators='ideal')
    j = 10
    # hbar of a step is evaluated at the effort being applied: the previous command
    outs = log.outputs
    pairs = [(a.command[j], b.status.hbar[j]) for a, b in zip(outs, outs[1:], strict=False)
             if a.command[j] > 1.0 and b.status.hbar[j] > 1.0]
    assert len(pairs) > 5
    cmds, hb = np.array(pairs).T
    order = np.argsort(cmds)
    assert np.all(np.diff(hb[order]) >= -1e-12) and hb.max() > 1.5


def test_rank_loss_is_finite_and_reported():
    alloc = Allocator(MODEL, AllocatorConfig())
    q = s.rest_pose(MODEL)
    hold_plan(alloc, q + 0.3)
    for name in ('thruster_1', 'thruster_2', 'thruster_3', 'thruster_4'):
        alloc.report_fault(name, 0.0)
    out = alloc.step(0.0, q, np.zeros(N))
    out = alloc.step(0.01, q, np.zeros(N))
    assert np.all(np.isfinite(out.command)) and np.all(out.command[:4] == 0.0)
    assert len(out.status.lost_directions) == 3, out.status.lost_directions
    text = ' '.join(out.status.lost_directions)
    assert all(c in text for c in ('x', 'y', 'yaw'))
    assert out.status.cond > 1e6


def test_model_error_tracks_a_feasible_square():
    """10 % model error, the square time-scaled to L = 40 s: the end effector follows."""
    q0 = s.rest_pose(MODEL)
    L = 40.0
    times, Q, QD, QDD, EE = s.clik_square(MODEL, q0, L, 2 * L, dt=0.002, every=25)
    alloc = Allocator(MODEL, AllocatorConfig(model_error_scale=0.1, model_error_seed=7))
    alloc.set_trajectory(0.0, times, Q, QD, QDD)
    log = s.run_loop(MODEL, alloc, q0, 2 * L, substeps=2)
    # the reference starts at a corner with 0.66 m/s^2 while the plant's thrusters start
    # at rest: their reach is the limit for the first periods only
    assert set(log.modes[100:]) == {'weighted'}
    ee = np.array([MODEL.end_effector_pose(q)[0] for q in log.q])
    ee_ref = np.array([MODEL.end_effector_pose(q)[0] for q in log.q_d])
    path = np.array([np.interp(log.t, times, EE[:, i]) for i in range(3)]).T
    assert np.linalg.norm(ee_ref - path, axis=1).max() < 0.03  # the reference is the path
    err = np.linalg.norm(ee - ee_ref, axis=1)
    rp = np.degrees(np.abs(log.q[:, 3:5])).max()
    print(f'feasible square L = 40 s: RMS {100 * np.sqrt(np.mean(err ** 2)):.2f} cm, max '
          f'{100 * err.max():.2f} cm, roll/pitch {rp:.2f} deg')
    # measured: see docs/allocator.md (Verification)
    assert np.sqrt(np.mean(err ** 2)) < 0.03 and err.max() < 0.08, (err.max(), err.mean())
    assert np.degrees(np.abs(log.q[:, 3:5])).max() < 1.0


ATTITUDE_BOUND_DEG = 10.0  # issue 24: roll/pitch < 10 deg on the literal square (measured
# 5.5 / 6.3 deg without / with model error; 5 deg held before issue 24, docs/allocator.md)


@pytest.mark.parametrize('model_error', [0.0, 0.1])
def test_infeasible_square_keeps_roll_and_pitch_bounded(model_error):
    """The literal L = 5 s square (several times the limits), faults of 1 and 5 at 6 s."""
    q0 = s.rest_pose(MODEL)
    L = 5.0
    times, Q, QD, QDD, _ = s.clik_square(MODEL, q0, L, 2 * L, dt=0.005, every=4)
    alloc = Allocator(MODEL, AllocatorConfig(model_error_scale=model_error))
    alloc.set_trajectory(0.0, times, Q, QD, QDD)

    def fail(a, eff):
        a.report_fault('thruster_1', 0.0)
        a.report_fault('thruster_5', 0.0)
        eff[[0, 4]] = 0.0

    log = s.run_loop(MODEL, alloc, q0, 25.0, events={600: fail})
    assert 'priority' in log.modes  # the demand really is beyond the limits
    assert np.degrees(np.abs(log.q[:, 3:5])).max() < ATTITUDE_BOUND_DEG
    assert np.all(np.isfinite(log.q))
    # tracking degrades, the loop does not: back on the held final pose afterwards
    final = np.abs(log.q_d[-1] - log.q[-1])
    assert final[6:].max() < 0.05 and final[3:5].max() < 0.01


# ---------------------------------------------------------------- input validation
@pytest.mark.parametrize(('mutate', 'why'), [
    (lambda q, w: (np.full(N, np.nan), w), 'NaN'),
    (lambda q, w: (q, np.full(N, np.inf)), 'NaN or Inf'),
    (lambda q, w: (q[:5], w), 'coordinates'),
])
@pytest.mark.parametrize('safe', ['zero_rate', 'zero_command'])
def test_invalid_state_gives_safe_output_and_resumes(mutate, why, safe):
    alloc = Allocator(MODEL, AllocatorConfig(safe_output=safe))
    q = s.rest_pose(MODEL)
    hold_plan(alloc, q)
    good = alloc.step(0.0, q, np.zeros(N))
    bad = alloc.step(0.01, *mutate(q, np.zeros(N)))
    assert bad.status.safe_output and why in bad.status.reason
    # zero_rate holds the law's effort (issue 24 item 5), not the command with its lead
    expected = np.clip(good.status.effort, *alloc.limits()) if safe == 'zero_rate' \
        else np.zeros(P)
    np.testing.assert_allclose(bad.command, expected)
    again = alloc.step(0.02, q, np.zeros(N))
    assert not again.status.safe_output and np.all(np.isfinite(again.command))


def test_stale_and_misnamed_state_refused():
    alloc = Allocator(MODEL, AllocatorConfig())
    q = s.rest_pose(MODEL)
    hold_plan(alloc, q)
    out = alloc.step(1.0, q, np.zeros(N), state_time=0.5)
    assert out.status.safe_output and 'old' in out.status.reason
    out = alloc.step(1.01, q, np.zeros(N), joint_names=['joint_1', 'joint_2', 'elbow'])
    assert out.status.safe_output and 'joint names' in out.status.reason
    # reordered names are accepted and reordered
    q2 = q.copy()
    q2[6:] = q[[8, 7, 6]]
    ok = alloc.step(1.02, q2, np.zeros(N), joint_names=['joint_3', 'joint_2', 'joint_1'])
    assert not ok.status.safe_output


def test_waiting_for_plan_and_repeated_stamp():
    alloc = Allocator(MODEL, AllocatorConfig(before_plan='wait'))
    q = s.rest_pose(MODEL)
    out = alloc.step(0.0, q, np.zeros(N))
    assert out.status.waiting_for_plan and 'waiting for plan' in out.status.reason
    assert not out.status.has_command and not alloc.commanding
    hold_plan(alloc, q + 0.1)
    a = alloc.step(0.01, q, np.zeros(N))
    b = alloc.step(0.01, q + 1.0, np.ones(N))  # a resend of the same stamp
    assert b is not a  # a copy (issue 24 item 5), equal
    np.testing.assert_array_equal(b.command, a.command)
    np.testing.assert_array_equal(b.demand, a.demand)


def test_report_fault_validation():
    alloc = Allocator(MODEL, AllocatorConfig())
    with pytest.raises(ValueError, match='unknown actuator'):
        alloc.report_fault('thruster_9', 0.0)
    with pytest.raises(ValueError, match=r'\[0, 1\]'):
        alloc.report_fault('thruster_1', 1.5)
    with pytest.raises(ValueError, match='11 values'):
        alloc.set_efficiencies([1.0] * 3)
    assert 'thruster_2' in alloc.report_fault(1, 0.5)
    lo, hi = alloc.limits()  # a partial fault scales the column, not the limits
    assert hi[1] == MODEL.actuator_max[1] and math.isclose(lo[0], -400)
    for bad in (float('nan'), -0.1, 1.0001, 'x', None):
        with pytest.raises(ValueError, match='thruster_3'):
            alloc.report_fault('thruster_3', bad)
    with pytest.raises(ValueError, match=r'\[0, 1\]'):
        alloc.set_efficiencies([1.0] * 10 + [float('nan')])
    # below min_efficiency (1e-3): failed, documented clamp
    assert 'failed' in alloc.report_fault('thruster_3', 1e-320)
    lo, hi = alloc.limits()
    assert lo[2] == hi[2] == 0.0


def _bent_pose():
    q0 = np.zeros(N)
    q0[6:] = (1.0, -1.6, -0.4)  # config/sim.yaml's initial arm pose (gravity loads it)
    return q0


def test_hold_before_plan_regulates_the_first_measured_state():
    """before_plan: hold keeps the arm and vehicle where they were first measured.

    Oracle: the plant's own kernel (Yoerger thrusters, first-order joints; 10 % model
    error in the controller). With ``wait`` (nothing commanded) the same plant sags
    (the check's counterpart: the hold is what keeps it). A fault before the plan gets
    exactly 0; every command within the limits.
    """
    q0 = _bent_pose()
    cfg = AllocatorConfig(model_error_scale=0.1)
    events = {100: lambda a, eff: a.report_fault('thruster_1', 0.0)}
    log = s.run_loop(MODEL, Allocator(MODEL, cfg), q0, 6.0, events=events)
    assert all(o == 'weighted' or o == 'priority' for o in log.modes)
    lo, hi = MODEL.actuator_min, MODEL.actuator_max
    assert np.all(log.command >= lo) and np.all(log.command <= hi)
    assert np.all(log.command[101:, 0] == 0.0)
    ee0 = MODEL.end_effector_pose(q0)[0]
    dev = [np.linalg.norm(MODEL.end_effector_pose(q)[0] - ee0) for q in log.q]
    assert max(dev) < 0.02, max(dev)  # m (measured 1.2 cm: the fault at 1 s)
    assert np.max(np.abs(log.q[:, 6:] - q0[6:])) < 0.02  # rad
    sag = s.run_loop(MODEL, Allocator(MODEL, replace_cfg(cfg, before_plan='wait')), q0, 2.0)
    assert np.all(sag.command == 0.0)
    sag_dev = max(np.linalg.norm(MODEL.end_effector_pose(q)[0] - ee0) for q in sag.q)
    assert sag_dev > 5.0 * max(dev), (sag_dev, max(dev))


def replace_cfg(cfg, **kw):
    return AllocatorConfig.from_parameters(cfg.parameters() | kw)


def test_hold_then_plan_is_blended_within_the_blend_limits():
    """The plan arrives later, away from the held state: blended in, sized by the limits.

    The blend starts from the held reference (no jump of the setpoint) and lasts at
    least what ``blend_acceleration`` needs for the distance (the septic blend's
    ``S2 d / T^2`` bound, checked here by finite differences of the setpoints).
    """
    q0 = _bent_pose()
    alloc = Allocator(MODEL, AllocatorConfig())
    target = q0.copy()
    target[0] += 0.3
    target[7] += 0.2
    T = alloc.config.period
    k_plan = 200
    events = {k_plan: lambda a, eff: a.set_trajectory(k_plan * T, [0.0], target[None],
                                                      np.zeros((1, N)), np.zeros((1, N)))}
    log = s.run_loop(MODEL, alloc, q0, 8.0, events=events, keep_outputs=True)
    sp = log.q_d
    np.testing.assert_allclose(sp[:k_plan], np.repeat(q0[None], k_plan, 0), atol=0)
    assert np.max(np.abs(sp[k_plan] - sp[k_plan - 1])) < 1e-3  # no setpoint jump
    assert log.outputs[k_plan - 1].status.waiting_for_plan
    assert not log.outputs[k_plan].status.waiting_for_plan
    start, duration = alloc.last_blend
    assert math.isclose(start, k_plan * T)
    acc = np.array([o.setpoint[2] for o in log.outputs])
    limit = np.array(alloc.config.blend_acceleration)
    assert np.all(np.abs(acc) <= limit * (1 + 1e-9))
    assert np.max(np.abs(acc[:, 0])) > 0.5 * limit[0]  # sized to the limit, not far below
    np.testing.assert_allclose(sp[-1], target, atol=1e-12)
    assert duration >= 1.0
