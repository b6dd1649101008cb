"""Conversions between numpy arrays (model convention) and the contract's messages.

Every ``*_to_msg`` has a ``*_from_msg`` inverse (round-trip tested). Frame handling:

- Vehicle pose/twist (``Odometry``), body wrench and end-effector poses are converted
  from the model's NED/FRD to ROS's ENU/FLU here (:mod:`uvms_msgs_py.frames`).
- Joint states, actuator efforts and trajectories over generalized coordinates carry
  the model's values unchanged (``q``, ``dq/dt``, ``d2q/dt2`` in NED/FRD terms, named by
  :func:`uvms_msgs_py.names.coordinate_names`).

``float64[]`` fields are never left empty (rosbags rejects empty ones in recorded
bags): a field that a stream does not carry is filled with NaN, one per name.
"""

from __future__ import annotations

from array import array
from collections.abc import Sequence

from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Pose, PoseStamped, Quaternion, WrenchStamped
from nav_msgs.msg import Odometry, Path
import numpy as np
from numpy.typing import ArrayLike, NDArray
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from uvms_msgs_py import frames
from uvms_msgs_py.names import BASE_FRAME, WORLD_FRAME

FloatArray = NDArray[np.float64]
_NS = 1_000_000_000


# --- time -----------------------------------------------------------------------------
def time_to_ns(t: float) -> int:
    """Return ``t`` seconds as a stamp in ns (rounded to 1 ns, t >= 0): every stamp's rounding."""
    ns = round(float(t) * _NS)
    if ns < 0:
        raise ValueError(f't must be >= 0 s, got {t}')
    return ns


