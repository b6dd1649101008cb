"""A bag's fixed-layout streams read as columns: :func:`uvms_bringup.rundata.load_run`'s fast path.

A run's bag holds tens of thousands of messages of a few fixed layouts (the contract's
odometry, joint states, poses, wrenches, setpoints, clock). Decoding each with rclpy
and converting it with :mod:`uvms_msgs_py.convert` costs 30-90 us a message; here a
stream's layout is taken from its first message (:mod:`uvms_msgs_py.cdr`: frame ids,
names, sequence lengths), every message of that byte length is compared with it at once
(:meth:`uvms_msgs_py.cdr.Encoder.unpack_block`, padding ignored) and the matching ones
are read as float64 columns and converted a block at a time by functions that give the
per-message conversion's values bit for bit (``wire_kernels.odometry_from_wire_rows``,
``wire_blocks.ee_pose_from_wire_block``, and copies, sign flips and the stamp's
``sec + nanosec * 1e-9``). Every other message (another layout, other names, a value
the contract's decoder might refuse) takes the per-message path: rclpy and the convert
function, whose refusals are counted as before (:class:`~uvms_bringup.rundata.Malformed`).
Tested against that path as the oracle (``test/bringup/test_bag_columns.py``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
import struct
from typing import Any

import numpy as np
from numpy.typing import NDArray

from uvms_msgs_py import cdr, convert, frames, wire_blocks

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
_NS = 1e-9


@dataclass
class Stream:
    """One topic's stored messages in bag order: bag stamps (ns) and CDR bytes."""

    topic: str
    msgtype: str
    cls: Any  # the rclpy message class
    stamps_ns: list[int] = field(default_factory=list)
    data: list[bytes] = field(default_factory=list)
    other_types: dict[int, Any] = field(default_factory=dict)  # message: its class, if not cls
    _messages: dict[int, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.data)

    def append(self, stamp_ns: int, data: bytes, cls: Any) -> None:
        """Append a stored message (``cls``: its rclpy class)."""
        if cls is not self.cls:
            self.other_types[len(self.data)] = cls  # never read by a fast decoder
        self.stamps_ns.append(stamp_ns)
        self.data.append(data)

    def message(self, k: int) -> Any:
        """Return message ``k`` deserialized by rclpy (once)."""
        msg = self._messages.get(k)
        if msg is None:
            from rclpy.serialization import deserialize_message

            msg = self._messages[k] = deserialize_message(
                self.data[k], self.other_types.get(k, self.cls))
        return msg

    def stamp(self, k: int) -> float:
        """Sim time (s) of message ``k``: its header stamp, else its bag stamp."""
        stamp = getattr(getattr(self.message(k), 'header', None), 'stamp', None)
        if stamp is None:
            return self.stamps_ns[k] * _NS
        return convert.time_from_msg(stamp)

    def pairs(self) -> list[tuple[float, Any]]:
        """``[(sim time s, message)]`` of every message, in bag order (the per-message path)."""
        return [(self.stamp(k), self.message(k)) for k in range(len(self))]


@dataclass
class Block:
    """The messages a fast decoder read: their indices, sim times and converted values."""

    index: IntArray
    t: FloatArray
    values: tuple[Any, ...]

    @staticmethod
    def empty() -> Block:
        """No message read."""
        return Block(np.empty(0, dtype=np.int64), np.empty(0), ())


def unpack(stream: Stream, encoder: cdr.Encoder) -> tuple[IntArray, FloatArray, FloatArray]:
    """Return ``(indices, header stamps s, values)`` of the messages of ``encoder``'s layout."""
    size = np.fromiter((len(d) for d in stream.data), dtype=np.int64, count=len(stream))
    same = size == encoder.size
    same[list(stream.other_types)] = False
    sized = np.flatnonzero(same)
    if sized.size == 0:
        return sized, np.empty(0), np.empty((0, encoder.n_values))
    rows = np.frombuffer(b''.join(stream.data[k] for k in sized.tolist()),
                         dtype=np.uint8).reshape(sized.size, encoder.size)
    match, sec, nanosec, values = encoder.unpack_block(rows)
    return sized[match], _seconds(sec[match, 0], nanosec[match, 0]), values[match]


def _seconds(sec: IntArray, nanosec: IntArray) -> FloatArray:
    """``convert.time_from_msg`` of stamps: ``sec + nanosec * 1e-9``, the same operations."""
    return sec.astype(np.float64) + nanosec.astype(np.float64) * 1e-9


