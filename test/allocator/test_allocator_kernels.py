"""The compiled equations (uvms_allocator.kernels) against their numpy references.

The references (``allocation_reference.py``, the implementation before the kernels) are
themselves checked against closed forms and SciPy in ``test_allocator_core.py``; the
actuator kernels are checked against the plant's own kernel (``uvms_model``); the strict
priority (``priority_allocation``) against SciPy level by level and brute force on small
problems (issue 24 item 6), not against a transcription of itself.
"""

from allocation_reference import (
    box_lsq,
    box_lsq_equality,
    fault_saturation_matrix,
    least_change_step,
    saturation_gradient,
    saturation_weights,
    weighted_pinv,
)
import allocator_support as s
import numpy as np
import pytest
from scipy.optimize import lsq_linear, minimize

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
        _, _, mode, _, hbar, _, _, _ = kernels.allocate(eta_e, b, M, B, F, lo, hi, psi, c,
                                                     scale, tol, baseline, prio)
        if mode == kernels.MODE_PRIORITY:
            half_range, regularization, assist, level, nt, rounds = prio
            problems.append((eta_e, b, scale, half_range, regularization, hbar,
                             np.minimum(np.maximum(F, lo), hi), lo, hi, assist, level, nt,
                             rounds))
    return problems


SQUARE = s.clik_square(MODEL, Q0, 5.0, 10.0, dt=0.005, every=4)[:4]



SQUARE = s.clik_square(MODEL, Q0, 5.0, 10.0, dt=0.005, every=4)[:4]


# ---------------------------------------------------------------- strict priority oracles
def _regularization(prob):
    """``(A, y, reg)``: the scaled rows and the weights of the least change (the docs'
    ``mu c hbar_i / r_i^2``, ``c`` the mean of ``|A_i|^2 r_i^2``), from the problem."""
    eta_e, b, scale, half_range, mu, hbar, *_ = prob
    A, y = eta_e * scale[:, None], b * scale
    c = float(np.mean((A * A).sum(axis=0) * half_range ** 2))
    return A, y, mu * c * hbar / half_range ** 2


def _levels(level):
    """The documented strict priority's rows: roll/pitch, the joints' rows, x y z yaw."""
    n = level.size
    return [np.flatnonzero(level == 0), np.arange(6, n), np.flatnonzero(level == 2)]


def lexicographic_scipy(A, y, levels, reg, x_ref, lo, hi):
    """The lexicographic optimum by SciPy, level by level (no package code).

    Level ``k`` minimizes ``||A_k x - y_k||^2 + sum reg_i (x_i - x_ref,i)^2`` on the box
    with every earlier level's ``A_j x`` kept at its optimum within 1e-9 (relative):
    level 0 by BVLS (``lsq_linear``), the later ones by SLSQP from the previous optimum.
    Fixed variables (``lo == hi``) are substituted, the others scaled to [-1, 1].
    Returns ``x`` and each level's residual ``||A_k x - y_k||``.
    """
    free = hi > lo
    mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    xf = np.where(free, mid, lo)

    def full(z):
        x = xf.copy()
        x[free] = mid[free] + half[free] * z
        return x

    Af = A[:, free] * half[free]  # d(A x)/dz
    sq = np.sqrt(reg[free]) * half[free]
    zref = (x_ref[free] - mid[free]) / half[free]
    nf = int(free.sum())
    rows = levels[0]
    M = np.vstack([Af[rows], np.diag(sq)])
    rhs = np.concatenate([y[rows] - A[rows] @ full(np.zeros(nf)), sq * zref])
    z = lsq_linear(M, rhs, bounds=(-np.ones(nf), np.ones(nf)), method='bvls',
                   tol=1e-15).x
    cons = []
    for k in range(1, len(levels)):
        prev = levels[k - 1]
        nrm = np.linalg.norm(Af[prev], axis=1)[:, None] + 1e-300  # unit rows
        c = A[prev] @ full(z) / nrm[:, 0]
        tol = 1e-9 * (1.0 + np.abs(c).max())
        Ap = Af[prev] / nrm
        off = A[prev] @ full(np.zeros(nf)) / nrm[:, 0]
        cons += [{'type': 'ineq', 'fun': lambda v, Ap=Ap, off=off, c=c, tol=tol:
                  tol - (Ap @ v + off - c), 'jac': lambda v, Ap=Ap: -Ap},
                 {'type': 'ineq', 'fun': lambda v, Ap=Ap, off=off, c=c, tol=tol:
                  tol + (Ap @ v + off - c), 'jac': lambda v, Ap=Ap: Ap}]
        rk = levels[k]
        Ak, yk = Af[rk], y[rk] - A[rk] @ full(np.zeros(nf))

        fs = 1.0 + float(np.sum(yk ** 2))  # SLSQP's ftol is absolute: scale to O(1)

        def f(v, Ak=Ak, yk=yk, fs=fs):
            return float(np.sum((Ak @ v - yk) ** 2) + np.sum((sq * (v - zref)) ** 2)) / fs

        def jac(v, Ak=Ak, yk=yk, fs=fs):
            return (2 * Ak.T @ (Ak @ v - yk) + 2 * sq * sq * (v - zref)) / fs

        res = minimize(f, z, jac=jac, bounds=[(-1.0, 1.0)] * nf, method='SLSQP',
                       constraints=cons, options={'ftol': 1e-15, 'maxiter': 2000})
        # converged, or stopped at its precision (8: no descent left in the line search)
        assert res.status in (0, 8), res.message
        z = np.clip(res.x, -1.0, 1.0)
        for con in cons:  # and feasible: every kept level within its band
            assert np.all(con['fun'](z) >= -1e-7), con['fun'](z)
        z = np.clip(z, -1.0, 1.0)
    x = full(z)
    return x, [float(np.linalg.norm(A[r] @ x - y[r])) for r in levels]


