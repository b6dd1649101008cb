"""The compiled equations (uvms_allocator.kernels) against their numpy references.

The references (``allocation_reference.py``, the implementation before the kernels) are
themselves checked against closed forms and SciPy in ``test_allocator_core.py``; the
actuator kernels are checked against the plant's own kernel (``uvms_model``).
"""

from allocation_reference import (
    box_lsq,
    box_lsq_equality,
    fault_saturation_matrix,
    least_change_step,
    priority_reference,
    saturation_gradient,
    saturation_weights,
    weighted_pinv,
)
import allocator_support as s
import numpy as np
import pytest
from scipy.optimize import lsq_linear

from uvms_allocator import Allocator, AllocatorConfig, kernels
from uvms_model import kernels as model_kernels

MODEL = s.load_model()
N, P = MODEL.dof, MODEL.n_actuators
Q0 = s.rest_pose(MODEL)
RTOL = 1e-9


def _rel(a, b):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return float(np.max(np.abs(a - b)) / max(1e-300, float(np.max(np.abs(b)))))


def test_weighted_terms_match_the_reference_functions():
    rng = np.random.default_rng(1)
    lo0, hi0 = np.array(MODEL.actuator_min), np.array(MODEL.actuator_max)
    for trial in range(60):
        q = Q0 + rng.normal(0.0, 0.3, N)
        eff = np.ones(P)
        if trial % 3 == 1:
            eff[rng.integers(0, P)] = 0.0
        if trial % 3 == 2:
            eff[rng.integers(0, P, 2)] = rng.uniform(0.0, 1.0, 2)
        eta = MODEL.eta(q) * eff  # the efficiency in the columns
        scale = 1.0 / np.linalg.norm(MODEL.eta(np.zeros(N)), axis=1)
        psi = (eff > 0.0).astype(float)
        lo, hi = lo0 * psi, hi0 * psi
        F = np.clip(rng.uniform(-1.0, 1.0, P) * hi0, lo, hi)  # some on their limits
        r = rng.normal(0.0, 1.0, N)
        c = rng.uniform(0.5, 2.0, P)
        hbar, mat, cond, d, _ = kernels.weighted_terms(eta, scale, psi, r, F, lo, hi, c, 1e-6)
        ref_h = saturation_weights(saturation_gradient(F, lo, hi, c),
                                   least_change_step(eta, psi, scale, r))
        ref = weighted_pinv(eta, fault_saturation_matrix(psi, ref_h), scale, 1e-6)
        assert _rel(hbar, ref_h) < RTOL
        assert _rel(mat, ref.matrix) < RTOL
        assert _rel(d, ref.eigenvalues) < RTOL
        assert cond == pytest.approx(ref.cond, rel=RTOL)


def test_quintic_eval_matches_numpy_polynomials():
    rng = np.random.default_rng(3)
    poly = np.polynomial.polynomial
    for _ in range(20):
        c = rng.normal(size=(6, N))
        t = float(rng.uniform(0.0, 0.5))
        for k, got in enumerate(kernels.quintic_eval(c, t)):
            ref = poly.polyval(t, poly.polyder(c, k, axis=0)) if k else poly.polyval(t, c)
            assert np.allclose(got, ref, rtol=1e-10, atol=1e-10)


def test_box_lsq_kernel_matches_reference():
    rng = np.random.default_rng(2)
    for _ in range(60):
        A = rng.normal(size=(P + 3, P))
        Q = A.T @ A + 0.1 * np.eye(P)  # well conditioned: the minimizer is sharp
        g = rng.normal(0.0, 3.0, P)
        lo, hi = -np.ones(P), np.ones(P)
        lo[0] = hi[0] = 0.0  # a fixed (failed) variable
        x0 = np.linalg.solve(Q, g)
        ref = box_lsq(Q, g, lo, hi, x0)
        x, _, conv = kernels.box_lsq_kernel(Q, g, np.zeros((0, P)), lo, hi, x0, 60)
        assert ref.converged and conv
        assert np.max(np.abs(x - ref.x)) < 1e-9


