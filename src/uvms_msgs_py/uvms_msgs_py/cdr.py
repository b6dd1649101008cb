"""Pre-built CDR of the fixed-layout contract streams: bytes without message objects.

The in-process twin writes about a dozen messages per control period into its bag.
Building each as an rclpy message and serializing it (``rclpy.serialization``) costs
10-20 us a message on the project's machine; here a stream's layout (frame ids, names,
sequence lengths: fixed for a run) is laid out once, and a message is the constant byte
segments joined with its stamp and ``float64`` values (a microsecond or two).

Encoding: XCDR1, little endian (encapsulation ``00 01 00 00``), what ROS 2's default
middleware and ``rosbags`` write; padding bytes are zero, so the result equals the
*canonical* CDR of the same message (``rosbags`` deserialize + ``serialize_cdr``). rclpy
leaves its padding bytes uninitialized, so its raw bytes may differ there and only there
(test/unit/test_cdr.py checks every encoder against rclpy's serializer in canonical form).
The values are the wire values of :mod:`uvms_msgs_py.convert` (``*_values``): ENU/FLU,
the same functions the nodes' ``*_to_msg`` use.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
import itertools
from operator import itemgetter
import struct

import numpy as np
from numpy.typing import NDArray

from uvms_msgs_py.names import BASE_FRAME, WORLD_FRAME

_ENCAPSULATION = b'\x00\x01\x00\x00'  # CDR, little endian, no options
_TIME = struct.Struct('<iI')
_NS = 1_000_000_000
_F8 = np.dtype('<f8')
_TIME_DTYPE = np.dtype([('sec', '<i4'), ('nanosec', '<u4')])


def stamp_bytes(stamp_ns: int) -> bytes:
    """Return the CDR of a ``builtin_interfaces/Time`` of ``stamp_ns`` (ns, >= 0)."""
    sec, nsec = divmod(int(stamp_ns), _NS)
    if sec < 0:
        raise ValueError(f'stamp must be >= 0 ns, got {stamp_ns}')
    return _TIME.pack(sec, nsec)


class CdrLayout:
    """A CDR message as constant byte runs between value slots (alignment from offset 0).

    Build it in field order with :meth:`time`, :meth:`string`, :meth:`strings`,
    :meth:`doubles` (a value slot) and :meth:`constant_doubles`; :meth:`encode` joins the
    constant runs with the slot values.
    """

    def __init__(self) -> None:
        self._runs: list[bytearray] = [bytearray()]
        self._sizes: list[int] = []
        self._kinds: list[str] = []  # 't' stamp, 'd' float64 values
        self._pos = 0  # offset after the encapsulation header (CDR alignment origin)
        self._padding: list[int] = []  # offsets (after the header) of the padding bytes

    def _put(self, data: bytes) -> None:
        self._runs[-1] += data
        self._pos += len(data)

    def _align(self, n: int) -> None:
        pad = (-self._pos) % n
        self._padding += range(self._pos, self._pos + pad)
        self._put(b'\x00' * pad)

    def _slot(self, size: int, kind: str) -> None:
        self._sizes.append(size)
        self._kinds.append(kind)
        self._runs.append(bytearray())
        self._pos += size

    def uint32(self, value: int) -> CdrLayout:
        """Append a constant ``uint32`` (sequence length, string length)."""
        self._align(4)
        self._put(struct.pack('<I', value))
        return self

    def time(self) -> CdrLayout:
        """Append a ``builtin_interfaces/Time`` slot (``int32 sec``, ``uint32 nanosec``)."""
        self._align(4)
        self._slot(8, 't')
        return self

    def zero_duration(self) -> CdrLayout:
        """Append a constant zero ``builtin_interfaces/Duration``."""
        self._align(4)
        self._put(bytes(8))
        return self

    def string(self, text: str) -> CdrLayout:
        """Append a constant ``string`` (length with the NUL, bytes, NUL)."""
        data = text.encode() + b'\x00'
        self.uint32(len(data))
        self._put(data)
        return self

    def strings(self, texts: Sequence[str]) -> CdrLayout:
        """Append a constant ``string[]``."""
        self.uint32(len(texts))
        for text in texts:
            self.string(text)
        return self

    def doubles(self, n: int, sequence: bool) -> CdrLayout:
        """Append a slot of ``n`` float64: a ``float64[]`` (``sequence``) or fixed fields."""
        if sequence:
            self.uint32(n)
        self._align(8)
        self._slot(8 * n, 'd')
        return self

    def constant_doubles(self, values: Sequence[float], sequence: bool) -> CdrLayout:
        """Append constant float64 values (zero covariances, NaN-filled fields)."""
        if sequence:
            self.uint32(len(values))
        self._align(8)
        self._put(np.asarray(values, dtype='<f8').tobytes())
        return self

    def encoder(self) -> Encoder:
        """Return the :class:`Encoder` of this layout."""
        runs = [bytes(r) for r in self._runs]
        runs[0] = _ENCAPSULATION + runs[0]
        padding = tuple(len(_ENCAPSULATION) + k for k in self._padding)
        return Encoder(runs, tuple(self._sizes), tuple(self._kinds), padding)


class StampBlock:
    """N stamps (ns) and their ``builtin_interfaces/Time`` CDR, checked and converted once.

    ``ns`` (N,) int64 (a read-only copy), ``time`` (N, 8) ``uint8``: ``int32 sec``,
    ``uint32 nanosec`` little endian, as :func:`stamp_bytes` of each stamp. Stamps must
    be >= 0 with seconds within ``int32`` (``ValueError`` otherwise).
    """

    def __init__(self, stamps_ns: NDArray[np.int64] | Sequence[int]) -> None:
        stamps = np.asarray(stamps_ns)
        if stamps.ndim != 1 or stamps.dtype.kind not in 'iu':
            raise ValueError(f'stamps_ns must be a 1-d integer array, got {stamps.dtype} '
                             f'{stamps.shape}')
        self.ns = stamps.astype(np.int64)  # a copy
        self.ns.setflags(write=False)
        sec, nsec = np.divmod(self.ns, _NS)
        if len(sec) and (sec.min() < 0 or sec.max() > 2**31 - 1):
            raise ValueError('stamps must be >= 0 ns with seconds within int32')
        time = np.empty(len(sec), dtype=_TIME_DTYPE)
        time['sec'], time['nanosec'] = sec, nsec
        self.time = time.view(np.uint8).reshape(len(sec), 8)
        self.time.setflags(write=False)

    def __len__(self) -> int:
        return len(self.ns)


class Encoder:
    """Joins constant runs and slot values into the CDR bytes of one message.

    Two ways in: :meth:`encode` (each slot's bytes) and :meth:`pack` (the stamp and the
    float64 values of every slot after it, flat: one ``struct`` call, the per-period path).
    """

    def __init__(self, runs: list[bytes], sizes: tuple[int, ...],
                 kinds: tuple[str, ...] | None = None, padding: tuple[int, ...] = ()) -> None:
        self.sizes = sizes
        self.padding = padding  # byte offsets of the alignment padding (any value on read)
        self.size = sum(len(r) for r in runs) + sum(sizes)
        # runs interleaved with placeholders for the slot values: [r0, -, r1, -, r2, ...]
        self._parts: list[bytes] = [b''] * (2 * len(runs) - 1)
        self._parts[0::2] = runs
        # pack(): the whole message as one struct, the constant runs as bytes fields;
        # slot 0 the stamp ('iI'), the others float64 ('<n>d'). Its arguments are picked
        # by one itemgetter from (sec, nsec, *values, *runs): no Python loop per slot.
        self._runs = tuple(runs)
        counts = tuple(s // 8 for s in sizes[1:])
        self.n_values = sum(counts)
        self._struct: struct.Struct | None = None
        self._pick: Callable[[tuple[object, ...]], tuple[object, ...]] | None = None
        if kinds is not None and kinds[:1] == ('t',) and set(kinds[1:]) <= {'d'}:
            self._struct = struct.Struct(f'<{len(runs[0])}siI{len(runs[1])}s' + ''.join(
                f'{count}d{len(run)}s' for count, run in zip(counts, runs[2:], strict=True)))
            run0 = 2 + self.n_values  # index of runs[0] in (sec, nsec, *values, *runs)
            order, i = [run0, 0, 1, run0 + 1], 2
            for k, count in enumerate(counts):
                order += range(i, i + count)
                order.append(run0 + 2 + k)
                i += count
            self._pick = itemgetter(*order)
        # pack_block(): each slot's byte offset in the message, the zero-slot template
        ends = list(itertools.accumulate(len(r) + z for r, z in zip(runs, sizes, strict=False)))
        self._offsets: tuple[int, ...] = tuple(e - z for e, z in zip(ends, sizes, strict=True))
        self._template: NDArray[np.uint8] | None = None
        self._kinds = kinds

    def encode(self, *values: bytes) -> bytes:
        """Return the message of the slot values (bytes, in slot order, exact sizes)."""
        parts = self._parts.copy()
        try:
            parts[1::2] = values
        except ValueError:
            raise ValueError(f'{len(self.sizes)} slot values expected, got {len(values)}'
                             ) from None
        data = b''.join(parts)
        if len(data) != self.size:
            got = tuple(len(v) for v in values)
            raise ValueError(f'slot values have {got} bytes, expected {self.sizes}')
        return data

    def pack(self, stamp_ns: int, values: Sequence[float]) -> bytes:
        """Return the message of a stamp (ns, >= 0) and the float64 slot values, flat.

        ``values`` are the floats of slots 1, 2, ... in order (:attr:`n_values` of them);
        the bytes equal :meth:`encode` of the same values (``stamp_bytes``, ``f64``).
        """
        st, pick = self._struct, self._pick
        if st is None or pick is None:
            raise ValueError('pack needs a layout of a stamp followed by float64 slots')
        sec, nsec = divmod(stamp_ns, _NS)
        if sec < 0:
            raise ValueError(f'stamp must be >= 0 ns, got {stamp_ns}')
        if len(values) != self.n_values:
            raise ValueError(f'{self.n_values} float64 values expected, got {len(values)}')
        return st.pack(*pick((sec, nsec, *values, *self._runs)))

    def pack_block(self, stamps_ns: StampBlock | NDArray[np.int64] | Sequence[int],
                   values: NDArray[np.float64]) -> NDArray[np.uint8]:
        """Return ``N`` messages at once: row ``k`` is ``pack(stamps_ns[k], values[k])``.

        ``stamps_ns`` (N,) stamps (ns, >= 0, seconds within ``int32``; or their
        :class:`StampBlock`, converted once for all streams of a block), ``values``
        (N, :attr:`n_values`) the float64 slot values. The template (the constant runs,
        zeroed slots) is copied into every row and each slot's bytes are copied into
        their columns: the same bytes as :meth:`pack`, byte for byte (IEEE float64 bits
        are copied, NaN payloads and zero signs included; test/unit/test_stream_blocks.py).
        Returns an (N, :attr:`size`) ``uint8`` array, C-contiguous.
        """
        if self._struct is None:
            raise ValueError('pack_block needs a layout of a stamp followed by float64 slots')
        block = stamps_ns if isinstance(stamps_ns, StampBlock) else StampBlock(stamps_ns)
        n = len(block.ns)
        vals = np.ascontiguousarray(values, dtype=_F8)
        if vals.shape != (n, self.n_values):
            raise ValueError(f'values must have shape ({n}, {self.n_values}), got {vals.shape}')
        out = np.empty((n, self.size), dtype=np.uint8)
        out[:] = self.template()
        offsets = self._offsets
        out[:, offsets[0]:offsets[0] + 8] = block.time
        raw = vals.view(np.uint8).reshape(n, 8 * self.n_values)
        col = 0
        for off, size in zip(offsets[1:], self.sizes[1:], strict=True):
            out[:, off:off + size] = raw[:, col:col + size]
            col += size
        return out

    def template(self) -> NDArray[np.uint8]:
        """Return the message with every slot zero (``uint8``, :attr:`size` bytes)."""
        if self._template is None:
            self._template = np.frombuffer(b''.join(
                part if i % 2 == 0 else bytes(self.sizes[i // 2])
                for i, part in enumerate(self._parts)), dtype=np.uint8)
        return self._template

    def unpack_block(self, rows: NDArray[np.uint8]) -> tuple[
            NDArray[np.bool_], NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]:
        """Read ``N`` messages of this layout at once: the inverse of :meth:`pack_block`.

        ``rows`` (N, :attr:`size`) ``uint8``, one message a row. Returns ``(match, sec,
        nanosec, values)``: ``match`` (N,) whether the row has this layout's constant
        bytes (frame ids, names, sequence lengths, the constant fields) wherever they are
        not padding (a serializer may leave padding uninitialized: rclpy does); ``sec``,
        ``nanosec`` (N, T) the ``T`` time slots; ``values`` (N, V) the float64 slots'
        values in slot order, their IEEE bits as stored. Rows that do not match carry no
        meaning. Any layout of time and float64 slots (a stamp first, or not).
        """
        kinds = self._kinds
        if kinds is None or not set(kinds) <= {'t', 'd'}:
            raise ValueError('unpack_block needs a layout of time and float64 slots')
        data = np.asarray(rows, dtype=np.uint8)
        if data.ndim != 2 or data.shape[1] != self.size:
            raise ValueError(f'rows must have shape (N, {self.size}), got {data.shape}')
        constant = np.ones(self.size, dtype=bool)
        constant[list(self.padding)] = False
        picks: dict[str, list[NDArray[np.int64]]] = {'t': [], 'd': []}
        for off, size, kind in zip(self._offsets, self.sizes, kinds, strict=True):
            constant[off:off + size] = False
            picks[kind].append(np.arange(off, off + size))
        match = np.all(data[:, constant] == self.template()[constant], axis=1)
        n = len(data)
        stamp = np.ascontiguousarray(data[:, np.concatenate(picks['t'] or [np.empty(0, int)])])
        stamp = stamp.view(_TIME_DTYPE).reshape(n, -1)
        raw = np.ascontiguousarray(data[:, np.concatenate(picks['d'] or [np.empty(0, int)])])
        return (match, stamp['sec'].astype(np.int64), stamp['nanosec'].astype(np.int64),
                raw.view(_F8).reshape(n, -1))


def f64(*arrays: NDArray[np.float64] | Sequence[float]) -> bytes:
    """Return the little-endian float64 bytes of the arrays, concatenated (one slot)."""
    out = []
    for a in arrays:
        if type(a) is np.ndarray and a.dtype == _F8:
            out.append(a.tobytes())  # C order, a copy of the values: exact
        else:
            out.append(np.asarray(a, dtype=_F8).tobytes())
    return out[0] if len(out) == 1 else b''.join(out)


# --- the contract's stream layouts (see uvms_msgs_py.convert for the values) -----------------
def clock() -> Encoder:
    """``rosgraph_msgs/Clock``: slots ``stamp``."""
    return CdrLayout().time().encoder()


def odometry(frame_id: str = WORLD_FRAME, child_frame_id: str = BASE_FRAME) -> Encoder:
    """``nav_msgs/Odometry`` (zero covariances): slots ``stamp, pose (7), twist (6)``.

    ``pose`` = ENU position + ``(x, y, z, w)`` quaternion, ``twist`` = FLU linear +
    angular (:func:`uvms_msgs_py.convert.odometry_values`).
    """
    zeros = [0.0] * 36
    return (CdrLayout().time().string(frame_id).string(child_frame_id)
            .doubles(7, False).constant_doubles(zeros, False)
            .doubles(6, False).constant_doubles(zeros, False).encoder())


def joint_state(names: Sequence[str], frame_id: str = '',
                nan_fields: Sequence[str] = ()) -> Encoder:
    """``sensor_msgs/JointState``: slots ``stamp, position (n), velocity (n), effort (n)``.

    The fields named in ``nan_fields`` (``'position'``, ``'velocity'``, ``'effort'``) are
    constant NaN-filled runs instead of slots (the streams that do not carry them, as
    :func:`uvms_msgs_py.convert.joint_state_to_msg` fills them): the same bytes, fewer
    values to pack.
    """
    unknown = set(nan_fields) - {'position', 'velocity', 'effort'}
    if unknown:
        raise ValueError(f'nan_fields: unknown JointState field(s) {sorted(unknown)}')
    n = len(names)
    layout = CdrLayout().time().string(frame_id).strings(names)
    for field in ('position', 'velocity', 'effort'):
        if field in nan_fields:
            layout.constant_doubles([float('nan')] * n, True)
        else:
            layout.doubles(n, True)
    return layout.encoder()


def pose_stamped(frame_id: str = WORLD_FRAME) -> Encoder:
    """``geometry_msgs/PoseStamped``: slots ``stamp, pose (7)`` (position, quaternion)."""
    return CdrLayout().time().string(frame_id).doubles(7, False).encoder()


def wrench_stamped(frame_id: str = BASE_FRAME) -> Encoder:
    """``geometry_msgs/WrenchStamped``: slots ``stamp, wrench (6)`` (force, torque)."""
    return CdrLayout().time().string(frame_id).doubles(6, False).encoder()


def setpoint(names: Sequence[str]) -> Encoder:
    """One-point ``trajectory_msgs/JointTrajectory`` (setpoint): slots ``stamp, q, qd, qdd``.

    Effort NaN-filled and ``time_from_start`` zero, as
    :func:`uvms_msgs_py.convert.setpoint_to_msg`.
    """
    n = len(names)
    return (CdrLayout().time().string('').strings(names).uint32(1)
            .doubles(n, True).doubles(n, True).doubles(n, True)
            .constant_doubles([float('nan')] * n, True).zero_duration().encoder())
