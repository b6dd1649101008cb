"""Frame conventions: model (NED/FRD, Fossen) <-> ROS (ENU/FLU, REP-103/105). Numpy only.

The math of the project uses Fossen's marine convention [1]_: the world frame
``world_ned`` (x North, y East, z Down) and the body frame ``base_link_frd``
(x Forward, y Right, z Down); the vehicle attitude is given by ZYX Euler angles
``(roll, pitch, yaw)`` with ``R_ned_frd = Rz(yaw) Ry(pitch) Rx(roll)`` (Fossen Eq. 2.18).
ROS messages use ``world`` (x East, y North, z Up) and ``base_link`` (x Forward,
y Left, z Up).

The two fixed changes of basis are proper rotations and their own inverses:

- ``T_ENU_NED`` swaps x and y and flips z: ``p_enu = T_ENU_NED @ p_ned``.
- ``T_FLU_FRD = diag(1, -1, -1)``: ``v_flu = T_FLU_FRD @ v_frd`` (any body vector:
  linear and angular velocity, force, torque).

so ``R_enu_flu = T_ENU_NED @ R_ned_frd @ T_FLU_FRD``. Known values: north in NED is
``+y`` in ENU; a vehicle with yaw 0 (facing north) in NED has ENU yaw ``+pi/2``.

Quaternions are ``(x, y, z, w)`` (ROS / ``geometry_msgs`` order), unit norm, ``w >= 0``.

References
----------
.. [1] T. I. Fossen, Handbook of Marine Craft Hydrodynamics and Motion Control,
   2nd ed., Wiley, 2021, Ch. 2.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

#: NED -> ENU change of basis (world frames); symmetric and its own inverse.
T_ENU_NED: FloatArray = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
#: FRD -> FLU change of basis (body frames); symmetric and its own inverse.
T_FLU_FRD: FloatArray = np.diag([1.0, -1.0, -1.0])


def _vec(name: str, value: ArrayLike, n: int) -> FloatArray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape[-1:] != (n,):
        raise ValueError(f'{name} must have shape (..., {n}), got {arr.shape}')
    return arr


def _mat3(name: str, value: ArrayLike) -> FloatArray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape[-2:] != (3, 3):
        raise ValueError(f'{name} must have shape (..., 3, 3), got {arr.shape}')
    return arr


# --- vectors ----------------------------------------------------------------------------
def ned_to_enu(p_ned: ArrayLike) -> FloatArray:
    """Convert world vectors (positions, velocities) from NED to ENU, shape ``(..., 3)``."""
    if type(p_ned) is np.ndarray and p_ned.shape == (3,) and p_ned.dtype == np.float64:
        x, y, z = p_ned.tolist()  # the per-message case: scalar, the same values
        return np.array((y, x, -z))
    p = _vec('p_ned', p_ned, 3)
    return np.stack((p[..., 1], p[..., 0], -p[..., 2]), axis=-1)


def enu_to_ned(p_enu: ArrayLike) -> FloatArray:
    """Convert world vectors from ENU to NED (the same map: it is an involution)."""
    return ned_to_enu(_vec('p_enu', p_enu, 3))


def frd_to_flu(v_frd: ArrayLike) -> FloatArray:
    """Convert body vectors (velocity, rate, force, torque) from FRD to FLU, ``(..., 3)``."""
    v = _vec('v_frd', v_frd, 3)
    return v * np.array([1.0, -1.0, -1.0])


def flu_to_frd(v_flu: ArrayLike) -> FloatArray:
    """Convert body vectors from FLU to FRD (the same map: it is an involution)."""
    return frd_to_flu(_vec('v_flu', v_flu, 3))


def body6_frd_to_flu(nu_frd: ArrayLike) -> FloatArray:
    """Convert a body 6-vector ``[linear, angular]`` (twist or wrench) from FRD to FLU."""
    nu = _vec('nu_frd', nu_frd, 6)
    return nu * np.array([1.0, -1.0, -1.0, 1.0, -1.0, -1.0])


def body6_flu_to_frd(nu_flu: ArrayLike) -> FloatArray:
    """Convert a body 6-vector ``[linear, angular]`` from FLU to FRD."""
    return body6_frd_to_flu(_vec('nu_flu', nu_flu, 6))


# --- rotations --------------------------------------------------------------------------
def rotation_from_euler(roll: float, pitch: float, yaw: float) -> FloatArray:
    """Return ``R = Rz(yaw) Ry(pitch) Rx(roll)`` (ZYX convention, Fossen Eq. 2.18).

    ``R`` maps body coordinates to world coordinates: ``v_world = R @ v_body``.
    """
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    return np.array(
        [
            [cy * cp, -sy * cr + cy * sp * sr, sy * sr + cy * cr * sp],
            [sy * cp, cy * cr + sr * sp * sy, -cy * sr + sp * sy * cr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def euler_from_rotation(R: ArrayLike) -> FloatArray:
    """Return ``[roll, pitch, yaw]`` (rad) of a rotation matrix, ZYX convention.

    Angles are in ``(-pi, pi]``, pitch in ``[-pi/2, pi/2]``. At ``|pitch| = pi/2``
    (gimbal lock) roll and yaw are not unique; this returns one valid pair.
    """
    Rm = _mat3('R', R)
    roll = np.arctan2(Rm[2, 1], Rm[2, 2])
    pitch = -np.arcsin(np.clip(Rm[2, 0], -1.0, 1.0))
    yaw = np.arctan2(Rm[1, 0], Rm[0, 0])
    return np.array([roll, pitch, yaw])


def quaternion_from_matrix(
    m00: float, m01: float, m02: float,
    m10: float, m11: float, m12: float,
    m20: float, m21: float, m22: float,
) -> tuple[float, float, float, float]:
    """Return the unit quaternion ``(x, y, z, w)``, ``w >= 0``, of a rotation matrix.

    Scalar form of :func:`quaternion_from_rotation` (the per-message path): the nine
    entries ``m_ij`` of ``R`` row by row. Shepperd's method: the branch of the largest
    of ``trace(R)`` and the diagonal terms, for numerical stability; then normalized.
    """
    trace = m00 + m11 + m22
    if trace > max(m00, m11, m22):
        s = 2.0 * math.sqrt(1.0 + trace)
        x, y, z, w = (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s, 0.25 * s
    elif m00 >= m11 and m00 >= m22:
        s = 2.0 * math.sqrt(1.0 + m00 - m11 - m22)
        x, y, z, w = 0.25 * s, (m01 + m10) / s, (m02 + m20) / s, (m21 - m12) / s
    elif m11 >= m22:
        s = 2.0 * math.sqrt(1.0 - m00 + m11 - m22)
        x, y, z, w = (m01 + m10) / s, 0.25 * s, (m12 + m21) / s, (m02 - m20) / s
    else:
        s = 2.0 * math.sqrt(1.0 - m00 - m11 + m22)
        x, y, z, w = (m02 + m20) / s, (m12 + m21) / s, 0.25 * s, (m10 - m01) / s
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if w < 0.0:
        norm = -norm
    return x / norm, y / norm, z / norm, w / norm


def quaternion_from_rotation(R: ArrayLike) -> FloatArray:
    """Return the unit quaternion ``(x, y, z, w)``, ``w >= 0``, of a rotation matrix.

    ``R`` has shape ``(3, 3)``; see :func:`quaternion_from_matrix` (the same numbers).
    """
    Rm = _mat3('R', R)
    if Rm.ndim != 2:
        raise ValueError(f'R must have shape (3, 3), got {Rm.shape}')
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = Rm.tolist()
    return np.array(quaternion_from_matrix(m00, m01, m02, m10, m11, m12, m20, m21, m22))


def rotation_from_quaternion(q_xyzw: ArrayLike) -> FloatArray:
    """Return the rotation matrix of a quaternion ``(x, y, z, w)`` (normalized first)."""
    q = _vec('q_xyzw', q_xyzw, 4)
    norm = float(np.linalg.norm(q))
    if not np.isfinite(norm) or norm < 1e-12:
        raise ValueError(f'q_xyzw must be a non-zero finite quaternion, got {q}')
    x, y, z, w = q / norm
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def rotation_ned_frd_to_enu_flu(R_ned_frd: ArrayLike) -> FloatArray:
    """Convert a body attitude ``R_ned_frd`` to ``R_enu_flu`` (both world and body change)."""
    return T_ENU_NED @ _mat3('R_ned_frd', R_ned_frd) @ T_FLU_FRD


def rotation_enu_flu_to_ned_frd(R_enu_flu: ArrayLike) -> FloatArray:
    """Convert a body attitude ``R_enu_flu`` to ``R_ned_frd``."""
    return T_ENU_NED @ _mat3('R_enu_flu', R_enu_flu) @ T_FLU_FRD


def rotation_ned_to_enu(R_ned_x: ArrayLike) -> FloatArray:
    """Re-express an orientation ``R_ned_x`` of any frame x in ENU: ``T_ENU_NED @ R``.

    Only the world frame changes; the axes of frame x stay as they are (used for the
    end-effector frame, whose axes the model defines).
    """
    return T_ENU_NED @ _mat3('R_ned_x', R_ned_x)


def rotation_enu_to_ned(R_enu_x: ArrayLike) -> FloatArray:
    """Inverse of :func:`rotation_ned_to_enu`."""
    return T_ENU_NED @ _mat3('R_enu_x', R_enu_x)


# --- quaternions (scalar math: the per-message path) ---------------------------------------
_S = math.sqrt(0.5)
#: Rotation of ``T_ENU_NED`` (pi about (1, 1, 0)/sqrt(2)) and of ``T_FLU_FRD`` (pi about x).
Q_ENU_NED = (_S, _S, 0.0, 0.0)
Q_FLU_FRD = (1.0, 0.0, 0.0, 0.0)


def quaternion_multiply(
    a: tuple[float, float, float, float], b: tuple[float, float, float, float]
) -> tuple[float, float, float, float]:
    """Return the Hamilton product ``a * b`` of quaternions ``(x, y, z, w)``."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    )