def test_box_lsq_kernel_keeps_its_equalities():
    rng = np.random.default_rng(7)
    for _ in range(40):
        A = rng.normal(size=(P, P))
        Q = A.T @ A + 1e-3 * np.eye(P)
        g = rng.normal(0.0, 5.0, P)
        C = rng.normal(size=(3, P))
        lo, hi = -np.ones(P), np.ones(P)
        x0 = rng.uniform(-0.5, 0.5, P)
        x, _, conv = kernels.box_lsq_kernel(Q, g, C, lo, hi, x0, 100)
        assert conv and np.all(x >= lo) and np.all(x <= hi)
        np.testing.assert_allclose(C @ x, C @ x0, atol=1e-9)
        # no feasible move along the null space of C improves it (first-order check)
        f = 0.5 * x @ Q @ x - g @ x
        for _ in range(20):
            z = np.linalg.svd(C)[2][3:].T @ rng.normal(size=P - 3)
            for h in (1e-4, -1e-4):
                y = x + h * z
                if np.all(y >= lo) and np.all(y <= hi):
                    assert 0.5 * y @ Q @ y - g @ y >= f - 1e-10


@pytest.mark.parametrize('kind', [model_kernels.ACTUATOR_FIRST_ORDER,
                                  model_kernels.ACTUATOR_YOERGER,
                                  model_kernels.ACTUATOR_IDEAL])
def test_actuator_model_is_the_plant_kernel_and_inverts(kind):
    """The controller's actuator prediction equals the plant's (uvms_model's kernel), and
    the inverse command reaches its target after one period (or the limit)."""
    assert (kernels.ACTUATOR_IDEAL, kernels.ACTUATOR_FIRST_ORDER, kernels.ACTUATOR_YOERGER) \
        == (model_kernels.ACTUATOR_IDEAL, model_kernels.ACTUATOR_FIRST_ORDER,
            model_kernels.ACTUATOR_YOERGER)
    p = P
    kinds = np.full(p, kind, dtype=np.int64)
    p1 = np.full(p, 0.064 if kind == model_kernels.ACTUATOR_YOERGER else 0.05)
    p2 = np.full(p, 0.0162)
    stepper = MODEL.actuated_stepper(kinds, p1, p2)
    rng = np.random.default_rng(4)
    lo, hi = np.array(MODEL.actuator_min), np.array(MODEL.actuator_max)
    for _ in range(10):
        xa = rng.uniform(-100.0, 100.0, p) if kind == model_kernels.ACTUATOR_YOERGER \
            else rng.uniform(-50.0, 50.0, p)
        u = rng.uniform(lo, hi)
        # the plant: 10 RK4 steps of 1 ms (uvms_sim at 1 kHz / 100 Hz)
        _, _, xa_plant, applied = stepper(Q0, np.zeros(N), xa, u, 1e-3, 10)
        xa_ctrl = kernels.actuator_advance(xa, u, kinds, p1, p2, 0.01, 10)
        if kind != model_kernels.ACTUATOR_IDEAL:
            np.testing.assert_allclose(xa_ctrl, xa_plant, rtol=1e-6, atol=1e-6)
        out = kernels.actuator_output(xa_ctrl, kinds, p2)
        np.testing.assert_allclose(np.clip(out, lo, hi), applied, rtol=1e-6, atol=1e-6)
        # inverse: the command whose output after the period is a reachable target
        reach = [kernels.actuator_output(kernels.actuator_advance(xa, b, kinds, p1, p2, 0.01,
                                                                  10), kinds, p2)
                 for b in (lo, hi)]
        target = reach[0] + rng.uniform(0.05, 0.95, p) * (reach[1] - reach[0])
        u_inv = kernels.actuator_inverse(xa, target, lo, hi, kinds, p1, p2, 0.01, 10)
        assert np.all(u_inv >= lo) and np.all(u_inv <= hi)
        reached = kernels.actuator_output(
            kernels.actuator_advance(xa, u_inv, kinds, p1, p2, 0.01, 10), kinds, p2)
        np.testing.assert_allclose(reached, target, rtol=1e-7, atol=1e-6)


def _plain_bisection(x, target, lo, hi, alpha, ct, dt, substeps):
    """The Yoerger inverse as a plain bisection (every midpoint evaluated), one actuator."""
    kind = np.array([kernels.ACTUATOR_YOERGER], dtype=np.int64)
    a1, c1 = np.array([alpha]), np.array([ct])

    def output(u):
        xa = kernels.actuator_advance(np.array([x]), np.array([u]), kind, a1, c1, dt,
                                      substeps)
        return kernels.actuator_output(xa, kind, c1)[0]

    a_lo, a_hi = lo, hi
    for _ in range(60):
        mid = 0.5 * (a_lo + a_hi)
        if output(mid) < target:
            a_lo = mid
        else:
            a_hi = mid
        if a_hi - a_lo <= 1e-12 * (hi - lo):
            break
    return min(max(0.5 * (a_lo + a_hi), lo), hi)