def _names(msg: Any, attr: str) -> tuple[str, ...]:
    return tuple(getattr(msg, attr))


def named(stream: Stream, attr: str, encoder_of: Callable[[Any], cdr.Encoder],
          fields: tuple[int, ...]) -> tuple[tuple[str, ...], Block]:
    """Return the name list most messages carry and the messages read in its layout.

    For the streams whose messages name their values (``JointState.name``, a setpoint's
    ``joint_names``: ``attr``). The most common list as ``collections.Counter`` finds
    it (a tie goes to the list seen first): the first message's layout
    (``encoder_of(first message)``) is counted at once, the other messages one by one.
    The block holds the messages of that layout when the common list is the first
    message's (else none: the per-message path reads them all), its values the slots
    ``fields`` (each as many float64 as names).
    """
    first = stream.message(0)
    names0 = _names(first, attr)
    index, t, values = unpack(stream, encoder_of(first))
    counts: dict[tuple[str, ...], int] = {names0: index.size}
    laid_out = np.zeros(len(stream), dtype=bool)
    laid_out[index] = True
    for k in np.flatnonzero(~laid_out).tolist():
        key = _names(stream.message(k), attr)
        counts[key] = counts.get(key, 0) + 1  # insertion order: first seen first
    common = max(counts, key=lambda key: counts[key])  # the first of the largest count
    if common != names0 or len(set(names0)) != len(names0) or not names0:
        return common, Block.empty()
    n = len(names0)
    return common, Block(index, t, tuple(values[:, f * n:(f + 1) * n] for f in fields))


def joint_state(stream: Stream, fields: tuple[int, ...]) -> tuple[tuple[str, ...], Block]:
    """``sensor_msgs/JointState``: the common names and ``convert.joint_state_from_msg``.

    ``fields``: which of its arrays, in that order (0 position, 1 velocity, 2 effort).
    """
    return named(stream, 'name',
                 lambda m: cdr.joint_state(_names(m, 'name'), m.header.frame_id), fields)


def setpoint(stream: Stream) -> tuple[tuple[str, ...], Block]:
    """One-point ``JointTrajectory`` setpoints: the common names and ``(q, qd, qdd)``.

    The values of ``convert.setpoint_from_msg``.
    """
    return named(stream, 'joint_names', lambda m: cdr.setpoint(_names(m, 'joint_names')),
                 (0, 1, 2))


# --- the contract's fixed-layout streams: fast decoders -------------------------------------
def odometry(stream: Stream) -> Block:
    """``nav_msgs/Odometry``: ``(eta, nu)`` of ``convert.odometry_from_msg_checked``."""
    from uvms_bringup import wire_kernels

    first = stream.message(0)
    index, t, wire = unpack(stream, cdr.odometry(first.header.frame_id,
                                                 first.child_frame_id))
    ok = convert.odometry_wire_surely_accepted(wire)
    eta, nu = wire_kernels.odometry_from_wire_rows(np.ascontiguousarray(wire[ok]))
    return Block(index[ok], t[ok], (eta, nu))


def pose(stream: Stream) -> Block:
    """``geometry_msgs/PoseStamped``: ``(position, rotation)`` of ``convert.ee_pose_from_msg``."""
    index, t, values = unpack(stream, cdr.pose_stamped(stream.message(0).header.frame_id))
    positions, rotations, done = wire_blocks.ee_pose_from_wire_block(values)
    return Block(index[done], t[done], (positions[done], rotations[done]))


def wrench(stream: Stream) -> Block:
    """``geometry_msgs/WrenchStamped``: ``tau`` of ``convert.wrench_from_msg``."""
    index, t, values = unpack(stream, cdr.wrench_stamped(stream.message(0).header.frame_id))
    return Block(index, t, (frames.body6_flu_to_frd(values.reshape(-1, 6)),))


def clock(stream: Stream) -> Block:
    """``rosgraph_msgs/Clock``: ``convert.clock_from_msg``; its time is the bag stamp."""
    index, value, _ = unpack(stream, cdr.clock())
    t = np.array(stream.stamps_ns, dtype=np.int64)[index] * _NS  # no header: the bag stamp
    return Block(index, t, (value,))


