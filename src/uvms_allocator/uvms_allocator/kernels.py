"""Compiled (numba) kernels of one allocation step: the same math as ``allocation``.

:mod:`uvms_allocator.allocation` holds the readable reference functions (tested against
closed forms and SciPy); these kernels fuse them so that one control step makes two
compiled calls instead of about a hundred small numpy ones (docs/allocator.md,
"Performance"). ``test/allocator/test_allocator_kernels.py`` checks that a closed loop
on the kernels reproduces the reference path to rounding.

- :func:`weighted_terms`: ``dH/dF`` (Eq. 19), the fault-only candidate step, ``hbar``
  (Eq. 20 with the rule along that step), ``Gamma`` (Eq. 22) and the selectively damped
  ``eta+_WF`` with its eigen-decomposition (condition, lost directions).
- :func:`derivative_point`, :func:`law_rhs`: the third-order law's vector algebra
  around the second model call (the directional differences for ``etadot`` and
  ``lambda_ddot``).
- :func:`priority_qp`: the box-constrained priority least squares of
  ``Allocator._allocate_box``, solved by :func:`box_lsq_kernel` (primal active set,
  Nocedal & Wright Alg. 16.3) warm-started from the previous step's active set.

``cache=True``: compiled once per install into numba's cache (a few seconds), loaded in
well under a second afterwards; ``Allocator`` calls :func:`warm_up` at construction.
No ROS here. Units as in :mod:`uvms_allocator.allocation`.
"""

from __future__ import annotations

from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

_jit = numba.njit(cache=True, nogil=True)

# Same margin as allocation._LIMIT_MARGIN (kept literal: a compiled global is a constant).
_LIMIT_MARGIN = 1e-6


@_jit
def weighted_terms(eta: FloatArray, scale: FloatArray, psi: FloatArray, r: FloatArray,
                   F: FloatArray, lo: FloatArray, hi: FloatArray, c: FloatArray,
                   tolerance: float) -> Any:
    """Return ``(hbar, winv, cond, d, V)`` of one step (Eqs. 19, 20, 22).

    The fused form of ``saturation_gradient``, ``least_change_step``,
    ``saturation_weights``, ``fault_saturation_matrix`` and ``weighted_pinv`` of
    :mod:`uvms_allocator.allocation` (see there for the math and the decisions).

    Parameters
    ----------
    eta : (n, p) ``B M^-1 E`` (Eq. 13).
    scale : (n,) row scaling (1 / norm of each healthy row, > 0).
    psi : (p,) fault matrix diagonal (Eq. 15).
    r : (n,) the law's right-hand side (rad/s^3, m/s^3).
    F : (p,) current efforts (N, N m), inside ``[lo, hi]``.
    lo, hi : (p,) limits.
    c : (p,) ``C_i`` of Eq. 18.
    tolerance : relative eigenvalue threshold of the damping.

    Returns
    -------
    hbar : (p,) saturation weights (Eq. 20).
    winv : (p, n) ``Gamma eta^T (eta Gamma eta^T)^+_damped`` (Eq. 22).
    cond : float, condition of ``S eta Gamma eta^T S`` (inf if singular).
    d, V : its eigenvalues (ascending) and eigenvectors (columns).
    """
    n, p = eta.shape
    # dH/dF of the corrected Eq. 18 (Eq. 19), finite at the limits.
    grad = np.zeros(p)
    for i in range(p):
        rng = hi[i] - lo[i]
        if rng > 0.0:
            margin = _LIMIT_MARGIN * rng
            Fc = min(max(F[i], lo[i] + margin), hi[i] - margin)
            den = c[i] * (hi[i] - Fc) ** 2 * (Fc - lo[i]) ** 2
            grad[i] = rng * rng * (2.0 * Fc - hi[i] - lo[i]) / den
    se = np.empty((n, p))
    for j in range(n):
        for i in range(p):
            se[j, i] = eta[j, i] * scale[j]
    # Fault-only least-change step psi eta^T (eta psi eta^T)^-1 r (signs only).
    A = (se * psi) @ se.T
    tr = 0.0
    for j in range(n):
        tr += A[j, j]
    for j in range(n):
        A[j, j] += 1e-12 * tr + 1e-300
    cand = psi * (se.T @ np.linalg.solve(A, scale * r))
    # Eq. 20 with the approaching/departing rule along the candidate step; Eq. 22.
    hbar = 1.0 + np.abs(grad)
    for i in range(p):
        if grad[i] * cand[i] < 0.0:
            hbar[i] = 1.0
    gamma = psi / hbar
    # Selectively damped weighted pseudoinverse (allocation.weighted_pinv).
    A = (se * gamma) @ se.T
    d, V = np.linalg.eigh(A)
    dmax = d[n - 1] if d[n - 1] > 0.0 else 0.0
    eps = tolerance * dmax if dmax > 0.0 else 1.0
    inv = np.empty(n)
    for j in range(n):
        dp = max(d[j], 0.0)
        inv[j] = 1.0 / max(dp, eps) if dp >= eps else dp / (eps * eps)
    Ainv = (V * inv) @ V.T
    mat = (np.expand_dims(gamma, 1) * se.T) @ Ainv
    for i in range(p):
        for j in range(n):
            mat[i, j] *= scale[j]
    cond = dmax / d[0] if d[0] > 0.0 and dmax > 0.0 else np.inf
    return hbar, mat, cond, d, V