def test_yoerger_inverse_is_bit_for_bit_the_plain_bisection():
    """The bisection that skips the midpoints a verified bound decides (issue 17) gives the
    plain bisection's command exactly: reachable targets, targets beyond either limit,
    around zero thrust (where the slope vanishes), narrow (max_lead) and wide brackets."""
    rng = np.random.default_rng(17)
    lo0, hi0 = np.array(MODEL.actuator_min), np.array(MODEL.actuator_max)
    nt = P - (N - 6)  # the thrusters (the joints are first-order motors)
    alpha, ct, dt, sub = 0.064, 0.0162, 0.01, 10
    kind = np.full(1, kernels.ACTUATOR_YOERGER, dtype=np.int64)
    checked = 0
    for case in range(120):
        i = case % nt
        lo, hi = float(lo0[i]), float(hi0[i])
        x = float(rng.uniform(-100.0, 100.0)) if case % 4 else float(rng.uniform(-1, 1))
        reach = [kernels.actuator_output(kernels.actuator_advance(
            np.array([x]), np.array([b]), kind, np.array([alpha]), np.array([ct]), dt, sub),
            kind, np.array([ct]))[0] for b in (lo, hi)]
        pick = case % 5
        target = {0: reach[0] - 5.0, 1: reach[1] + 5.0, 2: float(rng.uniform(-0.5, 0.5))}.get(
            pick, float(reach[0] + rng.uniform(0.0, 1.0) * (reach[1] - reach[0])))
        if case % 3 == 0:  # the max_lead cap: a bracket around the target
            lead = float(rng.uniform(0.01, 0.3)) * 0.5 * (hi - lo)
            lo, hi = max(lo, target - lead), min(hi, target + lead)
            if lo >= hi:
                continue
        got = kernels.actuator_inverse(np.array([x]), np.array([target]), np.array([lo]),
                                       np.array([hi]), kind, np.array([alpha]),
                                       np.array([ct]), dt, sub)[0]
        want = _plain_bisection(x, target, lo, hi, alpha, ct, dt, sub)
        assert got == want, (case, x, target, lo, hi, got, want)
        checked += 1
    assert checked >= 100


def test_yoerger_inverse_of_all_thrusters_at_once_is_each_plain_bisection():
    """The lockstep bisection of every thruster of a step (issue 17) gives each one's
    plain bisection exactly: mixed brackets (lead caps, full range, failed [0, 0]),
    targets beyond reach and around zero, joints (first order) in the same call."""
    rng = np.random.default_rng(23)
    lo0, hi0 = np.array(MODEL.actuator_min), np.array(MODEL.actuator_max)
    nt = P - (N - 6)
    kind = np.full(P, kernels.ACTUATOR_YOERGER, dtype=np.int64)
    kind[nt:] = kernels.ACTUATOR_FIRST_ORDER
    p1 = np.where(kind == kernels.ACTUATOR_YOERGER, 0.064, 0.02)
    p2 = np.where(kind == kernels.ACTUATOR_YOERGER, 0.0162, 1.0)
    for case in range(40):
        x = rng.uniform(-150.0, 150.0, P) if case % 3 else rng.uniform(-1.0, 1.0, P)
        target = rng.uniform(-450.0, 450.0, P) if case % 2 else rng.uniform(-2.0, 2.0, P)
        lead = rng.uniform(0.02, 1.0, P) * 0.5 * (hi0 - lo0)
        lo, hi = np.maximum(lo0, target - lead), np.minimum(hi0, target + lead)
        wide = rng.random(P) < 0.3
        lo[wide], hi[wide] = lo0[wide], hi0[wide]
        lo[case % nt] = hi[case % nt] = 0.0  # a failed thruster
        got = kernels.actuator_inverse(x, target, lo, hi, kind, p1, p2, 0.01, 10)
        for i in range(nt):
            want = lo[i] if lo[i] >= hi[i] else _plain_bisection(
                x[i], target[i], lo[i], hi[i], p1[i], p2[i], 0.01, 10)
            assert got[i] == want, (case, i)
        a = np.exp(-0.01 / p1[nt:])
        joints = np.where(lo[nt:] >= hi[nt:], lo[nt:], np.minimum(np.maximum(
            (target[nt:] - x[nt:] * a) / (1.0 - a), lo[nt:]), hi[nt:]))
        assert np.array_equal(got[nt:], joints)



