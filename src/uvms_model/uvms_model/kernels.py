"""Compiled (numba) kernels of the vehicle-manipulator model.

Everything on the hot path of the plant and of the controller lives here:
kinematics, the composite-rigid-body algorithm (CRBA) for ``M(q)``, the recursive
Newton-Euler algorithm (RNEA) for ``xi(q, w)``, forward dynamics and one RK4 step.
The algorithms are Featherstone's (Rigid Body Dynamics Algorithms, 2008, ch. 4-6),
written for general symmetric 6x6 body inertias so that the added mass of every body
enters exactly as in Kirchhoff's equations (Fossen 2011, Sec. 6.3; McMillan, Orin and
McGhee 1995 for the vehicle-manipulator case).

Conventions (see ``docs/model.md``)
-----------------------------------
* Spatial vectors are ordered ``[linear; angular]`` (Fossen's ``nu = [nu1; nu2]``),
  expressed in the frame of the body they belong to; body 0 is the vehicle, its frame is
  ``base_link_frd``; the world frame is ``world_ned``.
* Body ``i`` (``i >= 1``) is link ``i``; its frame is the frame of joint ``i``: the fixed
  transform ``tree[i]`` from the parent frame followed by a rotation ``q_i`` about
  ``axes[i]``. A link's cylinder runs along its frame's x axis.
* Generalized coordinates ``q = [x, y, z, roll, pitch, yaw, q_1..q_n]``; quasi-velocities
  ``w = [u, v, w, p, q, r, qdot_1..qdot_n]`` (Eq. 11 of the paper: ``qdot = B(q) w``).

Packed parameters (built by :mod:`uvms_model.model`)
----------------------------------------------------
``tree``      (nb, 4, 3)  rows 0-2: rotation parent->joint frame, row 3: origin in parent (m)
``axes``      (nb, 3)     joint axis in the joint frame (unit)
``inertia``   (nb, 6, 6)  rigid-body + added-mass inertia at the body origin (kg, kg m, kg m^2)
``restoring`` (nb, 8)     [m g (N), r_g (m, 3), rho V g (N), r_b (m, 3)]
``drag6``     (nb, 12)    linear (6) and quadratic (6) diagonal drag at the body origin
``strip``     (nb, ns, 4) strip-drag quadrature nodes [s (m), c_normal (N s^2/m^2),
                          c_axial (N s^2/m^2), c_linear (N s/m)] along the body x axis
                          (zeros: unused)
``ee``        (4, 3)      end-effector frame in the last link frame, same layout as ``tree``
``E``         (6+n, p)    actuator matrix (Eq. 9)
"""

from __future__ import annotations

from typing import cast

import numba
import numpy as np

from uvms_model.actuators import (  # the actuator models (re-exported: ACTUATOR_*)
    ACTUATOR_FIRST_ORDER,
    ACTUATOR_IDEAL,
    ACTUATOR_YOERGER,  # noqa: F401 - re-exported
    first_order_rate,
    yoerger_rate,
)

# Term selection for the bias ``xi`` (bit mask): lets the planner and the tests take
# ``C w``, ``D w`` and ``G`` apart without a second implementation.
TERM_CORIOLIS = 1
TERM_DRAG = 2
TERM_RESTORING = 4
TERM_ALL = TERM_CORIOLIS | TERM_DRAG | TERM_RESTORING

# |cos(pitch)| below this (within 0.06 deg of +-90 deg): T(Theta) of B(q) is singular
_PITCH_SINGULAR_COS = 1e-3

# Floating point: FMA contraction and reassociation are allowed (deterministic for a given
# build and CPU, a few ulp from strict IEEE order); no-NaN / no-inf assumptions are NOT, so
# the finiteness checks stay real. error_model "numpy": a division by zero gives inf / NaN
# (caught by those checks) instead of a Python exception branch in every division.
_FASTMATH = {"contract", "reassoc", "nsz", "arcp"}
_jit = numba.njit(cache=True, nogil=True, error_model="numpy", fastmath=_FASTMATH)
# Small helpers (a few dozen scalar operations) are inlined at the numba IR level: no call
# overhead, no array-view refcounts. The big ones (kinematics, RNEA, CRBA, the Cholesky
# solve, forward dynamics) are plain compiled functions that every public kernel calls:
# numba types and lowers them once per process instead of once per caller (IR inlining
# made the first-time compile about twice as long; docs/model.md, "Compile time").
_jit_inline = numba.njit(cache=True, nogil=True, error_model="numpy", fastmath=_FASTMATH,
                         inline="always")
# The flags passed to the shared helpers as typed values, not Python literals: a literal
# argument (``TERM_ALL``, ``False``) makes numba compile a separate specialization of the
# callee for each value. (Cast for mypy: the kernels take them as int and bool.)
_TERMS_ALL = cast(int, np.int64(TERM_ALL))
_INERTIAL = cast(bool, np.bool_(True))
_NO_INERTIAL = cast(bool, np.bool_(False))


