"""The compiled step (uvms_allocator.kernels) reproduces the numpy reference path.

The reference is the readable path of ``uvms_allocator.allocation`` that the other
allocator tests check against closed forms and SciPy (``Allocator._use_kernels = False``).
"""

import allocator_support as s
import numpy as np
import pytest

from uvms_allocator import Allocator, AllocatorConfig, kernels
from uvms_allocator.allocation import (
    box_lsq,
    fault_saturation_matrix,
    least_change_step,
    saturation_gradient,
    saturation_weights,
    weighted_pinv,
)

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
        eta = MODEL.eta(q)
        scale = 1.0 / np.linalg.norm(MODEL.eta(np.zeros(N)), axis=1)
        eff = np.ones(P)
        if trial % 3 == 1:
            eff[rng.integers(0, P)] = 0.0
        if trial % 3 == 2:
            eff[rng.integers(0, P, 2)] = rng.uniform(0.0, 1.0, 2)
        lo, hi = lo0 * eff, hi0 * eff
        psi = (eff > 0.0).astype(float)
        F = np.clip(rng.uniform(-1.0, 1.0, P) * hi0, lo, hi)  # some on their limits
        F[psi == 0.0] = 0.0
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


def test_quintic_eval_matches_numpy_horner():
    rng = np.random.default_rng(3)
    for _ in range(20):
        c = rng.normal(size=(6, N))
        t = float(rng.uniform(0.0, 0.5))
        want = (c[0] + t * (c[1] + t * (c[2] + t * (c[3] + t * (c[4] + t * c[5])))),
                c[1] + t * (2 * c[2] + t * (3 * c[3] + t * (4 * c[4] + t * 5 * c[5]))),
                2 * c[2] + t * (6 * c[3] + t * (12 * c[4] + t * 20 * c[5])),
                6 * c[3] + t * (24 * c[4] + t * 60 * c[5]))
        # against the definition: polyval of the coefficients and of their derivatives
        poly = np.polynomial.polynomial
        for k, got in enumerate(kernels.quintic_eval(c, t)):
            assert np.allclose(got, want[k], rtol=1e-12, atol=1e-12)
            ref = poly.polyval(t, poly.polyder(c, k, axis=0)) if k else poly.polyval(t, c)
            assert np.allclose(got, ref, rtol=1e-10, atol=1e-10)


def test_box_lsq_kernel_matches_reference_cold_and_warm():
    """Same minimizer from the reference's start and from any warm-start active set."""
    rng = np.random.default_rng(2)
    for _ in range(60):
        A = rng.normal(size=(P + 3, P))
        Q = A.T @ A + 0.1 * np.eye(P)  # well conditioned: the minimizer is sharp
        g = rng.normal(0.0, 3.0, P)
        lo, hi = -np.ones(P), np.ones(P)
        lo[0] = hi[0] = 0.0  # a fixed (failed) variable
        x0 = np.linalg.solve(Q, g)
        ref = box_lsq(Q, g, lo, hi, x0)
        x, _, conv, state = kernels.box_lsq_kernel(Q, g, lo, hi, x0,
                                                  np.zeros(P, dtype=np.int8), 60)
        assert ref.converged and conv
        assert np.max(np.abs(x - ref.x)) < 1e-9
        assert np.all(state[(x > lo) & (x < hi)] == 0)
        warm = rng.integers(-1, 2, P).astype(np.int8)
        xw, _, convw, _ = kernels.box_lsq_kernel(Q, g, lo, hi, x0, warm, 60)
        assert convw and np.max(np.abs(xw - ref.x)) < 1e-8


def _compare_loop(plan, events, allocation='weighted', steps=300):
    """Closed loop driven by the reference; the compiled allocator sees the same state.

    Before each step the compiled allocator takes the reference's integrated thrust, so
    each step is compared on identical inputs (a chaotic divergence of two closed loops
    would otherwise measure the plant, not the allocator).
    """
    cfg = AllocatorConfig(allocation=allocation)
    fast, ref = Allocator(MODEL, cfg), Allocator(MODEL, cfg)
    ref._use_kernels = False
    assert fast._use_kernels
    for a in (fast, ref):
        a.set_trajectory(0.0, *plan)
    T = cfg.period
    q, w = Q0.copy(), np.zeros(N)
    modes = set()
    worst = {'command': 0.0, 'acceleration': 0.0}
    for k in range(steps):
        for a in (fast, ref):
            if k in events:
                events[k](a)
        F_prev = None if ref._F is None else ref._F.copy()
        fast._F = None if F_prev is None else F_prev.copy()
        of, orf = fast.step(k * T, q, w), ref.step(k * T, q, w)
        st_f, st_r = of.status, orf.status
        assert st_f.mode == st_r.mode, k
        assert st_f.saturated == st_r.saturated and st_f.lost_directions == st_r.lost_directions
        assert st_f.hbar is not None and st_r.hbar is not None
        assert _rel(st_f.hbar, st_r.hbar) < RTOL
        if np.isfinite(st_r.cond):
            assert st_f.cond == pytest.approx(st_r.cond, rel=RTOL)
        else:
            assert not np.isfinite(st_f.cond)
        eta = MODEL.control_terms(q, w).eta
        rng_ = np.max(MODEL.actuator_max - MODEL.actuator_min)
        dc = float(np.max(np.abs(of.command - orf.command))) / rng_
        da = _rel(eta @ of.command, eta @ orf.command)
        worst['command'] = max(worst['command'], dc)
        worst['acceleration'] = max(worst['acceleration'], da)
        modes.add(st_r.mode)
        if st_r.mode in ('weighted', 'baseline'):
            assert dc < RTOL, k
            if F_prev is not None:
                # The step itself (T Fdot, Eq. 23) to rounding: the law, not only the
                # (much larger) integrated thrust.
                dF = np.abs(orf.command - F_prev)
                live = dF > 1e-9 * rng_
                if np.any(live):
                    assert _rel((of.command - F_prev)[live], (orf.command - F_prev)[live]) \
                        < RTOL, k
        else:
            # Priority mode: the QP's Hessian has cond ~1e12 (a near-null combination of
            # the vertical thrusters is held only by the 1e-6 regularization), so rounding
            # moves the command along that combination by up to ~1e-5 of the range; what
            # the command does (its accelerations) agrees to rounding.
            assert dc < 1e-4, k
            assert da < 1e-8, k
        q, w = MODEL.rk4_steps(q, w, orf.command, T / 2, 2)
    return modes, worst


def _fault_events():
    return {120: lambda a: a.report_fault('thruster_1', 0.0),
            180: lambda a: a.report_fault('joint_2', 0.5),
            240: lambda a: a.report_fault('thruster_5', 0.0)}


@pytest.mark.parametrize('allocation', ['weighted', 'baseline'])
def test_compiled_step_reproduces_reference_inside_limits(allocation):
    amp = np.array([0.5, 0.3, 0.2, 0, 0, 0.2, 0.1, -0.1, 0.1])
    plan = s.smooth_joint_plan(Q0, 20.0, amp, 20.0)
    modes, _ = _compare_loop(plan, _fault_events(), allocation)
    assert modes == {allocation}


def test_compiled_step_reproduces_reference_saturated_and_faulted():
    plan = s.clik_square(MODEL, Q0, 5.0, 4.0, dt=0.005, every=4)[:4]
    modes, worst = _compare_loop(plan, _fault_events())
    assert modes == {'weighted', 'priority'}
    assert worst['acceleration'] < 1e-8