def _random_problems(monkeypatch, count=40):
    """Random targets far beyond the limits, random faults and weights (seeded), with the
    allocator's own constant arguments."""
    rng = np.random.default_rng(11)
    _, _, scale, half_range, regularization, _, _, _, _, assist, level, nt, rounds = \
        _priority_problems(monkeypatch, False)[0]
    eta = MODEL.control_terms(Q0, np.zeros(N)).eta
    lo0, hi0 = Allocator(MODEL, AllocatorConfig()).limits()
    out = []
    for _ in range(count):
        e = np.ones(P)
        e[rng.choice(nt, size=int(rng.integers(0, 3)), replace=False)] = 0.0
        lo, hi = np.where(e > 0, lo0, 0.0), np.where(e > 0, hi0, 0.0)
        out.append((eta * e, rng.normal(0.0, 3.0, N), scale, half_range, regularization,
                    1.0 + rng.exponential(2.0, P), rng.uniform(lo, hi), lo, hi, assist,
                    level, nt, rounds))
    return out


def _priority_gaps(problems):
    """Check each kernel solve against SciPy's lexicographic optimum; return the gaps.

    Guaranteed (asserted): inside the box, failed actuators exactly 0, roll/pitch (level
    0) at least as good as the lexicographic optimum over the whole box (1e-7 of the
    target, the tolerance of the oracle's kept equality), and no later level better than
    the optimum allows (the oracle's own consistency). The joints' rows' and x y z yaw's
    gaps are returned (at their optimum where the kernel says converged:
    :func:`test_priority_allocation_converged_steps_at_the_lexicographic_optimum`).
    """
    gaps = []
    for prob in problems:
        lo, hi, level = prob[7], prob[8], prob[10]
        x = kernels.priority_allocation(*prob)
        assert np.all(x >= lo) and np.all(x <= hi)
        assert np.all(x[hi <= lo] == 0.0)
        A, y, reg = _regularization(prob)
        levels = _levels(level)
        opt, r_opt = lexicographic_scipy(A, y, levels, reg, prob[6], lo, hi)
        r_x = [float(np.linalg.norm(A[r] @ x - y[r])) for r in levels]
        ynorm = 1.0 + np.abs(y).max()
        assert r_x[0] <= r_opt[0] + 1e-7 * ynorm, (r_x, r_opt)
        if abs(r_x[0] - r_opt[0]) <= 1e-9 * ynorm:  # same level 0: level 1 no better
            assert r_x[1] >= r_opt[1] - 1e-5 * ynorm, (r_x, r_opt)
        gaps.append((r_x[1] - r_opt[1], r_x[2] - r_opt[2], r_opt[1], r_opt[2]))
    return np.array(gaps)


