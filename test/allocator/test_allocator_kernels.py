"""The compiled equations (uvms_allocator.kernels) against their numpy references.

The references (``allocation_reference.py``, the implementation before the kernels) are
themselves checked against closed forms and SciPy in ``test_allocator_core.py``; the
actuator kernels are checked against the plant's own kernel (``uvms_model``).
"""

from allocation_reference import (
    box_lsq,
    fault_saturation_matrix,
    least_change_step,
    saturation_gradient,
    saturation_weights,
    weighted_pinv,
)
import allocator_support as s
import numpy as np
import pytest

from uvms_allocator import kernels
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

