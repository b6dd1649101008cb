"""Readable numpy references of the allocator's compiled equations (tests only).

Saturation weights (Eqs. 18-20), the fault-saturation matrix (Eq. 22), the selectively
damped weighted pseudoinverse, and a box-constrained least squares: the implementation
the package used before ``uvms_allocator.kernels`` (one implementation per equation in
the package; this copy is the oracle of ``test_allocator_kernels.py``).

No ROS here. Units: thrust N, joint torque N m; ``eta`` maps actuator efforts to
generalized accelerations (m/s^2, rad/s^2 per N or N m).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

# Inside the open range, H' is evaluated at least this fraction of the range away from a
# limit: finite weights (a command on its limit gets 1/hbar ~ 1e-10, not 0/0).
_LIMIT_MARGIN = 1e-6


def saturation_gradient(F: FloatArray, f_min: FloatArray, f_max: FloatArray,
                        c: FloatArray) -> FloatArray:
    """Return ``dH/dF_i`` of the corrected Eq. 18 (Eq. 19), per actuator.

    ``H(F) = sum (1/C_i) (F_max - F_min)^2 / ((F_max - F_i)(F_i - F_min))`` (NOTES.md
    item 4, the joint-limit function of Chan & Dubey's weighted least-norm method),
    ``dH/dF_i = (F_max - F_min)^2 (2 F_i - F_max - F_min) /
    (C_i (F_max - F_i)^2 (F_i - F_min)^2)`` (1/(N C_i) for a thruster, 1/(N m C_i) for
    a joint). Zero at mid-range, growing without bound toward either limit.
    Actuators with an empty range (failed) get 0.

    Parameters
    ----------
    F : (p,) efforts (N, N m).
    f_min, f_max : (p,) limits (N, N m), ``f_min <= f_max``.
    c : (p,) ``C_i`` (> 0).
    """
    rng = f_max - f_min
    live = rng > 0.0
    margin = _LIMIT_MARGIN * rng
    Fc = np.minimum(np.maximum(F, f_min + margin), f_max - margin)
    den = np.where(live, c * (f_max - Fc) ** 2 * (Fc - f_min) ** 2, 1.0)
    g = np.where(live, rng * rng * (2.0 * Fc - f_max - f_min) / den, 0.0)
    return np.asarray(g, dtype=np.float64)


def saturation_weights(grad: FloatArray, step: FloatArray | None) -> FloatArray:
    """Return ``hbar_i`` of Eq. 20 with the approaching/departing rule.

    ``hbar_i = 1 + |dH/dF_i|`` while ``Delta |dH/dF_i| >= 0`` (approaching a limit),
    ``hbar_i = 1`` while it decreases (departing). ``Delta`` is taken along ``step``,
    the change of thrust the law is about to make (``sign(dH/dF_i) step_i``: ``|dH/dF|``
    grows when the thrust moves away from mid-range). The printed rule compares with the
    previous step instead; then an actuator whose weight has frozen it at a limit
    (``hbar -> inf``, no change) never counts as departing and stays there, also when
    the law wants it back (a deadlock seen in closed loop). ``step=None``: every
    actuator counts as approaching.
    """
    h = 1.0 + np.abs(grad)
    if step is not None:
        departing = grad * step < 0.0
        h = np.where(departing, 1.0, h)
    return np.asarray(h, dtype=np.float64)


def fault_saturation_matrix(psi: FloatArray, hbar: FloatArray) -> FloatArray:
    """Diagonal of ``Gamma = W_F^-1`` (Eq. 22): ``psi_i / hbar_i`` (0 for a failed actuator)."""
    return np.asarray(psi / hbar, dtype=np.float64)


@dataclass(frozen=True)
class WeightedInverse:
    """Selectively damped weighted pseudoinverse of ``eta`` with its diagnostics.

    Attributes
    ----------
    matrix : (p, n) ``Gamma eta^T (eta Gamma eta^T)^+_damped``.
    cond : float
        Condition number of the row-scaled ``S eta Gamma eta^T S`` (unit-free; inf if
        singular).
    eigenvalues : (n,) eigenvalues of that matrix, ascending.
    eigenvectors : (n, n) its eigenvectors (columns), in the scaled coordinates.
    """

    matrix: FloatArray
    cond: float
    eigenvalues: FloatArray
    eigenvectors: FloatArray


def weighted_pinv(eta: FloatArray, gamma: FloatArray, scale: FloatArray,
                  tolerance: float) -> WeightedInverse:
    """Return the weighted pseudoinverse ``eta+_WF = Gamma eta^T (eta Gamma eta^T)^-1``.

    The rows are scaled by ``S = diag(scale)`` first (``scale_j`` = 1 / norm of row ``j``
    of the healthy ``eta``), which leaves the exact inverse unchanged
    (``Gamma eta^T S (S eta Gamma eta^T S)^-1 S``) but makes the eigenvalues unit-free.
    Eigenvalues ``d < eps = tolerance * d_max`` are damped as in selectively damped
    least squares (Maciejewski & Klein 1988; Nakamura & Hanafusa 1986): ``1/d`` becomes
    ``d / (d^2 + lambda^2)`` with ``lambda^2 = eps^2 - d^2``, i.e. ``d / eps^2``:
    continuous at ``eps``, zero at ``d = 0``, bounded by ``1/eps``, so a lost direction
    gets no effort instead of an unbounded one.

    Parameters
    ----------
    eta : (n, p) ``B M^-1 E`` (Eq. 13).
    gamma : (p,) diagonal of ``Gamma`` (Eq. 22).
    scale : (n,) row scaling (> 0).
    tolerance : relative eigenvalue threshold of the damping.
    """
    se = eta * scale[:, None]
    A = (se * gamma) @ se.T
    d, V = np.linalg.eigh(A)
    dmax = float(d[-1]) if d[-1] > 0.0 else 0.0
    eps = tolerance * dmax if dmax > 0.0 else 1.0
    dpos = np.maximum(d, 0.0)
    inv = np.where(dpos >= eps, 1.0 / np.maximum(dpos, eps), dpos / (eps * eps))
    Ainv = (V * inv) @ V.T
    mat = (gamma[:, None] * se.T) @ Ainv * scale[None, :]
    cond = dmax / float(d[0]) if d[0] > 0.0 and dmax > 0.0 else float('inf')
    return WeightedInverse(mat, cond, d, V)


def least_change_step(eta: FloatArray, gamma: FloatArray, scale: FloatArray,
                      r: FloatArray) -> FloatArray:
    """Return ``Gamma eta^T (eta Gamma eta^T)^-1 r`` by one (lightly regularized) solve.

    The cheap form of :func:`weighted_pinv` applied to one vector, for the candidate step
    of the approaching/departing rule (only its signs are used). The regularization,
    1e-12 of the trace, keeps the solve finite when ``gamma`` zeroes a direction.
    """
    se = eta * scale[:, None]
    A = (se * gamma) @ se.T
    A[np.diag_indices_from(A)] += 1e-12 * float(np.trace(A)) + 1e-300
    return np.asarray(gamma * (se.T @ np.linalg.solve(A, scale * r)), dtype=np.float64)


def lost_directions(eigenvalues: FloatArray, eigenvectors: FloatArray, tolerance: float
                    ) -> list[FloatArray]:
    """Return the (scaled-coordinate) eigenvectors whose eigenvalue is below tolerance.

    These are the combinations of generalized accelerations that the weighted actuators
    cannot produce (left null space of ``S eta Gamma^(1/2)``).
    """
    dmax = float(eigenvalues[-1])
    if dmax <= 0.0:
        return [eigenvectors[:, i].copy() for i in range(eigenvalues.size)]
    return [eigenvectors[:, i].copy() for i in range(eigenvalues.size)
            if eigenvalues[i] < tolerance * dmax]


@dataclass(frozen=True)
class BoxLsqResult:
    """Result of :func:`box_lsq`: the solution, iterations, and whether it converged."""

    x: FloatArray
    iterations: int
    converged: bool


def box_lsq(Q: FloatArray, g: FloatArray, lo: FloatArray, hi: FloatArray,
            x0: FloatArray, max_iter: int = 60) -> BoxLsqResult:
    """Minimize ``1/2 x^T Q x - g^T x`` subject to ``lo <= x <= hi`` (primal active set).

    ``Q`` must be symmetric positive definite (the allocation adds a regularization
    term, so it is). Start from ``clip(x0)`` (feasible); each iteration solves the
    equality-constrained problem on the free variables, steps to the first bound it
    would cross (which then joins the active set) or, at a stationary point, releases
    the active bound with the most negative multiplier (Nocedal & Wright, Numerical
    Optimization, 2006, Alg. 16.3). The iterate is always feasible, so even an early
    stop returns a point inside the box.

    Parameters
    ----------
    Q : (p, p) SPD Hessian.
    g : (p,) linear term.
    lo, hi : (p,) bounds, ``lo <= hi`` (``lo == hi`` fixes a variable).
    x0 : (p,) start.
    max_iter : iteration limit.
    """
    x = np.minimum(np.maximum(x0, lo), hi)
    fixed = lo >= hi
    at_lo = (x <= lo) & ~fixed
    at_hi = (x >= hi) & ~fixed
    active = fixed | at_lo | at_hi
    for it in range(1, max_iter + 1):
        free = ~active
        if np.any(free):
            rhs = g[free] - Q[np.ix_(free, active)] @ x[active]
            xf = np.linalg.solve(Q[np.ix_(free, free)], rhs)
            step = xf - x[free]
            lo_f, hi_f, x_f = lo[free], hi[free], x[free]
            alpha = 1.0
            blocking = -1
            for j in range(step.size):
                if step[j] > 0.0 and x_f[j] + step[j] > hi_f[j]:
                    a = (hi_f[j] - x_f[j]) / step[j]
                elif step[j] < 0.0 and x_f[j] + step[j] < lo_f[j]:
                    a = (lo_f[j] - x_f[j]) / step[j]
                else:
                    continue
                if a < alpha:
                    alpha, blocking = a, j
            x_new = x_f + alpha * step
            x[free] = np.minimum(np.maximum(x_new, lo_f), hi_f)
            if blocking >= 0:
                idx = np.flatnonzero(free)[blocking]
                active[idx] = True
                at_hi[idx] = step[blocking] > 0.0
                at_lo[idx] = step[blocking] < 0.0
                continue
        # Stationary on the free set: check the multipliers of the active bounds.
        grad = Q @ x - g
        # At a lower bound the multiplier is grad_i (>= 0 needed), at an upper -grad_i.
        mult = np.where(at_lo, grad, np.where(at_hi, -grad, np.inf))
        mult[fixed] = np.inf
        j = int(np.argmin(mult))
        if mult[j] >= -1e-12 * (1.0 + float(np.abs(g).max())):
            return BoxLsqResult(x, it, True)
        active[j] = at_lo[j] = at_hi[j] = False
    return BoxLsqResult(x, max_iter, False)


# --------------------------------------------------------------------------------------
# The box LSQ with equalities as the package computed it before issue 17's fourth
# session (commit c2fe41f): the KKT system of each active-set iteration solved by an SVD
# least squares (``np.linalg.lstsq``). The kernels now solve it by the range space
# (Cholesky of the free Hessian and the Schur complement). The strict priority built on
# it is checked against SciPy and brute force instead (test_allocator_kernels.py).
# --------------------------------------------------------------------------------------
def box_lsq_equality(Q: FloatArray, g: FloatArray, C: FloatArray, lo: FloatArray,
                     hi: FloatArray, x0: FloatArray, max_iter: int = 60) -> BoxLsqResult:
    """Minimize ``1/2 x^T Q x - g^T x`` on ``lo <= x <= hi`` with ``C x = C x0``.

    The previous ``kernels.box_lsq_kernel``: primal active set (Nocedal & Wright
    Alg. 16.3), each step from ``[Q_ff C_f^T; C_f 0] [s; lambda] = [-grad_f; 0]`` by
    least squares; ``x0`` feasible.
    """
    x = np.minimum(np.maximum(x0, lo), hi)
    fixed = lo >= hi
    at_lo = (x <= lo) & ~fixed
    at_hi = (x >= hi) & ~fixed & ~at_lo
    active = fixed | at_lo | at_hi
    gscale = 1.0 + np.max(np.abs(g)) + np.max(np.abs(Q @ x))
    m = C.shape[0]
    for it in range(1, max_iter + 1):
        idx = np.flatnonzero(~active)
        grad = Q @ x - g
        lam = np.zeros(m)
        if idx.size:
            nf = idx.size
            K = np.zeros((nf + m, nf + m))
            K[:nf, :nf] = Q[np.ix_(idx, idx)]
            K[:nf, nf:] = C[:, idx].T
            K[nf:, :nf] = C[:, idx]
            sol = np.linalg.lstsq(K, np.concatenate([-grad[idx], np.zeros(m)]), rcond=1e-13)[0]
            step, lam = sol[:nf], sol[nf:]
            if np.max(np.abs(step)) > 1e-13 * (1.0 + np.max(np.abs(x))):
                alpha, blocking = 1.0, -1
                for a, i in enumerate(idx):
                    if step[a] > 0.0 and x[i] + step[a] > hi[i]:
                        al = (hi[i] - x[i]) / step[a]
                    elif step[a] < 0.0 and x[i] + step[a] < lo[i]:
                        al = (lo[i] - x[i]) / step[a]
                    else:
                        continue
                    if al < alpha:
                        alpha, blocking = al, a
                x[idx] = np.minimum(np.maximum(x[idx] + alpha * step, lo[idx]), hi[idx])
                if blocking >= 0:
                    ib = idx[blocking]
                    active[ib] = True
                    at_hi[ib] = step[blocking] > 0.0
                    at_lo[ib] = step[blocking] < 0.0
                    continue
                grad = Q @ x - g
        mult = grad + C.T @ lam
        mu = np.where(at_lo, mult, np.where(at_hi, -mult, np.inf))
        mu[fixed] = np.inf
        j = int(np.argmin(mu))
        if not np.isfinite(mu[j]) or mu[j] >= -1e-12 * gscale:
            return BoxLsqResult(x, it, True)
        active[j] = at_lo[j] = at_hi[j] = False
    return BoxLsqResult(x, max_iter, False)
