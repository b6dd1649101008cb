"""The in-process twin's vehicle-odometry conversions, compiled (numba).

Every control period the twin gives the allocator what the allocator node reads from the
simulator's ``nav_msgs/Odometry``: ``convert.odometry_from_wire(convert.odometry_wire(
eta, nu))`` (NED/FRD -> ENU/FLU wire values -> NED/FRD). In Python those two calls cost
about 17 us of the twin's 200 us budget a period (issue 17); this kernel does the same
operations in the same order on the same libm functions (``sin``, ``cos``, ``atan2``,
``asin``; ``sqrt`` is correctly rounded), without fast-math, so its values are those of
the Python functions bit for bit: tested against them on random and special values
(``test/bringup/test_wire_kernels.py``). The block of periods' true odometry for the
bag takes the same code (:func:`odometry_wire_rows`). :mod:`uvms_msgs_py.frames` stays
the one definition of the conversion; this is its compiled mirror for the twin.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from uvms_msgs_py.frames import Q_ENU_NED, Q_FLU_FRD

_jit = numba.njit(cache=True, nogil=True)  # strict IEEE: no fast-math, no FMA contraction

_AX, _AY, _AZ, _AW = Q_ENU_NED
_BX, _BY, _BZ, _BW = Q_FLU_FRD


@_jit
def _multiply(ax: float, ay: float, az: float, aw: float, bx: float, by: float, bz: float,
              bw: float) -> tuple[float, float, float, float]:
    """``frames.quaternion_multiply`` (Hamilton product, ``(x, y, z, w)``)."""
    return (aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz)


@_jit
def _fixed_frames(x: float, y: float, z: float, w: float
                  ) -> tuple[float, float, float, float]:
    """``Q_ENU_NED * q * Q_FLU_FRD`` (``frames.pose_values_*``: the same in both ways)."""
    ax, ay, az, aw = _multiply(_AX, _AY, _AZ, _AW, x, y, z, w)
    return _multiply(ax, ay, az, aw, _BX, _BY, _BZ, _BW)


@_jit
def _canonical(x: float, y: float, z: float, w: float) -> tuple[float, float, float, float]:
    """``frames._canonical``: unit norm, ``w >= 0``."""
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if not math.isfinite(norm) or norm < 1e-12:
        raise ValueError('q_xyzw must be a non-zero finite quaternion')
    k = (-1.0 if w < 0.0 else 1.0) / norm
    return x * k, y * k, z * k, w * k


@_jit
def _odometry_wire_into(q: np.ndarray, w: np.ndarray, wire: np.ndarray) -> None:
    """Write ``convert.odometry_wire(q[:6], w[:6])`` into ``wire`` (13,).

    ``frames.pose_values_ned_to_enu`` (``quaternion_from_euler``, the two fixed
    rotations, ``_canonical``) and the FRD -> FLU negations of the twist.
    """
    hr, hp, hy = 0.5 * q[3], 0.5 * q[4], 0.5 * q[5]
    cr, sr = math.cos(hr), math.sin(hr)
    cp, sp = math.cos(hp), math.sin(hp)
    cy, sy = math.cos(hy), math.sin(hy)
    ex, ey, ez, ew = _fixed_frames(sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
                                   cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy)
    qx, qy, qz, qw = _canonical(ex, ey, ez, ew)
    wire[0], wire[1], wire[2] = q[1], q[0], -q[2]
    wire[3], wire[4], wire[5], wire[6] = qx, qy, qz, qw
    wire[7], wire[8], wire[9] = w[0], -w[1], -w[2]
    wire[10], wire[11], wire[12] = w[3], -w[4], -w[5]


@_jit
def odometry_wire_rows(eta: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """Return the (N, 13) ``convert.odometry_wire`` values of N states, ``(N, 6)`` each.

    The twin's true odometry of a block of periods. A state whose quaternion cannot be
    normalized raises ``ValueError``, as the Python function does.
    """
    out = np.empty((eta.shape[0], 13))
    for i in range(eta.shape[0]):
        _odometry_wire_into(eta[i], nu[i], out[i])
    return out


@_jit
def odometry_round_trip(q: np.ndarray, w: np.ndarray, wire: np.ndarray, q_in: np.ndarray,
                        w_in: np.ndarray) -> None:
    """Write the odometry wire values of ``(q, w)`` and what a node reads back from them.

    ``wire`` (13,) receives ``convert.odometry_wire(q[:6], w[:6])``; ``q_in``, ``w_in``
    (``6 + n``) receive ``q``, ``w`` with the vehicle part replaced by
    ``convert.odometry_from_wire(wire)`` (the joints pass unchanged, as on the wire).
    """
    _odometry_wire_into(q, w, wire)
    for i in range(q.shape[0]):
        q_in[i] = q[i]
        w_in[i] = w[i]
    _odometry_from_wire_into(wire, q_in, w_in)


@_jit
def _odometry_from_wire_into(wire: np.ndarray, eta: np.ndarray, nu: np.ndarray) -> None:
    """Write ``convert.odometry_from_wire(wire)`` into ``eta[:6]``, ``nu[:6]``.

    ``frames.pose_values_enu_to_ned`` (``_canonical``, the two fixed rotations,
    ``_canonical``, ``euler_from_quaternion``) and the FLU -> FRD negations.
    """
    ux, uy, uz, uw = _canonical(wire[3], wire[4], wire[5], wire[6])
    nx, ny, nz, nw = _fixed_frames(ux, uy, uz, uw)
    x, y, z, v = _canonical(nx, ny, nz, nw)
    s = 2.0 * (v * y - z * x)
    s = s if s < 1.0 else 1.0  # Python's min(1.0, s) and max(-1.0, .): the same choices
    s = s if s > -1.0 else -1.0
    eta[0], eta[1], eta[2] = wire[1], wire[0], -wire[2]
    eta[3] = math.atan2(2.0 * (v * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    eta[4] = math.asin(s)
    eta[5] = math.atan2(2.0 * (v * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    nu[0], nu[1], nu[2] = wire[7], -wire[8], -wire[9]
    nu[3], nu[4], nu[5] = wire[10], -wire[11], -wire[12]


@_jit
def odometry_from_wire_rows(wire: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(eta, nu)`` (N, 6) each of N rows of odometry wire values (N, 13).

    Row ``k`` is ``convert.odometry_from_wire(wire[k])`` bit for bit (``uvms report``
    reads a bag's odometry a stream at a time). A row whose quaternion cannot be
    normalized raises ``ValueError``, as the Python function does.
    """
    n = wire.shape[0]
    eta, nu = np.empty((n, 6)), np.empty((n, 6))
    for i in range(n):
        _odometry_from_wire_into(wire[i], eta[i], nu[i])
    return eta, nu


def warm_up(dof: int = 9) -> None:
    """Compile (or load from numba's cache) this module's kernels now (``make setup``)."""
    z = np.zeros(dof)
    odometry_round_trip(z, z.copy(), np.empty(13), np.empty(dof), np.empty(dof))
    odometry_wire_rows(np.zeros((1, 6)), np.zeros((1, 6)))
    odometry_from_wire_rows(np.array([[0.0] * 6 + [1.0] + [0.0] * 6]))
