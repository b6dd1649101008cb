"""Compiled (numba) integration of the joint-space reference (Eqs. 7, 24, 25).

One call integrates the whole plan: per step the model's kinematics, ``Jdot`` by a
second-order backward difference of ``J`` along the plan, the drag gradient, one range
basis per band and the band chain (realizability), then a constant-acceleration step.
Calling the model's compiled kernels from inside the loop avoids the 5-15 us Python cost
per model call.
"""

from __future__ import annotations

import numba
import numpy as np

from uvms_model import kernels as mk

_jit = numba.njit(cache=True, nogil=True)

POLICY_REASSIGN = 0
POLICY_FILTER = 1


@_jit
def _wrap(a: float) -> float:
    return (a + np.pi) % (2.0 * np.pi) - np.pi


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
def range_basis(a: np.ndarray, rank_tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal basis ``U_r`` of ``range(a)`` and ``a^+`` (rank by ``s_i > tol s_max``).

    From ``a a^T = U S^2 U^T``: ``a^+ = a^T U_r S_r^-2 U_r^T``.
    """
    lam, u = _jacobi_eig(_gram(a))
    smax = np.sqrt(max(lam[0], 0.0))
    r = 0
    for i in range(lam.shape[0]):
        si = np.sqrt(max(lam[i], 0.0))
        if si > rank_tol * smax and si > 1e-12:
            r += 1
    ur = np.ascontiguousarray(u[:, :r])
    inv = np.zeros((r, r))
    for i in range(r):
        inv[i, i] = 1.0 / lam[i]
    apinv = a.T @ (ur @ inv @ ur.T)
    return ur, apinv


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
    smax = np.sqrt(max(lam[0], 0.0))
    r = 0
    for i in range(m):
        si = np.sqrt(max(lam[i], 0.0))
        if si > rank_tol * smax and si > 1e-12:
            r += 1
    smin = np.sqrt(max(lam[r - 1], 0.0)) if r > 0 else 0.0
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

    With ``a a^T = U S^2 U^T`` and the rank ``r`` of :func:`range_basis`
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
    _, jr = task_kinematics(q, rows, tree, axes, ee)
    lam, _ = _jacobi_eig(_gram(jr * sw))
    smax = np.sqrt(max(lam[0], 0.0))
    smin = 0.0
    for i in range(lam.shape[0]):
        si = np.sqrt(max(lam[i], 0.0))
        if si > rank_tol * smax and si > 1e-12:
            smin = si
    return smin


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
    """Task coordinates ``x`` (rows ``rows`` of the model's task vector) and ``J = dx/dq``.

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
    d = mk.bias(q, w, tree, axes, inertia, restoring, drag6, strip, ee, gdir, mk.TERM_DRAG,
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
    d = mk.bias(q, w, tree, axes, inertia, restoring, drag6, strip, ee, gdir, mk.TERM_DRAG,
                added, current)
    d2 = mk.bias(q, 2.0 * w, tree, axes, inertia, restoring, drag6, strip, ee, gdir,
                 mk.TERM_DRAG, added, current)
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


@_jit
def integrate(q0: np.ndarray, qdb0: np.ndarray, dt: float, n: int, per: int,
              rows: np.ndarray,
              band_acc: np.ndarray, band_vel: np.ndarray, k_exchange: float,
              d_exchange: float, x_ref: np.ndarray, v_ref: np.ndarray,
              a_ref: np.ndarray, winv: np.ndarray, kappa: np.ndarray, drag_on: bool,
              position_time: float, drag_every: int, k_post: float, d_post: float,
              q_rest: np.ndarray,
              policy: int, rank_tol: float, kp: float, kd: float,
              sing_threshold: float, sing_max_damping: float, avoid_threshold: float,
              avoid_gain: float, avoid_every: int, tree: np.ndarray,
              axes: np.ndarray, inertia: np.ndarray, restoring: np.ndarray,
              drag6: np.ndarray, strip: np.ndarray, ee: np.ndarray, gdir: np.ndarray,
              added: np.ndarray, current: np.ndarray
              ) -> tuple[np.ndarray, ...]:
    """Integrate the band-wise joint accelerations of Eqs. 24-25 and sum them (Eq. 7).

    Per band ``j`` (fastest first), with ``A_j = J W_j^-1/2`` and its SVD,
    ``qdd_j = W_j^-1/2 A_j^+ (xdd_j - Jdot qdot_j) + W_j^-1/2 (I - A_j^+ A_j) W_j^-1/2 phidd_j``
    (``J^+_W = W^-1/2 A^+``, the weighted pseudoinverse, rank-safe). The part of a band's
    task acceleration outside ``range(A_j)`` is handed to the next slower band
    (``policy`` reassign) or dropped (filter). A closed-loop inverse-kinematics term
    ``kp e + kd edot`` on the summed task error enters the fastest band and is always
    reassigned.
    ``phidd_j = -kappa_j grad p - k_post (q - q_rest) - d_post qdot_j + phidd_s``.

    Singularity robustness: every band maps with the damped inverse of
    :func:`damped_band_inverse` (``lambda^2`` of :func:`damping_schedule`, threshold
    ``sing_threshold``, ``lambda_max = sing_max_damping``); the part of the task
    acceleration that damping withholds goes down the same chain as the rank loss.
    ``phidd_s = avoid_gain (1 - s/s_a)_+ (d s/dq) / s_a`` is the gradient of the
    potential ``V = avoid_gain/2 (1 - s/s_a)_+^2`` in the smallest retained singular
    value ``s`` of the *fastest* band's matrix (``s_a = avoid_threshold``): inside the
    slower bands' null space it moves the fast subsystem away from its singularity while
    the slower ones keep the task (Case I: the vehicle takes over). ``s`` is the current
    step's; ``ds/dq`` is differenced every ``avoid_every`` steps while active and
    extrapolated linearly in between; zero when ``s >= s_a``.
    Reassigning with a time-varying projector does not keep each band's share periodic
    (the unrealizable part of a zero-mean acceleration need not have zero mean), so each
    band's task velocity error ``d_j = J qdot_j - xdot_j`` and its integral ``D_j`` feed
    back slowly: ``-d_exchange d_j - k_exchange D_j`` joins band ``j``'s task acceleration
    (through the same chain), returning drifted content to the band it came from.

    The path inputs ``band_acc, band_vel`` (nb, per, m) and ``x_ref, v_ref, a_ref``
    (per, m) cover one period of ``per`` steps; step ``k`` reads sample ``k % per``
    (the path is periodic: the inputs cost one period, whatever the plan's length).
    Every per-step product is an explicit loop over the small matrices (numba's BLAS
    call costs about 1 us each, several times the arithmetic).

    Returns
    -------
    q, qd, qdd : (n, dof)
    band_qd, band_qdd : (nb, n, dof)
    unrealized : (nb, n, m)   task acceleration moved out of (or removed from) each band
    lost : (n, m)             what not even the slowest band could realize
    x_target, x_fk, xd_fk : (n, m) target task path, FK(q) and J qdot
    sigma, lam2 : (nb, n)     smallest retained singular value of each band's matrix and
                              the damping ``lambda^2`` used
    damped_sq, damped_peak : (nb, m)  sum of squares and peak of the task acceleration
                              withheld by damping (within the range of the band)
    """
    dof = q0.shape[0]
    nb = winv.shape[0]
    m = rows.shape[0]
    q_out = np.empty((n, dof))
    qd_out = np.empty((n, dof))
    qdd_out = np.empty((n, dof))
    band_qd = np.empty((nb, n, dof))
    band_qdd = np.empty((nb, n, dof))
    unreal = np.zeros((nb, n, m))
    lost = np.zeros((n, m))
    x_target = np.empty((n, m))
    x_fk = np.empty((n, m))
    xd_fk = np.empty((n, m))
    q = q0.copy()
    qdb = qdb0.copy()
    eps = 1e-6
    xt = x_ref[0].copy()
    vt = v_ref[0].copy()
    angle = np.zeros(m, dtype=np.bool_)
    for i in range(m):
        angle[i] = rows[i] >= 3
    sw = np.sqrt(winv)
    qddb = np.zeros((nb, dof))
    grad = np.zeros(dof)
    dint = np.zeros((nb, m))
    dvel = np.zeros((nb, m))
    j_prev1 = np.zeros((m, dof))
    j_prev2 = np.zeros((m, dof))
    sigma_out = np.zeros((nb, n))
    lam2_out = np.zeros((nb, n))
    damped_sq = np.zeros((nb, m))
    damped_peak = np.zeros((nb, m))
    avoid = np.zeros(dof)
    g_last = np.zeros(dof)
    g_rate = np.zeros(dof)
    g_age = -1  # steps since d s/dq was evaluated (-1: not active)
    for k in range(n):
        qd = np.zeros(dof)
        for j in range(nb):
            qd += qdb[j]
        x, jr = task_kinematics(q, rows, tree, axes, ee)
        if k >= 2:
            # J along the plan: second-order backward difference (one kinematics call)
            jdot = (3.0 * jr - 4.0 * j_prev1 + j_prev2) / (2.0 * dt)
        else:
            _, jp = task_kinematics(q + eps * qd, rows, tree, axes, ee)
            _, jm = task_kinematics(q - eps * qd, rows, tree, axes, ee)
            jdot = (jp - jm) / (2.0 * eps)
        j_prev2 = j_prev1
        j_prev1 = jr
        xd = _mv(jr, qd)
        kp_ = k % per  # the inputs cover one period (the path is periodic)
        if policy == POLICY_REASSIGN:
            xt[:] = x_ref[kp_]
            vt[:] = v_ref[kp_]
        elif k == 0:
            vt[:] = xd
        e = xt - x
        for i in range(m):
            if angle[i]:
                e[i] = _wrap(e[i])
        corr = kp * e + kd * (vt - xd)
        if drag_on and k % drag_every == 0:
            # a slow secondary objective: evaluated every drag_every steps, held between
            grad = drag_gradient(q, qd, position_time, tree, axes, inertia, restoring, drag6,
                                 strip, ee, gdir, added, current)
        carry_n = np.zeros(m)
        carry_c = np.zeros(m)
        removed = np.zeros(m)
        for j in range(nb - 1, -1, -1):
            a = jr * sw[j]
            g, _, pr, mi, md, _, smin, lam2 = _band_factors(a, rank_tol, sing_threshold,
                                                             sing_max_damping)
            sigma_out[j, k] = smin
            lam2_out[j, k] = lam2
            proj = _mm(g, md)  # a a^# = G M_d: the damped projector (P_r undamped)
            if j == nb - 1 and avoid_gain > 0.0:
                if smin >= avoid_threshold:
                    avoid[:] = 0.0
                    g_age = -1
                else:
                    if g_age < 0 or g_age >= avoid_every:
                        # d s/dq every avoid_every steps, linearly extrapolated between
                        # (a held gradient would step qdd and spike the jerk)
                        gs = singularity_gradient(q, rows, sw[j], rank_tol, tree, axes, ee)
                        g_rate = (gs - g_last) / (avoid_every * dt) if g_age >= 0 else (
                            np.zeros(dof))
                        g_last = gs
                        g_age = 0
                    g_now = g_last + (g_age * dt) * g_rate
                    g_age += 1
                    avoid[:] = (avoid_gain * (1.0 - smin / avoid_threshold)
                                / avoid_threshold) * g_now
            dvel[j] = _mv(jr, qdb[j]) - band_vel[j, kp_]
            if policy == POLICY_FILTER:
                # only the band's realizable share feeds back: the removed part stays out
                dvel[j] = _mv(pr, dvel[j])
                dint[j] = _mv(pr, dint[j])
            nominal = (band_acc[j, kp_] - _mv(jdot, qdb[j]) - d_exchange * dvel[j]
                       - k_exchange * dint[j])
            if policy == POLICY_REASSIGN:
                need = nominal + carry_n
            else:
                need = nominal
            real = _mv(proj, need)
            if lam2 > 0.0:
                withheld = _mv(pr, need) - real
                for i in range(m):
                    damped_sq[j, i] += withheld[i] * withheld[i]
                    damped_peak[j, i] = max(damped_peak[j, i], abs(withheld[i]))
            if policy == POLICY_REASSIGN:
                carry_n = need - real
                unreal[j, k] = carry_n
            else:
                unreal[j, k] = nominal - real
                removed += nominal - real
            cneed = carry_c + (corr if j == nb - 1 else np.zeros(m))
            creal = _mv(proj, cneed)
            carry_c = cneed - creal
            qj = sw[j] * _mtv(a, _mv(md, need + cneed))  # W^-1/2 a^# (...)
            phi = -kappa[j] * grad - k_post * (q - q_rest) - d_post * qdb[j] + avoid
            phim = sw[j] * phi
            qj += sw[j] * (phim - _mtv(a, _mv(mi, _mv(a, phim))))  # (I - a^+ a) phim
            qddb[j] = qj
        lost[k] = carry_n + carry_c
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
        if policy == POLICY_FILTER:
            # the filtered target, leaked slowly back to the requested path (the double
            # integral of the removed part is not periodic; the leak sits below every band)
            at = (a_ref[kp_] - removed - d_exchange * (vt - v_ref[kp_])
                  - k_exchange * (xt - x_ref[kp_]))
            xt = xt + dt * vt + 0.5 * dt * dt * at
            vt = vt + dt * at
    return (q_out, qd_out, qdd_out, band_qd, band_qdd, unreal, lost, x_target, x_fk, xd_fk,
            sigma_out, lam2_out, damped_sq, damped_peak)


@_jit
def generalized_forces(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, tree: np.ndarray,
                       axes: np.ndarray, inertia: np.ndarray, restoring: np.ndarray,
                       drag6: np.ndarray, strip: np.ndarray, ee: np.ndarray,
                       gdir: np.ndarray, added: np.ndarray, current: np.ndarray
                       ) -> np.ndarray:
    """Inverse dynamics along samples ``(K, 6+n)`` of ``q, dq/dt, d2q/dt2`` (Eqs. 8, 11-12).

    ``w = B^-1 qdot``, ``wdot = B^-1 (qddot - Bdot w)``, ``tau = M wdot + xi`` (N, N m;
    body frame for the vehicle), one compiled loop over the samples.
    """
    k, dof = q.shape
    tau = np.empty((k, dof))
    for i in range(k):
        qi = q[i].copy()
        binv = mk.velocity_transform_inverse(qi)
        w = _mv(binv, qd[i])
        bdot = mk.velocity_transform_dot(qi, w)
        wdot = _mv(binv, qdd[i] - _mv(bdot, w))
        tau[i] = mk.inverse_dynamics(qi, w, wdot, tree, axes, inertia, restoring, drag6,
                                     strip, ee, gdir, added, current)
    return tau