def test_box_lsq_kernel_equals_the_lstsq_formulation_ill_conditioned():
    """The range-space KKT step (Cholesky, Schur complement, one refinement) against the
    SVD least squares of the previous kernel, on problems like the priority levels:
    low-rank ``A`` with a regularization of 1e-8 to 1e-2, equalities (also more rows
    than free variables: no freedom), fixed variables. Same optimum (1e-9 relative),
    equalities kept to 1e-9, both converged."""
    rng = np.random.default_rng(5)
    for _ in range(400):
        p, m, r = int(rng.integers(3, 12)), int(rng.integers(0, 4)), int(rng.integers(1, 6))
        A = rng.normal(size=(r, p))
        Q = A.T @ A + np.diag(10.0 ** rng.uniform(-8, -2, p))
        g = rng.normal(0.0, 3.0, p)
        C = rng.normal(size=(m, p))
        lo, hi = -np.ones(p), np.ones(p)
        nfix = int(rng.integers(0, 3))
        lo[:nfix] = hi[:nfix] = 0.0
        x0 = np.minimum(np.maximum(rng.uniform(-1.0, 1.0, p), lo), hi)
        x, _, conv = kernels.box_lsq_kernel(Q, g, C, lo, hi, x0, 100)
        ref = box_lsq_equality(Q, g, C, lo, hi, x0, 100)
        assert conv and ref.converged
        f_x, f_ref = 0.5 * x @ Q @ x - g @ x, 0.5 * ref.x @ Q @ ref.x - g @ ref.x
        assert abs(f_x - f_ref) <= 1e-9 * (1.0 + abs(f_ref))
        assert np.all(x >= lo) and np.all(x <= hi) and np.all(x[:nfix] == 0.0)
        if m:
            assert np.max(np.abs(C @ x - C @ x0)) < 1e-9


def _priority_problems(monkeypatch, fault: bool) -> list[tuple]:
    """The strict-priority problems of a closed loop on the infeasible L = 5 s square.

    Every ``kernels.control_step`` call of 250 steps (model as plant), the law's target
    and weights recomputed from its arguments, kept where the allocation is the strict
    priority: the benchmark's inputs (``benchmarks/bench_allocator.py``).
    """
    calls = []
    step = kernels.control_step

    def record(*args):
        calls.append(args)
        return step(*args)

    monkeypatch.setattr(kernels, 'control_step', record)
    alloc = Allocator(MODEL, AllocatorConfig())
    if fault:
        alloc.report_fault('thruster_1', 0.0)
        alloc.report_fault('thruster_5', 0.0)
    alloc.set_trajectory(0.0, *SQUARE)
    q, w = Q0.copy(), np.zeros(N)
    T = alloc.config.period
    for k in range(250):
        q, w = MODEL.rk4_steps(q, w, alloc.step(k * T, q, w).command, T / 2, 2)
    monkeypatch.undo()
    problems = []
    for (q, w, setpoint, plan, tau, F, z, _xa, _u, _adv, e_prev, fault_args, fresh, law,
         _lim, alloc_args, _act, angles, T, h, act, mdl, *_) in calls:
        if plan[0].size:
            setpoint = kernels.plan_sample(plan, tau)
        b, _, eta, M, B = kernels.law_target(q, w, setpoint, F, e_prev, fresh, z, law,
                                             angles, T, h, act, mdl)
        lo, hi, _, psi, e, baseline = fault_args
        c, scale, tol, prio = alloc_args
        eta_e = eta * e
        _, _, mode, _, hbar, _ = kernels.allocate(eta_e, b, M, B, F, lo, hi, psi, c, scale,
                                                  tol, baseline, prio)
        if mode == kernels.MODE_PRIORITY:
            half_range, regularization, assist, level, nt, rounds = prio
            problems.append((eta_e, b, scale, half_range, regularization, hbar,
                             np.minimum(np.maximum(F, lo), hi), lo, hi, assist, level, nt,
                             rounds))
    return problems


SQUARE = s.clik_square(MODEL, Q0, 5.0, 10.0, dt=0.005, every=4)[:4]