@pytest.mark.parametrize('fault', [False, True])
def test_priority_allocation_against_scipy_in_closed_loop(monkeypatch, fault):
    """The benchmark's saturated closed loop, healthy and with thrusters 1 and 5 failed:
    roll/pitch at SciPy's lexicographic optimum; the later levels' gaps measured
    (docs/allocator.md)."""
    problems = _priority_problems(monkeypatch, fault)
    assert len(problems) >= 50  # the square saturates: the strict priority is exercised
    g = _priority_gaps(problems)
    print('joints rows gap median/p95/max', np.percentile(g[:, 0], [50, 95, 100]),
          'vehicle rows gap', np.percentile(g[:, 1], [50, 95, 100]),
          'optimum joints/vehicle median', np.median(g[:, 2]), np.median(g[:, 3]))


def test_priority_allocation_against_scipy_on_random_problems(monkeypatch):
    """Random targets far beyond the limits, random faults and weights (seeded)."""
    g = _priority_gaps(_random_problems(monkeypatch))
    print('joints rows gap median/p95/max', np.percentile(g[:, 0], [50, 95, 100]),
          'vehicle rows gap', np.percentile(g[:, 1], [50, 95, 100]))


def _toy(rng):
    """A 3-actuator strict-priority problem (2 thrusters, 1 joint; 6 + 1 rows)."""
    eta = rng.normal(size=(7, 3))
    lo, hi = -np.array([2.0, 1.0, 1.5]), np.array([2.0, 1.0, 1.5])
    level = np.array([2, 2, 2, 0, 0, 2, -1], dtype=np.int64)
    return (eta, rng.normal(0.0, 4.0, 7), np.ones(7), hi.copy(), 1e-9, np.ones(3),
            np.zeros(3), lo, hi, np.zeros(1), level, 2, 3)


def test_priority_allocation_roll_pitch_against_brute_force():
    """3 actuators, every point of a 121^3 grid of the box: the kernel's roll/pitch
    residual is never above the best grid point's (grid points are feasible, so the
    grid minimum bounds the optimum from above) and within the grid's resolution of it."""
    rng = np.random.default_rng(29)
    axes = [np.linspace(-1.0, 1.0, 121)] * 3
    Z = np.stack(np.meshgrid(*axes, indexing='ij'), axis=-1).reshape(-1, 3)
    for _ in range(12):
        prob = _toy(rng)
        lo, hi = prob[7], prob[8]
        x = kernels.priority_allocation(*prob)
        A, y = prob[0], prob[1]
        X = Z * hi
        r_grid = np.linalg.norm(X @ A[3:5].T - y[3:5], axis=1)
        r_x = np.linalg.norm(A[3:5] @ x - y[3:5])
        h = float(np.linalg.norm(A[3:5], 2) * np.linalg.norm(hi) * (2 / 120))
        assert np.all(x >= lo) and np.all(x <= hi)
        assert r_x <= r_grid.min() + 1e-6, (r_x, r_grid.min())
        assert r_x >= r_grid.min() - h


def test_lexicographic_lsq_against_brute_force_on_the_level_0_plane():
    """3 actuators, level 0 one row whose zero set (a plane) cuts the box: level 1 over
    a 801^2 grid of the plane inside the box (exactly level-0 optimal points, so the
    grid minimum bounds level 1's optimum from above, within its resolution below)."""
    rng = np.random.default_rng(31)
    lo, hi = -np.ones(3), np.ones(3)
    checked = 0
    for _ in range(30):
        A = rng.normal(size=(2, 3))
        y = np.array([rng.uniform(-0.5, 0.5) * np.abs(A[0]).sum(), rng.normal(0.0, 4.0)])
        level = np.array([0, 1], dtype=np.int64)
        x, _, conv = kernels.lexicographic_lsq(A, y, level, 2, np.full(3, 1e-10),
                                               np.zeros(3), lo, hi, 60)
        assert conv and np.all(x >= lo) and np.all(x <= hi)
        a = A[0]
        p0 = a * y[0] / (a @ a)  # the plane a.x = y0, an orthonormal basis of it
        basis = np.linalg.svd(a[None, :])[2][1:]
        s = np.linspace(-np.sqrt(3) - 1, np.sqrt(3) + 1, 801)
        S = np.stack(np.meshgrid(s, s, indexing='ij'), axis=-1).reshape(-1, 2)
        X = p0 + S @ basis
        X = X[np.all(np.abs(X) <= 1.0, axis=1)]
        if X.shape[0] < 100:
            continue
        r1 = np.abs(X @ A[1] - y[1])
        spacing = s[1] - s[0]
        assert abs(a @ x - y[0]) < 1e-6 * (1 + abs(y[0]))  # level 0 kept
        got = abs(A[1] @ x - y[1])
        assert got <= r1.min() + 1e-6, (got, r1.min())
        assert got >= r1.min() - np.linalg.norm(A[1]) * spacing * 1.5
        checked += 1
    assert checked >= 15