def time_to_msg(t: float) -> Time:
    """Return a ``builtin_interfaces/Time`` for ``t`` seconds (rounded to 1 ns, t >= 0)."""
    ns = time_to_ns(t)
    return Time(sec=ns // _NS, nanosec=ns % _NS)


def time_from_msg(msg: Time | Duration) -> float:
    """Return seconds of a ``Time`` or ``Duration``."""
    return msg.sec + msg.nanosec * 1e-9


def duration_to_msg(t: float) -> Duration:
    """Return a ``builtin_interfaces/Duration`` for ``t`` seconds (t >= 0)."""
    ns = round(float(t) * _NS)
    if ns < 0:
        raise ValueError(f'duration must be >= 0 s, got {t}')
    return Duration(sec=ns // _NS, nanosec=ns % _NS)


def clock_to_msg(t: float) -> Clock:
    """Return a ``rosgraph_msgs/Clock`` at ``t`` seconds."""
    return Clock(clock=time_to_msg(t))


def clock_from_msg(msg: Clock) -> float:
    """Return the time of a ``Clock`` message in seconds."""
    return time_from_msg(msg.clock)


# --- helpers ----------------------------------------------------------------------------
def _array(name: str, value: ArrayLike, shape: tuple[int, ...]) -> FloatArray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != shape:
        raise ValueError(f'{name} must have shape {shape}, got {arr.shape}')
    return arr


def _names(name: str, names: Sequence[str]) -> list[str]:
    out = [str(n) for n in names]
    if not out:
        raise ValueError(f'{name} must not be empty')
    if len(set(out)) != len(out):
        raise ValueError(f'{name} has duplicates: {out}')
    return out


def _dbl(values: FloatArray) -> array[float]:
    return array('d', np.ascontiguousarray(values, dtype=np.float64).tobytes())


def _filled(name: str, value: ArrayLike | None, n: int) -> FloatArray:
    if value is None:
        return np.full(n, np.nan)
    return _array(name, value, (n,))


def _np(values: Sequence[float]) -> FloatArray:
    return np.array(values, dtype=np.float64)


def _pose_msg(p_enu: FloatArray, q_xyzw: FloatArray) -> Pose:
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in p_enu)
    pose.orientation = Quaternion(
        x=float(q_xyzw[0]), y=float(q_xyzw[1]), z=float(q_xyzw[2]), w=float(q_xyzw[3])
    )
    return pose


def _pose_arrays(pose: Pose) -> tuple[FloatArray, FloatArray]:
    p = np.array([pose.position.x, pose.position.y, pose.position.z])
    o = pose.orientation
    return p, np.array([o.x, o.y, o.z, o.w])


# --- vehicle odometry -------------------------------------------------------------------
#: Number of float64 wire values of a vehicle state: ENU position (3), quaternion (4), twist (6).
ODOMETRY_WIRE_SIZE = 13


def odometry_wire(eta: ArrayLike, nu: ArrayLike) -> tuple[float, ...]:
    """Return the wire values of the vehicle state as 13 floats (the per-message path).

    ``(px, py, pz, qx, qy, qz, qw, vx, vy, vz, wx, wy, wz)``: ENU position (m), FLU
    attitude quaternion ``(x, y, z, w)``, ``w >= 0``, and ``[linear (m/s), angular
    (rad/s)]`` twist in ``base_link`` (FLU), the order of the ``Odometry`` fields
    (:mod:`uvms_msgs_py.cdr` packs them as they are). ``eta`` and ``nu`` as in
    :func:`odometry_to_msg`.
    """
    eta_a = _array('eta', eta, (6,))
    u, v, w, p, q, r = _array('nu', nu, (6,)).tolist()
    # FRD -> FLU of a body 6-vector (frames.body6_frd_to_flu): y and z negated, exact
    return (*frames.pose_values_ned_to_enu(*eta_a.tolist()), u, -v, -w, p, -q, -r)


def odometry_values(eta: ArrayLike, nu: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Return the wire values of the vehicle state: ``(p_enu, q_xyzw, twist_flu)``.

    The numbers :func:`odometry_to_msg` puts into the message (ENU position (m), FLU
    attitude quaternion ``(x, y, z, w)`` and ``[linear (m/s), angular (rad/s)]`` twist in
    ``base_link``): :func:`odometry_wire` as arrays.
    """
    v = odometry_wire(eta, nu)
    return np.array(v[:3]), np.array(v[3:7]), np.array(v[7:])


def odometry_from_wire(values: Sequence[float]) -> tuple[FloatArray, FloatArray]:
    """Return ``(eta, nu)`` of the 13 wire values (inverse of :func:`odometry_wire`)."""
    if len(values) != ODOMETRY_WIRE_SIZE:
        raise ValueError(f'odometry wire values: {ODOMETRY_WIRE_SIZE} floats expected, '
                         f'got {len(values)}')
    px, py, pz, qx, qy, qz, qw, u, v, w, p, q, r = values
    eta = np.array(frames.pose_values_enu_to_ned(px, py, pz, qx, qy, qz, qw))
    # FLU -> FRD (frames.body6_flu_to_frd): the same negations
    return eta, np.array((u, -v, -w, p, -q, -r), dtype=np.float64)


def odometry_from_values(
    p_enu: FloatArray, q_xyzw: FloatArray, twist_flu: ArrayLike
) -> tuple[FloatArray, FloatArray]:
    """Return ``(eta, nu)`` of the wire values (inverse of :func:`odometry_values`)."""
    return odometry_from_wire((*_array('p_enu', p_enu, (3,)).tolist(),
                               *_array('q_xyzw', q_xyzw, (4,)).tolist(),
                               *_array('twist_flu', twist_flu, (6,)).tolist()))


def odometry_round_trip(eta: ArrayLike, nu: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Return ``odometry_from_msg(odometry_to_msg(eta, nu, ...))`` without a message.

    The message carries float64 fields, which hold the wire values exactly, so this is
    bit for bit what a node reads back (tested); the in-process loop uses it.
    """
    return odometry_from_wire(odometry_wire(eta, nu))


def odometry_to_msg(
    eta: ArrayLike,
    nu: ArrayLike,
    stamp: Time,
    frame_id: str = WORLD_FRAME,
    child_frame_id: str = BASE_FRAME,
) -> Odometry:
    """Return an ``Odometry`` for the vehicle state.

    Parameters
    ----------
    eta : array_like, shape (6,)
        ``[x, y, z, roll, pitch, yaw]``: body origin in ``world_ned`` (m) and ZYX Euler
        angles of ``base_link_frd`` (rad).
    nu : array_like, shape (6,)
        ``[u, v, w, p, q, r]``: body-frame (FRD) linear (m/s) and angular (rad/s) velocity.
    stamp : builtin_interfaces.msg.Time
        Time of the state.

    Notes
    -----
    The message holds the pose of ``base_link`` (FLU) in ``world`` (ENU) and the twist
    in ``base_link`` (REP-105). Covariances are left zero (not estimated).
    """
    p_enu, q, tw = odometry_values(eta, nu)
    msg = Odometry()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    msg.pose.pose = _pose_msg(p_enu, q)
    lin, ang = msg.twist.twist.linear, msg.twist.twist.angular
    lin.x, lin.y, lin.z = float(tw[0]), float(tw[1]), float(tw[2])
    ang.x, ang.y, ang.z = float(tw[3]), float(tw[4]), float(tw[5])
    return msg


def odometry_from_msg(msg: Odometry) -> tuple[FloatArray, FloatArray]:
    """Return ``(eta, nu)`` (model convention, see :func:`odometry_to_msg`)."""
    p_enu, q = _pose_arrays(msg.pose.pose)
    lin, ang = msg.twist.twist.linear, msg.twist.twist.angular
    return odometry_from_values(p_enu, q, [lin.x, lin.y, lin.z, ang.x, ang.y, ang.z])


# --- joint states and actuators -----------------------------------------------------------
def joint_state_to_msg(
    names: Sequence[str],
    position: ArrayLike,
    velocity: ArrayLike | None,
    stamp: Time,
    effort: ArrayLike | None = None,
) -> JointState:
    """Return a ``JointState`` (rad, rad/s, N m); missing fields are NaN-filled.

    Parameters
    ----------
    names : sequence of str
        Joint names (``joint_1..joint_n``).
    position, velocity, effort : array_like, shape (n,), or None
        Joint angles (rad), rates (rad/s), torques (N m). ``None`` fills NaN.
    """
    n_list = _names('names', names)
    n = len(n_list)
    msg = JointState()
    msg.header.stamp = stamp
    msg.name = n_list
    msg.position = _dbl(_filled('position', position, n))
    msg.velocity = _dbl(_filled('velocity', velocity, n))
    msg.effort = _dbl(_filled('effort', effort, n))
    return msg


def joint_state_from_msg(
    msg: JointState, names: Sequence[str] | None = None
) -> tuple[list[str], FloatArray, FloatArray, FloatArray]:
    """Return ``(names, position, velocity, effort)``; empty fields come back NaN.

    With ``names``, the arrays are reordered to that order (``KeyError`` names a
    missing joint, ``ValueError`` a name given twice).
    """
    msg_names = list(msg.name)
    n = len(msg_names)
    fields = []
    for field in ('position', 'velocity', 'effort'):
        values = getattr(msg, field)
        arr = _np(values) if len(values) else np.full(n, np.nan)
        if arr.shape != (n,):
            raise ValueError(f'JointState.{field} has {arr.shape[0]} values for {n} names')
        fields.append(arr)
    if names is not None:
        index = {name: i for i, name in enumerate(msg_names)}
        if len(index) != n:
            raise ValueError(f'JointState names a joint twice: {msg_names}')
        missing = [name for name in names if name not in index]
        if missing:
            raise KeyError(f'JointState lacks {missing}')
        order = [index[name] for name in names]
        fields = [f[order] for f in fields]
        msg_names = list(names)
    return msg_names, fields[0], fields[1], fields[2]


def actuators_to_msg(names: Sequence[str], effort: ArrayLike, stamp: Time) -> JointState:
    """Return the actuator stream: ``JointState`` with ``effort`` = thrust (N) or torque (N m).

    ``position`` and ``velocity`` are NaN-filled (not carried; never empty, see module).
    """
    n_list = _names('names', names)
    return joint_state_to_msg(n_list, np.full(len(n_list), np.nan), None, stamp, effort)


def actuators_from_msg(
    msg: JointState, names: Sequence[str] | None = None
) -> tuple[list[str], FloatArray]:
    """Return ``(names, effort)`` of an actuator stream, optionally reordered to ``names``."""
    out_names, _, _, effort = joint_state_from_msg(msg, names)
    return out_names, effort


def availability_to_msg(names: Sequence[str], efficiency: ArrayLike, stamp: Time) -> JointState:
    """Return the availability message: ``JointState`` with ``position`` = efficiency (0..1).

    ``velocity`` and ``effort`` are NaN-filled (not carried; never empty).
    """
    n_list = _names('names', names)
    e = _array('efficiency', efficiency, (len(n_list),))
    if not np.all(np.isfinite(e)) or np.any(e < 0.0) or np.any(e > 1.0):
        raise ValueError(f'efficiency: values in [0, 1] expected, got {e.tolist()}')
    return joint_state_to_msg(n_list, e, None, stamp, None)


def availability_from_msg(
    msg: JointState, names: Sequence[str] | None = None
) -> tuple[float, list[str], FloatArray]:
    """Return ``(stamp (s), names, efficiency)`` of an availability message.

    Raises ``ValueError`` (or ``KeyError`` for a missing name) for an efficiency that is
    not a finite number in ``[0, 1]``.
    """
    out_names, e, _, _ = joint_state_from_msg(msg, names)
    if not np.all(np.isfinite(e)) or np.any(e < 0.0) or np.any(e > 1.0):
        raise ValueError(f'availability: efficiency values in [0, 1] expected, got '
                         f'{e.tolist()}')
    return time_from_msg(msg.header.stamp), out_names, e


# --- wrench -------------------------------------------------------------------------------
def wrench_values(tau: ArrayLike) -> FloatArray:
    """Return the wire values ``[force, torque]`` (FLU, N and N m) of a body wrench (FRD)."""
    return frames.body6_frd_to_flu(_array('tau', tau, (6,)))


def wrench_to_msg(tau: ArrayLike, stamp: Time, frame_id: str = BASE_FRAME) -> WrenchStamped:
    """Return a ``WrenchStamped`` in ``base_link`` (FLU) of a body wrench.

    ``tau = [X, Y, Z, K, M, N]``: force (N) and moment (N m) in ``base_link_frd``.
    """
    t = wrench_values(tau)
    msg = WrenchStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    f, m = msg.wrench.force, msg.wrench.torque
    f.x, f.y, f.z = float(t[0]), float(t[1]), float(t[2])
    m.x, m.y, m.z = float(t[3]), float(t[4]), float(t[5])
    return msg


def wrench_from_msg(msg: WrenchStamped) -> FloatArray:
    """Return the body wrench ``tau`` (FRD, N and N m) of a ``WrenchStamped``."""
    f, m = msg.wrench.force, msg.wrench.torque
    return frames.body6_flu_to_frd([f.x, f.y, f.z, m.x, m.y, m.z])


# --- end-effector pose and task path ----------------------------------------------------
def ee_pose_wire(position: ArrayLike, rotation: ArrayLike) -> tuple[float, ...]:
    """Return the wire values of an end-effector pose as 7 floats (the per-message path).

    ``(px, py, pz, qx, qy, qz, qw)``: ENU position (m) and the quaternion of
    ``T_ENU_NED @ R_ned_ee`` (``frames.ee_pose_values_ned_to_enu``); ``position`` (3,) in
    ``world_ned`` (m), ``rotation`` (3, 3) ``R_ned_ee``, see :func:`ee_pose_to_msg`.
    """
    return frames.ee_pose_values_ned_to_enu(position, rotation)  # checks both shapes


def ee_pose_values(position: ArrayLike, rotation: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Return the wire values ``(p_enu, q_xyzw)`` of an end-effector pose.

    :func:`ee_pose_wire` as arrays; see :func:`ee_pose_to_msg`.
    """
    v = ee_pose_wire(position, rotation)
    return np.array(v[:3]), np.array(v[3:])


def ee_pose_to_msg(
    position: ArrayLike, rotation: ArrayLike, stamp: Time, frame_id: str = WORLD_FRAME
) -> PoseStamped:
    """Return a ``PoseStamped`` in ``world`` (ENU) of an end-effector pose.

    Parameters
    ----------
    position : array_like, shape (3,)
        End-effector origin in ``world_ned`` (m).
    rotation : array_like, shape (3, 3)
        ``R_ned_ee``: end-effector axes in ``world_ned`` (the model's ee frame; only the
        world frame is converted, the ee axes are kept).
    """
    p, q = ee_pose_values(position, rotation)
    msg = PoseStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.pose = _pose_msg(p, q)
    return msg


def ee_pose_from_msg(msg: PoseStamped) -> tuple[FloatArray, FloatArray]:
    """Return ``(position, rotation)`` in ``world_ned`` (inverse of :func:`ee_pose_to_msg`)."""
    p_enu, q = _pose_arrays(msg.pose)
    R = frames.rotation_enu_to_ned(frames.rotation_from_quaternion(q))
    return frames.enu_to_ned(p_enu), R


def path_to_msg(
    times: ArrayLike,
    positions: ArrayLike,
    rotations: ArrayLike,
    stamp: Time,
    frame_id: str = WORLD_FRAME,
) -> Path:
    """Return a ``nav_msgs/Path`` of end-effector poses.

    Parameters
    ----------
    times : array_like, shape (N,)
        Time of each pose, s after ``stamp`` (stamped into each pose's header).
    positions : array_like, shape (N, 3)
        Positions in ``world_ned`` (m).
    rotations : array_like, shape (N, 3, 3)
        ``R_ned_ee`` of each pose.
    stamp : builtin_interfaces.msg.Time
        Start time of the path (``Path.header.stamp``).
    """
    t = np.asarray(times, dtype=np.float64)
    if t.ndim != 1 or t.size == 0:
        raise ValueError(f'times must have shape (N,), N >= 1, got {t.shape}')
    n = t.size
    p = _array('positions', positions, (n, 3))
    R = _array('rotations', rotations, (n, 3, 3))
    t0 = time_from_msg(stamp)
    msg = Path()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    poses = []
    for i in range(n):
        pose = ee_pose_to_msg(p[i], R[i], time_to_msg(t0 + t[i]), frame_id)
        poses.append(pose)
    msg.poses = poses
    return msg


def path_from_msg(msg: Path) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Return ``(times, positions, rotations)`` (inverse of :func:`path_to_msg`)."""
    t0 = time_from_msg(msg.header.stamp)
    n = len(msg.poses)
    times = np.empty(n)
    positions = np.empty((n, 3))
    rotations = np.empty((n, 3, 3))
    for i, pose in enumerate(msg.poses):
        times[i] = time_from_msg(pose.header.stamp) - t0
        positions[i], rotations[i] = ee_pose_from_msg(pose)
    return times, positions, rotations


# --- generalized-coordinate trajectories and setpoints ---------------------------------------
def trajectory_to_msg(
    names: Sequence[str],
    times: ArrayLike,
    q: ArrayLike,
    qd: ArrayLike,
    qdd: ArrayLike,
    stamp: Time,
    effort: ArrayLike | None = None,
) -> JointTrajectory:
    """Return a ``JointTrajectory`` over generalized coordinates (model convention).

    Parameters
    ----------
    names : sequence of str
        ``coordinate_names(n)``: ``x, y, z, roll, pitch, yaw, joint_1..joint_n``.
    times : array_like, shape (N,)
        ``time_from_start`` of each point (s, non-decreasing, >= 0).
    q, qd, qdd : array_like, shape (N, 6 + n)
        Generalized coordinates (m, rad; NED position, ZYX Euler angles, joint angles),
        their time derivatives ``dq/dt`` and ``d2q/dt2`` (not body quasi-velocities).
    stamp : builtin_interfaces.msg.Time
        Start time of the trajectory (``header.stamp``).
    effort : array_like, shape (N, 6 + n), optional
        Generalized forces if planned; NaN-filled otherwise.
    """
    name_list = _names('names', names)
    t = np.asarray(times, dtype=np.float64)
    if t.ndim != 1 or t.size == 0:
        raise ValueError(f'times must have shape (N,), N >= 1, got {t.shape}')
    if np.any(t < 0) or np.any(np.diff(t) < 0):
        raise ValueError('times must be >= 0 and non-decreasing')
    shape = (t.size, len(name_list))
    arrays = [_array(k, v, shape) for k, v in (('q', q), ('qd', qd), ('qdd', qdd))]
    eff = np.full(shape, np.nan) if effort is None else _array('effort', effort, shape)
    msg = JointTrajectory()
    msg.header.stamp = stamp
    msg.joint_names = name_list
    points = []
    for i in range(t.size):
        pt = JointTrajectoryPoint()
        pt.positions = _dbl(arrays[0][i])
        pt.velocities = _dbl(arrays[1][i])
        pt.accelerations = _dbl(arrays[2][i])
        pt.effort = _dbl(eff[i])
        pt.time_from_start = duration_to_msg(t[i])
        points.append(pt)
    msg.points = points
    return msg


def trajectory_from_msg(
    msg: JointTrajectory,
) -> tuple[list[str], FloatArray, FloatArray, FloatArray, FloatArray]:
    """Return ``(names, times, q, qd, qdd)`` (inverse of :func:`trajectory_to_msg`)."""
    names = list(msg.joint_names)
    k = len(names)
    n = len(msg.points)
    times = np.empty(n)
    out = [np.empty((n, k)) for _ in range(3)]
    for i, pt in enumerate(msg.points):
        times[i] = time_from_msg(pt.time_from_start)
        for arr, field in zip(out, ('positions', 'velocities', 'accelerations'), strict=True):
            values = getattr(pt, field)
            if len(values) != k:
                raise ValueError(
                    f'point {i}: {field} has {len(values)} values for {k} joint_names'
                )
            arr[i] = values
    return names, times, out[0], out[1], out[2]


def setpoint_to_msg(
    names: Sequence[str], q: ArrayLike, qd: ArrayLike, qdd: ArrayLike, stamp: Time
) -> JointTrajectory:
    """Return the setpoint: a one-point ``JointTrajectory`` (time_from_start 0).

    ``stamp`` is the time the setpoint is for; ``q, qd, qdd`` have shape ``(6 + n,)``.
    """
    k = len(names)
    return trajectory_to_msg(
        names,
        [0.0],
        _array('q', q, (k,))[None],
        _array('qd', qd, (k,))[None],
        _array('qdd', qdd, (k,))[None],
        stamp,
    )


def setpoint_from_msg(
    msg: JointTrajectory,
) -> tuple[list[str], float, FloatArray, FloatArray, FloatArray]:
    """Return ``(names, t, q, qd, qdd)`` of a setpoint (``t`` = header stamp, s)."""
    if len(msg.points) != 1:
        raise ValueError(f'a setpoint has exactly one point, got {len(msg.points)}')
    names, _, q, qd, qdd = trajectory_from_msg(msg)
    return names, time_from_msg(msg.header.stamp), q[0], qd[0], qdd[0]


# Largest | |q| - 1 | accepted for an incoming orientation (a unit quaternion written in
# float64 or float32 and renormalized by the sender is far inside).
QUATERNION_NORM_TOLERANCE = 1e-3


def odometry_from_msg_checked(msg: Odometry) -> tuple[FloatArray, FloatArray]:
    """:func:`odometry_from_msg` for untrusted input: a clear ``ValueError`` if invalid.

    Refused: non-finite position, orientation or twist, and an orientation that is not
    a unit quaternion within ``QUATERNION_NORM_TOLERANCE`` (zero norm included).
    """
    p, q = _pose_arrays(msg.pose.pose)
    lin, ang = msg.twist.twist.linear, msg.twist.twist.angular
    tw = np.array([lin.x, lin.y, lin.z, ang.x, ang.y, ang.z])
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(q)) and np.all(np.isfinite(tw))):
        raise ValueError('odometry: non-finite pose or twist (NaN or Inf)')
    norm = float(np.linalg.norm(q))
    if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
        raise ValueError(f'odometry: orientation quaternion has norm {norm:.6g}, not 1')
    return odometry_from_msg(msg)


def odometry_wire_surely_accepted(values: ArrayLike) -> NDArray[np.bool_]:
    """Rows of odometry wire values (N, 13) that :func:`odometry_from_msg_checked` accepts.

    With a margin: every value finite and the quaternion's norm within half of
    ``QUATERNION_NORM_TOLERANCE`` of 1, so that no rounding of the norm can change the
    answer. The rows this leaves out (refused, or near the edge) are for
    :func:`odometry_from_msg_checked` itself to decide (``uvms report``'s columnar read).
    """
    v = np.asarray(values, dtype=np.float64).reshape(-1, ODOMETRY_WIRE_SIZE)
    with np.errstate(all='ignore'):
        norm = np.linalg.norm(v[:, 3:7], axis=1)
        return (np.all(np.isfinite(v), axis=1)
                & (np.abs(norm - 1.0) < 0.5 * QUATERNION_NORM_TOLERANCE))