@pytest.mark.parametrize('fault', [False, True])
def test_priority_allocation_equals_the_previous_formulation_in_closed_loop(monkeypatch,
                                                                             fault):
    """The range-space KKT solve against the SVD least squares it replaced (and SciPy).

    Same efforts to 1e-6 N (measured: 1.5e-8 N worst) on the benchmark's saturated
    closed loop, healthy and with thrusters 1 and 5 failed; inside the limits, failed
    actuators exactly 0; the roll/pitch accelerations (the first level) those of SciPy's
    BVLS optimum of the same regularized level, with the joints at their efforts.
    """
    problems = _priority_problems(monkeypatch, fault)
    assert len(problems) >= 50  # the square saturates: the strict priority is exercised
    released = 0
    for prob in problems:
        (eta_e, b, scale, half_range, regularization, hbar, F0, lo, hi, _, level, nt,
         _) = prob
        x = kernels.priority_allocation(*prob)
        ref = priority_reference(*prob)
        assert np.all(x >= lo) and np.all(x <= hi)
        assert np.all(x[hi <= lo] == 0.0)
        if _attitude_first(prob, x, ref):
            released += 1
            continue
        assert np.max(np.abs(x - ref)) < 1e-6
        # Level 0 (roll, pitch) of the last thruster solve, joints at their efforts: the
        # same regularized problem by SciPy's BVLS.
        A, y = eta_e * scale[:, None], b * scale
        reg = regularization * np.sum((A * A).sum(axis=0) * half_range ** 2) / A.shape[1] \
            * hbar / half_range ** 2
        rp, t = np.flatnonzero(level == 0), np.flatnonzero(hi[:nt] > lo[:nt])
        sq = np.sqrt(reg[t])
        M = np.vstack([A[np.ix_(rp, t)], np.diag(sq)])
        rhs = np.concatenate([y[rp] - A[rp, nt:] @ x[nt:], sq * F0[t]])
        opt = lsq_linear(M, rhs, bounds=(lo[t], hi[t]), method='bvls', tol=1e-14)
        k = rp.size  # the later level keeps A_rp x at the level's (unique) optimum
        np.testing.assert_allclose(M[:k] @ x[t], M[:k] @ opt.x, rtol=0.0,
                                   atol=1e-6 * (1.0 + np.abs(rhs[:k]).max()))
    print('joints released for roll/pitch in', released, 'of', len(problems))


def _attitude_first(prob, x, ref):
    """Whether the reference (joints held at their own torques) misses roll/pitch.

    Then (issue 23 item 3) the joints give way: ``x``'s roll/pitch accelerations must be
    those of SciPy's BVLS optimum of the same regularized level over the whole box (all
    actuators free) and its residual below the reference's. Returns False when the
    reference gives roll/pitch exactly (``x`` is then compared with it).
    """
    eta_e, b, scale, half_range, regularization, hbar, F0, lo, hi, _, level, _, _ = prob
    A, y = eta_e * scale[:, None], b * scale
    rp = np.flatnonzero(level == 0)
    r_ref = np.linalg.norm(A[rp] @ ref - y[rp])
    if r_ref <= 1e-9 * (1.0 + np.linalg.norm(y[rp])):
        return False
    reg = regularization * np.sum((A * A).sum(axis=0) * half_range ** 2) / A.shape[1] \
        * hbar / half_range ** 2
    t = np.flatnonzero(hi > lo)
    sq = np.sqrt(reg[t])
    M = np.vstack([A[np.ix_(rp, t)], np.diag(sq)])
    rhs = np.concatenate([y[rp], sq * F0[t]])
    opt = lsq_linear(M, rhs, bounds=(lo[t], hi[t]), method='bvls', tol=1e-14)
    r_x = np.linalg.norm(A[rp] @ x - y[rp])
    assert r_x <= r_ref + 1e-9 * (1.0 + np.linalg.norm(y[rp]))  # the kernel chose it
    np.testing.assert_allclose(A[rp] @ x, A[np.ix_(rp, t)] @ opt.x, rtol=0.0,
                               atol=1e-5 * (1.0 + np.abs(y[rp]).max()))  # cond ~1e12
    return True


def test_priority_allocation_equals_the_previous_formulation_on_random_problems(monkeypatch):
    """Random targets far beyond the limits, random faults and weights (seeded)."""
    rng = np.random.default_rng(11)
    # The allocator's own constant arguments, from one of its closed-loop problems.
    _, _, scale, half_range, regularization, _, _, _, _, assist, level, nt, rounds = \
        _priority_problems(monkeypatch, False)[0]
    eta = MODEL.control_terms(Q0, np.zeros(N)).eta
    lo0, hi0 = Allocator(MODEL, AllocatorConfig()).limits()
    for _ in range(40):
        e = np.ones(P)
        e[rng.choice(nt, size=int(rng.integers(0, 3)), replace=False)] = 0.0
        lo, hi = np.where(e > 0, lo0, 0.0), np.where(e > 0, hi0, 0.0)
        b = rng.normal(0.0, 3.0, N)
        hbar = 1.0 + rng.exponential(2.0, P)
        F0 = rng.uniform(lo, hi)
        prob = (eta * e, b, scale, half_range, regularization, hbar, F0, lo, hi, assist,
                level, nt, rounds)
        x = kernels.priority_allocation(*prob)
        ref = priority_reference(*prob)
        if not _attitude_first(prob, x, ref):
            assert np.max(np.abs(x - ref)) < 1e-6
        assert np.all(x[e == 0] == 0.0)