def quaternion_from_euler(
    roll: float, pitch: float, yaw: float
) -> tuple[float, float, float, float]:
    """Return ``(x, y, z, w)`` of ``Rz(yaw) Ry(pitch) Rx(roll)`` (ZYX, as Fossen Eq. 2.18)."""
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    return (
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    )


def euler_from_quaternion(q_xyzw: tuple[float, float, float, float]) -> tuple[float, float, float]:
    """Return ``(roll, pitch, yaw)`` (ZYX) of a unit quaternion ``(x, y, z, w)``."""
    x, y, z, w = q_xyzw
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def _canonical(q: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
    norm = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if not math.isfinite(norm) or norm < 1e-12:
        raise ValueError(f'q_xyzw must be a non-zero finite quaternion, got {q}')
    k = (-1.0 if q[3] < 0.0 else 1.0) / norm
    return (q[0] * k, q[1] * k, q[2] * k, q[3] * k)


# --- vehicle pose and twist ---------------------------------------------------------------
def pose_values_ned_to_enu(
    x: float, y: float, z: float, roll: float, pitch: float, yaw: float
) -> tuple[float, float, float, float, float, float, float]:
    """Scalar form of :func:`pose_ned_to_enu`: ``(px, py, pz, qx, qy, qz, qw)`` (ENU/FLU).

    ``(x, y, z)`` body origin in ``world_ned`` (m), ZYX Euler angles of ``base_link_frd``
    (rad); returns the ENU position (m) and the ``base_link`` (FLU) quaternion, ``w >= 0``.
    """
    q_ned = quaternion_from_euler(roll, pitch, yaw)
    qx, qy, qz, qw = _canonical(
        quaternion_multiply(quaternion_multiply(Q_ENU_NED, q_ned), Q_FLU_FRD))
    return y, x, -z, qx, qy, qz, qw


def pose_ned_to_enu(eta: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Convert the vehicle pose ``eta = [x, y, z, roll, pitch, yaw]`` (NED/FRD).

    Returns
    -------
    position : ndarray, shape (3,)
        Body origin in ``world`` (ENU), m.
    quaternion : ndarray, shape (4,)
        Orientation of ``base_link`` (FLU) in ``world`` (ENU), ``(x, y, z, w)``, ``w >= 0``.

    Notes
    -----
    ``q_enu_flu = Q_ENU_NED * q_ned_frd * Q_FLU_FRD``, the quaternion form of
    ``R_enu_flu = T_ENU_NED R_ned_frd T_FLU_FRD`` (:func:`pose_values_ned_to_enu`).
    """
    e = np.asarray(eta, dtype=np.float64)
    if e.shape != (6,):
        raise ValueError(f'eta must have shape (6,), got {e.shape}')
    v = pose_values_ned_to_enu(*e.tolist())
    return np.array(v[:3]), np.array(v[3:])


def ee_pose_values_ned_to_enu(
    position: FloatArray, rotation: FloatArray
) -> tuple[float, float, float, float, float, float, float]:
    """Return ``(px, py, pz, qx, qy, qz, qw)`` of a pose of frame x given in NED.

    ``position`` (3,) in ``world_ned`` (m) and ``rotation`` (3, 3) ``R_ned_x``, both float64
    arrays; the ENU position and the quaternion of ``T_ENU_NED @ R_ned_x`` (only the world
    frame changes: :func:`ned_to_enu`, :func:`rotation_ned_to_enu`,
    :func:`quaternion_from_matrix` in scalar form, the same numbers bit for bit).
    ``T_ENU_NED @ R`` swaps the first two rows and negates the third: exact, but numpy's
    product sums into a ``+0.0`` accumulator, so a zero entry comes out ``+0.0``; the
    ``+ 0.0`` below does the same (so the quaternion's zero signs are those of the matrix
    path too).
    """
    p = np.asarray(position, dtype=np.float64)
    R = np.asarray(rotation, dtype=np.float64)
    if p.shape != (3,):
        raise ValueError(f'position must have shape (3,), got {p.shape}')
    if R.shape != (3, 3):
        raise ValueError(f'rotation must have shape (3, 3), got {R.shape}')
    x, y, z = p.tolist()
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = R.tolist()
    qx, qy, qz, qw = quaternion_from_matrix(
        m10 + 0.0, m11 + 0.0, m12 + 0.0, m00 + 0.0, m01 + 0.0, m02 + 0.0,
        0.0 - m20, 0.0 - m21, 0.0 - m22)
    return y, x, -z, qx, qy, qz, qw


def pose_values_enu_to_ned(
    px: float, py: float, pz: float, qx: float, qy: float, qz: float, qw: float
) -> tuple[float, float, float, float, float, float]:
    """Scalar form of :func:`pose_enu_to_ned`: ``(x, y, z, roll, pitch, yaw)`` (NED/FRD)."""
    q_enu = _canonical((qx, qy, qz, qw))
    # Both fixed rotations are by pi: their inverses are their negatives (same rotation).
    q_ned = quaternion_multiply(quaternion_multiply(Q_ENU_NED, q_enu), Q_FLU_FRD)
    roll, pitch, yaw = euler_from_quaternion(_canonical(q_ned))
    return py, px, -pz, roll, pitch, yaw


def pose_enu_to_ned(position_enu: ArrayLike, q_xyzw: ArrayLike) -> FloatArray:
    """Inverse of :func:`pose_ned_to_enu`: return ``eta = [x, y, z, roll, pitch, yaw]``."""
    p = np.asarray(position_enu, dtype=np.float64)
    qa = np.asarray(q_xyzw, dtype=np.float64)
    if p.shape != (3,):
        raise ValueError(f'position_enu must have shape (3,), got {p.shape}')
    if qa.shape != (4,):
        raise ValueError(f'q_xyzw must have shape (4,), got {qa.shape}')
    return np.array(pose_values_enu_to_ned(*p.tolist(), *qa.tolist()))


def wrap_angle(angle: Any) -> Any:
    """Wrap angles (rad) to ``(-pi, pi]``."""
    wrapped = np.pi - np.mod(np.pi - np.asarray(angle, dtype=np.float64), 2.0 * np.pi)
    return float(wrapped) if np.ndim(wrapped) == 0 else wrapped
