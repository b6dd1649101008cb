"""Compiled (numba) math of one control step: the one implementation of each equation.

Each paper equation is one function tagged with its number; ``test/allocator`` holds
readable numpy references of them (``allocation_reference.py``) and checks these
kernels against the references, closed forms and SciPy.

- :func:`saturation_gradient` (Eq. 19), :func:`saturation_weights` (Eq. 20),
  :func:`weighted_pinv` (Eq. 22, selectively damped), :func:`weighted_terms` (the three
  fused with the candidate step of the approaching/departing rule).
- :func:`box_lsq_kernel`: box-constrained least squares with equality constraints
  (primal active set, Nocedal & Wright Alg. 16.3 on the null space of the equalities).
- :func:`lexicographic_lsq`: strict-priority allocation, one box LSQ per level, each
  level's optimum kept as an equality for the next (``docs/allocator.md``).
- :func:`derivative_point`, :func:`law_rhs`: the third-order law (NOTES.md item 3,
  Eqs. 13, 17, 22) around the second model call, with integral action.
- :func:`actuator_inverse`: the plant's actuator models (``uvms_model.actuators``:
  first-order lag; Yoerger, Cooke & Slotine 1990; their period prediction
  ``actuator_advance``, re-exported here) inverted over a period.
- :func:`plan_sample`: the plan's quintic Hermite segments (``uvms_model.hermite``).
- :func:`control_step`: the whole compiled step of ``Allocator`` (issue 17: one call per
  period): :func:`law_target` (the model's Eq. 13 terms from
  ``uvms_model.kernels.evaluate`` on ``UvmsModel.kernel_arrays()``, twice),
  :func:`allocate` (:func:`weighted_terms`, the baseline or
  :func:`priority_allocation`), the actuator inversion, :func:`saturated_mask`.

``cache=True``: compiled once per install into numba's cache, loaded in well under a
second afterwards; ``Allocator`` calls :func:`warm_up` at construction
(``uvms_allocator.warmup`` warms the model-typed step too). No ROS here.
Units: thrust N, joint torque N m; ``eta`` maps efforts to generalized accelerations
(m/s^2, rad/s^2 per N or N m).
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from uvms_model import kernels as mk
from uvms_model.actuators import (  # the plant's actuator models (re-exported here)
    actuator_advance,
    ACTUATOR_FIRST_ORDER,
    ACTUATOR_IDEAL,
    actuator_output,
    ACTUATOR_YOERGER,  # noqa: F401 - re-exported
    yoerger_rk4,
    yoerger_rk4_slope,
)
from uvms_model.angles import wrap_angle_jit
from uvms_model.hermite import quintic_eval_jit as quintic_eval  # (re-exported)

FloatArray = NDArray[np.float64]

_jit = numba.njit(cache=True, nogil=True)

# Inside the open range, H' is evaluated at least this fraction of the range away from a
# limit: finite weights (a command on its limit gets 1/hbar ~ 1e-10, not 0/0).
LIMIT_MARGIN = 1e-6
# Allocation modes of :func:`control_step` (``AllocatorStatus.mode``: MODE_NAMES).
MODE_WEIGHTED, MODE_PRIORITY, MODE_BASELINE = 0, 1, 2
# Under a strict priority that a lost wrench direction alone calls for (beyond
# redundancy), the command is the lead of the smooth rate, not the one-period inverse,
# while every effort is inside its range by this fraction (docs/allocator.md
# "Command quality", beyond redundancy).
LOST_DIRECTION_LEAD_MARGIN = 0.1
MODE_NAMES = ('weighted', 'priority', 'baseline')
# det / trace^3 of the working actuators' heave-roll-pitch Gram (rows scaled by their
# healthy norms) below this: rank below 3 (attitude_uncontrolled)
ATTITUDE_RANK_TOLERANCE = 1e-6
# ... and their rows weigh this much more than the position's there: the restoring moment
# alone let the one vertical thruster left tilt the vehicle 9-10 deg for depth (weight 1);
# 3: tilt <= 3.7 deg, end effector 4.7-11.8 cm RMS after the fault; 10: 2.2-2.6 deg but
# 18-29 cm (docs/allocator.md "Attitude the thrusters cannot hold")
ATTITUDE_FREE_WEIGHT = 3.0
# Under a lost direction the yaw row weighs this much more than x, y, z in the strict
# priority's vehicle level: the lost direction ties yaw to surge or sway, and a yaw error
# swings the end effector, 3 m ahead, around (1.9 rad with thrusters 2, 4, 5 lost);
# paper_square_beyond_redundancy (twin) 10.6 / 14.4 / 4.6 -> 4.5 / 7.0 / 1.9 cm RMS after
# the fault (docs/allocator.md "Yaw first where a direction is lost")
LOST_YAW_WEIGHT = 3.0
# Back from the strict priority to the weighted law only with the demand this fraction
# of each range inside the limits (hysteresis, issue 24 item 2).
MODE_MARGIN = 0.05
# ... and only after this many strict-priority steps in a row (a dwell: at most two mode
# switches in MODE_DWELL + 1 steps; the strict priority of a feasible target is exact).
MODE_DWELL = 50
# Largest time constant (s) of the linear lead a Yoerger command carries (its own time
# constant 1/(2 alpha |Omega|) is unbounded at zero thrust; docs/allocator.md).
LEAD_TIME_CONSTANT_MAX = 0.5


@_jit
def _matvec(A: FloatArray, x: FloatArray) -> FloatArray:
    """Return ``A x`` by loops (no BLAS call for a handful of values; issue 17)."""
    m, k = A.shape
    out = np.empty(m)
    for i in range(m):
        s = 0.0
        for j in range(k):
            s += A[i, j] * x[j]
        out[i] = s
    return out


@_jit
def _gram(se: FloatArray, wgt: FloatArray) -> FloatArray:
    """Return ``(se diag(wgt)) se^T`` by loops (symmetric, n x n)."""
    n, p = se.shape
    A = np.empty((n, n))
    for j in range(n):
        for k in range(j + 1):
            s = 0.0
            for i in range(p):
                s += se[j, i] * wgt[i] * se[k, i]
            A[j, k] = A[k, j] = s
    return A


@_jit
def _spd_solve(A: FloatArray, b: FloatArray) -> FloatArray:
    """Return ``A^-1 b`` for a symmetric positive definite ``A`` (Cholesky; LU if not)."""
    L, ok = _cholesky(A)
    if not ok:
        return np.asarray(np.linalg.solve(A, b), dtype=np.float64)
    x = b.copy()
    _forward_into(L, x)
    _backward_into(L, x)
    return x


@_jit
def saturation_gradient(F: FloatArray, lo: FloatArray, hi: FloatArray,
                        c: FloatArray) -> FloatArray:
    """Return ``dH/dF_i`` (Eq. 19) of the corrected Eq. 18, per actuator.

    ``H(F) = sum (1/C_i) (F_max - F_min)^2 / ((F_max - F_i)(F_i - F_min))`` (NOTES.md
    item 4), ``dH/dF_i = (F_max - F_min)^2 (2 F_i - F_max - F_min) /
    (C_i (F_max - F_i)^2 (F_i - F_min)^2)`` (1/N, 1/(N m)); evaluated at least
    ``LIMIT_MARGIN`` of the range inside the limits; 0 for an empty range (failed).
    """
    p = F.size
    grad = np.zeros(p)
    for i in range(p):
        rng = hi[i] - lo[i]
        if rng > 0.0:
            margin = LIMIT_MARGIN * rng
            Fc = min(max(F[i], lo[i] + margin), hi[i] - margin)
            den = c[i] * (hi[i] - Fc) ** 2 * (Fc - lo[i]) ** 2
            grad[i] = rng * rng * (2.0 * Fc - hi[i] - lo[i]) / den
    return grad


@_jit
def saturation_weights(grad: FloatArray, step: FloatArray) -> FloatArray:
    """Return ``hbar_i`` (Eq. 20): ``1 + |dH/dF_i|`` approaching a limit, 1 departing.

    ``Delta |dH/dF_i|`` is taken along ``step``, the change of effort the law is about
    to make (departing: ``dH/dF_i step_i < 0``), not against the previous step: the
    printed rule deadlocks an actuator frozen at a limit (docs/allocator.md).
    """
    hbar = 1.0 + np.abs(grad)
    for i in range(grad.size):
        if grad[i] * step[i] < 0.0:
            hbar[i] = 1.0
    return hbar


@_jit
def weighted_pinv(eta: FloatArray, gamma: FloatArray, scale: FloatArray,
                  tolerance: float) -> Any:
    """Return ``(eta+_WF, cond, d, V)``: Eq. 22's ``Gamma eta^T (eta Gamma eta^T)^-1``.

    Rows scaled by ``S = diag(scale)`` (unit-free eigenvalues, same exact inverse);
    eigenvalues ``d < eps = tolerance d_max`` of ``S eta Gamma eta^T S`` are damped
    (``1/d -> d / eps^2``, selectively damped least squares, Maciejewski & Klein 1988):
    continuous, bounded by ``1/eps``, zero for a lost direction. ``cond`` is
    ``d_max / d_min`` (inf if singular); ``d`` ascending, ``V`` the eigenvectors where
    an eigenvalue is damped, else zeros (none is needed: with no eigenvalue below
    ``eps`` the inverse is the exact one, by a solve instead of the eigenvectors; the
    same to rounding, issue 17: the Cholesky solve instead of the eigenvectors).
    """
    n, p = eta.shape
    se = np.empty((n, p))
    for j in range(n):
        for i in range(p):
            se[j, i] = eta[j, i] * scale[j]
    A = (se * gamma) @ se.T  # BLAS, as the reference: the rank decisions at a singular A
    d = np.linalg.eigvalsh(A)
    dmax = d[n - 1] if d[n - 1] > 0.0 else 0.0
    eps = tolerance * dmax if dmax > 0.0 else 1.0
    cond = dmax / d[0] if d[0] > 0.0 and dmax > 0.0 else np.inf
    if d[0] >= eps:  # nothing damped: Gamma (S eta)^T A^-1 S, A^-1 (S eta) by Cholesky
        L, ok = _cholesky(A)
        if ok:
            mat = np.empty((p, n))
            col = np.empty(n)
            for i in range(p):
                for j in range(n):
                    col[j] = se[j, i]
                _forward_into(L, col)
                _backward_into(L, col)
                for j in range(n):
                    mat[i, j] = gamma[i] * col[j] * scale[j]
            return mat, cond, d, np.zeros((n, n))
    d, V = np.linalg.eigh(A)  # a damped direction: the eigenvectors (and cond from them)
    V = np.ascontiguousarray(V)
    dmax = d[n - 1] if d[n - 1] > 0.0 else 0.0
    eps = tolerance * dmax if dmax > 0.0 else 1.0
    cond = dmax / d[0] if d[0] > 0.0 and dmax > 0.0 else np.inf
    inv = np.empty(n)
    for j in range(n):
        dp = max(d[j], 0.0)
        inv[j] = 1.0 / max(dp, eps) if dp >= eps else dp / (eps * eps)
    Ainv = (V * inv) @ V.T
    mat = (np.expand_dims(gamma, 1) * se.T) @ Ainv
    for i in range(p):
        for j in range(n):
            mat[i, j] *= scale[j]
    return mat, cond, d, V


@_jit
def weighted_terms(eta: FloatArray, scale: FloatArray, psi: FloatArray, r: FloatArray,
                   F: FloatArray, lo: FloatArray, hi: FloatArray, c: FloatArray,
                   tolerance: float) -> Any:
    """Return ``(hbar, eta+_WF, cond, d, V)`` of one step (Eqs. 19, 20, 22).

    The candidate step of Eq. 20's rule is the fault-only least-change step
    ``psi eta^T (eta psi eta^T)^-1 r`` (lightly regularized: 1e-12 of the trace).
    ``eta`` here has the efficiency in its columns (``eta diag(e)``).
    """
    n, p = eta.shape
    grad = saturation_gradient(F, lo, hi, c)
    se = np.empty((n, p))
    for j in range(n):
        for i in range(p):
            se[j, i] = eta[j, i] * scale[j]
    A = _gram(se, psi)
    tr = 0.0
    for j in range(n):
        tr += A[j, j]
    for j in range(n):
        A[j, j] += 1e-12 * tr + 1e-300
    cand = psi * _matvec(se.T, _spd_solve(A, scale * r))
    hbar = saturation_weights(grad, cand)
    mat, cond, d, V = weighted_pinv(eta, psi / hbar, scale, tolerance)
    return hbar, mat, cond, d, V


@_jit
def _box_start(Q: FloatArray, g: FloatArray, lo: FloatArray, hi: FloatArray,
               x0: FloatArray) -> Any:
    """Return the clipped start ``x``, ``fixed``, ``at_lo``, ``at_hi`` and ``gscale``."""
    p = g.size
    x = np.minimum(np.maximum(x0, lo), hi)
    fixed = lo >= hi
    at_lo = np.zeros(p, dtype=np.bool_)
    at_hi = np.zeros(p, dtype=np.bool_)
    for i in range(p):
        if not fixed[i]:
            at_lo[i] = x[i] <= lo[i]
            at_hi[i] = x[i] >= hi[i] and not at_lo[i]
    gscale = 1.0 + _max_abs(g) + _max_abs(_matvec(Q, x))
    return x, fixed, at_lo, at_hi, gscale


@_jit
def _dot(a: FloatArray, b: FloatArray) -> float:
    """Return ``a . b`` of two 1-D arrays (a loop: no BLAS call for a handful of values)."""
    s = 0.0
    for i in range(a.size):
        s += a[i] * b[i]
    return s


@_jit
def _max_abs(a: FloatArray) -> float:
    """``np.max(np.abs(a))`` of a non-empty 1-D array without the temporary (NaN: NaN)."""
    m = abs(a[0])
    for i in range(1, a.size):
        v = abs(a[i])
        if v > m or v != v:
            m = v
        if m != m:
            return m
    return m


@_jit
def _gradient(Q: FloatArray, g: FloatArray, x: FloatArray, C: FloatArray,
              lam: FloatArray, out: FloatArray) -> FloatArray:
    """Return ``out = Q x - g + C^T lambda`` (the gradient; with ``lambda``: the multipliers)."""
    for i in range(g.size):
        out[i] = _dot(Q[i], x) - g[i]
    for j in range(lam.size):
        for i in range(g.size):
            out[i] += C[j, i] * lam[j]
    return out


@_jit
def _forward_into(L: FloatArray, b: FloatArray) -> None:
    """Overwrite ``b`` with ``L^-1 b`` (``L`` lower triangular)."""
    for i in range(L.shape[0]):
        s = b[i]
        for k in range(i):
            s -= L[i, k] * b[k]
        b[i] = s / L[i, i]


@_jit
def _backward_into(L: FloatArray, b: FloatArray) -> None:
    """Overwrite ``b`` with ``L^-T b`` (``L`` lower triangular)."""
    n = L.shape[0]
    for i in range(n - 1, -1, -1):
        s = b[i]
        for k in range(i + 1, n):
            s -= L[k, i] * b[k]
        b[i] = s / L[i, i]


@_jit
def _cholesky(A: FloatArray) -> Any:
    """Return ``(L, ok)``, ``A = L L^T`` (``ok`` False at a pivot <= 0: not positive definite)."""
    n = A.shape[0]
    L = np.zeros((n, n))
    for j in range(n):
        s = A[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not s > 0.0:
            return L, False
        L[j, j] = math.sqrt(s)
        for i in range(j + 1, n):
            t = A[i, j]
            for k in range(j):
                t -= L[i, k] * L[j, k]
            L[i, j] = t / L[j, j]
    return L, True


@_jit
def _psd_solve(S: FloatArray, b: FloatArray) -> Any:
    """Return ``(x, rank)``: a solution of the consistent ``S x = b``, ``S`` positive semidefinite.

    Cholesky with diagonal pivoting; pivots below ``1e-13`` of the largest diagonal end
    the factor (their unknowns 0: a rank-deficient ``S``).
    """
    m = S.shape[0]
    A = S.copy()
    perm = np.arange(m)
    x = np.zeros(m)
    dmax = S[0, 0] if m > 0 else 0.0
    for j in range(1, m):
        if S[j, j] > dmax or S[j, j] != S[j, j]:
            dmax = S[j, j]
        if dmax != dmax:
            break
    tol = 1e-13 * max(dmax, 0.0) if m > 0 else 0.0
    r = 0
    for j in range(m):
        piv = j
        for i in range(j + 1, m):
            if A[i, i] > A[piv, piv]:
                piv = i
        if not A[piv, piv] > tol:
            break
        if piv != j:  # symmetric swap of row/column j and piv
            for k in range(m):
                A[j, k], A[piv, k] = A[piv, k], A[j, k]
            for k in range(m):
                A[k, j], A[k, piv] = A[k, piv], A[k, j]
            perm[j], perm[piv] = perm[piv], perm[j]
        A[j, j] = math.sqrt(A[j, j])
        for i in range(j + 1, m):
            A[i, j] /= A[j, j]
        for i in range(j + 1, m):  # the whole trailing block (both halves: later swaps)
            for k in range(j + 1, m):
                A[i, k] -= A[i, j] * A[k, j]
        r += 1
    y = np.empty(r)
    for i in range(r):
        y[i] = b[perm[i]]
    Lr = A[:r, :r]
    _forward_into(Lr, y)
    _backward_into(Lr, y)
    for i in range(r):
        x[perm[i]] = y[i]
    return x, r


@_jit
def _range_space_solve(L: FloatArray, W: FloatArray, a: FloatArray, c: FloatArray) -> Any:
    """Return ``(s, lambda, rank)`` of ``[L L^T W^T L^T; L W 0] [s; lambda] = [a; c]``.

    I.e. ``Q s + C^T lambda = a``, ``C s = c`` with ``Q = L L^T``, ``W = L^-1 C^T`` (rows
    ``j``: column ``j``): ``W^T W lambda = W^T L^-1 a - c`` (:func:`_psd_solve`), ``s =
    L^-T (L^-1 a - W lambda)``; ``rank`` of ``W^T W``.
    """
    m, nf = W.shape
    u = a.copy()
    _forward_into(L, u)
    lam = np.zeros(m)
    rank = 0
    if m > 0:
        S = np.empty((m, m))
        rhs = np.empty(m)
        for j in range(m):
            rhs[j] = _dot(W[j], u) - c[j]
            for k in range(j + 1):
                S[j, k] = S[k, j] = _dot(W[j], W[k])
        lam, rank = _psd_solve(S, rhs)
    for j in range(m):
        for i in range(nf):
            u[i] -= W[j, i] * lam[j]
    _backward_into(L, u)
    return u, lam, rank


@_jit
def _free_kkt_step(Q: FloatArray, C: FloatArray, grad: FloatArray,
                   idx: NDArray[np.int64]) -> Any:
    """Return ``(step, lambda, ok)`` of the equality-constrained step on the free set ``idx``.

    ``[Q_ff C_f^T; C_f 0] [step; lambda] = [-grad_f; 0]`` by the range space
    (:func:`_range_space_solve`: ``Q_ff = L L^T``, positive definite as the levels are
    regularized) and one step of iterative refinement (the residual of the whole KKT
    system; ``Q_ff`` may be ill-conditioned). Dependent rows of ``C`` are harmless
    (``step`` and ``C^T lambda`` are unique); ``step`` is exactly 0 when ``C_f`` leaves
    no freedom (rank ``nf``). ``ok`` False if ``Q_ff`` is not numerically positive
    definite.
    """
    nf = idx.size
    m = C.shape[0]
    Qf = np.empty((nf, nf))
    Cf = np.empty((m, nf))
    a = np.empty(nf)
    for i in range(nf):
        a[i] = -grad[idx[i]]
        for k in range(nf):
            Qf[i, k] = Q[idx[i], idx[k]]
        for j in range(m):
            Cf[j, i] = C[j, idx[i]]
    L, ok = _cholesky(Qf)
    if not ok:
        return a, np.zeros(m), False
    W = Cf.copy()
    for j in range(m):
        _forward_into(L, W[j])
    step, lam, rank = _range_space_solve(L, W, a, np.zeros(m))
    if rank >= nf:
        return np.zeros(nf), lam, True
    ra = a.copy()  # residual of the KKT system, solved once more (refinement)
    rc = np.empty(m)
    for i in range(nf):
        ra[i] -= _dot(Qf[i], step)
        for j in range(m):
            ra[i] -= Cf[j, i] * lam[j]
    for j in range(m):
        rc[j] = -_dot(Cf[j], step)
    ds, dl, _ = _range_space_solve(L, W, ra, rc)
    return step + ds, lam + dl, True


@_jit
def _step_to_bound(x: FloatArray, step: FloatArray, idx: NDArray[np.int64],
                   lo: FloatArray, hi: FloatArray) -> int:
    """Move the free ``x[idx]`` along ``step`` up to the first bound; return its index.

    -1: the full step was taken (no bound crossed). ``x`` is changed in place and kept
    inside the box.
    """
    alpha = 1.0
    blocking = -1
    for a in range(idx.size):
        ia = idx[a]
        st = step[a]
        if st > 0.0 and x[ia] + st > hi[ia]:
            al = (hi[ia] - x[ia]) / st
        elif st < 0.0 and x[ia] + st < lo[ia]:
            al = (lo[ia] - x[ia]) / st
        else:
            continue
        if al < alpha:
            alpha = al
            blocking = a
    for a in range(idx.size):
        ia = idx[a]
        x[ia] = min(max(x[ia] + alpha * step[a], lo[ia]), hi[ia])
    return blocking


@_jit
def _most_negative_multiplier(mult: FloatArray, fixed: NDArray[np.bool_],
                              at_lo: NDArray[np.bool_], at_hi: NDArray[np.bool_]) -> Any:
    """Return ``(i, mu_i)``: the active bound with the most negative multiplier.

    ``mu = grad + C^T lambda`` at a lower bound, ``-mu`` at an upper one (KKT: ``>= 0``
    at the optimum); ``(-1, inf)`` when no bound is active.
    """
    jmin = -1
    mmin = np.inf
    for i in range(mult.size):
        if fixed[i]:
            continue
        if at_lo[i]:
            mu = mult[i]
        elif at_hi[i]:
            mu = -mult[i]
        else:
            continue
        if mu < mmin:
            mmin = mu
            jmin = i
    return jmin, mmin


@_jit
def box_lsq_kernel(Q: FloatArray, g: FloatArray, C: FloatArray, lo: FloatArray,
                   hi: FloatArray, x0: FloatArray, max_iter: int) -> Any:
    """Minimize ``1/2 x^T Q x - g^T x`` on ``lo <= x <= hi`` with ``C x = C x0``.

    Primal active set (Nocedal & Wright, Numerical Optimization 2006, Alg. 16.3): each
    iteration solves the equality-constrained problem on the free variables
    (:func:`_free_kkt_step`), steps to the first bound it would cross
    (:func:`_step_to_bound`) or, at a stationary point, releases the active bound with
    the most negative multiplier (:func:`_most_negative_multiplier`). ``x0`` must be
    feasible (inside the box); every iterate is, and keeps ``C x`` (so an early stop
    still returns a feasible point). ``Q`` must be positive definite (the levels are
    regularized); if its free block is not numerically, the iteration stops there
    (``converged`` False, ``x`` feasible).

    Returns
    -------
    x : (p,) the minimizer. iterations : int. converged : bool.
    """
    m, p = C.shape
    x, fixed, at_lo, at_hi, gscale = _box_start(Q, g, lo, hi, x0)
    active = fixed | at_lo | at_hi
    free = np.empty(p, dtype=np.int64)
    grad, mult, lam0 = np.empty(p), np.empty(p), np.zeros(m)
    it = 0
    while it < max_iter:
        it += 1
        nf = 0
        for i in range(p):
            if not active[i]:
                free[nf] = i
                nf += 1
        idx = free[:nf]
        lam = lam0
        _gradient(Q, g, x, C, lam, grad)
        if nf > 0:
            step, lam, ok = _free_kkt_step(Q, C, grad, idx)
            if not ok:
                return x, it, False
            if _max_abs(step) > 1e-13 * (1.0 + _max_abs(x)):
                blocking = _step_to_bound(x, step, idx, lo, hi)
                if blocking >= 0:
                    ib = idx[blocking]
                    active[ib] = True
                    at_hi[ib] = step[blocking] > 0.0
                    at_lo[ib] = step[blocking] < 0.0
                    continue
                # A full step: x is the minimizer on this free set and lambda its
                # multiplier (Q is quadratic: grad(x + p) + C^T lambda = 0 there).
        # Stationary on the free set: release the most negative multiplier, if any.
        _gradient(Q, g, x, C, lam, mult)
        jmin, mmin = _most_negative_multiplier(mult, fixed, at_lo, at_hi)
        if jmin < 0 or mmin >= -1e-12 * gscale:
            return x, it, True
        active[jmin] = False
        at_lo[jmin] = False
        at_hi[jmin] = False
    return x, it, False


@_jit
def _level_terms(Ak: FloatArray, yk: FloatArray, reg: FloatArray, x_ref: FloatArray) -> Any:
    """Return ``(Q, g)`` of a level: ``Ak^T Ak + diag(reg)``, ``Ak^T yk + reg x_ref``."""
    r, p = Ak.shape
    Q = np.zeros((p, p))
    g = reg * x_ref
    for a in range(p):
        for b in range(a + 1):
            s = 0.0
            for j in range(r):
                s += Ak[j, a] * Ak[j, b]
            Q[a, b] = Q[b, a] = s
        Q[a, a] += reg[a]
        for j in range(r):
            g[a] += Ak[j, a] * yk[j]
    return Q, g


@_jit
def lexicographic_lsq(A: FloatArray, y: FloatArray, level: NDArray[np.int64],
                      n_levels: int, reg: FloatArray, x_ref: FloatArray, lo: FloatArray,
                      hi: FloatArray, max_iter: int) -> Any:
    """Strict-priority box least squares: level 0 first, then 1, ...

    Level ``k`` minimizes ``||A_k x - y_k||^2 + sum reg_i (x_i - x_ref,i)^2`` on the box
    subject to ``A_j x = A_j x_j*`` for every earlier level ``j`` (its optimum, kept as
    an equality): no lower level can cost a higher one anything (up to the
    regularization ``reg``, which makes each level strictly convex). Rows with
    ``level < 0`` are ignored. The optimal ``A_k x`` of a convex level is unique (the
    projection of ``y_k`` on the convex set ``A_k(box)``), so the equality is exactly
    the lexicographic constraint.

    Returns
    -------
    x : (p,) inside ``[lo, hi]``. iterations : int (all levels). converged : bool.
    """
    n, p = A.shape
    # Level 0 starts at the clipped free minimizer of its own problem.
    x = np.minimum(np.maximum(x_ref, lo), hi)
    C = np.zeros((0, p))
    total = 0
    ok = True
    for k in range(n_levels):
        rows = np.flatnonzero(level == k)
        if rows.size == 0:
            continue
        Ak = A[rows]
        Q, g = _level_terms(Ak, y[rows], reg, x_ref)
        if C.shape[0] == 0:
            L, pd = _cholesky(Q)
            if not pd:
                return x, total, False
            x = g.copy()
            _forward_into(L, x)
            _backward_into(L, x)
            x = np.minimum(np.maximum(x, lo), hi)
        x, it, conv = box_lsq_kernel(Q, g, C, lo, hi, x, max_iter)
        total += it
        ok = ok and conv
        C2 = np.empty((C.shape[0] + rows.size, p))
        C2[:C.shape[0]] = C
        C2[C.shape[0]:] = Ak
        C = C2
    return x, total, ok


@_jit
def derivative_point(eta: FloatArray, lam: FloatArray, M: FloatArray, bias: FloatArray,
                     E: FloatArray, B: FloatArray, F: FloatArray, q: FloatArray,
                     w: FloatArray, h: float) -> Any:
    """Return ``(qd, qdd, q_h, w_h)``: rates, model acceleration, difference point.

    ``qd = B w`` (Eq. 11), ``qdd = eta F + lambda_dot`` (Eq. 13, ``eta`` and ``E`` with
    the efficiency in their columns, ``F`` the efforts being applied), ``wdot = M^-1
    (E F - xi)`` and the point ``(q + h qd, w + h wdot)`` of the directional differences
    that give ``etadot`` and ``lambda_ddot``.
    """
    qd = _matvec(B, w)
    qdd = _matvec(eta, F) + lam
    wdot = np.linalg.solve(M, _matvec(E, F) - bias)
    return qd, qdd, q + h * qd, w + h * wdot


@_jit
def law_rhs(eta: FloatArray, lam: FloatArray, eta_h: FloatArray, lam_h: FloatArray,
            h: float, F: FloatArray, q: FloatArray, qd: FloatArray, qdd: FloatArray,
            q_d: FloatArray, qd_d: FloatArray, qdd_d: FloatArray, qddd_d: FloatArray,
            angles: NDArray[np.bool_], K1: FloatArray, K2: FloatArray, K3: FloatArray,
            K0: FloatArray, z: FloatArray, e_max: FloatArray,
            v_max: FloatArray, v_int: FloatArray) -> Any:
    """Return ``(r, e_sat)`` of the third-order law (NOTES.md item 3, Eqs. 13/17).

    ``eta Fdot = r = qddd_d + K1 (qdd_d - qdd) + K2 sat(e' + K3/K2 sat(e)) + K0 z
    - (etadot F + lambda_ddot)``, ``etadot = (eta_h - eta) / h``, ``lambda_ddot =
    (lam_h - lam) / h``, ``e = q_d - q`` (angles wrapped to ``[-pi, pi)``), ``z`` the
    integral of ``sat(e)`` (integral action: a constant acceleration bias leaves no
    constant error). Returns the integrand too: ``e`` where the nested saturation is
    inactive (``|e| <= e_max``) and the velocity error is within ``v_int``, 0 elsewhere
    (conditional integration: no integral is built during a catch-up, whose discharge
    overshot the target by 6.7 cm after a 2-5 m step; issue 24 item 2).
    """
    eta_dot = (eta_h - eta) / h
    lam_dd = (lam_h - lam) / h
    e = q_d - q
    for j in range(e.size):
        if angles[j]:
            e[j] = wrap_angle_jit(e[j])
    e_sat = np.minimum(np.maximum(e, -e_max), e_max)
    s = qd_d - qd + (K3 / K2) * e_sat
    s = np.minimum(np.maximum(s, -v_max), v_max)
    v = qddd_d + K1 * (qdd_d - qdd) + K2 * s + K0 * z
    e_int = e_sat.copy()
    for j in range(e.size):
        if abs(e[j]) > e_max[j] or abs(qd_d[j] - qd[j]) > v_int[j]:
            e_int[j] = 0.0
    return v - _matvec(eta_dot, F) - lam_dd, e_int


@_jit
def _yoerger_periods(x: FloatArray, u: FloatArray, alpha: FloatArray, ct: FloatArray,
                     hs: float, substeps: int, sel: NDArray[np.int64], m: int,
                     slope: bool, y: FloatArray, dy: FloatArray) -> None:
    """Write the outputs ``y = C_t Omega |Omega|`` after the period of the ``sel[:m]``.

    All selected thrusters in lockstep (``uvms_model.actuators.yoerger_rk4`` per substep,
    the thrusters innermost: independent chains the processor overlaps; each entry's
    arithmetic is that of ``uvms_model.actuators.yoerger_advance``). ``slope``: with the
    sensitivity (``yoerger_rk4_slope``), ``dy = d y / d u``. Written at the entries'
    indices.
    """
    xi, sv = np.empty(m), np.zeros(m)
    uc, al, du = np.empty(m), np.empty(m), np.empty(m)
    for a in range(m):
        b = sel[a]
        xi[a], uc[a], al[a], du[a] = x[b], u[b] / ct[b], alpha[b], alpha[b] / ct[b]
    if slope:
        for _ in range(substeps):
            for a in range(m):
                xi[a], sv[a] = yoerger_rk4_slope(xi[a], sv[a], uc[a], al[a], du[a], hs)
    else:
        for _ in range(substeps):
            for a in range(m):
                xi[a] = yoerger_rk4(xi[a], uc[a], al[a], hs)
    for a in range(m):
        b = sel[a]
        y[b] = ct[b] * xi[a] * abs(xi[a])
        if slope:
            dy[b] = 2.0 * ct[b] * abs(xi[a]) * sv[a]


@_jit
def _yoerger_newton(x: FloatArray, target: FloatArray, lo: FloatArray, hi: FloatArray,
                    alpha: FloatArray, ct: FloatArray, hs: float, substeps: int) -> FloatArray:
    """Newton estimates of the commands whose outputs are ``target`` (a guess only).

    Up to 8 steps per thruster from the clipped target, each stopped when its step is
    within ``1e-13`` of its range or its slope vanishes; all in lockstep.
    """
    k = x.size
    u = np.empty(k)
    for b in range(k):
        u[b] = min(max(target[b], lo[b]), hi[b])
    sel = np.arange(k)
    y, dy = np.empty(k), np.empty(k)
    m = k
    for _ in range(8):
        if m == 0:
            break
        _yoerger_periods(x, u, alpha, ct, hs, substeps, sel, m, True, y, dy)
        m2 = 0
        for a in range(m):
            b = sel[a]
            if not (dy[b] > 0.0 and math.isfinite(y[b])):
                continue
            un = min(max(u[b] - (y[b] - target[b]) / dy[b], lo[b]), hi[b])
            done = abs(un - u[b]) <= 1e-13 * (hi[b] - lo[b])
            u[b] = un
            if not done:
                sel[m2] = b
                m2 += 1
        m = m2
    return u


@_jit
def _yoerger_inverse(x: FloatArray, target: FloatArray, lo: FloatArray, hi: FloatArray,
                     alpha: FloatArray, ct: FloatArray, hs: float,
                     substeps: int) -> FloatArray:
    """Bisection for the Yoerger commands in ``[lo, hi]`` whose outputs are ``target``.

    Per thruster (arrays: one entry each, all in lockstep, :func:`_yoerger_periods`):
    the output is increasing in the command, so a command ``u_m`` verified below the
    target (``u_p`` verified at or above it) decides every midpoint on its side without
    evaluating it: the same midpoints, decisions and result as the plain bisection, with
    the evaluations only within ``2 delta`` of a Newton estimate
    (:func:`_yoerger_newton`; ``delta = 2e-12`` of the range; its margin ``delta
    dy/du`` is orders above the rounding of the output).
    """
    k = x.size
    rng = hi - lo
    u = _yoerger_newton(x, target, lo, hi, alpha, ct, hs, substeps)
    delta = 2e-12 * rng
    u_m, u_p = u - delta, u + delta
    sel = np.arange(k)
    y, y_p = np.empty(k), np.empty(k)
    _yoerger_periods(x, u_m, alpha, ct, hs, substeps, sel, k, False, y, y)
    _yoerger_periods(x, u_p, alpha, ct, hs, substeps, sel, k, False, y_p, y_p)
    for b in range(k):
        if not y[b] < target[b]:
            u_m[b] = -np.inf
        if y_p[b] < target[b]:
            u_p[b] = np.inf
    a_lo, a_hi = lo.copy(), hi.copy()
    mid, below = np.empty(k), np.zeros(k, dtype=np.bool_)
    need = np.empty(k, dtype=np.int64)
    m = k
    for _ in range(60):
        if m == 0:
            break
        ne = 0
        for a in range(m):
            b = sel[a]
            mid[b] = 0.5 * (a_lo[b] + a_hi[b])
            if mid[b] <= u_m[b]:
                below[b] = True
            elif mid[b] >= u_p[b]:
                below[b] = False
            else:
                need[ne] = b
                ne += 1
        if ne > 0:
            _yoerger_periods(x, mid, alpha, ct, hs, substeps, need, ne, False, y, y)
            for a in range(ne):
                below[need[a]] = y[need[a]] < target[need[a]]
        m2 = 0
        for a in range(m):
            b = sel[a]
            if below[b]:
                a_lo[b] = mid[b]
            else:
                a_hi[b] = mid[b]
            if not a_hi[b] - a_lo[b] <= 1e-12 * rng[b]:
                sel[m2] = b
                m2 += 1
        m = m2
    return 0.5 * (a_lo + a_hi)


@_jit
def actuator_inverse(x: FloatArray, target: FloatArray, lo: FloatArray, hi: FloatArray,
                     kind: NDArray[np.int64], p1: FloatArray, p2: FloatArray, dt: float,
                     substeps: int) -> FloatArray:
    """Return the commands in ``[lo, hi]`` whose output after ``dt`` is ``target``.

    One period ahead, the inverse of :func:`actuator_advance` (deadbeat): ideal
    ``u = target``; first order ``u = (target - y a) / (1 - a)``, ``a = exp(-dt/tau)``
    (the continuous-time ``u = F + tau Fdot`` in the limit ``dt -> 0``); Yoerger by
    bisection (the output after ``dt`` is increasing in ``u``; all thrusters in one
    lockstep bisection, :func:`_yoerger_inverse`). A target beyond reach
    gives the limit (the reachable output is :func:`actuator_advance` at ``lo``/``hi``).
    """
    u = np.empty(x.size)
    hs = dt / substeps
    yo = np.empty(x.size, dtype=np.int64)  # the Yoerger thrusters: one lockstep bisection
    k = 0
    for i in range(x.size):
        if lo[i] < hi[i] and kind[i] == ACTUATOR_YOERGER:
            yo[k] = i
            k += 1
    if k > 0:
        idx = yo[:k]
        uy = _yoerger_inverse(x[idx], target[idx], lo[idx], hi[idx], p1[idx], p2[idx], hs,
                              substeps)
        for a in range(k):
            u[idx[a]] = uy[a]
    for i in range(x.size):
        if lo[i] >= hi[i]:
            u[i] = lo[i]
            continue
        if kind[i] == ACTUATOR_FIRST_ORDER:
            a = np.exp(-dt / p1[i])
            ui = (target[i] - x[i] * a) / (1.0 - a)
        elif kind[i] == ACTUATOR_YOERGER:
            ui = u[i]
        else:
            ui = target[i]
        u[i] = min(max(ui, lo[i]), hi[i])
    return u


@_jit
def law_target(q: FloatArray, w: FloatArray, setpoint: Any, F: FloatArray,
               e_prev: FloatArray, fresh: bool, z: FloatArray, law: Any,
               angles: NDArray[np.bool_], T: float, h: float, act: FloatArray,
               mdl: Any) -> Any:
    """Return ``(b, e_sat, eta, M, B)``: the law's acceleration target (Eqs. 13, 17, 23).

    ``b`` is what the actuators' generalized acceleration ``eta_e F`` should be at
    ``t + T``: one Euler step of Eq. 23's ``eta Fdot = r`` (:func:`law_rhs`) from the
    efforts ``F`` applied with the efficiency ``e_prev``; at a start (``fresh``) the
    plan's acceleration less ``lambda_dot`` (bumpless). The model terms (Eq. 13) at
    ``(q, w)`` and at the difference point come from ``uvms_model.kernels.evaluate``
    (``mdl``: ``UvmsModel.kernel_arrays()``, ``act``: its ``E``); ``law`` is
    ``(K1, K2, K3, K0, e_max, v_max, v_int)`` (``v_int``: :func:`law_rhs`).
    """
    tree, axes, inertia, restoring, drag6, strip, ee, gdir, added, current = mdl
    q_d, qd_d, qdd_d, qddd_d = setpoint
    K1, K2, K3, K0, e_max, v_max, v_int = law
    M, xi, eta, lam = mk.evaluate(q, w, tree, axes, inertia, restoring, drag6, strip, ee,
                                  gdir, act, added, current)
    B = mk.velocity_transform(q)
    eta_prev = eta * e_prev
    qd, qdd, q_h, w_h = derivative_point(eta_prev, lam, M, xi, act * e_prev, B, F, q, w, h)
    _, _, eta_h, lam_h = mk.evaluate(q_h, w_h, tree, axes, inertia, restoring, drag6,
                                     strip, ee, gdir, act, added, current)
    r, e_sat = law_rhs(eta_prev, lam, eta_h * e_prev, lam_h, h, F, q, qd, qdd, q_d, qd_d,
                       qdd_d, qddd_d, angles, K1, K2, K3, K0, z, e_max, v_max, v_int)
    if fresh:
        b = qdd_d - lam
    else:
        b = _matvec(eta_prev, F) + T * r
    return b, e_sat, eta, M, B


@_jit
def joint_efforts(A0: FloatArray, y0: FloatArray, F: FloatArray, lo: FloatArray,
                  hi: FloatArray, reg: FloatArray, nt: int) -> FloatArray:
    """Joint efforts (box LSQ) for the joint rows of ``A0 F = y0``, thrusters held at ``F``.

    ``min ||A_j x - (y_j - A_jt F_t)||^2 + sum reg_i (x_i - F_i)^2`` on the joints' box
    (:func:`box_lsq_kernel`), from the clipped unconstrained minimizer (a Cholesky
    solve: ``Q`` is positive definite, ``reg > 0``). Small loops instead of BLAS and
    LAPACK calls on 3 x 3 blocks (issue 17: same to rounding).
    """
    n, p = A0.shape
    nj = p - nt
    yj = np.empty(n - 6)
    for r in range(n - 6):
        yj[r] = y0[6 + r] - _dot(A0[6 + r, :nt], F[:nt])
    Q = np.empty((nj, nj))
    g = np.empty(nj)
    for a in range(nj):
        for b in range(a + 1):
            sq = 0.0
            for r in range(n - 6):
                sq += A0[6 + r, nt + a] * A0[6 + r, nt + b]
            Q[a, b] = Q[b, a] = sq
        Q[a, a] += reg[nt + a]
        sg = 0.0
        for r in range(n - 6):
            sg += A0[6 + r, nt + a] * yj[r]
        g[a] = sg + reg[nt + a] * F[nt + a]
    lj, hj = np.ascontiguousarray(lo[nt:]), np.ascontiguousarray(hi[nt:])
    L, ok = _cholesky(Q)
    if ok:
        xf = g.copy()
        _forward_into(L, xf)
        _backward_into(L, xf)
    else:
        xf = np.linalg.solve(Q, g)
    x0 = np.minimum(np.maximum(xf, lj), hj)
    x, _, _ = box_lsq_kernel(Q, g, np.zeros((0, nj)), lj, hj, x0, 60)
    return x


@_jit
def _pairwise_sum(a: FloatArray) -> float:
    """``np.sum`` of a 1-D array in numpy's own (pairwise, 8-way) order, for < 128 values."""
    m = a.size
    if m < 8:
        s = 0.0
        for i in range(m):
            s += a[i]
        return s
    r = a[:8].copy()
    i = 8
    while i + 8 <= m:
        for j in range(8):
            r[j] += a[i + j]
        i += 8
    s = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
    while i < m:
        s += a[i]
        i += 1
    return s


@_jit
def priority_allocation(eta_e: FloatArray, b: FloatArray, scale: FloatArray,
                        half_range: FloatArray, regularization: float, hbar: FloatArray,
                        F0: FloatArray, lo: FloatArray, hi: FloatArray, assist: FloatArray,
                        level: NDArray[np.int64], nt: int, rounds: int) -> FloatArray:
    """Return the efforts of :func:`priority_solve` (its ``converged`` flag dropped)."""
    F, _ = priority_solve(eta_e, b, scale, half_range, regularization, hbar, F0, lo, hi,
                          assist, level, nt, rounds)
    return F


@_jit
def _level_residuals(A0: FloatArray, y0: FloatArray, lev: NDArray[np.int64],
                     F: FloatArray) -> FloatArray:
    """``||A_k F - y_k||`` of the levels 0, 1, 2 of ``lev`` (scaled rows)."""
    r = np.zeros(3)
    for j in range(y0.size):
        if 0 <= lev[j] < 3:
            d = _dot(A0[j], F) - y0[j]
            r[lev[j]] += d * d
    return np.sqrt(r)


@_jit
def _lexicographically_better(ra: FloatArray, rb: FloatArray, tol: float) -> bool:
    """Return whether the level residuals ``ra`` beat ``rb``.

    They do when the first level that differs by more than ``tol`` is smaller.
    """
    for k in range(ra.size):
        if ra[k] < rb[k] - tol:
            return True
        if ra[k] > rb[k] + tol:
            return False
    return False


@_jit
def priority_solve(eta_e: FloatArray, b: FloatArray, scale: FloatArray,
                   half_range: FloatArray, regularization: float, hbar: FloatArray,
                   F0: FloatArray, lo: FloatArray, hi: FloatArray, assist: FloatArray,
                   level: NDArray[np.int64], nt: int, rounds: int) -> Any:
    """Strict-priority allocation of ``eta_e F = b`` within ``[lo, hi]`` (docs/allocator.md).

    Returns ``(F, converged)``: the lexicographic solve (:func:`lexicographic_lsq`) of
    the documented levels over the whole box (roll/pitch, the joints' rows, x y z yaw;
    each regularized by the weighted least change ``mu c sum hbar_i ((F_i - F0_i) /
    r_i)^2``, ``mu = regularization``), rows scaled by ``scale`` (unit-free): at the
    lexicographic optimum when it converged (issue 24 item 3). When it did not
    (``converged`` False), the lexicographically better (level residuals in order) of its
    last iterate and the thruster/joint alternation of before (the joints by the joint
    motors alone, :func:`joint_efforts`, with the thrusters' real coupling, within
    ``assist`` of their own solve, alternated ``rounds`` times; ``level``'s joint rows
    at -1 when ``assist`` is 0).
    """
    n, p = eta_e.shape
    A0 = np.empty((n, p))
    for j in range(n):
        for i in range(p):
            A0[j, i] = eta_e[j, i] * scale[j]
    y0 = b * scale
    rr = half_range
    col = np.zeros(p)
    for j in range(n):
        for i in range(p):
            col[i] += A0[j, i] * A0[j, i]
    c = _pairwise_sum(col * rr * rr) / p
    reg = regularization * c * hbar / (rr * rr)
    lev = level.copy()
    for j in range(n):
        if j >= 6:
            lev[j] = 1
    Fa, _, conv = lexicographic_lsq(A0, y0, lev, 3, reg, F0, lo, hi, 60)
    if conv:
        return Fa, True
    F = np.minimum(np.maximum(F0, lo), hi)
    lo_b, hi_b = lo.copy(), hi.copy()
    for _ in range(rounds):
        Fj = joint_efforts(A0, y0, F, lo, hi, reg, nt)
        for a in range(p - nt):
            lo_b[nt + a] = max(lo[nt + a], Fj[a] - assist[a])
            hi_b[nt + a] = min(hi[nt + a], Fj[a] + assist[a])
        F, _, _ = lexicographic_lsq(A0, y0, level, 3, reg, F0, lo_b, hi_b, 60)
    tol = 1e-9 * (1.0 + _max_abs(y0))
    if _lexicographically_better(_level_residuals(A0, y0, lev, Fa),
                                 _level_residuals(A0, y0, lev, F), tol):
        return Fa, False
    return F, False


@_jit
def _inside(x: FloatArray, lo: FloatArray, hi: FloatArray, margin: float) -> bool:
    """Whether ``x`` lies within ``[lo, hi]`` shrunk by ``margin`` of each range.

    An empty range (a failed actuator) is inside when ``x`` equals it.
    """
    for i in range(x.size):
        m = margin * (hi[i] - lo[i])
        if not (lo[i] + m <= x[i] <= hi[i] - m):
            return False
    return True


@_jit
def attitude_uncontrolled(act: FloatArray, e: FloatArray) -> bool:
    """Whether the working actuators' own heave, roll and pitch have rank below 3.

    ``act`` is ``E`` (body wrench rows first), ``e`` the efficiencies: the rows
    ``E[2:5] diag(e)``, each scaled by its healthy norm (N and N m made comparable).
    Below rank 3 the working vertical thrusters cannot give heave, roll and pitch
    independently (two of the four vertical thrusters lost, or three): the strict
    priority's attitude level then held roll and pitch exactly with them and by pinning
    the other actuators through the coupling (a surge or heave force tips the vehicle),
    so no heave was left, or no surge: the vehicle sank, rose or drifted at 0.23-0.33
    m/s with every horizontal thruster healthy (campaign, docs/allocator.md). The hull's
    restoring moment holds the attitude instead within a few degrees, and roll and pitch
    join the vehicle's level, their rows weighted by :data:`ATTITUDE_FREE_WEIGHT`
    (docs/allocator.md "Attitude the thrusters cannot hold").
    """
    p = e.size
    norm = np.empty(3)
    for a in range(3):
        acc = 0.0
        for i in range(p):
            acc += act[2 + a, i] * act[2 + a, i]
        norm[a] = math.sqrt(acc) if acc > 0.0 else 1.0
    G = np.zeros((3, 3))
    for a in range(3):
        for b in range(a + 1):
            g = 0.0
            for i in range(p):
                g += act[2 + a, i] * act[2 + b, i] * e[i] * e[i]
            G[a, b] = G[b, a] = g / (norm[a] * norm[b])
    tr = G[0, 0] + G[1, 1] + G[2, 2]
    det = (G[0, 0] * (G[1, 1] * G[2, 2] - G[1, 2] * G[2, 1])
           - G[0, 1] * (G[1, 0] * G[2, 2] - G[1, 2] * G[2, 0])
           + G[0, 2] * (G[1, 0] * G[2, 1] - G[1, 1] * G[2, 0]))
    return det <= ATTITUDE_RANK_TOLERANCE * tr * tr * tr


@_jit
def allocate(eta_e: FloatArray, b: FloatArray, M: FloatArray, B: FloatArray,
             F: FloatArray, lo: FloatArray, hi: FloatArray, psi: FloatArray, c: FloatArray,
             scale: FloatArray, tolerance: float, baseline: FloatArray,
             prio: Any, prio_steps: int = 0, attitude_free: bool = False) -> Any:
    """Return ``(F, want, mode, inside, hbar, cond, converged, lost)``: the efforts for ``b``.

    Eqs. 15 (``psi``), 19-20 (``hbar``) and 22-23 (``F = F_c + eta+_WF (b - eta_e F_c)``,
    :func:`weighted_terms`) or, with a ``baseline`` matrix (``pinv(E psi)``, ``(p, 6+n)``;
    empty: the weighted law), ``F = pinv(E psi) M B^-1 b`` clipped. Beyond the limits
    the weighted law gives way to :func:`priority_allocation` (``prio``: its
    ``(half_range, regularization, assist, level, nt, rounds)``). ``want`` is the
    unclipped demand, ``inside`` whether it is within ``[lo, hi]``, ``converged``
    whether the strict priority reached its lexicographic optimum (True otherwise),
    ``lost`` whether a wrench direction is lost (the strict priority is then used
    whatever the limits).

    Mode hysteresis (issue 24 item 2): after ``prio_steps`` strict-priority steps in a
    row the weighted law is taken back only when there were at least ``MODE_DWELL`` of
    them and its demand is inside the limits by ``MODE_MARGIN`` of each range, so that
    a priority step that leaves actuators on a limit is not followed by a weighted step
    that jumps back inward and out again (the limit cycle of the literal square). With
    a lost direction (a damped eigenvalue: the weighted law drops that direction's
    target whatever coordinates it involves) the strict priority is used (issue 23
    item 3: roll and pitch first).
    """
    Fc = np.minimum(np.maximum(F, lo), hi)  # failed: 0
    db = b - _matvec(eta_e, Fc)
    hbar, winv, cond, d, _ = weighted_terms(eta_e, scale, psi, db, Fc, lo, hi, c, tolerance)
    if baseline.shape[0] > 0:
        want = baseline @ (M @ np.linalg.solve(B, b))
        mode = MODE_BASELINE
    else:
        want = Fc + _matvec(winv, db)
        mode = MODE_WEIGHTED
    inside = _inside(want, lo, hi, 0.0)
    n = d.size
    lost = not (d[0] >= tolerance * d[n - 1] and d[n - 1] > 0.0)
    keep = inside and not lost
    if keep and prio_steps > 0:
        keep = prio_steps >= MODE_DWELL and _inside(want, lo, hi, MODE_MARGIN)
    converged = True
    if keep or mode == MODE_BASELINE:
        Fn = np.minimum(np.maximum(want, lo), hi)
    else:
        half_range, regularization, assist, level, nt, rounds = prio
        pscale = scale
        if lost:  # yaw first among x, y, z, yaw (LOST_YAW_WEIGHT)
            pscale = scale.copy()
            pscale[5] *= LOST_YAW_WEIGHT
        if attitude_free:  # roll and pitch join the vehicle's level (attitude_uncontrolled)
            level = level.copy()
            level[3] = level[4] = level[0]
            pscale = pscale.copy()
            pscale[3] *= ATTITUDE_FREE_WEIGHT
            pscale[4] *= ATTITUDE_FREE_WEIGHT
        Fn, converged = priority_solve(eta_e, b, pscale, half_range, regularization, hbar,
                                       Fc, lo, hi, assist, level, nt, rounds)
        mode = MODE_PRIORITY
    return Fn, want, mode, inside, hbar, cond, converged, lost


@_jit
def saturated_mask(u: FloatArray, lo: FloatArray, hi: FloatArray,
                   band: FloatArray) -> NDArray[np.bool_]:
    """Actuators within ``band`` of a limit (an empty range, failed, is never saturated)."""
    sat = np.zeros(u.size, dtype=np.bool_)
    for i in range(u.size):
        if hi[i] > lo[i]:
            sat[i] = u[i] >= hi[i] - band[i] or u[i] <= lo[i] + band[i]
    return sat


@_jit
def lead_command(xa: FloatArray, Fn: FloatArray, fdot: FloatArray,
                 kind: NDArray[np.int64], p1: FloatArray, p2: FloatArray) -> FloatArray:
    """Return ``u = F + tau(y) fdot``: the effort plus the linear lead of its smooth rate.

    ``tau`` the actuator's own time constant at its present state: first order ``p1``;
    Yoerger ``1 / (2 alpha |Omega|)`` (``y' = (u - y) / tau`` exactly, ``Omega`` the
    state), at most ``LEAD_TIME_CONSTANT_MAX``; ideal 0. Linear in ``fdot``: noise in
    the effort is not amplified by the inverse's vanishing gain near zero thrust
    (docs/allocator.md "Command quality").
    """
    u = Fn.copy()
    for i in range(Fn.size):
        if kind[i] == ACTUATOR_FIRST_ORDER:
            tau = p1[i]
        elif kind[i] == ACTUATOR_YOERGER:
            om = abs(xa[i])
            tau = LEAD_TIME_CONSTANT_MAX
            if om > 0.0:
                tau = min(tau, 1.0 / (2.0 * p1[i] * om))
        else:
            tau = 0.0
        u[i] = Fn[i] + tau * fdot[i]
    return u


@_jit
def control_period(q: FloatArray, w: FloatArray, setpoint: Any, plan: Any, tau: float,
                   F: FloatArray, z: FloatArray, xa: FloatArray, u_prev: FloatArray,
                   advance: Any, e_prev: FloatArray, fault: Any, fresh: bool, law: Any,
                   lim: Any, alloc: Any, act_model: Any, angles: NDArray[np.bool_],
                   T: float, h: float, act: FloatArray, mdl: Any, fdot: FloatArray,
                   prio_steps: int) -> Any:
    """One period of the law and the allocation (:func:`control_step` packs its outputs).

    The internal actuator model advanced over ``advance = (dt, substeps)`` (s; ``dt <=
    0``: not) with the last command ``u_prev`` held (:func:`actuator_advance`); the
    reference sampled from ``plan`` (:func:`plan_sample` at ``tau`` s after its start;
    an empty ``plan[0]``: ``setpoint`` is the reference); :func:`law_target` (Eqs. 13,
    17, 23), :func:`allocate` (Eqs. 15, 19-23 or the strict priority, with the mode
    hysteresis after ``prio_steps`` strict-priority steps in a row), then the command.
    ``fault = (lo, hi, failed, psi, e, baseline)``, ``lim = (z_max, wide, band,
    box_s)`` (``box_s``: the plan's box filter, :func:`plan_box_sample`),
    ``alloc = (c, scale, tolerance, prio)``, ``act_model = (kind, p1, p2, lead,
    substeps, rate_step, filter_s, lead_margin)``.

    The command (issue 24 item 1): with ``filter_s > 0`` the allocated effort plus the
    linear lead of its low-passed rate ``fdot`` (:func:`lead_command`; ``fdot`` the
    first-order filter, time constant ``filter_s``, of ``(F_alloc - F) / T``), within
    ``lead`` of the effort, the limits and ``rate_step`` of the last command (the
    actuator's command-rate limit); under the strict priority (beyond the limits, where
    roll and pitch need the effort at once) and with ``filter_s = 0`` the
    one-period-ahead inverse of the actuator model (:func:`actuator_inverse`, the
    previous design), within the same bounds. Either way
    the law's new state ``F`` is what the actuators will produce at ``t + T`` with that
    command (the internal model's prediction): the law's estimate ``eta diag(e) F +
    lambda_dot`` uses what the actuators give, and no effort beyond their one-period
    reach is integrated (anti-windup).

    Returns
    -------
    (u, demand, Fn, mode, hbar, cond, z_new, wrench, saturated, eta_e, finite, xa,
    setpoint, fdot): the command, the unclipped demand as a command (``u`` when inside
    the limits), the predicted efforts, :data:`MODE_NAMES` index, Eq. 20's weights,
    ``cond``, the integral after this period (anti-windup: integrated only while the
    allocation's demand is inside the limits, in every mode, and not under the strict
    priority), the body wrench ``E[:6] diag(e) u``, the indices of
    :func:`saturated_mask`, ``eta_e``, whether command and demand are finite, the
    advanced actuator states, the reference tracked, the filtered effort rate and
    whether the strict priority reached its lexicographic optimum (:func:`allocate`).
    """
    lo, hi, failed, psi, e, baseline = fault
    z_max, wide, band, box_s = lim
    c, scale, tolerance, prio = alloc
    kind, p1, p2, lead, substeps, rate_step, filter_s, lead_margin = act_model
    dt_adv, sub_adv = advance
    if dt_adv > 0.0:
        xa = actuator_advance(xa, u_prev, kind, p1, p2, dt_adv, sub_adv)
    if plan[0].size > 0:
        setpoint = plan_box_sample(plan, tau, box_s)
    b, e_sat, eta, M, B = law_target(q, w, setpoint, F, e_prev, fresh, z, law, angles, T,
                                     h, act, mdl)
    eta_e = eta * e
    Fa, want, mode, inside, hbar, cond, converged, lost = allocate(
        eta_e, b, M, B, F, lo, hi, psi, c, scale, tolerance, baseline, prio, prio_steps,
        attitude_uncontrolled(act, e))
    Fa[failed] = 0.0
    ulo = np.maximum(lo, np.maximum(Fa - lead, u_prev - rate_step))
    uhi = np.minimum(hi, np.minimum(Fa + lead, u_prev + rate_step))
    for i in range(ulo.size):  # a command-rate bound never excludes the limits' range
        if ulo[i] > uhi[i]:
            ulo[i] = uhi[i] = min(max(u_prev[i], lo[i]), hi[i])
    g = T / (filter_s + T) if filter_s > 0.0 else 1.0
    fdot_new = np.zeros(F.size) if fresh else fdot + g * ((Fa - F) / T - fdot)
    fdot_new[failed] = 0.0
    if filter_s > 0.0 and (mode != MODE_PRIORITY or (
            inside and _inside(Fa, lo, hi, lead_margin)) or (
            lost and _inside(Fa, lo, hi, LOST_DIRECTION_LEAD_MARGIN))):
        # (also while the mode dwell holds the strict priority on a target the weighted
        # law gives inside the limits and its effort is inside by lead_margin of each
        # range: the effort is exact there and no actuator near a limit; issue 24 item 1;
        # and where the strict priority is there only for a lost direction and every
        # effort is inside by LOST_DIRECTION_LEAD_MARGIN: beyond redundancy the inverse
        # turned the noise into +-100 N swings at tens of Hz on every thruster left)
        u = np.minimum(np.maximum(lead_command(xa, Fa, fdot_new, kind, p1, p2), ulo), uhi)
    else:  # beyond the limits the strict priority's effort is reached at once
        u = actuator_inverse(xa, Fa, ulo, uhi, kind, p1, p2, T, substeps)
    u[failed] = 0.0
    Fn = actuator_output(actuator_advance(xa, u, kind, p1, p2, T, substeps), kind, p2)
    Fn[failed] = 0.0
    if inside:
        demand = u.copy()
    else:
        demand = np.minimum(np.maximum(u + (want - Fa), lo - wide), hi + wide)
        demand[failed] = 0.0
    z_new = z.copy()
    if inside and mode != MODE_PRIORITY and not fresh:
        z_new = np.minimum(np.maximum(z + T * e_sat, -z_max), z_max)
    wrench = _matvec(act[:6], e * u)
    finite = math.isfinite(np.sum(u)) and math.isfinite(np.sum(demand)) and \
        math.isfinite(np.sum(Fn))
    return (u, demand, Fn, mode, hbar, cond, z_new, wrench,
            np.flatnonzero(saturated_mask(u, lo, hi, band)), eta_e, finite, xa, setpoint,
            fdot_new, converged)


# Fields of control_step's packed output, in order, and their sizes (n coordinates,
# p actuators): step_layout gives their slices.
STEP_FIELDS = (('command', 'p'), ('demand', 'p'), ('effort', 'p'), ('hbar', 'p'),
               ('actuator_state', 'p'), ('saturated', 'p'), ('integral', 'n'),
               ('q_d', 'n'), ('qd_d', 'n'), ('qdd_d', 'n'), ('qddd_d', 'n'), ('wrench', '6'),
               ('eta_e', 'np'), ('effort_rate', 'p'))


def step_layout(n: int, p: int) -> dict[str, slice]:
    """Return the slice of each field of :func:`control_step`'s packed output."""
    size = {'p': p, 'n': n, '6': 6, 'np': n * p}
    out, at = {}, 0
    for name, kind in STEP_FIELDS:
        out[name] = slice(at, at + size[kind])
        at += size[kind]
    return out


@_jit
def _pack(buf: FloatArray, at: int, a: FloatArray) -> int:
    """Copy the 1-D ``a`` into ``buf`` from ``at``; return the next offset."""
    for i in range(a.size):
        buf[at + i] = a[i]
    return at + a.size


@_jit
def control_step(q: FloatArray, w: FloatArray, setpoint: Any, plan: Any, tau: float,
                 F: FloatArray, z: FloatArray, xa: FloatArray, u_prev: FloatArray,
                 advance: Any, e_prev: FloatArray, fault: Any, fresh: bool, law: Any,
                 lim: Any, alloc: Any, act_model: Any, angles: NDArray[np.bool_], T: float,
                 h: float, act: FloatArray, mdl: Any, fdot: FloatArray,
                 prio_steps: int) -> Any:
    """Run the whole compiled step of ``Allocator``: :func:`control_period`, packed.

    Returns ``(out, mode, cond, finite, n_saturated, converged)``: ``out`` one new array
    holding the period's arrays in the order of :data:`STEP_FIELDS` (slices:
    :func:`step_layout`; ``saturated``: the first ``n_saturated`` entries are the
    indices of :func:`saturated_mask`), so that one array crosses back to Python
    instead of twelve (each boxed array costs about 0.5 us; issue 17).
    """
    (u, demand, Fn, mode, hbar, cond, z_new, wrench, sat, eta_e, finite, xa_new,
     sp, fdot_new, converged) = control_period(
        q, w, setpoint, plan, tau, F, z, xa, u_prev, advance, e_prev, fault, fresh, law,
        lim, alloc, act_model, angles, T, h, act, mdl, fdot, prio_steps)
    n, p = eta_e.shape
    buf = np.empty(7 * p + 5 * n + 6 + n * p)
    at = _pack(buf, 0, u)
    at = _pack(buf, at, demand)
    at = _pack(buf, at, Fn)
    at = _pack(buf, at, hbar)
    at = _pack(buf, at, xa_new)
    for i in range(sat.size):
        buf[at + i] = sat[i]
    at += p
    at = _pack(buf, at, z_new)
    for k in range(4):
        at = _pack(buf, at, sp[k])
    at = _pack(buf, at, wrench)
    for j in range(n):
        at = _pack(buf, at, eta_e[j])
    at = _pack(buf, at, fdot_new)
    return buf, mode, cond, finite, sat.size, converged


@_jit
def plan_sample(plan: Any, tau: float) -> Any:
    """Return ``(q, qd, qdd, qddd)`` of a plan's quintic Hermite segments at ``tau`` (s).

    ``plan = (times, coef, q_first, q_last)`` (``trajectory.PlanSampler.segments``:
    ``times`` (N,) s from the plan's start, ``coef`` (N-1, 6, n) of
    :func:`quintic_eval` per segment). Before ``times[0]`` (or a one-point plan) the
    first pose is held, from ``times[-1]`` on the last, with zero derivatives; else the
    segment ``i`` with ``times[i] <= tau < times[i+1]`` (``searchsorted(tau, 'right') -
    1``, by bisection).
    """
    times, coef, q_first, q_last = plan
    m = times.size
    if tau < times[0] or m == 1 or tau >= times[m - 1]:
        z = np.zeros(q_first.size)
        q0 = q_first.copy() if tau < times[0] or m == 1 else q_last.copy()
        return q0, z, z.copy(), z.copy()
    lo, hi = 0, m - 1  # times[lo] <= tau < times[hi]
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if times[mid] <= tau:
            lo = mid
        else:
            hi = mid
    return quintic_eval(coef[lo], tau - times[lo])


@_jit
def plan_box_sample(plan: Any, tau: float, width: float) -> Any:
    """Return ``(q, qd, qdd, qddd)`` of the plan through a centred box filter of ``width`` s.

    The law's reference (issue 24 item 1, docs/allocator.md "Reference box filter"): the
    plan's mean over ``[tau - width/2, tau + width/2]`` and its exact derivatives,
    ``qd = (q(tau+) - q(tau-)) / width``, ``qdd = (qd(tau+) - qd(tau-)) / width``,
    ``qddd = (qdd(tau+) - qdd(tau-)) / width`` (:func:`plan_sample` at the window's ends),
    the mean of ``q`` by Simpson's rule (its error ``width^4 q'''' / 2880``). An
    acceleration step ``da`` of the plan between two knots becomes a jerk of at most
    ``|da| / width`` instead of the quintic Hermite's ``1.875 |da| / h`` over the knot
    interval ``h``. Centred (the plan is known ahead): no delay; the filtered plan
    differs from the plan by ``width^2 / 24`` times its second derivative. ``width <=
    0``: :func:`plan_sample`.
    """
    if width <= 0.0:
        return plan_sample(plan, tau)
    qa, qda, qdda, _ = plan_sample(plan, tau - 0.5 * width)
    qc, _, _, _ = plan_sample(plan, tau)
    qb, qdb, qddb, _ = plan_sample(plan, tau + 0.5 * width)
    return ((qa + 4.0 * qc + qb) / 6.0, (qb - qa) / width, (qdb - qda) / width,
            (qddb - qdda) / width)


def warm_up(n: int = 9, p: int = 11) -> None:
    """Call every kernel once (numba compiles them or loads them from its cache).

    :func:`control_step` takes the model's packed arrays: it is warmed through an
    ``Allocator`` (at its construction; ``uvms_allocator.warmup.warm_up(model=...)`` is
    what ``make setup`` calls), not here, so this module imports nothing of the core.
    """
    rng = np.random.default_rng(0)
    eta = rng.standard_normal((n, p))
    ones_n, ones_p = np.ones(n), np.ones(p)
    lo, hi = -ones_p, ones_p.copy()
    weighted_terms(eta, ones_n, ones_p, ones_n, np.zeros(p), lo, hi, ones_p, 1e-6)
    level = np.zeros(n, dtype=np.int64)
    level[n // 2:] = 1
    lexicographic_lsq(eta, ones_n, level, 2, 1e-6 * ones_p, np.zeros(p), lo, hi, 60)
    quintic_eval(np.ones((6, n)), 0.5)
    plan_sample((np.arange(2.0), np.ones((1, 6, n)), ones_n, ones_n.copy()), 0.5)
    plan_box_sample((np.arange(2.0), np.ones((1, 6, n)), ones_n, ones_n.copy()), 0.5, 0.04)
    eye = np.eye(n)
    z = np.zeros(n)
    derivative_point(eta, z, eye, z, eta.copy(), eye, np.zeros(p), z, z, 1e-3)
    att = np.zeros(n, dtype=np.bool_)
    law_rhs(eta, z, eta, z, 1e-3, np.zeros(p), z, z, z, z, z, z, z, att, ones_n, ones_n,
            ones_n, ones_n, z.copy(), ones_n, ones_n, ones_n)
    kind = np.full(p, ACTUATOR_YOERGER, dtype=np.int64)
    kind[0] = ACTUATOR_FIRST_ORDER
    kind[1] = ACTUATOR_IDEAL
    xa = actuator_advance(np.zeros(p), ones_p, kind, 0.1 * ones_p, ones_p, 0.01, 10)
    actuator_output(xa, kind, ones_p)
    actuator_inverse(xa, 0.5 * ones_p, lo, hi, kind, 0.1 * ones_p, ones_p, 0.01, 10)
    saturated_mask(xa, lo, hi, 0.1 * ones_p)