@_jit
def box_lsq_kernel(Q: FloatArray, g: FloatArray, lo: FloatArray, hi: FloatArray,
                   x0: FloatArray, state: NDArray[np.int8], max_iter: int) -> Any:
    """Minimize ``1/2 x^T Q x - g^T x`` on ``lo <= x <= hi`` (primal active set).

    The compiled ``allocation.box_lsq`` (same iteration: Nocedal & Wright Alg. 16.3),
    with a warm start: ``state`` (p,) marks the bounds active at the previous solution
    (-1 lower, +1 upper, 0 free); those variables start on that bound. Any feasible
    start and working set reach the same unique minimizer (``Q`` SPD); a good one
    needs fewer iterations.

    Returns
    -------
    x : (p,) the minimizer (always feasible).
    iterations : int
    converged : bool
    state : (p,) int8, the final active set (for the next warm start).
    """
    p = g.size
    x = np.minimum(np.maximum(x0, lo), hi)
    fixed = lo >= hi
    at_lo = np.zeros(p, dtype=np.bool_)
    at_hi = np.zeros(p, dtype=np.bool_)
    for i in range(p):
        if fixed[i]:
            continue
        if state[i] < 0:
            x[i] = lo[i]
        elif state[i] > 0:
            x[i] = hi[i]
        at_lo[i] = x[i] <= lo[i]
        at_hi[i] = x[i] >= hi[i] and not at_lo[i]
    active = fixed | at_lo | at_hi
    gmax = 0.0
    for i in range(p):
        gmax = max(gmax, abs(g[i]))
    it = 0
    converged = False
    while it < max_iter:
        it += 1
        nf = 0
        for i in range(p):
            if not active[i]:
                nf += 1
        if nf > 0:
            idx = np.empty(nf, dtype=np.int64)
            k = 0
            for i in range(p):
                if not active[i]:
                    idx[k] = i
                    k += 1
            Qf = np.empty((nf, nf))
            rhs = np.empty(nf)
            for a in range(nf):
                ia = idx[a]
                s = g[ia]
                for j in range(p):
                    if active[j]:
                        s -= Q[ia, j] * x[j]
                rhs[a] = s
                for b in range(nf):
                    Qf[a, b] = Q[ia, idx[b]]
            xf = np.linalg.solve(Qf, rhs)
            alpha = 1.0
            blocking = -1
            step = np.empty(nf)
            for a in range(nf):
                ia = idx[a]
                st = xf[a] - x[ia]
                step[a] = st
                if st > 0.0 and x[ia] + st > hi[ia]:
                    al = (hi[ia] - x[ia]) / st
                elif st < 0.0 and x[ia] + st < lo[ia]:
                    al = (lo[ia] - x[ia]) / st
                else:
                    continue
                if al < alpha:
                    alpha = al
                    blocking = a
            for a in range(nf):
                ia = idx[a]
                x[ia] = min(max(x[ia] + alpha * step[a], lo[ia]), hi[ia])
            if blocking >= 0:
                ib = idx[blocking]
                active[ib] = True
                at_hi[ib] = step[blocking] > 0.0
                at_lo[ib] = step[blocking] < 0.0
                continue
        # Stationary on the free set: multipliers of the active bounds.
        grad = Q @ x - g
        jmin = -1
        mmin = np.inf
        for i in range(p):
            if fixed[i]:
                continue
            if at_lo[i]:
                m = grad[i]
            elif at_hi[i]:
                m = -grad[i]
            else:
                continue
            if m < mmin:
                mmin = m
                jmin = i
        if jmin < 0 or mmin >= -1e-12 * (1.0 + gmax):
            converged = True
            break
        active[jmin] = False
        at_lo[jmin] = False
        at_hi[jmin] = False
    out = np.zeros(p, dtype=np.int8)
    for i in range(p):
        if at_lo[i] and not fixed[i]:
            out[i] = -1
        elif at_hi[i] and not fixed[i]:
            out[i] = 1
    return x, it, converged, out


