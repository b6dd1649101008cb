"""Wire values of many messages at once, bit for bit those of the per-message functions.

The in-process twin encodes its bag a block of control periods at a time
(:meth:`uvms_msgs_py.streams.StreamEncoders.ee_pose_block` and friends). A conversion is
vectorised here only where the result is provably the same float64 bits as the scalar
path of :mod:`uvms_msgs_py.frames` / :mod:`uvms_msgs_py.convert`: the same IEEE
operations (``+``, ``-``, ``*``, ``/``, ``sqrt``: correctly rounded, so numpy's SIMD
loops give what Python's floats give) in the same order, the same comparisons for the
branches (NaN compares false in both), copies and sign flips. Nothing here uses
``sin``/``cos``/``atan2`` (numpy's SIMD versions may differ from libm by ULPs): the
vehicle odometry, whose quaternion comes from Euler angles, is not here (the twin
compiles it on libm's functions: ``uvms_bringup.wire_kernels``). Numpy only.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from uvms_msgs_py import frames

FloatArray = NDArray[np.float64]


def _pick(b1: NDArray[np.bool_], b2: NDArray[np.bool_], b3: NDArray[np.bool_],
          v1: FloatArray, v2: FloatArray, v3: FloatArray, v4: FloatArray) -> FloatArray:
    """Per row, the value of the first true branch (``v4`` where none is): a selection."""
    return np.where(b1, v1, np.where(b2, v2, np.where(b3, v3, v4)))


def ee_pose_wire_block(positions: FloatArray, rotations: FloatArray) -> FloatArray:
    """Return the (N, 7) wire values of N end-effector poses (``convert.ee_pose_wire``).

    Row ``k`` is ``frames.ee_pose_values_ned_to_enu(positions[k], rotations[k])`` bit for
    bit: the ENU position ``(y, x, -z)`` and Shepperd's quaternion of
    ``T_ENU_NED @ R_ned_ee`` (:func:`uvms_msgs_py.frames.quaternion_from_matrix`: the
    branch of the largest of the trace and the diagonal, chosen with the same
    comparisons as Python's ``max`` and ``elif`` chain, each branch with the same
    operations in the same order; then normalized, sign of ``w`` made >= 0).
    Rows where the scalar function raises (a non-rotation: ``sqrt`` of a negative, a
    zero divisor) are handed to it, so it raises exactly as the per-message path.

    Parameters
    ----------
    positions : ndarray, shape (N, 3)
        End-effector origins in ``world_ned`` (m).
    rotations : ndarray, shape (N, 3, 3)
        ``R_ned_ee`` of each pose.
    """
    p = np.asarray(positions, dtype=np.float64)
    R = np.asarray(rotations, dtype=np.float64)
    n = len(p)
    if p.shape != (n, 3):
        raise ValueError(f'positions must have shape (N, 3), got {p.shape}')
    if R.shape != (n, 3, 3):
        raise ValueError(f'rotations must have shape ({n}, 3, 3), got {R.shape}')
    out = np.empty((n, 7))
    out[:, 0] = p[:, 1]
    out[:, 1] = p[:, 0]
    out[:, 2] = -p[:, 2]
    with np.errstate(all='ignore'):  # NaN, inf: the values, as Python's floats give them
        # T_ENU_NED @ R: rows swapped, third negated; "+ 0.0" / "0.0 -" as the scalar path
        a00, a01, a02 = R[:, 1, 0] + 0.0, R[:, 1, 1] + 0.0, R[:, 1, 2] + 0.0
        a10, a11, a12 = R[:, 0, 0] + 0.0, R[:, 0, 1] + 0.0, R[:, 0, 2] + 0.0
        a20, a21, a22 = 0.0 - R[:, 2, 0], 0.0 - R[:, 2, 1], 0.0 - R[:, 2, 2]
        trace = a00 + a11 + a22
        largest = np.where(a11 > a00, a11, a00)  # Python's max(a00, a11, a22)
        largest = np.where(a22 > largest, a22, largest)
        b1 = trace > largest
        b2 = ~b1 & (a00 >= a11) & (a00 >= a22)
        b3 = ~b1 & ~b2 & (a11 >= a22)
        arg = _pick(b1, b2, b3, 1.0 + trace, 1.0 + a00 - a11 - a22,
                    1.0 - a00 + a11 - a22, 1.0 - a00 - a11 + a22)
        s = 2.0 * np.sqrt(arg)
        quarter = 0.25 * s
        d21, d02, d10 = (a21 - a12) / s, (a02 - a20) / s, (a10 - a01) / s
        s01, s02, s12 = (a01 + a10) / s, (a02 + a20) / s, (a12 + a21) / s
        x = _pick(b1, b2, b3, d21, quarter, s01, s02)
        y = _pick(b1, b2, b3, d02, s01, quarter, s12)
        z = _pick(b1, b2, b3, d10, s02, s12, quarter)
        w = _pick(b1, b2, b3, quarter, d21, d02, d10)
        norm = np.sqrt(x * x + y * y + z * z + w * w)
        norm = np.where(w < 0.0, -norm, norm)
        out[:, 3], out[:, 4], out[:, 5], out[:, 6] = x / norm, y / norm, z / norm, w / norm
    # where Python raises (math domain error, ZeroDivisionError): the scalar path itself
    for k in np.flatnonzero((arg < 0.0) | (s == 0.0) | (norm == 0.0)):
        out[k] = frames.ee_pose_values_ned_to_enu(p[k], R[k])
    return out


def ee_pose_from_wire_block(values: FloatArray) -> tuple[FloatArray, FloatArray,
                                                          NDArray[np.bool_]]:
    """Return ``(positions (N, 3), rotations (N, 3, 3), done (N,))`` of N pose wire rows.

    ``values`` (N, 7): ``(px, py, pz, qx, qy, qz, qw)`` as a ``PoseStamped`` carries them.
    Row ``k`` where ``done[k]`` is ``convert.ee_pose_from_msg`` of that pose bit for bit:
    ``frames.enu_to_ned`` of the position; ``frames.rotation_from_quaternion`` (the norm
    as ``np.linalg.norm`` sums a 4-vector: in order, then ``sqrt``; the same products) and
    ``frames.rotation_enu_to_ned`` (``T_ENU_NED @ R``: the rows swapped and the third
    negated, exactly, into a ``+0.0`` accumulator as the matrix product: ``+ 0.0``,
    ``0.0 -``). Rows whose quaternion norm is not finite or below 1e-11 (the scalar path
    raises below 1e-12) are not done: leave them to the scalar path (``done`` False,
    their values meaningless).
    """
    v = np.asarray(values, dtype=np.float64)
    n = len(v)
    if v.shape != (n, 7):
        raise ValueError(f'values must have shape (N, 7), got {v.shape}')
    positions = np.empty((n, 3))
    positions[:, 0], positions[:, 1], positions[:, 2] = v[:, 1], v[:, 0], -v[:, 2]
    with np.errstate(all='ignore'):
        norm = np.linalg.norm(v[:, 3:7], axis=1)
        done = np.isfinite(norm) & (norm >= 1e-11)
        q = v[:, 3:7] / np.where(done, norm, 1.0)[:, None]
        x, y, z, w = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
        r = np.empty((n, 3, 3))
        # rotation_from_quaternion's rows, already in the order T_ENU_NED puts them
        r[:, 1, 0], r[:, 1, 1], r[:, 1, 2] = (1 - 2 * (y * y + z * z), 2 * (x * y - z * w),
                                              2 * (x * z + y * w))
        r[:, 0, 0], r[:, 0, 1], r[:, 0, 2] = (2 * (x * y + z * w), 1 - 2 * (x * x + z * z),
                                              2 * (y * z - x * w))
        r20, r21, r22 = 2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)
        r[:, :2] += 0.0
        r[:, 2, 0], r[:, 2, 1], r[:, 2, 2] = 0.0 - r20, 0.0 - r21, 0.0 - r22
    return positions, r, done