def path(data: bytes) -> tuple[float, FloatArray, FloatArray, FloatArray] | None:
    """One ``nav_msgs/Path`` of the contract's layout: ``convert.path_from_msg``'s values.

    Returns ``(start (s), times, positions, rotations)``: the header stamp and what
    :func:`uvms_msgs_py.convert.path_from_msg` returns, bit for bit; ``None`` for a path
    of another layout (each pose's frame id the path's, little-endian CDR) or with a pose
    its per-message conversion may refuse (then the per-message path reads it).
    """
    if len(data) < 20 or data[:4] != b'\x00\x01\x00\x00':
        return None
    (length,) = struct.unpack_from('<I', data, 12)
    if length == 0 or 16 + length > len(data):
        return None
    frame = bytes(data[16:16 + length - 1])
    head = 8 + 4 + length  # after the header, relative to the CDR origin (offset 4)
    at = 4 + head + (-head) % 4
    if at + 4 > len(data):
        return None
    (count,) = struct.unpack_from('<I', data, at)
    if count * (8 + 4 + length + 56) > len(data):  # no room for that many poses
        return None
    try:
        encoder = _path_layout(frame.decode(), count)
    except UnicodeDecodeError:
        return None
    if encoder.size != len(data):
        return None
    match, sec, nanosec, values = encoder.unpack_block(np.frombuffer(data, np.uint8)[None])
    positions, rotations, done = wire_blocks.ee_pose_from_wire_block(values.reshape(-1, 7))
    if not match[0] or not done.all():
        return None
    stamps = _seconds(sec[0], nanosec[0])
    return float(stamps[0]), stamps[1:] - stamps[0], positions, rotations


def _path_layout(frame: str, count: int) -> cdr.Encoder:
    """``nav_msgs/Path`` of ``count`` poses, every frame id ``frame`` (``convert.path_to_msg``)."""
    layout = cdr.CdrLayout().time().string(frame).uint32(count)
    for _ in range(count):
        layout.time().string(frame).doubles(7, False)
    return layout.encoder()


def _cdr_strings(data: bytes, at: int, count: int) -> tuple[list[str], int] | None:
    """Read ``count`` CDR strings from offset ``at`` (each 4-aligned from offset 4)."""
    out = []
    for _ in range(count):
        at += (-(at - 4)) % 4
        if at + 4 > len(data):
            return None
        (length,) = struct.unpack_from('<I', data, at)
        if length == 0 or at + 4 + length > len(data):
            return None
        out.append(bytes(data[at + 4:at + 3 + length]).decode())
        at += 4 + length
    return out, at


def trajectory(data: bytes) -> tuple[float, list[str], FloatArray, FloatArray, FloatArray,
                                     FloatArray] | None:
    """One ``JointTrajectory`` (the plan): its start and ``convert.trajectory_from_msg``.

    Returns ``(start (s), names, times, q, qd, qdd)`` bit for bit, or ``None`` for
    another layout (every point with as many positions, velocities, accelerations and
    efforts as names) or little-endian CDR not found (the per-message path reads it).
    """
    if len(data) < 24 or data[:4] != b'\x00\x01\x00\x00':
        return None
    try:
        head = _cdr_strings(data, 12, 1)
        if head is None:
            return None
        (frame,), at = head
        at += (-(at - 4)) % 4
        (n_names,) = struct.unpack_from('<I', data, at)
        named_ = _cdr_strings(data, at + 4, n_names) if 8 * n_names < len(data) else None
        if named_ is None:
            return None
        names_, at = named_
        at += (-(at - 4)) % 4
        (count,) = struct.unpack_from('<I', data, at)
    except (struct.error, UnicodeDecodeError):
        return None
    k = len(names_)
    if count * (4 * (4 + 8 * k) + 8) > len(data):
        return None
    layout = cdr.CdrLayout().time().string(frame).strings(names_).uint32(count)
    for _ in range(count):
        for _field in range(4):  # positions, velocities, accelerations, effort
            layout.doubles(k, True)
        layout.time()  # time_from_start: a Duration, laid out as a Time
    encoder = layout.encoder()
    if encoder.size != len(data):
        return None
    match, sec, nanosec, values = encoder.unpack_block(np.frombuffer(data, np.uint8)[None])
    if not match[0]:
        return None
    stamps = _seconds(sec[0], nanosec[0])
    fields = values.reshape(count, 4, k)
    return (float(stamps[0]), names_, stamps[1:], np.array(fields[:, 0]),
            np.array(fields[:, 1]), np.array(fields[:, 2]))