@_jit
def priority_qp(eta: FloatArray, E: FloatArray, scale: FloatArray, scale_E: FloatArray,
                attitude: NDArray[np.bool_], P: FloatArray, b: FloatArray, tau: FloatArray,
                F0: FloatArray, hbar: FloatArray, half_range: FloatArray, mu: float,
                lo: FloatArray, hi: FloatArray, state: NDArray[np.int8],
                max_iter: int) -> Any:
    """Solve the priority allocation of ``Allocator._allocate_box`` (docs/allocator.md).

    ``min ||P (A F - y)||^2 + mu c sum hbar_i ((F_i - F0_i) / r_i)^2`` on the box, rows
    ``attitude`` (vehicle) in acceleration space (``eta F = b``), the others in
    generalized-force space (``E F = tau``), each row scaled by 1/norm of its healthy
    row, ``r_i`` = ``half_range``. Returns :func:`box_lsq_kernel`'s tuple.
    """
    n, p = eta.shape
    A0 = np.empty((n, p))
    y0 = np.empty(n)
    for j in range(n):
        if attitude[j]:
            for i in range(p):
                A0[j, i] = eta[j, i] * scale[j]
            y0[j] = b[j] * scale[j]
        else:
            for i in range(p):
                A0[j, i] = E[j, i] * scale_E[j]
            y0[j] = tau[j] * scale_E[j]
    A = A0 * np.expand_dims(P, 1)
    Q = A.T @ A
    # Scale of the regularization: the unit-weight effect of each actuator over its
    # half range (mean over actuators), so mu is relative to the task rows.
    csum = 0.0
    for i in range(p):
        col = 0.0
        for j in range(n):
            col += A0[j, i] * A0[j, i]
        csum += col * half_range[i] * half_range[i]
    cr = csum / p
    reg = mu * cr * hbar / (half_range * half_range)
    for i in range(p):
        Q[i, i] += reg[i]
    g = A.T @ (P * y0) + reg * F0
    F_free = np.linalg.solve(Q, g)
    return box_lsq_kernel(Q, g, lo, hi, F_free, state, max_iter)


@_jit
def derivative_point(eta: FloatArray, lam: FloatArray, M: FloatArray, bias: FloatArray,
                     E: FloatArray, B: FloatArray, F: FloatArray, q: FloatArray,
                     w: FloatArray, h: float) -> Any:
    """Return ``(qd, qdd, q_h, w_h)``: rates, model acceleration and the difference point.

    ``qd = B w`` (Eq. 11), ``qdd = eta F + lambda_dot`` (Eq. 13, with the thrust being
    applied), ``wdot = M^-1 (E F - xi)`` and the point ``(q + h qd, w + h wdot)`` of the
    directional differences that give ``etadot`` and ``lambda_ddot``.
    """
    qd = B @ w
    qdd = eta @ F + lam
    wdot = np.linalg.solve(M, E @ F - bias)
    return qd, qdd, q + h * qd, w + h * wdot