@_jit
def rotation_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Rotation ``R = Rz(yaw) Ry(pitch) Rx(roll)`` (body -> world), Fossen Eq. 2.18."""
    r = np.empty((3, 3))
    _rotation_rpy_into(roll, pitch, yaw, r)
    return r


@_jit_inline
def _rotation_rpy_into(roll: float, pitch: float, yaw: float, r: np.ndarray) -> None:
    """:func:`rotation_rpy` written into ``r`` (no allocation on the hot path)."""
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    r[0, 0] = cy * cp
    r[0, 1] = -sy * cr + cy * sp * sr
    r[0, 2] = sy * sr + cy * cr * sp
    r[1, 0] = sy * cp
    r[1, 1] = cy * cr + sr * sp * sy
    r[1, 2] = -cy * sr + sp * sy * cr
    r[2, 0] = -sp
    r[2, 1] = cp * sr
    r[2, 2] = cp * cr


@_jit
def euler_rate_matrix(roll: float, pitch: float) -> np.ndarray:
    """``T(Theta)`` with ``Theta_dot = T omega_body`` (Fossen Eq. 2.29); singular at +-90 deg."""
    cr, sr = np.cos(roll), np.sin(roll)
    cp, tp = np.cos(pitch), np.tan(pitch)
    t = np.zeros((3, 3))
    t[0, 0] = 1.0
    t[0, 1] = sr * tp
    t[0, 2] = cr * tp
    t[1, 1] = cr
    t[1, 2] = -sr
    t[2, 1] = sr / cp
    t[2, 2] = cr / cp
    return t


@_jit
def euler_rate_matrix_dot(roll: float, pitch: float, roll_dot: float,
                          pitch_dot: float) -> np.ndarray:
    """Time derivative of :func:`euler_rate_matrix` for given Euler-angle rates."""
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp, tp = np.cos(pitch), np.sin(pitch), np.tan(pitch)
    sec2 = 1.0 / (cp * cp)
    td = np.zeros((3, 3))
    td[0, 1] = cr * tp * roll_dot + sr * sec2 * pitch_dot
    td[0, 2] = -sr * tp * roll_dot + cr * sec2 * pitch_dot
    td[1, 1] = -sr * roll_dot
    td[1, 2] = -cr * roll_dot
    td[2, 1] = cr / cp * roll_dot + sr * sp * sec2 * pitch_dot
    td[2, 2] = -sr / cp * roll_dot + cr * sp * sec2 * pitch_dot
    return td


@_jit
def rpy_from_rotation(r: np.ndarray) -> np.ndarray:
    """ZYX Euler angles ``[roll, pitch, yaw]`` of a rotation matrix (pitch in [-pi/2, pi/2])."""
    out = np.empty(3)
    out[0] = np.arctan2(r[2, 1], r[2, 2])
    out[1] = -np.arcsin(min(1.0, max(-1.0, r[2, 0])))
    out[2] = np.arctan2(r[1, 0], r[0, 0])
    return out


@_jit_inline
def _cross_motion(v: np.ndarray, m: np.ndarray, out: np.ndarray) -> None:
    """Spatial motion cross product ``v x m`` for ``[lin; ang]`` vectors."""
    vx, vy, vz, wx, wy, wz = v[0], v[1], v[2], v[3], v[4], v[5]
    mx, my, mz, nx, ny, nz = m[0], m[1], m[2], m[3], m[4], m[5]
    out[0] = wy * mz - wz * my + vy * nz - vz * ny
    out[1] = wz * mx - wx * mz + vz * nx - vx * nz
    out[2] = wx * my - wy * mx + vx * ny - vy * nx
    out[3] = wy * nz - wz * ny
    out[4] = wz * nx - wx * nz
    out[5] = wx * ny - wy * nx


@_jit_inline
def _cross_force(v: np.ndarray, f: np.ndarray, out: np.ndarray) -> None:
    """Spatial force cross product ``v x* f`` for ``[lin; ang]`` vectors.

    ``[omega x f_lin; v_lin x f_lin + omega x f_ang]``: applied to the momentum ``I v``
    this gives the Coriolis-centripetal terms, Munk moment included (Fossen Eq. 6.43).
    """
    vx, vy, vz, wx, wy, wz = v[0], v[1], v[2], v[3], v[4], v[5]
    fx, fy, fz, nx, ny, nz = f[0], f[1], f[2], f[3], f[4], f[5]
    out[0] = wy * fz - wz * fy
    out[1] = wz * fx - wx * fz
    out[2] = wx * fy - wy * fx
    out[3] = vy * fz - vz * fy + wy * nz - wz * ny
    out[4] = vz * fx - vx * fz + wz * nx - wx * nz
    out[5] = vx * fy - vy * fx + wx * ny - wy * nx


@_jit_inline
def _finite(x: np.ndarray) -> bool:
    """Tell whether every entry of the vector is finite (no NaN, no inf)."""
    for i in range(x.shape[0]):
        if not np.isfinite(x[i]):
            return False
    return True


@_jit_inline
def _to_child(xf: np.ndarray, m: np.ndarray, out: np.ndarray) -> None:
    """Motion vector from the parent frame to the child: ``out = X m`` (no aliasing).

    ``xf`` holds the child frame in the parent (rows 0-2: rotation ``R``, row 3: origin
    ``p``); ``X m = [R^T (m_lin + m_ang x p); R^T m_ang]`` (Featherstone Eq. 2.24).
    """
    px, py, pz = xf[3, 0], xf[3, 1], xf[3, 2]
    ax = m[0] + m[4] * pz - m[5] * py
    ay = m[1] + m[5] * px - m[3] * pz
    az = m[2] + m[3] * py - m[4] * px
    for i in range(3):
        out[i] = xf[0, i] * ax + xf[1, i] * ay + xf[2, i] * az
        out[3 + i] = xf[0, i] * m[3] + xf[1, i] * m[4] + xf[2, i] * m[5]


@_jit_inline
def _rot_sym(r00: float, r01: float, r02: float, r10: float, r11: float, r12: float,
             r20: float, r21: float, r22: float, x00: float, x01: float, x02: float,
             x11: float, x12: float, x22: float) -> tuple[float, float, float, float,
                                                         float, float]:
    """``R X R^T`` of a symmetric 3x3 ``X``: upper triangle ``(y00, y01, y02, y11, y12, y22)``."""
    t00 = x00 * r00 + x01 * r01 + x02 * r02  # T = X R^T
    t01 = x00 * r10 + x01 * r11 + x02 * r12
    t02 = x00 * r20 + x01 * r21 + x02 * r22
    t10 = x01 * r00 + x11 * r01 + x12 * r02
    t11 = x01 * r10 + x11 * r11 + x12 * r12
    t12 = x01 * r20 + x11 * r21 + x12 * r22
    t20 = x02 * r00 + x12 * r01 + x22 * r02
    t21 = x02 * r10 + x12 * r11 + x22 * r12
    t22 = x02 * r20 + x12 * r21 + x22 * r22
    return (r00 * t00 + r01 * t10 + r02 * t20, r00 * t01 + r01 * t11 + r02 * t21,
            r00 * t02 + r01 * t12 + r02 * t22, r10 * t01 + r11 * t11 + r12 * t21,
            r10 * t02 + r11 * t12 + r12 * t22, r20 * t02 + r21 * t12 + r22 * t22)


@_jit_inline
def _inertia_to_parent_add(xforms: np.ndarray, comp: np.ndarray, b: int) -> None:
    """Body inertia moved to the parent frame, accumulated: ``comp[b-1] += X^T comp[b] X``.

    With ``I = [[A, B], [B^T, C]]`` rotated to the parent (``A1 = R A R^T`` ...) and
    ``S = S(p)`` (``p``: the child's origin in the parent): ``[[A1, E], [E^T, C1 + S E -
    B1^T S]]`` with ``E = B1 - A1 S`` (the block form of Featherstone Eq. 2.66, about a
    third of the work of the 6x6 product). Written on scalars: the compiler keeps them in
    registers (array entries it must reload after every store, as they might alias).
    """
    r00, r01, r02 = xforms[b, 0, 0], xforms[b, 0, 1], xforms[b, 0, 2]
    r10, r11, r12 = xforms[b, 1, 0], xforms[b, 1, 1], xforms[b, 1, 2]
    r20, r21, r22 = xforms[b, 2, 0], xforms[b, 2, 1], xforms[b, 2, 2]
    px, py, pz = xforms[b, 3, 0], xforms[b, 3, 1], xforms[b, 3, 2]
    a00, a01, a02, a11, a12, a22 = _rot_sym(
        r00, r01, r02, r10, r11, r12, r20, r21, r22, comp[b, 0, 0], comp[b, 0, 1],
        comp[b, 0, 2], comp[b, 1, 1], comp[b, 1, 2], comp[b, 2, 2])
    c00, c01, c02, c11, c12, c22 = _rot_sym(
        r00, r01, r02, r10, r11, r12, r20, r21, r22, comp[b, 3, 3], comp[b, 3, 4],
        comp[b, 3, 5], comp[b, 4, 4], comp[b, 4, 5], comp[b, 5, 5])
    # B1 = R B R^T (B general): T = B R^T, then R T
    q00 = comp[b, 0, 3] * r00 + comp[b, 0, 4] * r01 + comp[b, 0, 5] * r02
    q01 = comp[b, 0, 3] * r10 + comp[b, 0, 4] * r11 + comp[b, 0, 5] * r12
    q02 = comp[b, 0, 3] * r20 + comp[b, 0, 4] * r21 + comp[b, 0, 5] * r22
    q10 = comp[b, 1, 3] * r00 + comp[b, 1, 4] * r01 + comp[b, 1, 5] * r02
    q11 = comp[b, 1, 3] * r10 + comp[b, 1, 4] * r11 + comp[b, 1, 5] * r12
    q12 = comp[b, 1, 3] * r20 + comp[b, 1, 4] * r21 + comp[b, 1, 5] * r22
    q20 = comp[b, 2, 3] * r00 + comp[b, 2, 4] * r01 + comp[b, 2, 5] * r02
    q21 = comp[b, 2, 3] * r10 + comp[b, 2, 4] * r11 + comp[b, 2, 5] * r12
    q22 = comp[b, 2, 3] * r20 + comp[b, 2, 4] * r21 + comp[b, 2, 5] * r22
    b00 = r00 * q00 + r01 * q10 + r02 * q20
    b01 = r00 * q01 + r01 * q11 + r02 * q21
    b02 = r00 * q02 + r01 * q12 + r02 * q22
    b10 = r10 * q00 + r11 * q10 + r12 * q20
    b11 = r10 * q01 + r11 * q11 + r12 * q21
    b12 = r10 * q02 + r11 * q12 + r12 * q22
    b20 = r20 * q00 + r21 * q10 + r22 * q20
    b21 = r20 * q01 + r21 * q11 + r22 * q21
    b22 = r20 * q02 + r21 * q12 + r22 * q22
    # E = B1 - A1 S, S = [[0, -pz, py], [pz, 0, -px], [-py, px, 0]]
    e00 = b00 - (a01 * pz - a02 * py)
    e01 = b01 - (a02 * px - a00 * pz)
    e02 = b02 - (a00 * py - a01 * px)
    e10 = b10 - (a11 * pz - a12 * py)
    e11 = b11 - (a12 * px - a01 * pz)
    e12 = b12 - (a01 * py - a11 * px)
    e20 = b20 - (a12 * pz - a22 * py)
    e21 = b21 - (a22 * px - a02 * pz)
    e22 = b22 - (a02 * py - a12 * px)
    # lower-right: C1 + S E - B1^T S (symmetric: the upper triangle)
    v00 = c00 + (py * e20 - pz * e10) - (b10 * pz - b20 * py)
    v01 = c01 + (py * e21 - pz * e11) - (b20 * px - b00 * pz)
    v02 = c02 + (py * e22 - pz * e12) - (b00 * py - b10 * px)
    v11 = c11 + (pz * e01 - px * e21) - (b21 * px - b01 * pz)
    v12 = c12 + (pz * e02 - px * e22) - (b01 * py - b11 * px)
    v22 = c22 + (px * e12 - py * e02) - (b02 * py - b12 * px)
    o = b - 1
    comp[o, 0, 0] += a00
    comp[o, 0, 1] += a01
    comp[o, 0, 2] += a02
    comp[o, 1, 0] += a01
    comp[o, 1, 1] += a11
    comp[o, 1, 2] += a12
    comp[o, 2, 0] += a02
    comp[o, 2, 1] += a12
    comp[o, 2, 2] += a22
    comp[o, 0, 3] += e00
    comp[o, 0, 4] += e01
    comp[o, 0, 5] += e02
    comp[o, 1, 3] += e10
    comp[o, 1, 4] += e11
    comp[o, 1, 5] += e12
    comp[o, 2, 3] += e20
    comp[o, 2, 4] += e21
    comp[o, 2, 5] += e22
    comp[o, 3, 0] += e00
    comp[o, 4, 0] += e01
    comp[o, 5, 0] += e02
    comp[o, 3, 1] += e10
    comp[o, 4, 1] += e11
    comp[o, 5, 1] += e12
    comp[o, 3, 2] += e20
    comp[o, 4, 2] += e21
    comp[o, 5, 2] += e22
    comp[o, 3, 3] += v00
    comp[o, 3, 4] += v01
    comp[o, 3, 5] += v02
    comp[o, 4, 3] += v01
    comp[o, 4, 4] += v11
    comp[o, 4, 5] += v12
    comp[o, 5, 3] += v02
    comp[o, 5, 4] += v12
    comp[o, 5, 5] += v22


@_jit_inline
def _motion_to_child_row(xforms: np.ndarray, b: int, arr: np.ndarray) -> None:
    """``arr[b] = X_b arr[b-1]`` for motion vectors (the row form of :func:`_to_child`)."""
    px, py, pz = xforms[b, 3, 0], xforms[b, 3, 1], xforms[b, 3, 2]
    m0, m1, m2 = arr[b - 1, 0], arr[b - 1, 1], arr[b - 1, 2]
    m3, m4, m5 = arr[b - 1, 3], arr[b - 1, 4], arr[b - 1, 5]
    ax = m0 + m4 * pz - m5 * py
    ay = m1 + m5 * px - m3 * pz
    az = m2 + m3 * py - m4 * px
    for i in range(3):
        r0, r1, r2 = xforms[b, 0, i], xforms[b, 1, i], xforms[b, 2, i]
        arr[b, i] = r0 * ax + r1 * ay + r2 * az
        arr[b, 3 + i] = r0 * m3 + r1 * m4 + r2 * m5


@_jit_inline
def _force_to_parent_row(xforms: np.ndarray, b: int, arr: np.ndarray) -> None:
    """``arr[b-1] += X_b^T arr[b]`` for force vectors: ``[R f_lin; R f_ang + p x (R f_lin)]``."""
    f0, f1, f2 = arr[b, 0], arr[b, 1], arr[b, 2]
    f3, f4, f5 = arr[b, 3], arr[b, 4], arr[b, 5]
    fx = xforms[b, 0, 0] * f0 + xforms[b, 0, 1] * f1 + xforms[b, 0, 2] * f2
    fy = xforms[b, 1, 0] * f0 + xforms[b, 1, 1] * f1 + xforms[b, 1, 2] * f2
    fz = xforms[b, 2, 0] * f0 + xforms[b, 2, 1] * f1 + xforms[b, 2, 2] * f2
    px, py, pz = xforms[b, 3, 0], xforms[b, 3, 1], xforms[b, 3, 2]
    p = b - 1
    arr[p, 0] += fx
    arr[p, 1] += fy
    arr[p, 2] += fz
    arr[p, 3] += xforms[b, 0, 0] * f3 + xforms[b, 0, 1] * f4 + xforms[b, 0, 2] * f5 + \
        py * fz - pz * fy
    arr[p, 4] += xforms[b, 1, 0] * f3 + xforms[b, 1, 1] * f4 + xforms[b, 1, 2] * f5 + \
        pz * fx - px * fz
    arr[p, 5] += xforms[b, 2, 0] * f3 + xforms[b, 2, 1] * f4 + xforms[b, 2, 2] * f5 + \
        px * fy - py * fx


@_jit
def kinematics(q: np.ndarray, tree: np.ndarray, axes: np.ndarray, ee: np.ndarray,
               xforms: np.ndarray, rot_world: np.ndarray, pos_world: np.ndarray) -> None:
    """Forward kinematics of every body and of the end effector.

    Fills ``xforms[i]`` (frame i in its parent: rows 0-2 rotation, row 3 origin; the
    parent -> child transform of :func:`_to_child`), ``rot_world[i]`` and
    ``pos_world[i]`` (orientation and origin of frame i in ``world_ned``); index ``nb``
    is the end-effector frame. ``xforms[0]`` is unused.
    """
    nb = tree.shape[0]
    _rotation_rpy_into(q[3], q[4], q[5], rot_world[0])
    pos_world[0, 0] = q[0]
    pos_world[0, 1] = q[1]
    pos_world[0, 2] = q[2]
    for b in range(1, nb + 1):
        if b < nb:
            # tree rotation times the joint's rotation (Rodrigues' formula, on scalars)
            c, s = np.cos(q[5 + b]), np.sin(q[5 + b])
            x, y, z = axes[b, 0], axes[b, 1], axes[b, 2]
            v = 1.0 - c
            j00, j01, j02 = c + x * x * v, x * y * v - z * s, x * z * v + y * s
            j10, j11, j12 = y * x * v + z * s, c + y * y * v, y * z * v - x * s
            j20, j21, j22 = z * x * v - y * s, z * y * v + x * s, c + z * z * v
            for i in range(3):
                t0, t1, t2 = tree[b, i, 0], tree[b, i, 1], tree[b, i, 2]
                xforms[b, i, 0] = t0 * j00 + t1 * j10 + t2 * j20
                xforms[b, i, 1] = t0 * j01 + t1 * j11 + t2 * j21
                xforms[b, i, 2] = t0 * j02 + t1 * j12 + t2 * j22
            for k in range(3):
                xforms[b, 3, k] = tree[b, 3, k]
        else:
            for i in range(4):
                for k in range(3):
                    xforms[b, i, k] = ee[i, k]
        parent = b - 1
        for i in range(3):
            r0, r1, r2 = rot_world[parent, i, 0], rot_world[parent, i, 1], \
                rot_world[parent, i, 2]
            for j in range(3):
                rot_world[b, i, j] = r0 * xforms[b, 0, j] + r1 * xforms[b, 1, j] + \
                    r2 * xforms[b, 2, j]
            pos_world[b, i] = pos_world[parent, i] + r0 * xforms[b, 3, 0] + \
                r1 * xforms[b, 3, 1] + r2 * xforms[b, 3, 2]


# the same function inlined at the IR level into the forward dynamics (_forward_dynamics_into)
kinematics_inline = _jit_inline(kinematics.py_func)


@_jit_inline
def _external_wrench(b: int, v: np.ndarray, rot_world: np.ndarray, restoring: np.ndarray,
                     drag6: np.ndarray, strip: np.ndarray, gravity_dir: np.ndarray,
                     terms: int) -> tuple[float, float, float, float, float, float]:
    """Hydrostatic and hydrodynamic wrench on body ``b`` at its origin, body frame (N, N m).

    Restoring: weight ``m g`` at ``r_g`` and buoyancy ``rho V g`` at ``r_b`` along the
    world down axis (Fossen Eq. 4.5-4.6). Drag: diagonal linear + quadratic terms at the
    origin (Fossen Eq. 6.61) and, for slender links, strip-theory cross-flow drag
    ``-1/2 rho C_D d |v_n| v_n`` per unit length plus an axial term, integrated by the
    quadrature nodes in ``strip`` (Morison-type, Faltinsen 1990 ch. 4).
    """
    o0 = o1 = o2 = o3 = o4 = o5 = 0.0  # accumulated on scalars, stored once
    if terms & TERM_RESTORING:
        # gravity direction (world unit vector) in body coordinates: R^T g_dir
        g0 = rot_world[b, 0, 0] * gravity_dir[0] + rot_world[b, 1, 0] * gravity_dir[1] + \
            rot_world[b, 2, 0] * gravity_dir[2]
        g1 = rot_world[b, 0, 1] * gravity_dir[0] + rot_world[b, 1, 1] * gravity_dir[1] + \
            rot_world[b, 2, 1] * gravity_dir[2]
        g2 = rot_world[b, 0, 2] * gravity_dir[0] + rot_world[b, 1, 2] * gravity_dir[1] + \
            rot_world[b, 2, 2] * gravity_dir[2]
        weight, buoyancy = restoring[b, 0], restoring[b, 4]
        net = weight - buoyancy
        o0 += net * g0
        o1 += net * g1
        o2 += net * g2
        # moments r_g x (W g) - r_b x (B g)
        mx = weight * restoring[b, 1] - buoyancy * restoring[b, 5]
        my = weight * restoring[b, 2] - buoyancy * restoring[b, 6]
        mz = weight * restoring[b, 3] - buoyancy * restoring[b, 7]
        o3 += my * g2 - mz * g1
        o4 += mz * g0 - mx * g2
        o5 += mx * g1 - my * g0
    if terms & TERM_DRAG:
        v0, v1, v2, v3, v4, v5 = v[0], v[1], v[2], v[3], v[4], v[5]
        o0 -= (drag6[b, 0] + drag6[b, 6] * abs(v0)) * v0
        o1 -= (drag6[b, 1] + drag6[b, 7] * abs(v1)) * v1
        o2 -= (drag6[b, 2] + drag6[b, 8] * abs(v2)) * v2
        o3 -= (drag6[b, 3] + drag6[b, 9] * abs(v3)) * v3
        o4 -= (drag6[b, 4] + drag6[b, 10] * abs(v4)) * v4
        o5 -= (drag6[b, 5] + drag6[b, 11] * abs(v5)) * v5
        for k in range(strip.shape[1]):
            s = strip[b, k, 0]
            cn = strip[b, k, 1]
            ca = strip[b, k, 2]
            cl = strip[b, k, 3]
            if cn == 0.0 and ca == 0.0 and cl == 0.0:
                continue
            # velocity of the point (s, 0, 0): v_lin + omega x (s e_x)
            vy = v1 + s * v5
            vz = v2 - s * v4
            vn = np.sqrt(vy * vy + vz * vz)
            fx = -(ca * abs(v0) + cl) * v0
            fy = -(cn * vn + cl) * vy
            fz = -(cn * vn + cl) * vz
            o0 += fx
            o1 += fy
            o2 += fz
            o4 -= s * fz
            o5 += s * fy
    return o0, o1, o2, o3, o4, o5


@_jit
def rnea(q: np.ndarray, w: np.ndarray, wdot: np.ndarray, tree: np.ndarray,
         axes: np.ndarray, inertia: np.ndarray, restoring: np.ndarray, drag6: np.ndarray,
         strip: np.ndarray, gravity_dir: np.ndarray, xforms: np.ndarray,
         rot_world: np.ndarray, terms: int, inertial: bool, added: np.ndarray,
         current: np.ndarray) -> np.ndarray:
    """Recursive Newton-Euler: ``tau = M wdot + xi`` with the selected terms of ``xi``.

    ``inertial=False`` drops ``M wdot`` (then ``wdot`` is ignored) and returns the bias
    ``xi = C w + D w + G`` of Eq. 8/10, as selected by ``terms``. Kinematics
    (``xforms``, ``rot_world``) must already be computed for ``q``. ``added`` (nb, 6, 6)
    is the added-mass part of ``inertia`` and ``current`` the water velocity
    (``world_ned``, m/s), see :func:`_rnea_into`.
    """
    nb = tree.shape[0]
    tau = np.empty(w.shape[0])
    _rnea_into(q, w, wdot, tree, axes, inertia, restoring, drag6, strip, gravity_dir, xforms,
               rot_world, terms, inertial, np.empty((3, nb, 6)), np.empty((6, 6)), tau,
               added, current)
    return tau


@_jit
def _rnea_into(q: np.ndarray, w: np.ndarray, wdot: np.ndarray, tree: np.ndarray,
               axes: np.ndarray, inertia: np.ndarray, restoring: np.ndarray,
               drag6: np.ndarray, strip: np.ndarray, gravity_dir: np.ndarray,
               xforms: np.ndarray, rot_world: np.ndarray, terms: int, inertial: bool,
               work: np.ndarray, small: np.ndarray, tau: np.ndarray, added: np.ndarray,
               current: np.ndarray) -> None:
    """:func:`rnea` into ``tau`` with scratch ``work`` (3, nb, 6) and ``small`` (6, 6).

    Water current (``current``: uniform, steady flow velocity ``v_c`` in ``world_ned``,
    m/s). Each body ``b`` moves through the water with the relative velocity
    ``v_r = v - [R_b^T v_c; 0]`` (body frame). Drag takes ``v_r``; the added-mass
    (fluid) part of the inertia obeys Kirchhoff's equations in the frame that moves with
    the water (inertial for a steady current; Fossen 2011, Sec. 10.3, Property 10.1):
    ``f_A = M_A (a + [omega x v_c^b; 0]) + v_r x* (M_A v_r)`` with
    ``d/dt v_c^b = -omega x v_c^b``. The rigid-body terms keep the inertial ``v``, so
    ``M`` is unchanged and the current enters ``xi`` only. A zero current takes the exact
    code path of the current-free model.

    Array rows are indexed in place (``vel[b, k]``, no per-body views): the hot path of
    the plant (four calls per RK4 step).
    """
    nb = tree.shape[0]
    vel, acc, force = work[0], work[1], work[2]
    tmp, mom, vrel = small[0], small[2], small[4]
    has_current = current[0] != 0.0 or current[1] != 0.0 or current[2] != 0.0
    coriolis = (terms & TERM_CORIOLIS) != 0
    for k in range(6):
        vel[0, k] = w[k]
        acc[0, k] = wdot[k] if inertial else 0.0
    for b in range(1, nb):
        qd = w[5 + b]
        _motion_to_child_row(xforms, b, vel)
        _motion_to_child_row(xforms, b, acc)
        sx, sy, sz = axes[b, 0] * qd, axes[b, 1] * qd, axes[b, 2] * qd
        vel[b, 3] += sx
        vel[b, 4] += sy
        vel[b, 5] += sz
        if inertial:
            qdd = wdot[5 + b]
            acc[b, 3] += axes[b, 0] * qdd
            acc[b, 4] += axes[b, 1] * qdd
            acc[b, 5] += axes[b, 2] * qdd
        if coriolis:
            # v_b x [0; s qd] (spatial motion cross product, Featherstone Eq. 2.31)
            vx, vy, vz = vel[b, 0], vel[b, 1], vel[b, 2]
            wx, wy, wz = vel[b, 3], vel[b, 4], vel[b, 5]
            acc[b, 0] += vy * sz - vz * sy
            acc[b, 1] += vz * sx - vx * sz
            acc[b, 2] += vx * sy - vy * sx
            acc[b, 3] += wy * sz - wz * sy
            acc[b, 4] += wz * sx - wx * sz
            acc[b, 5] += wx * sy - wy * sx
    for b in range(nb):
        vcx = vcy = vcz = 0.0
        if has_current:  # v_c in body b's frame
            vcx = rot_world[b, 0, 0] * current[0] + rot_world[b, 1, 0] * current[1] + \
                rot_world[b, 2, 0] * current[2]
            vcy = rot_world[b, 0, 1] * current[0] + rot_world[b, 1, 1] * current[1] + \
                rot_world[b, 2, 1] * current[2]
            vcz = rot_world[b, 0, 2] * current[0] + rot_world[b, 1, 2] * current[1] + \
                rot_world[b, 2, 2] * current[2]
        vrel[0] = vel[b, 0] - vcx
        vrel[1] = vel[b, 1] - vcy
        vrel[2] = vel[b, 2] - vcz
        for k in range(3, 6):
            vrel[k] = vel[b, k]
        if inertial or coriolis:
            for i in range(6):  # I a and the momentum I v, one pass over I
                sa = 0.0
                sv = 0.0
                for j in range(6):
                    inertia_ij = inertia[b, i, j]
                    sa += inertia_ij * acc[b, j]
                    sv += inertia_ij * vel[b, j]
                force[b, i] = sa
                mom[i] = sv
        else:
            for i in range(6):
                force[b, i] = 0.0
        if coriolis:
            # v x* (I v): Coriolis-centripetal terms, Munk moment included (Fossen Eq. 6.43)
            vx, vy, vz = vel[b, 0], vel[b, 1], vel[b, 2]
            wx, wy, wz = vel[b, 3], vel[b, 4], vel[b, 5]
            hx, hy, hz, kx, ky, kz = mom[0], mom[1], mom[2], mom[3], mom[4], mom[5]
            force[b, 0] += wy * hz - wz * hy
            force[b, 1] += wz * hx - wx * hz
            force[b, 2] += wx * hy - wy * hx
            force[b, 3] += vy * hz - vz * hy + wy * kz - wz * ky
            force[b, 4] += vz * hx - vx * hz + wz * kx - wx * kz
            force[b, 5] += vx * hy - vy * hx + wx * ky - wy * kx
            if has_current:
                # added mass in the water's frame: + M_A [omega x v_c; 0]
                # + v_r x* M_A v_r - v x* M_A v (the last undoes it in the lines above)
                wx, wy, wz = vel[b, 3], vel[b, 4], vel[b, 5]
                ox = wy * vcz - wz * vcy
                oy = wz * vcx - wx * vcz
                oz = wx * vcy - wy * vcx
                for i in range(6):
                    force[b, i] += added[b, i, 0] * ox + added[b, i, 1] * oy + \
                        added[b, i, 2] * oz
                for i in range(6):
                    s = 0.0
                    for j in range(6):
                        s += added[b, i, j] * vrel[j]
                    mom[i] = s
                _cross_force(vrel, mom, tmp)
                for k in range(6):
                    force[b, k] += tmp[k]
                for i in range(6):
                    s = 0.0
                    for j in range(6):
                        s += added[b, i, j] * vel[b, j]
                    mom[i] = s
                _cross_force(vel[b], mom, tmp)
                for k in range(6):
                    force[b, k] -= tmp[k]
        if terms & (TERM_DRAG | TERM_RESTORING):
            e0, e1, e2, e3, e4, e5 = _external_wrench(b, vrel, rot_world, restoring, drag6,
                                                      strip, gravity_dir, terms)
            force[b, 0] -= e0
            force[b, 1] -= e1
            force[b, 2] -= e2
            force[b, 3] -= e3
            force[b, 4] -= e4
            force[b, 5] -= e5
    for b in range(nb - 1, 0, -1):
        tau[5 + b] = axes[b, 0] * force[b, 3] + axes[b, 1] * force[b, 4] + \
            axes[b, 2] * force[b, 5]
        _force_to_parent_row(xforms, b, force)
    for k in range(6):
        tau[k] = force[0, k]


# the same function inlined at the IR level into the forward dynamics (_forward_dynamics_into)
_rnea_into_inline = _jit_inline(_rnea_into.py_func)


@_jit
def crba(tree: np.ndarray, axes: np.ndarray, inertia: np.ndarray,
         xforms: np.ndarray) -> np.ndarray:
    """Composite-rigid-body algorithm: the generalized inertia ``M(q_m)`` of Eq. 8.

    Floating base: the 6x6 block of the vehicle is its composite inertia (Featherstone
    2008, Sec. 9.2). Kinematics (``xforms``) must already be computed.
    """
    nb = tree.shape[0]
    m = np.empty((nb + 5, nb + 5))
    _crba_into(tree, axes, inertia, xforms, np.empty((nb + 3, 6, 6)), m)
    return m


@_jit
def _crba_into(tree: np.ndarray, axes: np.ndarray, inertia: np.ndarray,
               xforms: np.ndarray, comp: np.ndarray, m: np.ndarray) -> None:
    """:func:`crba` into ``m`` with scratch ``comp`` (at least nb, 6, 6)."""
    nb = tree.shape[0]
    for b in range(nb):  # composite inertias, tip to base
        for i in range(6):
            for j in range(6):
                comp[b, i, j] = inertia[b, i, j]
    for b in range(nb - 1, 0, -1):
        _inertia_to_parent_add(xforms, comp, b)
    # no zeroing: on a serial chain every entry of m is written below (each joint
    # couples to the vehicle and to every joint before it)
    for i in range(6):
        for j in range(6):
            m[i, j] = comp[0, i, j]
    for b in range(1, nb):
        i = 5 + b
        ax, ay, az = axes[b, 0], axes[b, 1], axes[b, 2]
        # the column F = I_b^c s_b, moved towards the base (Featherstone Table 6.2)
        c0 = comp[b, 0, 3] * ax + comp[b, 0, 4] * ay + comp[b, 0, 5] * az
        c1 = comp[b, 1, 3] * ax + comp[b, 1, 4] * ay + comp[b, 1, 5] * az
        c2 = comp[b, 2, 3] * ax + comp[b, 2, 4] * ay + comp[b, 2, 5] * az
        c3 = comp[b, 3, 3] * ax + comp[b, 3, 4] * ay + comp[b, 3, 5] * az
        c4 = comp[b, 4, 3] * ax + comp[b, 4, 4] * ay + comp[b, 4, 5] * az
        c5 = comp[b, 5, 3] * ax + comp[b, 5, 4] * ay + comp[b, 5, 5] * az
        m[i, i] = ax * c3 + ay * c4 + az * c5
        j = b
        while j > 0:
            # X_j^T F: [R f_lin; R f_ang + p x (R f_lin)]
            fx = xforms[j, 0, 0] * c0 + xforms[j, 0, 1] * c1 + xforms[j, 0, 2] * c2
            fy = xforms[j, 1, 0] * c0 + xforms[j, 1, 1] * c1 + xforms[j, 1, 2] * c2
            fz = xforms[j, 2, 0] * c0 + xforms[j, 2, 1] * c1 + xforms[j, 2, 2] * c2
            px, py, pz = xforms[j, 3, 0], xforms[j, 3, 1], xforms[j, 3, 2]
            n3 = xforms[j, 0, 0] * c3 + xforms[j, 0, 1] * c4 + xforms[j, 0, 2] * c5 + \
                py * fz - pz * fy
            n4 = xforms[j, 1, 0] * c3 + xforms[j, 1, 1] * c4 + xforms[j, 1, 2] * c5 + \
                pz * fx - px * fz
            n5 = xforms[j, 2, 0] * c3 + xforms[j, 2, 1] * c4 + xforms[j, 2, 2] * c5 + \
                px * fy - py * fx
            c0, c1, c2, c3, c4, c5 = fx, fy, fz, n3, n4, n5
            j -= 1
            if j > 0:
                k = 5 + j
                m[i, k] = axes[j, 0] * c3 + axes[j, 1] * c4 + axes[j, 2] * c5
                m[k, i] = m[i, k]
            else:
                m[0, i] = m[i, 0] = c0
                m[1, i] = m[i, 1] = c1
                m[2, i] = m[i, 2] = c2
                m[3, i] = m[i, 3] = c3
                m[4, i] = m[i, 4] = c4
                m[5, i] = m[i, 5] = c5


# the same function inlined at the IR level into the forward dynamics (_forward_dynamics_into)
_crba_into_inline = _jit_inline(_crba_into.py_func)


@_jit
def _cholesky_solve_inplace(m: np.ndarray, x: np.ndarray) -> None:
    """Solve ``m x = b`` (``b`` given in ``x``) by a block Cholesky factorization ``m = U^T U``.

    ``m`` is the generalized inertia of Eq. 8: a floating base (the 6 x 6 vehicle block
    ``A``) and ``n - 6`` joints. ``A = U_A^T U_A`` is factored on scalars (written out:
    loops with runtime trip counts of 1-8 cost about three times as much at this size),
    then the coupling rows ``U_B = U_A^-T B`` and the joint block ``C - U_B^T U_B``, which
    is factored in place by the right-looking loops. Only the upper triangle of ``m`` is
    read; it is overwritten (strict upper triangle of the joint block: ``U``, its
    diagonal: ``1 / U_jj``; rows 0-5 of the joint columns: ``U_B``). Same arithmetic as
    the plain Cholesky factorization, in another order (a few ulp).

    Raises
    ------
    ValueError
        ``m`` is not positive definite (or not finite).
    """
    n = m.shape[0]
    a00, a01, a02, a03, a04, a05 = m[0, 0], m[0, 1], m[0, 2], m[0, 3], m[0, 4], m[0, 5]
    a11, a12, a13, a14, a15 = m[1, 1], m[1, 2], m[1, 3], m[1, 4], m[1, 5]
    a22, a23, a24, a25 = m[2, 2], m[2, 3], m[2, 4], m[2, 5]
    a33, a34, a35 = m[3, 3], m[3, 4], m[3, 5]
    a44, a45 = m[4, 4], m[4, 5]
    a55 = m[5, 5]
    d = a00
    if not d > 0.0:  # also catches NaN
        raise ValueError("mass matrix is not positive definite (or not finite)")
    r0 = 1.0 / np.sqrt(d)
    u01 = (a01) * r0
    u02 = (a02) * r0
    u03 = (a03) * r0
    u04 = (a04) * r0
    u05 = (a05) * r0
    d = a11 - u01 * u01
    if not d > 0.0:  # also catches NaN
        raise ValueError("mass matrix is not positive definite (or not finite)")
    r1 = 1.0 / np.sqrt(d)
    u12 = (a12 - u01 * u02) * r1
    u13 = (a13 - u01 * u03) * r1
    u14 = (a14 - u01 * u04) * r1
    u15 = (a15 - u01 * u05) * r1
    d = a22 - u02 * u02 - u12 * u12
    if not d > 0.0:  # also catches NaN
        raise ValueError("mass matrix is not positive definite (or not finite)")
    r2 = 1.0 / np.sqrt(d)
    u23 = (a23 - u02 * u03 - u12 * u13) * r2
    u24 = (a24 - u02 * u04 - u12 * u14) * r2
    u25 = (a25 - u02 * u05 - u12 * u15) * r2
    d = a33 - u03 * u03 - u13 * u13 - u23 * u23
    if not d > 0.0:  # also catches NaN
        raise ValueError("mass matrix is not positive definite (or not finite)")
    r3 = 1.0 / np.sqrt(d)
    u34 = (a34 - u03 * u04 - u13 * u14 - u23 * u24) * r3
    u35 = (a35 - u03 * u05 - u13 * u15 - u23 * u25) * r3
    d = a44 - u04 * u04 - u14 * u14 - u24 * u24 - u34 * u34
    if not d > 0.0:  # also catches NaN
        raise ValueError("mass matrix is not positive definite (or not finite)")
    r4 = 1.0 / np.sqrt(d)
    u45 = (a45 - u04 * u05 - u14 * u15 - u24 * u25 - u34 * u35) * r4
    d = a55 - u05 * u05 - u15 * u15 - u25 * u25 - u35 * u35 - u45 * u45
    if not d > 0.0:  # also catches NaN
        raise ValueError("mass matrix is not positive definite (or not finite)")
    r5 = 1.0 / np.sqrt(d)
    for c in range(6, n):  # U_B = U_A^-T B, one joint column at a time
        b0 = (m[0, c]) * r0
        b1 = (m[1, c] - u01 * b0) * r1
        b2 = (m[2, c] - u02 * b0 - u12 * b1) * r2
        b3 = (m[3, c] - u03 * b0 - u13 * b1 - u23 * b2) * r3
        b4 = (m[4, c] - u04 * b0 - u14 * b1 - u24 * b2 - u34 * b3) * r4
        b5 = (m[5, c] - u05 * b0 - u15 * b1 - u25 * b2 - u35 * b3 - u45 * b4) * r5
        m[0, c] = b0
        m[1, c] = b1
        m[2, c] = b2
        m[3, c] = b3
        m[4, c] = b4
        m[5, c] = b5
    for i in range(6, n):  # joint block C - U_B^T U_B (upper triangle)
        for j in range(i, n):
            m[i, j] -= (m[0, i] * m[0, j] + m[1, i] * m[1, j] + m[2, i] * m[2, j] +
                        m[3, i] * m[3, j] + m[4, i] * m[4, j] + m[5, i] * m[5, j])
    for j in range(6, n):  # its right-looking factorization
        s = m[j, j]
        if not s > 0.0:
            raise ValueError("mass matrix is not positive definite (or not finite)")
        inv_d = 1.0 / np.sqrt(s)
        m[j, j] = inv_d
        for i in range(j + 1, n):
            m[j, i] *= inv_d
        for c in range(j + 1, n):
            u = m[j, c]
            for i in range(c, n):
                m[c, i] -= u * m[j, i]
    # U^T y = b: the vehicle rows, then the joint rows
    y0 = (x[0]) * r0
    y1 = (x[1] - u01 * y0) * r1
    y2 = (x[2] - u02 * y0 - u12 * y1) * r2
    y3 = (x[3] - u03 * y0 - u13 * y1 - u23 * y2) * r3
    y4 = (x[4] - u04 * y0 - u14 * y1 - u24 * y2 - u34 * y3) * r4
    y5 = (x[5] - u05 * y0 - u15 * y1 - u25 * y2 - u35 * y3 - u45 * y4) * r5
    for i in range(6, n):
        s = x[i] - (m[0, i] * y0 + m[1, i] * y1 + m[2, i] * y2 + m[3, i] * y3 +
                    m[4, i] * y4 + m[5, i] * y5)
        for k in range(6, i):
            s -= m[k, i] * x[k]
        x[i] = s * m[i, i]
    # U x = y: the joint rows, then the vehicle rows
    for i in range(n - 1, 5, -1):
        s = x[i]
        for k in range(i + 1, n):
            s -= m[i, k] * x[k]
        x[i] = s * m[i, i]
    c0 = y0
    c1 = y1
    c2 = y2
    c3 = y3
    c4 = y4
    c5 = y5
    for c in range(6, n):  # minus U_B x_joints
        xc = x[c]
        c0 -= m[0, c] * xc
        c1 -= m[1, c] * xc
        c2 -= m[2, c] * xc
        c3 -= m[3, c] * xc
        c4 -= m[4, c] * xc
        c5 -= m[5, c] * xc
    z5 = (c5) * r5
    z4 = (c4 - u45 * z5) * r4
    z3 = (c3 - u34 * z4 - u35 * z5) * r3
    z2 = (c2 - u23 * z3 - u24 * z4 - u25 * z5) * r2
    z1 = (c1 - u12 * z2 - u13 * z3 - u14 * z4 - u15 * z5) * r1
    z0 = (c0 - u01 * z1 - u02 * z2 - u03 * z3 - u04 * z4 - u05 * z5) * r0
    x[0] = z0
    x[1] = z1
    x[2] = z2
    x[3] = z3
    x[4] = z4
    x[5] = z5


# the same function inlined at the IR level into the forward dynamics (_forward_dynamics_into)
_cholesky_solve_inplace_inline = _jit_inline(_cholesky_solve_inplace.py_func)


@_jit
def velocity_transform(q: np.ndarray) -> np.ndarray:
    """``B(q)`` of Eq. 11: ``qdot = B w``, ``B = diag(R(Theta), T(Theta), I_n)``."""
    dof = q.shape[0]
    b = np.eye(dof)
    b[0:3, 0:3] = rotation_rpy(q[3], q[4], q[5])
    b[3:6, 3:6] = euler_rate_matrix(q[3], q[4])
    return b


@_jit
def velocity_transform_dot(q: np.ndarray, w: np.ndarray) -> np.ndarray:
    """``Bdot(q, w)`` of Eq. 12: ``diag(R S(omega), Tdot, 0)``."""
    dof = q.shape[0]
    bd = np.zeros((dof, dof))
    rot = rotation_rpy(q[3], q[4], q[5])
    p, qq, r = w[3], w[4], w[5]
    # R S(omega), S(omega) = [[0,-r,q],[r,0,-p],[-q,p,0]]
    for i in range(3):
        bd[i, 0] = rot[i, 1] * r - rot[i, 2] * qq
        bd[i, 1] = -rot[i, 0] * r + rot[i, 2] * p
        bd[i, 2] = rot[i, 0] * qq - rot[i, 1] * p
    t = euler_rate_matrix(q[3], q[4])
    rates = t @ w[3:6]
    bd[3:6, 3:6] = euler_rate_matrix_dot(q[3], q[4], rates[0], rates[1])
    return bd


@_jit
def velocity_transform_inverse(q: np.ndarray) -> np.ndarray:
    """``B(q)^-1``: ``w = B^-1 qdot``, ``diag(R^T, T^-1, I_n)`` (Fossen Eq. 2.28)."""
    dof = q.shape[0]
    binv = np.eye(dof)
    binv[0:3, 0:3] = rotation_rpy(q[3], q[4], q[5]).T
    cr, sr = np.cos(q[3]), np.sin(q[3])
    cp, sp = np.cos(q[4]), np.sin(q[4])
    binv[3, 3] = 1.0
    binv[3, 4] = 0.0
    binv[3, 5] = -sp
    binv[4, 3] = 0.0
    binv[4, 4] = cr
    binv[4, 5] = sr * cp
    binv[5, 3] = 0.0
    binv[5, 4] = -sr
    binv[5, 5] = cr * cp
    return binv


@_jit
def forward_dynamics(q: np.ndarray, w: np.ndarray, forces: np.ndarray, tree: np.ndarray,
                     axes: np.ndarray, inertia: np.ndarray, restoring: np.ndarray,
                     drag6: np.ndarray, strip: np.ndarray, ee: np.ndarray,
                     gravity_dir: np.ndarray, act: np.ndarray, added: np.ndarray,
                     current: np.ndarray) -> np.ndarray:
    """Eq. 10: ``wdot = M^-1 (E F - xi)`` (m/s^2, rad/s^2), water current ``current``."""
    if not (_finite(q) and _finite(w) and _finite(forces) and _finite(current)):
        raise ValueError("forward_dynamics: q, w, forces and current must be finite")
    out = np.empty(w.shape[0])
    _forward_dynamics_into(q, w, forces, tree, axes, inertia, restoring, drag6, strip, ee,
                           gravity_dir, act, _fd_work(tree.shape[0]), out, added, current)
    return out


@_jit
def _fd_work(nb: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                               np.ndarray, np.ndarray]:
    """Scratch arrays of one forward-dynamics evaluation, reused across RK4 stages.

    ``(xforms, rot_world, pos_world, work, small, comp, m)``; a tuple (not a jitclass)
    so that the kernels stay cacheable. Views of one allocation (one call of the
    allocator instead of seven).
    """
    sizes = ((nb + 1) * 12, (nb + 1) * 9, (nb + 1) * 3, 18 * nb, 36, (nb + 3) * 36,
             (nb + 5) * (nb + 5))
    buf = np.empty(sizes[0] + sizes[1] + sizes[2] + sizes[3] + sizes[4] + sizes[5] +
                   sizes[6])
    o1 = sizes[0]
    o2 = o1 + sizes[1]
    o3 = o2 + sizes[2]
    o4 = o3 + sizes[3]
    o5 = o4 + sizes[4]
    o6 = o5 + sizes[5]
    return (buf[:o1].reshape((nb + 1, 4, 3)), buf[o1:o2].reshape((nb + 1, 3, 3)),
            buf[o2:o3].reshape((nb + 1, 3)), buf[o3:o4].reshape((3, nb, 6)),
            buf[o4:o5].reshape((6, 6)), buf[o5:o6].reshape((nb + 3, 6, 6)),
            buf[o6:].reshape((nb + 5, nb + 5)))


@_jit
def _forward_dynamics_into(q: np.ndarray, w: np.ndarray, forces: np.ndarray,
                           tree: np.ndarray, axes: np.ndarray, inertia: np.ndarray,
                           restoring: np.ndarray, drag6: np.ndarray, strip: np.ndarray,
                           ee: np.ndarray, gravity_dir: np.ndarray, act: np.ndarray,
                           ws: tuple, out: np.ndarray, added: np.ndarray,
                           current: np.ndarray) -> None:
    """Eq. 10 into ``out`` using the scratch arrays ``ws`` of :func:`_fd_work`."""
    xforms, rot_world, pos_world, work, small, comp, m = ws
    kinematics_inline(q, tree, axes, ee, xforms, rot_world, pos_world)
    _rnea_into_inline(q, w, w, tree, axes, inertia, restoring, drag6, strip, gravity_dir,
                      xforms, rot_world, _TERMS_ALL, _NO_INERTIAL, work, small, out, added,
                      current)
    _crba_into_inline(tree, axes, inertia, xforms, comp, m)
    for i in range(out.shape[0]):
        s = -out[i]
        for j in range(forces.shape[0]):
            s += act[i, j] * forces[j]
        out[i] = s
    _cholesky_solve_inplace_inline(m, out)


@_jit_inline
def _qdot_from_rotation(q: np.ndarray, w: np.ndarray, rot_world: np.ndarray,
                        out: np.ndarray) -> None:
    """``qdot = B(q) w`` (Eq. 11) from the vehicle's rotation ``rot_world[0]`` of ``q``.

    With ``R = Rz Ry Rx`` the last row is ``(-sin p, cos p sin r, cos p cos r)``, so
    ``T(Theta)`` (Fossen Eq. 2.29) follows from ``R`` with one square root instead of six
    trigonometric calls (the forward dynamics computed ``R`` already). ``|pitch| < 90 deg``.
    """
    r20, r21, r22 = rot_world[0, 2, 0], rot_world[0, 2, 1], rot_world[0, 2, 2]
    u, v, wz = w[0], w[1], w[2]
    for i in range(3):
        out[i] = rot_world[0, i, 0] * u + rot_world[0, i, 1] * v + rot_world[0, i, 2] * wz
    cp2 = r21 * r21 + r22 * r22  # cos^2 pitch
    inv_cp = 1.0 / np.sqrt(cp2)
    sr, cr = r21 * inv_cp, r22 * inv_cp
    tp = -r20 * inv_cp  # tan pitch
    out[3] = w[3] + sr * tp * w[4] + cr * tp * w[5]
    out[4] = cr * w[4] - sr * w[5]
    out[5] = (sr * w[4] + cr * w[5]) * inv_cp
    for i in range(6, q.shape[0]):
        out[i] = w[i]


@_jit
def rk4_step(q: np.ndarray, w: np.ndarray, forces: np.ndarray, dt: float, tree: np.ndarray,
             axes: np.ndarray, inertia: np.ndarray, restoring: np.ndarray,
             drag6: np.ndarray, strip: np.ndarray, ee: np.ndarray, gravity_dir: np.ndarray,
             act: np.ndarray, added: np.ndarray,
             current: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One classical Runge-Kutta step of ``qdot = B(q) w``, Eq. 10, forces held constant.

    Raises ``ValueError`` on non-finite input or a non-finite result (e.g. a step through
    the Euler-angle singularity at pitch +-90 deg).
    """
    if not (_finite(q) and _finite(w) and _finite(forces)):
        raise ValueError("rk4_step: q, w and forces must be finite")
    if not (dt > 0.0 and np.isfinite(dt)):
        raise ValueError("rk4_step: dt must be positive and finite")
    if abs(np.cos(q[4])) < _PITCH_SINGULAR_COS:
        raise ValueError("rk4_step: pitch at +-90 deg, the Euler-angle singularity of B(q)")
    n = q.shape[0]
    ws = _fd_work(tree.shape[0])
    kq = np.empty((4, n))  # stage derivatives of q and w
    kw = np.empty((4, n))
    stage = np.empty((2, n))  # stage state (q, w)
    qs, wsv = stage[0], stage[1]
    qs[:] = q
    wsv[:] = w
    weights = (0.5, 0.5, 1.0)
    for i in range(4):
        _forward_dynamics_into(qs, wsv, forces, tree, axes, inertia, restoring, drag6, strip,
                               ee, gravity_dir, act, ws, kw[i], added, current)
        _qdot_from_rotation(qs, wsv, ws[1], kq[i])
        if i < 3:
            h = weights[i] * dt
            for j in range(n):
                qs[j] = q[j] + h * kq[i, j]
                wsv[j] = w[j] + h * kw[i, j]
    qn = np.empty(n)
    wn = np.empty(n)
    c = dt / 6.0
    for j in range(n):
        qn[j] = q[j] + c * (kq[0, j] + 2.0 * kq[1, j] + 2.0 * kq[2, j] + kq[3, j])
        wn[j] = w[j] + c * (kw[0, j] + 2.0 * kw[1, j] + 2.0 * kw[2, j] + kw[3, j])
    if not (_finite(qn) and _finite(wn)):
        raise ValueError("rk4_step: the step produced a non-finite state")
    if abs(np.cos(qn[4])) < _PITCH_SINGULAR_COS:
        raise ValueError("rk4_step: pitch reached +-90 deg, the Euler-angle singularity")
    return qn, wn