def test_lexicographic_lsq_against_brute_force_at_a_corner():
    """2 actuators, level 0 beyond the box: its optimum (unique, on the boundary) is the
    best point of a 2001^2 grid of the box, to the grid's spacing."""
    rng = np.random.default_rng(37)
    s = np.linspace(-1.0, 1.0, 2001)
    X = np.stack(np.meshgrid(s, s, indexing='ij'), axis=-1).reshape(-1, 2)
    for _ in range(20):
        A = rng.normal(size=(2, 2))
        y = A @ rng.uniform(1.5, 3.0, 2) * rng.choice([-1.0, 1.0], 2)  # outside the box
        x, _, conv = kernels.lexicographic_lsq(A, y, np.array([0, 0], dtype=np.int64), 1,
                                               np.full(2, 1e-10), np.zeros(2), -np.ones(2),
                                               np.ones(2), 60)
        r = np.linalg.norm(X @ A.T - y, axis=1)
        best = X[np.argmin(r)]
        assert conv and np.linalg.norm(A @ x - y) <= r.min() + 1e-9
        assert np.abs(x - best).max() <= 2 * (s[1] - s[0]), (x, best)


def _converged_gaps(problems):
    """``(gaps, flags)``: :func:`_priority_gaps` of each problem and the kernel's
    ``converged`` flag (``kernels.priority_solve``, what the status reports)."""
    flags = [bool(kernels.priority_solve(*prob)[1]) for prob in problems]
    return _priority_gaps(problems), np.array(flags)


@pytest.mark.parametrize('source', ['random', 'closed_loop', 'closed_loop_faults'])
def test_priority_allocation_converged_steps_at_the_lexicographic_optimum(monkeypatch,
                                                                          source):
    """Issue 24 item 3: every solve that ``priority_solve`` calls converged is at SciPy's
    lexicographic optimum of the documented levels over the whole box: the joints' rows
    within 1e-5 and x, y, z, yaw within 1e-4 (scaled rows, times 1 + max |y|; the
    oracle keeps each earlier level within 1e-9 relative and SLSQP stops at 1e-15 of
    its objective: the kernel's active-set solve is exact to rounding, measured gaps
    below 1e-7). The ones it does not call converged are only flagged (none here).
    Before, the three-round alternation alone missed the joints' rows' optimum by up to
    2.7 (random) / 0.20 (closed loop) and dropped its flags."""
    if source == 'random':
        problems = _random_problems(monkeypatch)
    else:
        problems = _priority_problems(monkeypatch, source == 'closed_loop_faults')
    g, conv = _converged_gaps(problems)
    ynorm = np.array([1.0 + np.abs(prob[1] * prob[2]).max() for prob in problems])
    rel = g[:, :2] / ynorm[:, None]  # signed: > 0 the kernel above the optimum
    print(f'{source}: {conv.sum()} of {conv.size} converged; relative gaps (joints rows,'
          f' vehicle rows) min {rel.min(axis=0)} max {rel.max(axis=0)}')
    assert conv.sum() >= 0.9 * conv.size  # the solve is exercised, not flagged away
    assert np.all(np.abs(g[conv, 0]) <= 1e-5 * ynorm[conv]), np.abs(g[conv, 0]).max()
    assert np.all(g[conv, 1] <= 1e-4 * ynorm[conv]), g[conv, 1].max()