@_jit
def law_rhs(eta: FloatArray, lam: FloatArray, eta_h: FloatArray, lam_h: FloatArray,
            h: float, F: FloatArray, q: FloatArray, qd: FloatArray, qdd: FloatArray,
            q_d: FloatArray, qd_d: FloatArray, qdd_d: FloatArray, qddd_d: FloatArray,
            angles: NDArray[np.bool_], K1: FloatArray, K2: FloatArray, K3: FloatArray,
            e_max: FloatArray, v_max: FloatArray) -> FloatArray:
    """Return ``r = qddd_d + K1 e'' + K2 sat(e' + K3/K2 sat(e)) - (etadot F + lambda_ddot)``.

    The third-order law (NOTES.md item 3) with the nested saturation of the error terms
    (docs/allocator.md), ``etadot = (eta_h - eta) / h``, ``lambda_ddot = (lam_h - lam) / h``,
    angle errors wrapped to ``[-pi, pi)``.
    """
    eta_dot = (eta_h - eta) / h
    lam_dd = (lam_h - lam) / h
    e = q_d - q
    for j in range(e.size):
        if angles[j]:
            e[j] = (e[j] + np.pi) % (2.0 * np.pi) - np.pi
    e_sat = np.minimum(np.maximum(e, -e_max), e_max)
    s = qd_d - qd + (K3 / K2) * e_sat
    s = np.minimum(np.maximum(s, -v_max), v_max)
    v = qddd_d + K1 * (qdd_d - qdd) + K2 * s
    return v - eta_dot @ F - lam_dd


@_jit
def quintic_eval(c: FloatArray, s: float) -> Any:
    """Return ``(q, qd, qdd, qddd)`` of the quintic segment ``c`` (6, n) at ``s`` (s).

    The Horner forms of ``trajectory.PlanSampler.sample`` (same operations, one call).
    """
    q = c[0] + s * (c[1] + s * (c[2] + s * (c[3] + s * (c[4] + s * c[5]))))
    qd = c[1] + s * (2.0 * c[2] + s * (3.0 * c[3] + s * (4.0 * c[4] + s * 5.0 * c[5])))
    qdd = 2.0 * c[2] + s * (6.0 * c[3] + s * (12.0 * c[4] + s * 20.0 * c[5]))
    qddd = 6.0 * c[3] + s * (24.0 * c[4] + s * 60.0 * c[5])
    return q, qd, qdd, qddd


def warm_up(n: int = 9, p: int = 11) -> None:
    """Call every kernel once (numba compiles them or loads them from its cache)."""
    rng = np.random.default_rng(0)
    eta = rng.standard_normal((n, p))
    ones_n, ones_p = np.ones(n), np.ones(p)
    lo, hi = -ones_p, ones_p.copy()
    weighted_terms(eta, ones_n, ones_p, ones_n, np.zeros(p), lo, hi, ones_p, 1e-6)
    E = np.zeros((n, p))
    E[:, :] = eta
    att = np.zeros(n, dtype=np.bool_)
    att[:min(6, n)] = True
    priority_qp(eta, E, ones_n, ones_n, att, ones_n, ones_n, ones_n, np.zeros(p), ones_p,
                ones_p, 1e-6, lo, hi, np.zeros(p, dtype=np.int8), 60)
    quintic_eval(np.ones((6, n)), 0.5)
    eye = np.eye(n)
    z = np.zeros(n)
    derivative_point(eta, z, eye, z, E, eye, np.zeros(p), z, z, 1e-3)
    law_rhs(eta, z, eta, z, 1e-3, np.zeros(p), z, z, z, z, z, z, z, att, ones_n, ones_n,
            ones_n, ones_n, ones_n)