@_jit
def rk4_steps(q: np.ndarray, w: np.ndarray, forces: np.ndarray, dt: float, steps: int,
              tree: np.ndarray, axes: np.ndarray, inertia: np.ndarray, restoring: np.ndarray,
              drag6: np.ndarray, strip: np.ndarray, ee: np.ndarray, gravity_dir: np.ndarray,
              act: np.ndarray, added: np.ndarray,
              current: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Take ``steps`` RK4 steps with the forces held (zero-order hold over ``steps dt``)."""
    for _ in range(steps):
        q, w = rk4_step(q, w, forces, dt, tree, axes, inertia, restoring, drag6, strip, ee,
                        gravity_dir, act, added, current)
    return q, w


@_jit
def evaluate(q: np.ndarray, w: np.ndarray, tree: np.ndarray, axes: np.ndarray,
             inertia: np.ndarray, restoring: np.ndarray, drag6: np.ndarray,
             strip: np.ndarray, ee: np.ndarray, gravity_dir: np.ndarray,
             act: np.ndarray, added: np.ndarray,
             current: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Everything the controller needs per period: ``M``, ``xi``, ``eta``, ``lambda_dot``.

    ``eta = B M^-1 E`` and ``lambda_dot = Bdot w - B M^-1 xi`` (Eq. 13).
    """
    if not (_finite(q) and _finite(w)):
        raise ValueError("evaluate: q and w must be finite")
    nb = tree.shape[0]
    xforms = np.empty((nb + 1, 4, 3))
    rot_world = np.empty((nb + 1, 3, 3))
    pos_world = np.empty((nb + 1, 3))
    kinematics(q, tree, axes, ee, xforms, rot_world, pos_world)
    xi = rnea(q, w, w, tree, axes, inertia, restoring, drag6, strip, gravity_dir, xforms,
              rot_world, _TERMS_ALL, _NO_INERTIAL, added, current)
    m = crba(tree, axes, inertia, xforms)
    bmat = velocity_transform(q)
    minv = np.linalg.inv(m)
    minv_e = minv @ act
    eta = bmat @ minv_e
    lam_dot = velocity_transform_dot(q, w) @ w - bmat @ (minv @ xi)
    return m, xi, eta, lam_dot


@_jit
def geometric_jacobian_into(axes: np.ndarray, rot_world: np.ndarray, pos_world: np.ndarray,
                            jg: np.ndarray) -> None:
    """End-effector geometric Jacobian w.r.t. the quasi-velocities ``w``, into ``jg``.

    ``jg`` (6, 6 + n): rows ``[v; omega]`` of the end effector in ``world_ned`` (m/s,
    rad/s per unit of ``w``), from the frames of :func:`kinematics` (``rot_world``,
    ``pos_world``; index ``nb`` is the end effector). Vehicle columns: ``R_0`` for the
    body linear velocity, ``-S(p_ee - p_0) R_0`` and ``R_0`` for the body rates; joint
    ``b``: ``z_b x (p_ee - p_b)`` and ``z_b`` with ``z_b = R_b axis_b``.
    """
    nb = rot_world.shape[0] - 1
    for i in range(6):
        for c in range(jg.shape[1]):
            jg[i, c] = 0.0
    d0, d1, d2 = (pos_world[nb, 0] - pos_world[0, 0], pos_world[nb, 1] - pos_world[0, 1],
                  pos_world[nb, 2] - pos_world[0, 2])
    for k in range(3):
        ax0, ax1, ax2 = rot_world[0, 0, k], rot_world[0, 1, k], rot_world[0, 2, k]
        for i in range(3):
            jg[i, k] = rot_world[0, i, k]
            jg[3 + i, 3 + k] = rot_world[0, i, k]
        # linear velocity from the base rotation: omega_w x d0 = -S(d0) R0 e_k
        jg[0, 3 + k] = ax1 * d2 - ax2 * d1
        jg[1, 3 + k] = ax2 * d0 - ax0 * d2
        jg[2, 3 + k] = ax0 * d1 - ax1 * d0
    for b in range(1, nb):
        a0 = rot_world[b, 0, 0] * axes[b, 0] + rot_world[b, 0, 1] * axes[b, 1] + \
            rot_world[b, 0, 2] * axes[b, 2]
        a1 = rot_world[b, 1, 0] * axes[b, 0] + rot_world[b, 1, 1] * axes[b, 1] + \
            rot_world[b, 1, 2] * axes[b, 2]
        a2 = rot_world[b, 2, 0] * axes[b, 0] + rot_world[b, 2, 1] * axes[b, 1] + \
            rot_world[b, 2, 2] * axes[b, 2]
        e0, e1, e2 = (pos_world[nb, 0] - pos_world[b, 0], pos_world[nb, 1] - pos_world[b, 1],
                      pos_world[nb, 2] - pos_world[b, 2])
        c = 5 + b
        jg[0, c] = a1 * e2 - a2 * e1
        jg[1, c] = a2 * e0 - a0 * e2
        jg[2, c] = a0 * e1 - a1 * e0
        jg[3, c] = a0
        jg[4, c] = a1
        jg[5, c] = a2


@_jit
def end_effector_kinematics(q: np.ndarray, qdot: np.ndarray, tree: np.ndarray,
                            axes: np.ndarray, ee: np.ndarray
                            ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """End-effector pose, task-space Jacobian ``J(q)`` and ``Jdot qdot``.

    Task coordinates ``x = [p_ee (world_ned, m); roll, pitch, yaw of the end-effector
    frame w.r.t. world_ned (rad)]``; ``J = dx/dq`` (6 x (6+n)) maps the derivative of the
    generalized coordinates, as Eqs. 3-4 and 24-25 use it.

    Returns
    -------
    position, rotation, jacobian, jdot_qdot
        ``p_ee`` (3,), ``R_ee`` (3, 3), ``J`` (6, 6+n), ``Jdot qdot`` (6,).
    """
    if not (_finite(q) and _finite(qdot)):
        raise ValueError("end_effector_kinematics: q and qdot must be finite")
    nb = tree.shape[0]
    dof = nb + 5
    xforms = np.empty((nb + 1, 4, 3))
    rot_world = np.empty((nb + 1, 3, 3))
    pos_world = np.empty((nb + 1, 3))
    kinematics(q, tree, axes, ee, xforms, rot_world, pos_world)
    p_ee = pos_world[nb]
    r_ee = rot_world[nb]
    # geometric Jacobian in world_ned w.r.t. the quasi-velocities w
    jg = np.empty((6, dof))
    geometric_jacobian_into(axes, rot_world, pos_world, jg)
    rpy = rpy_from_rotation(r_ee)
    t_ee = euler_rate_matrix(rpy[0], rpy[1])
    a = t_ee @ r_ee.T
    binv = velocity_transform_inverse(q)
    jw = np.empty((6, dof))
    jw[0:3] = jg[0:3]
    jw[3:6] = a @ jg[3:6]
    jac = jw @ binv
    # Jdot qdot: the task acceleration with qddot = 0, i.e. wdot = -B^-1 Bdot w.
    w = binv @ qdot
    wdot = -(binv @ (velocity_transform_dot(q, w) @ w))
    vel = np.empty(6)
    acc = np.empty(6)
    tmp = np.zeros(6)
    tmp2 = np.empty(6)
    vel[:] = w[0:6]
    acc[:] = wdot[0:6]
    for b in range(1, nb + 1):
        vel_new = np.empty(6)
        acc_new = np.empty(6)
        _to_child(xforms[b], vel, vel_new)
        _to_child(xforms[b], acc, acc_new)
        if b < nb:
            qd = w[5 + b]
            qdd = wdot[5 + b]
            for k in range(3):
                vel_new[3 + k] += axes[b, k] * qd
                acc_new[3 + k] += axes[b, k] * qdd
                tmp[3 + k] = axes[b, k] * qd
            _cross_motion(vel_new, tmp, tmp2)
            acc_new += tmp2
        vel[:] = vel_new
        acc[:] = acc_new
    # classical acceleration of the origin: R (a_lin + omega x v_lin)
    om = vel[3:6]
    vl = vel[0:3]
    cl = np.empty(3)
    cl[0] = acc[0] + om[1] * vl[2] - om[2] * vl[1]
    cl[1] = acc[1] + om[2] * vl[0] - om[0] * vl[2]
    cl[2] = acc[2] + om[0] * vl[1] - om[1] * vl[0]
    jdqd = np.empty(6)
    jdqd[0:3] = r_ee @ cl
    rates = t_ee @ om
    t_dot = euler_rate_matrix_dot(rpy[0], rpy[1], rates[0], rates[1])
    jdqd[3:6] = t_dot @ om + t_ee @ acc[3:6]
    return p_ee.copy(), r_ee.copy(), jac, jdqd


@_jit
def link_poses(q: np.ndarray, tree: np.ndarray, axes: np.ndarray,
               ee: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World poses of every body frame and of the end effector (index ``nb``)."""
    if not (_finite(q)):
        raise ValueError("link_poses: q must be finite")
    nb = tree.shape[0]
    xforms = np.empty((nb + 1, 4, 3))
    rot_world = np.empty((nb + 1, 3, 3))
    pos_world = np.empty((nb + 1, 3))
    kinematics(q, tree, axes, ee, xforms, rot_world, pos_world)
    return pos_world, rot_world


@_jit
def mass_matrix(q: np.ndarray, tree: np.ndarray, axes: np.ndarray, inertia: np.ndarray,
                ee: np.ndarray) -> np.ndarray:
    """``M(q)`` of Eq. 8 (depends only on the joint angles)."""
    if not (_finite(q)):
        raise ValueError("mass_matrix: q must be finite")
    nb = tree.shape[0]
    xforms = np.empty((nb + 1, 4, 3))
    rot_world = np.empty((nb + 1, 3, 3))
    pos_world = np.empty((nb + 1, 3))
    kinematics(q, tree, axes, ee, xforms, rot_world, pos_world)
    return crba(tree, axes, inertia, xforms)


@_jit
def bias(q: np.ndarray, w: np.ndarray, tree: np.ndarray, axes: np.ndarray,
         inertia: np.ndarray, restoring: np.ndarray, drag6: np.ndarray, strip: np.ndarray,
         ee: np.ndarray, gravity_dir: np.ndarray, terms: int, added: np.ndarray,
         current: np.ndarray) -> np.ndarray:
    """``xi = C w + D w + G`` of Eq. 10, restricted to ``terms`` (bit mask)."""
    if not (_finite(q) and _finite(w)):
        raise ValueError("bias: q and w must be finite")
    nb = tree.shape[0]
    xforms = np.empty((nb + 1, 4, 3))
    rot_world = np.empty((nb + 1, 3, 3))
    pos_world = np.empty((nb + 1, 3))
    kinematics(q, tree, axes, ee, xforms, rot_world, pos_world)
    return rnea(q, w, w, tree, axes, inertia, restoring, drag6, strip, gravity_dir, xforms,
                rot_world, terms, _NO_INERTIAL, added, current)


@_jit
def inverse_dynamics(q: np.ndarray, w: np.ndarray, wdot: np.ndarray, tree: np.ndarray,
                     axes: np.ndarray, inertia: np.ndarray, restoring: np.ndarray,
                     drag6: np.ndarray, strip: np.ndarray, ee: np.ndarray,
                     gravity_dir: np.ndarray, added: np.ndarray,
                     current: np.ndarray) -> np.ndarray:
    """``tau = M wdot + xi`` (Eq. 8), the generalized force that produces ``wdot``."""
    if not (_finite(q) and _finite(w) and _finite(wdot)):
        raise ValueError("inverse_dynamics: q, w and wdot must be finite")
    nb = tree.shape[0]
    xforms = np.empty((nb + 1, 4, 3))
    rot_world = np.empty((nb + 1, 3, 3))
    pos_world = np.empty((nb + 1, 3))
    kinematics(q, tree, axes, ee, xforms, rot_world, pos_world)
    return rnea(q, w, wdot, tree, axes, inertia, restoring, drag6, strip, gravity_dir, xforms,
                rot_world, _TERMS_ALL, _INERTIAL, added, current)


# ---------------------------------------------------------------------- plant with actuators
# Actuator models of :func:`plant_steps_into` (one integer per actuator): the models are
# uvms_model.actuators' (ACTUATOR_IDEAL, ACTUATOR_FIRST_ORDER, ACTUATOR_YOERGER, imported
# above), inlined here with this module's floating-point flags.


@_jit_inline
def _actuator_outputs(xa: np.ndarray, command: np.ndarray, kind: np.ndarray,
                      p2: np.ndarray, efficiency: np.ndarray, fmin: np.ndarray,
                      fmax: np.ndarray, out: np.ndarray) -> None:
    """Force or torque each actuator produces from its state (N, N m), into ``out``.

    The output is scaled by the efficiency (1 healthy, 0 failed) and clipped to the
    physical limits, so the applied effort never leaves them.
    """
    # The effort of uvms_model.actuators.actuator_effort, written out here: called through
    # that function (inlined) under this file's fastmath flags the plant's numbers moved
    # in the last bits (LLVM contracts the product with the efficiency differently), so
    # the plant keeps its own three lines, bit for bit as before (docs/model.md).
    for i in range(xa.shape[0]):
        kd = kind[i]
        if kd == ACTUATOR_IDEAL:
            y = command[i]
        elif kd == ACTUATOR_FIRST_ORDER:
            y = xa[i]
        else:
            y = p2[i] * xa[i] * abs(xa[i])
        y *= efficiency[i]
        out[i] = min(fmax[i], max(fmin[i], y))


@_jit_inline
def _actuator_rates(xa: np.ndarray, command: np.ndarray, kind: np.ndarray, p1: np.ndarray,
                    p2: np.ndarray, out: np.ndarray) -> None:
    """Time derivative of the actuator states.

    First order: :func:`uvms_model.actuators.first_order_rate` (``p1 = tau``, s).
    Yoerger, Cooke & Slotine (1990): :func:`uvms_model.actuators.yoerger_rate`
    (``p1 = alpha``, 1/rad; ``p2 = C_t``, N s^2/rad^2), thrust ``C_t Omega |Omega|``.
    """
    for i in range(xa.shape[0]):
        kd = kind[i]
        if kd == ACTUATOR_IDEAL:
            out[i] = 0.0
        elif kd == ACTUATOR_FIRST_ORDER:
            out[i] = first_order_rate(xa[i], command[i], p1[i])
        else:
            out[i] = yoerger_rate(xa[i], command[i] / p2[i], p1[i])


# Layout of the packed plant constants of :func:`plant_period` (``layout`` vector):
# [nb, ns, p, s, kind_1..kind_p]; ``consts`` holds, in this order, p1, p2, fmin, fmax
# (p each), rk_a (s, s), rk_b (s), tree, axes, inertia, restoring, drag6, strip, ee,
# gravity_dir, act, added (the shapes of the module docstring).
PLANT_LAYOUT_HEADER = 4


@_jit
def plant_period(q: np.ndarray, w: np.ndarray, xa: np.ndarray, held: np.ndarray,
                 applied: np.ndarray, command: np.ndarray, efficiency: np.ndarray,
                 current: np.ndarray, dt: float, steps: int, consts: np.ndarray,
                 layout: np.ndarray) -> None:
    """:func:`plant_steps_into` with the constant parameters packed in two vectors.

    ``consts`` and ``layout`` (see ``PLANT_LAYOUT_HEADER``) carry the actuator models,
    the Runge-Kutta tableau and the packed model: 12 arguments instead of 27 (the
    dispatch of a compiled call costs about 0.15 us per array argument, a few percent
    of a 10-step control period). The views below copy nothing.
    """
    nb, ns, p, s = layout[0], layout[1], layout[2], layout[3]
    n = nb + 5
    kind = layout[PLANT_LAYOUT_HEADER:PLANT_LAYOUT_HEADER + p]
    o = 0
    p1 = consts[o:o + p]
    o += p
    p2 = consts[o:o + p]
    o += p
    fmin = consts[o:o + p]
    o += p
    fmax = consts[o:o + p]
    o += p
    rk_a = consts[o:o + s * s].reshape((s, s))
    o += s * s
    rk_b = consts[o:o + s]
    o += s
    tree = consts[o:o + nb * 12].reshape((nb, 4, 3))
    o += nb * 12
    axes = consts[o:o + nb * 3].reshape((nb, 3))
    o += nb * 3
    inertia = consts[o:o + nb * 36].reshape((nb, 6, 6))
    o += nb * 36
    restoring = consts[o:o + nb * 8].reshape((nb, 8))
    o += nb * 8
    drag6 = consts[o:o + nb * 12].reshape((nb, 12))
    o += nb * 12
    strip = consts[o:o + nb * ns * 4].reshape((nb, ns, 4))
    o += nb * ns * 4
    ee = consts[o:o + 12].reshape((4, 3))
    o += 12
    gravity_dir = consts[o:o + 3]
    o += 3
    act = consts[o:o + n * p].reshape((n, p))
    o += n * p
    added = consts[o:o + nb * 36].reshape((nb, 6, 6))
    plant_steps_into(q, w, xa, held, applied, command, efficiency, kind, p1, p2, fmin, fmax,
                     dt, steps, rk_a, rk_b, tree, axes, inertia, restoring, drag6, strip, ee,
                     gravity_dir, act, added, current)


@_jit
def plant_steps_into(q: np.ndarray, w: np.ndarray, xa: np.ndarray, held: np.ndarray,
                     applied: np.ndarray, command: np.ndarray, efficiency: np.ndarray,
                     kind: np.ndarray, p1: np.ndarray, p2: np.ndarray, fmin: np.ndarray,
                     fmax: np.ndarray, dt: float, steps: int, rk_a: np.ndarray,
                     rk_b: np.ndarray, tree: np.ndarray, axes: np.ndarray,
                     inertia: np.ndarray, restoring: np.ndarray, drag6: np.ndarray,
                     strip: np.ndarray, ee: np.ndarray, gravity_dir: np.ndarray,
                     act: np.ndarray, added: np.ndarray, current: np.ndarray) -> None:
    """Integrate the plant and its actuators together over ``steps`` steps of ``dt`` (s).

    The state ``(q, w, x_a)`` (coordinates, quasi-velocities, actuator states) follows
    ``qdot = B(q) w`` (Eq. 11), Eq. 10 with the applied efforts ``F(x_a, u)`` of
    :func:`_actuator_outputs`, and the actuator dynamics of :func:`_actuator_rates`, all
    with one explicit Runge-Kutta method of Butcher tableau ``(rk_a, rk_b)`` (nodes
    ``c`` are not needed: the system is autonomous over the hold). ``command`` ``u``
    (N, N m) is clipped to ``[fmin, fmax]`` and held (zero-order hold), as are
    ``efficiency`` and ``current`` (``world_ned``, m/s).

    In place, all or nothing: on success ``q``, ``w``, ``xa`` hold the state after the
    steps, ``held`` the clipped command and ``applied`` the efforts applied at the end
    (N, N m); on an error nothing is written (the plant keeps its last valid state).
    Nothing is returned: boxing four result arrays cost more than a plant step.

    Raises
    ------
    ValueError
        On a non-finite command, a non-finite state or a pitch at the Euler-angle
        singularity.
    """
    n = q.shape[0]
    na = xa.shape[0]
    if not _finite(command):
        raise ValueError("command: finite efforts needed (N, N m)")
    s_count = rk_b.shape[0]
    ws = _fd_work(tree.shape[0])
    # the stage and state vectors: views of one allocation
    buf = np.empty(s_count * (2 * n + na) + 4 * n + 4 * na)
    o = 0
    kq = buf[o:o + s_count * n].reshape((s_count, n))
    o += s_count * n
    kw = buf[o:o + s_count * n].reshape((s_count, n))
    o += s_count * n
    kx = buf[o:o + s_count * na].reshape((s_count, na))
    o += s_count * na
    qs, wsv, qc, wc = buf[o:o + n], buf[o + n:o + 2 * n], buf[o + 2 * n:o + 3 * n], \
        buf[o + 3 * n:o + 4 * n]
    o += 4 * n
    xs, forces, xc, u = buf[o:o + na], buf[o + na:o + 2 * na], \
        buf[o + 2 * na:o + 3 * na], buf[o + 3 * na:o + 4 * na]
    for j in range(na):
        u[j] = min(fmax[j], max(fmin[j], command[j]))
        xc[j] = xa[j]
    for j in range(n):
        qc[j] = q[j]
        wc[j] = w[j]
    for _ in range(steps):
        if abs(np.cos(qc[4])) < _PITCH_SINGULAR_COS:
            raise ValueError("plant: pitch at +-90 deg, the Euler-angle singularity")
        for st in range(s_count):
            for j in range(n):
                aq = 0.0
                aw = 0.0
                for m in range(st):
                    a = rk_a[st, m]
                    if a != 0.0:
                        aq += a * kq[m, j]
                        aw += a * kw[m, j]
                qs[j] = qc[j] + dt * aq
                wsv[j] = wc[j] + dt * aw
            for j in range(na):
                ax = 0.0
                for m in range(st):
                    a = rk_a[st, m]
                    if a != 0.0:
                        ax += a * kx[m, j]
                xs[j] = xc[j] + dt * ax
            _actuator_outputs(xs, u, kind, p2, efficiency, fmin, fmax, forces)
            _forward_dynamics_into(qs, wsv, forces, tree, axes, inertia, restoring, drag6,
                                   strip, ee, gravity_dir, act, ws, kw[st], added, current)
            _qdot_from_rotation(qs, wsv, ws[1], kq[st])
            _actuator_rates(xs, u, kind, p1, p2, kx[st])
        for j in range(n):
            sq = 0.0
            sw = 0.0
            for st in range(s_count):
                sq += rk_b[st] * kq[st, j]
                sw += rk_b[st] * kw[st, j]
            qc[j] += dt * sq
            wc[j] += dt * sw
        for j in range(na):
            sx = 0.0
            for st in range(s_count):
                sx += rk_b[st] * kx[st, j]
            xc[j] += dt * sx
        if not (_finite(qc) and _finite(wc) and _finite(xc)):
            raise ValueError("plant: the step produced a non-finite state")
    _actuator_outputs(xc, u, kind, p2, efficiency, fmin, fmax, applied)
    for j in range(n):
        q[j] = qc[j]
        w[j] = wc[j]
    for j in range(na):
        xa[j] = xc[j]
        held[j] = u[j]
