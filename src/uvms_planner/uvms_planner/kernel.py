"""Compiled (numba) integration of the joint-space reference (Eqs. 3-7, 24, 25).

One call integrates the whole plan: per step the model's kinematics, ``Jdot`` by a
second-order backward difference of ``J`` along the plan, the drag gradient, one range
basis per band and the band chain (realizability), then a constant-acceleration step.
Calling the model's compiled kernels from inside the loop avoids the 5-15 us Python cost
per model call.
"""

from __future__ import annotations

from typing import cast

import numba
import numpy as np

from uvms_model import KernelArrays
from uvms_model import kernels as mk
from uvms_model.angles import wrap_angle_jit

_jit = numba.njit(cache=True, nogil=True)
# the model's drag-term mask as a typed value: a Python-int literal would make numba compile
# a separate specialization of the model's bias kernel (and of its RNEA) for it
_TERM_DRAG = cast(int, np.int64(mk.TERM_DRAG))  # cast for mypy: the kernel takes an int

POLICY_REASSIGN = 0
POLICY_FILTER = 1


@_jit
def _mv(a: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Return ``a x`` for small matrices (loops: numba's BLAS call costs about 1 us)."""
    p, r = a.shape
    out = np.empty(p)
    for i in range(p):
        acc = 0.0
        for k in range(r):
            acc += a[i, k] * x[k]
        out[i] = acc
    return out


@_jit
def _mtv(a: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Return ``a^T x`` for small matrices."""
    p, r = a.shape
    out = np.zeros(r)
    for i in range(p):
        xi = x[i]
        for k in range(r):
            out[k] += a[i, k] * xi
    return out


@_jit
def _mm(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Return ``a b`` for small matrices."""
    p, r = a.shape
    c = b.shape[1]
    out = np.zeros((p, c))
    for i in range(p):
        for k in range(r):
            aik = a[i, k]
            for j in range(c):
                out[i, j] += aik * b[k, j]
    return out


@_jit
def _gram(a: np.ndarray) -> np.ndarray:
    """Return ``a a^T`` for a small matrix."""
    p, r = a.shape
    g = np.empty((p, p))
    for i in range(p):
        for j in range(i, p):
            acc = 0.0
            for k in range(r):
                acc += a[i, k] * a[j, k]
            g[i, j] = acc
            g[j, i] = acc
    return g


@_jit
def _jacobi_eig(g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues (descending) and eigenvectors of a small symmetric matrix (cyclic Jacobi).

    numba's LAPACK SVD of a 3 x 9 matrix costs about 40 us per call (copies, workspace
    queries); Jacobi sweeps on the m x m Gram matrix ``A A^T`` (m <= 6) take about 1 us.
    """
    m = g.shape[0]
    a = g.copy()
    v = np.eye(m)
    for _ in range(30):
        off = 0.0
        for i in range(m):
            for j in range(i + 1, m):
                off += a[i, j] * a[i, j]
        if off <= 1e-30 * (np.trace(a) ** 2 + 1e-300):
            break
        for p in range(m):
            for r in range(p + 1, m):
                if a[p, r] == 0.0:
                    continue
                theta = (a[r, r] - a[p, p]) / (2.0 * a[p, r])
                t = (1.0 if theta >= 0.0 else -1.0) / (abs(theta) + np.sqrt(theta * theta + 1.0))
                c = 1.0 / np.sqrt(t * t + 1.0)
                s = t * c
                for k in range(m):
                    akp = a[k, p]
                    akr = a[k, r]
                    a[k, p] = c * akp - s * akr
                    a[k, r] = s * akp + c * akr
                for k in range(m):
                    apk = a[p, k]
                    ark = a[r, k]
                    a[p, k] = c * apk - s * ark
                    a[r, k] = s * apk + c * ark
                for k in range(m):
                    vkp = v[k, p]
                    vkr = v[k, r]
                    v[k, p] = c * vkp - s * vkr
                    v[k, r] = s * vkp + c * vkr
    lam = np.empty(m)
    for i in range(m):
        lam[i] = a[i, i]
    order = np.argsort(-lam)
    return lam[order], v[:, order]


@_jit
def retained_rank(lam: np.ndarray, rank_tol: float) -> tuple[int, float]:
    """Apply the rank rule: how many singular values a band matrix keeps, and the least.

    ``lam`` are the eigenvalues of ``a a^T`` in descending order (:func:`_jacobi_eig`),
    ``s_i = sqrt(max(lam_i, 0))``; ``s_i`` is retained when ``s_i > rank_tol s_max`` and
    ``s_i > 1e-12`` (the retained ones are the first ``r``: ``s`` descends). Returns ``r``
    and ``sigma_min = s_r`` (0 when ``r = 0``). Directions below it are lost exactly
    (e.g. the planar arm's lateral one), reassigned or removed by the band chain.
    """
    smax = np.sqrt(max(lam[0], 0.0))
    r = 0
    for i in range(lam.shape[0]):
        si = np.sqrt(max(lam[i], 0.0))
        if si > rank_tol * smax and si > 1e-12:
            r += 1
    smin = np.sqrt(max(lam[r - 1], 0.0)) if r > 0 else 0.0
    return r, smin


@_jit
def damping_schedule(sigma_min: float, threshold: float, max_damping: float) -> float:
    """Squared damping factor ``lambda^2`` of the damped least-squares inverse.

    Chiaverini (1997), after Nakamura & Hanafusa (1986)::

        lambda^2 = 0                                          sigma_min >= eps
        lambda^2 = (1 - (sigma_min / eps)^2) lambda_max^2      sigma_min <  eps

    ``sigma_min`` is the smallest retained singular value of the band matrix
    ``A = J W^-1/2`` (m/rad for unit weights), ``eps`` = ``threshold``, ``lambda_max`` =
    ``max_damping`` (same unit). ``threshold <= 0`` switches damping off.
    """
    if threshold <= 0.0 or sigma_min >= threshold:
        return 0.0
    r = sigma_min / threshold
    return (1.0 - r * r) * max_damping * max_damping


@_jit
def _band_factors(a: np.ndarray, rank_tol: float, threshold: float, max_damping: float
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, int,
                             float, float]:
    """Return the m x m factors of :func:`damped_band_inverse` (used by the kernel's step).

    Returns ``G = a a^T``, ``U`` (eigenvectors, descending), ``P_r = U_r U_r^T``,
    ``M = U_r S_r^-2 U_r^T``, ``M_d = U_r (S_r^2 + lambda^2)^-1 U_r^T``, ``r``,
    ``sigma_min`` and ``lambda^2``: ``a^+ = a^T M``, ``a^# = a^T M_d``,
    ``a a^# = G M_d``.
    """
    g = _gram(a)
    lam, u = _jacobi_eig(g)
    m = g.shape[0]
    r, smin = retained_rank(lam, rank_tol)
    lam2 = damping_schedule(smin, threshold, max_damping)
    pr = np.zeros((m, m))
    mi = np.zeros((m, m))
    md = np.zeros((m, m))
    for i in range(r):
        wi = 1.0 / lam[i]
        wd = 1.0 / (lam[i] + lam2)
        for p in range(m):
            for c in range(m):
                uu = u[p, i] * u[c, i]
                pr[p, c] += uu
                mi[p, c] += uu * wi
                md[p, c] += uu * wd
    return g, u, pr, mi, md, r, smin, lam2


@_jit
def damped_band_inverse(a: np.ndarray, rank_tol: float, threshold: float,
                        max_damping: float
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, float]:
    """Range basis, exact and damped pseudoinverses of a band matrix ``a`` (m x k).

    With ``a a^T = U S^2 U^T`` and the rank ``r`` of :func:`retained_rank`
    (``s_i > rank_tol s_max``, directions below it are lost exactly, e.g. the planar arm's
    lateral one):

    ``a^+ = a^T U_r S_r^-2 U_r^T`` (exact, for the null-space projector ``I - a^+ a``),
    ``a^# = a^T U_r (S_r^2 + lambda^2 I)^-1 U_r^T`` (damped least squares,
    ``lambda^2`` from :func:`damping_schedule` on ``sigma_min = s_r``). For full rank
    ``a^# = a^T (a a^T + lambda^2 I)^-1`` (Wampler 1986; Nakamura & Hanafusa 1986). The
    task part that ``a^#`` realizes is ``a a^# = U_r S_r^2 (S_r^2 + lambda^2)^-1 U_r^T``;
    the rest, ``(I - a a^#) xdd``, is what damping withheld (reassigned or removed, and
    reported, like the exact rank loss). ``a^#`` is bounded by ``1 / (2 lambda)``.

    Returns
    -------
    ur : (m, r) array
    apinv, apinv_damped : (k, m) arrays
    sigma_min : float
        Smallest retained singular value (0 if ``r = 0``).
    lam2 : float
        ``lambda^2`` used.
    """
    _, u, _, mi, md, r, smin, lam2 = _band_factors(a, rank_tol, threshold, max_damping)
    ur = np.ascontiguousarray(u[:, :r])
    return ur, _mm(a.T.copy(), mi), _mm(a.T.copy(), md), smin, lam2


@_jit
def _band_sigma_min(q: np.ndarray, rows: np.ndarray, sw: np.ndarray, rank_tol: float,
                    tree: np.ndarray, axes: np.ndarray, ee: np.ndarray) -> float:
    """``sigma_min`` of the band matrix ``J(q) W^-1/2`` (:func:`retained_rank`)."""
    _, jr = task_kinematics(q, rows, tree, axes, ee)
    lam, _ = _jacobi_eig(_gram(jr * sw))
    return retained_rank(lam, rank_tol)[1]


@_jit
def singularity_gradient(q: np.ndarray, rows: np.ndarray, sw: np.ndarray, rank_tol: float,
                         tree: np.ndarray, axes: np.ndarray, ee: np.ndarray) -> np.ndarray:
    """``d sigma_min / dq`` of the band matrix ``J W^-1/2`` (central differences).

    Only coordinates the band moves (``sw > 0``) and not the vehicle position (the task
    Jacobian does not depend on it) are differenced: 2 kinematics calls each.
    """
    n = q.shape[0]
    g = np.zeros(n)
    qq = q.copy()
    step = 1e-6
    for i in range(3, n):
        if sw[i] == 0.0:
            continue
        qq[i] = q[i] + step
        sp = _band_sigma_min(qq, rows, sw, rank_tol, tree, axes, ee)
        qq[i] = q[i] - step
        sm = _band_sigma_min(qq, rows, sw, rank_tol, tree, axes, ee)
        qq[i] = q[i]
        g[i] = (sp - sm) / (2.0 * step)
    return g


@_jit
def task_kinematics(q: np.ndarray, rows: np.ndarray, tree: np.ndarray, axes: np.ndarray,
          ee: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Task coordinates ``x`` (rows ``rows`` of the model's task vector), ``J = dx/dq`` (Eq. 3).

    The same kinematics as ``uvms_model.kernels.end_effector_kinematics`` (its
    ``kinematics`` for the frames and its ``geometric_jacobian_into`` w.r.t. the
    quasi-velocities; orientation rows through the Euler-rate matrix, times ``B^-1``),
    fused for the planner's step: only the requested rows, explicit loops instead of
    small BLAS calls, and no ``Jdot qdot`` (the planner differences ``J`` along the plan).
    Equal to the model's to rounding (tested). Raises ``ValueError`` on a non-finite
    ``q`` (a diverged reference), as the model does.
    """
    dof = q.shape[0]
    for i in range(dof):
        if not np.isfinite(q[i]):
            raise ValueError("end_effector_kinematics: q and qdot must be finite")
    nb = tree.shape[0]
    xforms = np.empty((nb + 1, 4, 3))
    rot_world = np.empty((nb + 1, 3, 3))
    pos_world = np.empty((nb + 1, 3))
    mk.kinematics(q, tree, axes, ee, xforms, rot_world, pos_world)
    p_ee = pos_world[nb]
    r_ee = rot_world[nb]
    # geometric Jacobian in world_ned w.r.t. the quasi-velocities w (6 x dof)
    jg = np.empty((6, dof))
    mk.geometric_jacobian_into(axes, rot_world, pos_world, jg)
    rpy = mk.rpy_from_rotation(r_ee)
    binv = mk.velocity_transform_inverse(q)
    m = rows.shape[0]
    x = np.empty(m)
    jr = np.zeros((m, dof))
    a = np.zeros((3, 3))
    rot_rows = False
    for i in range(m):
        rot_rows = rot_rows or rows[i] >= 3
    if rot_rows:
        # orientation rows: Euler rates = T(rpy_ee) R_ee^T omega_world
        t_ee = mk.euler_rate_matrix(rpy[0], rpy[1])
        for i in range(3):
            for j in range(3):
                a[i, j] = t_ee[i, 0] * r_ee[j, 0] + t_ee[i, 1] * r_ee[j, 1] + \
                    t_ee[i, 2] * r_ee[j, 2]
    roww = np.empty(dof)
    for i in range(m):
        r = rows[i]
        if r < 3:
            x[i] = p_ee[r]
            for c in range(dof):
                roww[c] = jg[r, c]
        else:
            x[i] = rpy[r - 3]
            for c in range(dof):
                roww[c] = a[r - 3, 0] * jg[3, c] + a[r - 3, 1] * jg[4, c] + \
                    a[r - 3, 2] * jg[5, c]
        for c in range(dof):
            acc = 0.0
            for ll in range(dof):
                acc += roww[ll] * binv[ll, c]
            jr[i, c] = acc
    return x, jr


@_jit
def _drag_power(q: np.ndarray, qd: np.ndarray, tree: np.ndarray, axes: np.ndarray,
                inertia: np.ndarray, restoring: np.ndarray, drag6: np.ndarray,
                strip: np.ndarray, ee: np.ndarray, gdir: np.ndarray, added: np.ndarray,
                current: np.ndarray) -> float:
    w = _mv(mk.velocity_transform_inverse(q), qd)
    d = mk.bias(q, w, tree, axes, inertia, restoring, drag6, strip, ee, gdir, _TERM_DRAG,
                added, current)
    return float(np.sum(w * d))


@_jit
def drag_gradient(q: np.ndarray, qd: np.ndarray, position_time: float, tree: np.ndarray,
                  axes: np.ndarray, inertia: np.ndarray, restoring: np.ndarray,
                  drag6: np.ndarray, strip: np.ndarray, ee: np.ndarray,
                  gdir: np.ndarray, added: np.ndarray, current: np.ndarray) -> np.ndarray:
    """Gradient of the drag power ``p = w . D(q, w) w`` (W), ``w = B^-1 qdot`` (Sec. 2.4).

    ``dp/dqdot = B^-T (d + (dd/dw)^T w)``: the model's drag forces derive from a
    dissipation function (every strip and hull term is ``b v`` or ``c |v| v``), so
    ``dd/dw`` is symmetric and ``(dd/dw)^T w = (dd/dw) w = d_lin + 2 d_quad`` (Euler's
    theorem on the degree-1 and degree-2 parts); with ``d(2w) = 2 d_lin + 4 d_quad`` this is
    ``d(2w) / 2``, exactly, from one more drag evaluation.
    With ``position_time > 0`` (s) the gradient adds ``position_time * dp/dq``
    (central differences over roll, pitch and the joints; ``p`` does not depend on the
    position or the yaw of the vehicle: no current).
    """
    binv = mk.velocity_transform_inverse(q)
    w = _mv(binv, qd)
    d = mk.bias(q, w, tree, axes, inertia, restoring, drag6, strip, ee, gdir, _TERM_DRAG,
                added, current)
    d2 = mk.bias(q, 2.0 * w, tree, axes, inertia, restoring, drag6, strip, ee, gdir,
                 _TERM_DRAG, added, current)
    # d = d_lin + d_quad, degree 1 and 2 in w: (dd/dw) w = d_lin + 2 d_quad = d(2w) / 2
    gw = d + 0.5 * d2
    g = _mtv(binv, gw)
    if position_time > 0.0:
        n = q.shape[0]
        qq = q.copy()
        for i in range(3, n):
            if i == 5:
                continue
            step = 1e-6
            qq[i] = q[i] + step
            pp = _drag_power(qq, qd, tree, axes, inertia, restoring, drag6, strip, ee, gdir,
                             added, current)
            qq[i] = q[i] - step
            pm = _drag_power(qq, qd, tree, axes, inertia, restoring, drag6, strip, ee, gdir,
                             added, current)
            qq[i] = q[i]
            g[i] += position_time * (pp - pm) / (2.0 * step)
    return g


# --- the integration of the plan ------------------------------------------------------------
# Indices of the packed scalar parameters of :func:`integrate` (``gains``, float64) ...
G_K_EXCHANGE, G_D_EXCHANGE, G_KP, G_KD, G_K_POST, G_D_POST, G_POSITION_TIME = 0, 1, 2, 3, 4, 5, 6
G_RANK_TOL, G_SING_THRESHOLD, G_SING_MAX_DAMPING, G_AVOID_THRESHOLD, G_AVOID_GAIN = (
    7, 8, 9, 10, 11)
N_GAINS = 12
# ... and of the integer ones (``ints``, int64): rates, policy and the input segments
I_DRAG_EVERY, I_AVOID_EVERY, I_POLICY, I_N_IN, I_PER, I_N_PERIODIC, I_OFFSET = (
    0, 1, 2, 3, 4, 5, 6)
N_INTS = 7


@_jit
def input_index(k: int, seg: np.ndarray) -> int:
    """Row of the path inputs that step ``k`` reads (lead-in, periodic, lead-out).

    ``seg = [n_in, per, n_periodic, offset]`` (``PhaseTiming.ints()``; in the kernel's
    ``ints`` at ``I_N_IN..I_OFFSET``). The inputs hold ``n_in`` lead-in samples, one
    period of ``per`` samples and the lead-out (with the plan's last sample): step
    ``k < n_in`` reads row ``k``; the periodic part (``n_periodic`` steps) reads row
    ``n_in + (k - n_in + offset) % per``, ``offset`` = the path phase (in steps) where the
    lead-in ends; the rest reads the lead-out rows in order. The inputs cost one period,
    whatever the plan's length.
    """
    n_in, per, n_periodic, offset = seg[0], seg[1], seg[2], seg[3]
    if k < n_in:
        return k
    kk = k - n_in
    if kk < n_periodic:
        return n_in + (kk + offset) % per
    return n_in + per + kk - n_periodic


@_jit
def input_indices(n: int, seg: np.ndarray) -> np.ndarray:
    """:func:`input_index` of every step ``0..n-1`` (int64, ``n``)."""
    out = np.empty(n, np.int64)
    for k in range(n):
        out[k] = input_index(k, seg)
    return out


@_jit
def _jdot(k: int, q: np.ndarray, qd: np.ndarray, jr: np.ndarray, j_prev1: np.ndarray,
          j_prev2: np.ndarray, dt: float, rows: np.ndarray, tree: np.ndarray,
          axes: np.ndarray, ee: np.ndarray) -> np.ndarray:
    """``Jdot`` along the plan: second-order backward difference of ``J`` (Eq. 4's term).

    The first two steps difference along ``qdot`` instead (two kinematics calls).
    """
    if k >= 2:
        return (3.0 * jr - 4.0 * j_prev1 + j_prev2) / (2.0 * dt)
    eps = 1e-6
    _, jp = task_kinematics(q + eps * qd, rows, tree, axes, ee)
    _, jm = task_kinematics(q - eps * qd, rows, tree, axes, ee)
    return (jp - jm) / (2.0 * eps)


@_jit
def _avoidance(q: np.ndarray, smin: float, sw: np.ndarray, rows: np.ndarray, dt: float,
               gains: np.ndarray, every: int, state: np.ndarray, age: np.ndarray,
               tree: np.ndarray, axes: np.ndarray, ee: np.ndarray) -> np.ndarray:
    """Singularity-avoidance null-space acceleration ``-dV/dq`` (docs/planner.md item 9).

    ``V = k/2 (1 - s/s_a)_+^2`` on the fastest band's smallest retained singular value
    ``s``; ``ds/dq`` differenced every ``every`` steps while active and linearly
    extrapolated between (``state`` = [last gradient; its rate], ``age[0]`` = steps since,
    -1 when inactive).
    """
    dof = q.shape[0]
    s_a = gains[G_AVOID_THRESHOLD]
    if smin >= s_a:
        age[0] = -1
        return np.zeros(dof)
    if age[0] < 0 or age[0] >= every:
        gs = singularity_gradient(q, rows, sw, gains[G_RANK_TOL], tree, axes, ee)
        if age[0] >= 0:
            state[1] = (gs - state[0]) / (every * dt)
        else:
            state[1] = 0.0
        state[0] = gs
        age[0] = 0
    g_now = state[0] + (age[0] * dt) * state[1]
    age[0] += 1
    return (gains[G_AVOID_GAIN] * (1.0 - smin / s_a) / s_a) * g_now


@_jit
def null_space_acceleration(q: np.ndarray, qd_j: np.ndarray, q_rest: np.ndarray,
                            kappa_j: float, grad: np.ndarray, avoid: np.ndarray,
                            gains: np.ndarray) -> np.ndarray:
    """``phidd_j`` of Eqs. 24-25: drag (Sec. 2.4), posture pull and avoidance.

    ``phidd_j = -kappa_j grad p - k_post (q - q_rest) - d_post qdot_j - dV/dq``
    (1/s^2 units per coordinate; ``grad`` from :func:`drag_gradient`).
    """
    return (-kappa_j * grad - gains[G_K_POST] * (q - q_rest) - gains[G_D_POST] * qd_j
            + avoid)


@_jit
def _band_step(jr: np.ndarray, winv_j: np.ndarray, gains: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                          np.ndarray, float, float]:
    """Band ``j``'s matrix ``A = J W_j^-1/2`` and its factors, for both band chains.

    Returns ``A``, ``W_j^-1/2`` (``sw``), ``P_r``, ``M``, ``M_d`` (:func:`_band_factors`),
    the damped projector ``A A^# = G M_d`` (the part of a task vector the band
    realizes; ``P_r`` undamped), ``sigma_min`` and ``lambda^2``.
    """
    sw = np.sqrt(winv_j)
    a = jr * sw
    g, _, pr, mi, md, _, smin, lam2 = _band_factors(
        a, gains[G_RANK_TOL], gains[G_SING_THRESHOLD], gains[G_SING_MAX_DAMPING])
    return a, sw, pr, mi, md, _mm(g, md), smin, lam2


@_jit
def damped_band_solution(a: np.ndarray, sw: np.ndarray, md: np.ndarray, v: np.ndarray
                         ) -> np.ndarray:
    """``J^#_Wj v = W_j^-1/2 A^# v``, ``A^# = A^T M_d`` (Eqs. 3 and 6 per band, damped).

    A task velocity ``v`` gives the band's joint velocity (Eq. 3), a task acceleration
    the range part of its joint acceleration (Eqs. 4, 24).
    """
    return sw * _mtv(a, _mv(md, v))


@_jit
def initial_band_velocities(jr: np.ndarray, band_vel: np.ndarray, winv: np.ndarray,
                            gains: np.ndarray, policy: int) -> np.ndarray:
    """Eq. 3 at the plan's first sample: ``qdot_j(0) = J^#_Wj xdot_j(0)`` per band.

    The band chain of :func:`_band_chain` on velocities, fastest band first, with the
    same factors (:func:`_band_step`): what a band cannot realize goes to the next slower
    one (``reassign``) or is dropped (``filter``). ``jr`` (m, dof) is ``J`` at the initial
    state, ``band_vel`` (nb, m) the bands' task velocities there (zero for a plan that
    starts at rest: the lead-in). Returns (nb, dof).
    """
    nb, dof = winv.shape
    out = np.zeros((nb, dof))
    carry = np.zeros(jr.shape[0])
    for j in range(nb - 1, -1, -1):
        a, sw, _, _, md, proj, _, _ = _band_step(jr, winv[j], gains)
        need = band_vel[j] + carry if policy == POLICY_REASSIGN else band_vel[j].copy()
        carry = need - _mv(proj, need)
        out[j] = damped_band_solution(a, sw, md, need)
    return out


@_jit
def band_acceleration(a: np.ndarray, sw: np.ndarray, mi: np.ndarray, md: np.ndarray,
                      task_acc: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """Eq. 24 (Eq. 25 for the second band; any number of bands), with ``A = J W^-1/2``.

    Without the null-space term this is Eq. 4, and Eq. 6 per band with ``Jdot qdot_j``
    in place of the printed ``Jdot xdot_j`` (NOTES.md: the band terms then sum to
    ``Jdot qdot``).

    ``qdd_j = W^-1/2 A^# task_acc + W^-1/2 (I - A^+ A) W^-1/2 phidd_j`` where
    ``task_acc = xdd_j - Jdot qdot_j (+ reassigned and CLIK terms)``, ``A^# = A^T M_d``
    (damped least squares, :func:`damped_band_inverse`), ``A^+ = A^T M``: ``W^-1/2 A^+``
    is the weighted pseudoinverse ``J^+_W = W^-1 J^T (J W^-1 J^T)^-1`` of Eqs. 3-4 and the
    null-space term is multiplied by ``W^-1/2`` on both sides, so a frozen coordinate
    (zero inverse weight) is not moved by it either.
    """
    qj = damped_band_solution(a, sw, md, task_acc)
    phim = sw * phi
    return qj + sw * (phim - _mtv(a, _mv(mi, _mv(a, phim))))


@_jit
def _record_damping(lam2: float, pr: np.ndarray, need: np.ndarray, real: np.ndarray,
                    damped_sq: np.ndarray, damped_peak: np.ndarray) -> None:
    """Accumulate the task acceleration that damping withheld in one band."""
    if lam2 <= 0.0:
        return
    withheld = _mv(pr, need) - real
    for i in range(need.shape[0]):
        damped_sq[i] += withheld[i] * withheld[i]
        damped_peak[i] = max(damped_peak[i], abs(withheld[i]))


@_jit
def _band_chain(k: int, q: np.ndarray, jr: np.ndarray, jdot: np.ndarray, qdb: np.ndarray,
                corr: np.ndarray, grad: np.ndarray, band_acc_k: np.ndarray,
                band_vel_k: np.ndarray, winv: np.ndarray, kappa: np.ndarray,
                q_rest: np.ndarray, dint: np.ndarray, dvel: np.ndarray, qddb: np.ndarray,
                gains: np.ndarray, ints: np.ndarray, dt: float, rows: np.ndarray,
                avoid_state: np.ndarray, avoid_age: np.ndarray, out: tuple,
                tree: np.ndarray, axes: np.ndarray, ee: np.ndarray) -> np.ndarray:
    """One step of the bands, fastest first (Eqs. 6-7, 24-25); writes ``qddb``.

    Each band's task acceleration ``xdd_j - Jdot qdot_j`` minus the band-share feedback
    ``d_exchange d_j + k_exchange D_j`` (plus, with ``reassign``, what the faster bands
    could not realize) goes through :func:`band_acceleration`; the CLIK correction
    enters the fastest band and is always reassigned. Returns the task acceleration the
    filter removed (``filter``; zero with ``reassign``).
    """
    unreal, lost, sigma_out, lam2_out, damped_sq, damped_peak = out
    nb, m = winv.shape[0], rows.shape[0]
    policy = ints[I_POLICY]
    carry_n, carry_c, removed = np.zeros(m), np.zeros(m), np.zeros(m)
    avoid = np.zeros(q.shape[0])
    for j in range(nb - 1, -1, -1):
        a, sw, pr, mi, md, proj, smin, lam2 = _band_step(jr, winv[j], gains)
        sigma_out[j, k] = smin
        lam2_out[j, k] = lam2
        if j == nb - 1 and gains[G_AVOID_GAIN] > 0.0:
            avoid = _avoidance(q, smin, sw, rows, dt, gains, ints[I_AVOID_EVERY],
                               avoid_state, avoid_age, tree, axes, ee)
        dvel[j] = _mv(jr, qdb[j]) - band_vel_k[j]
        if policy == POLICY_FILTER:  # only the realizable share feeds back
            dvel[j] = _mv(pr, dvel[j])
            dint[j] = _mv(pr, dint[j])
        nominal = (band_acc_k[j] - _mv(jdot, qdb[j]) - gains[G_D_EXCHANGE] * dvel[j]
                   - gains[G_K_EXCHANGE] * dint[j])
        need = nominal + carry_n if policy == POLICY_REASSIGN else nominal
        real = _mv(proj, need)
        _record_damping(lam2, pr, need, real, damped_sq[j], damped_peak[j])
        if policy == POLICY_REASSIGN:
            carry_n = need - real
            unreal[j, k] = carry_n
        else:
            unreal[j, k] = nominal - real
            removed += nominal - real
        cneed = carry_c + (corr if j == nb - 1 else np.zeros(m))
        carry_c = cneed - _mv(proj, cneed)
        phi = null_space_acceleration(q, qdb[j], q_rest, kappa[j], grad, avoid, gains)
        qddb[j] = band_acceleration(a, sw, mi, md, need + cneed, phi)
    lost[k] = carry_n + carry_c
    return removed


@_jit
def integrate(q0: np.ndarray, qdb0: np.ndarray, dt: float, n: int, rows: np.ndarray,
              inputs: tuple, gains: np.ndarray, ints: np.ndarray, winv: np.ndarray,
              kappa: np.ndarray, q_rest: np.ndarray, mdl: KernelArrays) -> tuple:
    """Integrate the band-wise joint accelerations of Eqs. 24-25 and sum them (Eq. 7).

    ``inputs = (band_acc, band_vel, x_ref, v_ref, a_ref)``: the bands' task accelerations
    and velocities (nb, L, m) and the target path, velocity and acceleration (L, m) over
    the rows of :func:`input_index` (lead-in, one period, lead-out). ``gains`` and
    ``ints`` are packed as ``G_*`` and ``I_*``; ``mdl`` is ``UvmsModel.kernel_arrays()``
    (read by field name).
    Per step: the task kinematics, ``Jdot`` (:func:`_jdot`), the CLIK correction
    ``kp e + kd edot`` on the summed reference (drift), the drag gradient every
    ``drag_every`` steps, the band chain (:func:`_band_chain`), then a
    constant-acceleration step of ``q`` and of each band's ``qdot_j`` (docs/planner.md).

    Returns
    -------
    q, qd, qdd : (n, dof); band_qd, band_qdd : (nb, n, dof)
    unrealized : (nb, n, m); lost : (n, m)
    x_target, x_fk, xd_fk : (n, m)
    sigma, lam2 : (nb, n); damped_sq, damped_peak : (nb, m)
    """
    tree, axes, inertia, restoring = mdl.tree, mdl.axes, mdl.inertia, mdl.restoring
    drag6, strip, ee, gdir = mdl.drag6, mdl.strip, mdl.ee, mdl.gravity_dir
    added, current = mdl.added, mdl.current
    band_acc, band_vel, x_ref, v_ref, a_ref = inputs
    dof, nb, m = q0.shape[0], winv.shape[0], rows.shape[0]
    q_out, qd_out, qdd_out = np.empty((n, dof)), np.empty((n, dof)), np.empty((n, dof))
    band_qd, band_qdd = np.empty((nb, n, dof)), np.empty((nb, n, dof))
    x_target, x_fk, xd_fk = np.empty((n, m)), np.empty((n, m)), np.empty((n, m))
    out = (np.zeros((nb, n, m)), np.zeros((n, m)), np.zeros((nb, n)), np.zeros((nb, n)),
           np.zeros((nb, m)), np.zeros((nb, m)))
    q, qdb = q0.copy(), qdb0.copy()
    xt, vt = x_ref[0].copy(), v_ref[0].copy()
    qddb, grad = np.zeros((nb, dof)), np.zeros(dof)
    dint, dvel = np.zeros((nb, m)), np.zeros((nb, m))
    j_prev1, j_prev2 = np.zeros((m, dof)), np.zeros((m, dof))
    avoid_state = np.zeros((2, dof))
    avoid_age = np.zeros(1, np.int64) - 1
    filt = ints[I_POLICY] == POLICY_FILTER
    seg = ints[I_N_IN:I_OFFSET + 1].copy()
    for k in range(n):
        qd = np.zeros(dof)
        for j in range(nb):
            qd += qdb[j]
        x, jr = task_kinematics(q, rows, tree, axes, ee)
        jdot = _jdot(k, q, qd, jr, j_prev1, j_prev2, dt, rows, tree, axes, ee)
        j_prev2, j_prev1 = j_prev1, jr
        xd = _mv(jr, qd)
        r = input_index(k, seg)
        if not filt:
            xt[:] = x_ref[r]
            vt[:] = v_ref[r]
        elif k == 0:
            vt[:] = xd
        e = xt - x
        for i in range(m):
            if rows[i] >= 3:
                e[i] = wrap_angle_jit(e[i])
        corr = gains[G_KP] * e + gains[G_KD] * (vt - xd)
        if np.any(kappa > 0.0) and k % ints[I_DRAG_EVERY] == 0:
            grad = drag_gradient(q, qd, gains[G_POSITION_TIME], tree, axes, inertia,
                                 restoring, drag6, strip, ee, gdir, added, current)
        removed = _band_chain(k, q, jr, jdot, qdb, corr, grad, band_acc[:, r], band_vel[:, r],
                              winv, kappa, q_rest, dint, dvel, qddb, gains, ints, dt, rows,
                              avoid_state, avoid_age, out, tree, axes, ee)
        qdd = np.zeros(dof)
        for j in range(nb):
            qdd += qddb[j]
        q_out[k] = q
        qd_out[k] = qd
        qdd_out[k] = qdd
        band_qd[:, k] = qdb
        band_qdd[:, k] = qddb
        x_target[k] = xt
        x_fk[k] = x
        xd_fk[k] = xd
        # constant acceleration over the step (consistent q, qd, qdd to O(dt^2))
        q = q + dt * qd + 0.5 * dt * dt * qdd
        for j in range(nb):
            qdb[j] = qdb[j] + dt * qddb[j]
            dint[j] = dint[j] + dt * dvel[j]
        if filt:
            # the filtered target, leaked slowly back to the requested path (the double
            # integral of the removed part is not periodic; the leak sits below every band)
            at = (a_ref[r] - removed - gains[G_D_EXCHANGE] * (vt - v_ref[r])
                  - gains[G_K_EXCHANGE] * (xt - x_ref[r]))
            xt = xt + dt * vt + 0.5 * dt * dt * at
            vt = vt + dt * at
    unreal, lost, sigma_out, lam2_out, damped_sq, damped_peak = out
    return (q_out, qd_out, qdd_out, band_qd, band_qdd, unreal, lost, x_target, x_fk, xd_fk,
            sigma_out, lam2_out, damped_sq, damped_peak)


@_jit
def generalized_forces(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, mdl: KernelArrays
                       ) -> np.ndarray:
    """Inverse dynamics along samples ``(K, 6+n)`` of ``q, dq/dt, d2q/dt2`` (Eqs. 8, 11-12).

    ``w = B^-1 qdot`` (Eq. 11), ``wdot = B^-1 (qddot - Bdot w)`` (Eq. 12),
    ``tau = M wdot + xi`` (Eq. 8; N, N m, body frame for the vehicle), one compiled loop
    over the samples; ``mdl`` is ``UvmsModel.kernel_arrays()`` (read by field name).
    """
    k, dof = q.shape
    tau = np.empty((k, dof))
    for i in range(k):
        qi = q[i].copy()
        binv = mk.velocity_transform_inverse(qi)
        w = _mv(binv, qd[i])
        bdot = mk.velocity_transform_dot(qi, w)
        wdot = _mv(binv, qdd[i] - _mv(bdot, w))
        tau[i] = mk.inverse_dynamics(qi, w, wdot, mdl.tree, mdl.axes, mdl.inertia,
                                     mdl.restoring, mdl.drag6, mdl.strip, mdl.ee,
                                     mdl.gravity_dir, mdl.added, mdl.current)
    return tau
