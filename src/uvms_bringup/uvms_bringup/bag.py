"""Run bags: a rosbag2 (MCAP storage) writer and a raw reader, both built on ``rosbags``.

One writer serves the recorder node (raw CDR bytes from its subscriptions) and the
in-process run (pre-built CDR, one :class:`FrameWriter` frame a control period, no DDS):
the same bag layout either way.

Layout (rosbag2 version 9, readable by ``ros2 bag``, ``rosbags`` and the ``mcap`` readers)::

    <bag>/metadata.yaml          written on close (topics, counts, custom_data)
    <bag>/<bag>.mcap             chunked MCAP
    <bag>/uvms_metadata.yaml     sidecar with custom_data while the bag is open (removed on
                                 close), so a killed recorder's bag still names its run

Timestamps: every message is stored with the **sim time of the message** (its
``header.stamp``, or ``Clock.clock``) when its type starts with a ``std_msgs/Header`` or a
``builtin_interfaces/Time``; otherwise with the time the caller gives (the recorder: its
sim clock at reception). MCAP ``log_time`` and ``publish_time`` are both that stamp.

Crash safety: the writer closes the pending MCAP chunk and flushes the file every
``flush_period_s`` seconds (wall clock) and whenever the chunk reaches ``chunk_bytes``;
:meth:`FrameWriter.write_block` (the in-process twin) writes whole chunks and flushes
after each block.
A process killed with SIGKILL leaves every closed chunk on disk but no summary and no
``metadata.yaml``; :func:`iter_raw`/:func:`bag_info` read such a bag with the ``mcap``
package's stream reader (up to the last complete record) and :func:`recover_bag`
re-writes it as a complete bag. rosbags 0.11.9 (pinned) has no public "close chunk" call:
:meth:`BagWriter.flush` uses its MCAP storage's ``close_chunk()`` and file handle.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
import importlib
from itertools import chain
import json
import os
from pathlib import Path
import struct
import time
from typing import Any

from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import get_typestore, Stores
import yaml

from uvms_msgs_py import names

SIDECAR = 'uvms_metadata.yaml'
#: Custom-data keys the project writes (values are strings in rosbag2's ``custom_data``).
METADATA_KEYS = ('scenario', 'method', 'seed', 'git_revision', 'wall_time_s', 'sim_time_s',
                 'events')
_TYPESTORE = None
#: MCAP Message record header: opcode, record length, channel id, sequence, log and
#: publish time (ns); the record length counts the 22 bytes after it plus the data.
_MCAP_MESSAGE = struct.Struct('<BQHIQQ')


def typestore() -> Any:
    """Return the rosbags type store of ROS 2 Jazzy (message definitions and hashes)."""
    global _TYPESTORE
    if _TYPESTORE is None:
        _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
    return _TYPESTORE


# --- message types -------------------------------------------------------------------------
def msgtype_of(msg_or_class: Any) -> str:
    """Return ``pkg/msg/Name`` of an rclpy message (instance or class)."""
    cls = msg_or_class if isinstance(msg_or_class, type) else type(msg_or_class)
    package = cls.__module__.split('.')[0]
    return f'{package}/msg/{cls.__name__}'


def message_class(msgtype: str) -> Any:
    """Return the rclpy message class of ``pkg/msg/Name`` (``ImportError`` if not built)."""
    package, kind, name = msgtype.split('/')
    module = importlib.import_module(f'{package}.{kind}')
    return getattr(module, name)


def stamp_first(msgtype: str) -> bool:
    """Return whether the type's first field is a ``Header`` or a ``Time`` (CDR offset 4)."""
    try:
        fields = message_class(msgtype).get_fields_and_field_types()
    except (ImportError, AttributeError, ValueError):
        return False
    first = next(iter(fields.values()), '')
    return first in ('std_msgs/Header', 'builtin_interfaces/Time')


def cdr_stamp_ns(data: bytes | memoryview) -> int | None:
    """Return the leading ``builtin_interfaces/Time`` of a CDR message in ns, or ``None``.

    Only meaningful for types where :func:`stamp_first` holds: after the 4-byte
    encapsulation header come ``int32 sec`` and ``uint32 nanosec`` (aligned at 0).
    """
    if len(data) < 12:
        return None
    kind = data[1]
    if kind == 0x01:  # CDR little endian
        sec, nsec = struct.unpack_from('<iI', data, 4)
    elif kind == 0x00:  # CDR big endian
        sec, nsec = struct.unpack_from('>iI', data, 4)
    else:
        return None
    if sec < 0 or nsec >= 1_000_000_000:
        return None
    return sec * 1_000_000_000 + nsec


def _kind(field_type: str) -> str | None:
    if field_type == 'sequence<double>' or field_type.startswith('sequence<double,'):
        return 'd'
    if field_type.startswith('sequence<') and '/' in field_type:
        return 's'
    if '/' in field_type and not field_type.startswith(('sequence<', 'string')):
        return 'm'
    return None


_PLANS: dict[type, tuple[tuple[str, str], ...]] = {}


def empty_float64_arrays(msg: Any, prefix: str = '') -> list[str]:
    """Return the paths of empty ``float64[]`` fields of an rclpy message (recursively).

    rclpy's CDR of an empty ``float64[]`` is rejected by rosbags' reader (TOOLCHAIN.md), so
    :meth:`BagWriter.write` refuses such messages; the contract NaN-fills instead.
    """
    cls = type(msg)
    plan = _PLANS.get(cls)
    if plan is None:
        plan = tuple(
            (name, kind)
            for name, ftype in cls.get_fields_and_field_types().items()
            if (kind := _kind(ftype)) is not None
        )
        _PLANS[cls] = plan
    found: list[str] = []
    for name, kind in plan:
        value = getattr(msg, name)
        if kind == 'd':
            if len(value) == 0:
                found.append(prefix + name)
        elif kind == 'm':
            found += empty_float64_arrays(value, f'{prefix}{name}.')
        else:
            for i, item in enumerate(value):
                found += empty_float64_arrays(item, f'{prefix}{name}[{i}].')
    return found


def _header_stamp_ns(msg: Any) -> int | None:
    stamp = getattr(getattr(msg, 'header', None), 'stamp', None)
    if stamp is None:
        stamp = getattr(msg, 'clock', None)
    if stamp is None or not hasattr(stamp, 'nanosec'):
        return None
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


# --- QoS -----------------------------------------------------------------------------------
_INFINITE = QosTime(0, 0)  # rosbag2: 0 = the middleware default (infinite)


def rosbags_qos(profile: Any) -> Qos:
    """Return the rosbags ``Qos`` of an rclpy ``QoSProfile`` (enum values are rmw's)."""
    return Qos(
        QosHistory(int(profile.history.value)),
        int(profile.depth),
        QosReliability(int(profile.reliability.value)),
        QosDurability(int(profile.durability.value)),
        _INFINITE,
        _INFINITE,
        QosLiveliness(int(profile.liveliness.value)),
        _INFINITE,
        False,
    )


def contract_qos(topic: str) -> list[Qos]:
    """Return the offered QoS of a contract topic (empty for a foreign topic)."""
    from uvms_msgs_py import qos

    for entry in names.TOPICS:
        if entry.name == topic:
            return [rosbags_qos(qos.PROFILES[entry.qos])]
    return []


# --- writer ----------------------------------------------------------------------------------
class BagWriter:
    """A rosbag2 bag with MCAP storage, flushed chunk by chunk.

    Parameters
    ----------
    path : str or Path
        Bag directory to create (must not exist).
    metadata : mapping, optional
        ``custom_data`` of the bag (str keys; values are stored as strings, non-strings
        as JSON): ``scenario``, ``method``, ``seed``, ``git_revision``, ``events``, ...
    flush_period_s : float
        Wall-clock period (s) after which the pending chunk is closed and flushed at the
        next write; what a SIGKILL can lose at most (plus ``chunk_bytes``).
    chunk_bytes : int
        Chunk size (bytes) that closes and flushes the chunk at once.
    compression : bool
        zstd-compress each chunk (rosbag2's ``storage`` compression mode).

    Notes
    -----
    Use as a context manager, or call :meth:`close`; an exception inside the ``with``
    block still closes the bag (everything written is kept).
    """

    def __init__(
        self,
        path: str | Path,
        metadata: Mapping[str, object] | None = None,
        *,
        flush_period_s: float = 1.0,
        chunk_bytes: int = 1 << 19,
        compression: bool = False,
    ) -> None:
        if not flush_period_s > 0.0:
            raise ValueError(f'flush_period_s must be > 0 s, got {flush_period_s}')
        if chunk_bytes < 1024:
            raise ValueError(f'chunk_bytes must be >= 1024, got {chunk_bytes}')
        self.path = Path(path)
        self.flush_period_s = float(flush_period_s)
        self.chunk_bytes = int(chunk_bytes)
        self._writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        if compression:
            from rosbags.rosbag2 import CompressionFormat, CompressionMode

            self._writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        self._metadata: dict[str, str] = {}
        self._connections: dict[str, Any] = {}
        self._types: dict[str, str] = {}
        self._counts: dict[str, int] = {}
        self._frames: list[FrameWriter] = []
        self._last_flush = time.monotonic()
        self._closed = False
        self._writer.open()
        self._append = self._append_direct if self._direct_ok() else self._append_rosbags
        self.update_metadata(metadata or {})

    # -- topics and metadata
    def add_topic(self, topic: str, msgtype: str, qos: list[Qos] | None = None) -> None:
        """Register a topic (done on its first write otherwise); QoS defaults to the contract's."""
        if topic in self._connections:
            if self._types[topic] != msgtype:
                raise ValueError(f'{topic} is {self._types[topic]}, not {msgtype}')
            return
        store = typestore()
        if msgtype not in store.types:
            raise ValueError(f'{topic}: message type {msgtype} is unknown to the type store')
        self._connections[topic] = self._writer.add_connection(
            topic,
            msgtype,
            typestore=store,
            offered_qos_profiles=contract_qos(topic) if qos is None else qos,
        )
        self._types[topic] = msgtype
        self._counts[topic] = 0

    def update_metadata(self, values: Mapping[str, object]) -> None:
        """Set ``custom_data`` entries (str values kept, others stored as JSON)."""
        for key, value in values.items():
            text = value if isinstance(value, str) else json.dumps(value)
            self._writer.set_custom_data(str(key), text)
            self._metadata[str(key)] = text
        if not self._closed:
            _atomic_write(self.path / SIDECAR, yaml.safe_dump({'custom_data': self._metadata}))

    @property
    def counts(self) -> dict[str, int]:
        """Messages written so far, per topic."""
        self._settle_frames()
        return self._counts

    def _settle_frames(self) -> None:
        for frame in self._frames:
            frame._settle()  # noqa: SLF001 - the frames' deferred counts

    @property
    def metadata(self) -> dict[str, str]:
        """The ``custom_data`` so far."""
        return dict(self._metadata)

    # -- writing
    def write_raw(
        self, topic: str, msgtype: str, stamp_ns: int, data: bytes | memoryview
    ) -> None:
        """Write one serialized (CDR) message stamped ``stamp_ns`` (ns, sim time)."""
        conn = self._connections.get(topic)
        if conn is None:
            self.add_topic(topic, msgtype)
            conn = self._connections[topic]
        self._append(conn, int(stamp_ns), data)
        self._counts[topic] += 1
        if (self._chunk_bio().tell() >= self.chunk_bytes
                or time.monotonic() - self._last_flush >= self.flush_period_s):
            self.flush()

    def write_many(self, items: Iterable[tuple[str, str, int, bytes]]) -> None:
        """Write ``(topic, msgtype, stamp_ns, data)`` messages in order (one flush check).

        With the direct append (:meth:`_append_direct`), the batch's records are joined
        and written to the chunk at once (:meth:`_write_many_direct`): the same bytes.
        """
        if self._append == self._append_direct:
            self._write_many_direct(items)
        else:
            connections, counts, append = self._connections, self._counts, self._append
            for topic, msgtype, stamp_ns, data in items:
                conn = connections.get(topic)
                if conn is None:
                    self.add_topic(topic, msgtype)
                    conn = connections[topic]
                append(conn, stamp_ns, data)
                counts[topic] += 1
        if (self._chunk_bio().tell() >= self.chunk_bytes
                or time.monotonic() - self._last_flush >= self.flush_period_s):
            self.flush()

    def _write_many_direct(self, items: Iterable[tuple[str, str, int, bytes]]) -> None:
        """:meth:`_append_direct` of a batch: one chunk write, time ranges updated once.

        The records, chunk message index, counts and time ranges are those of one
        :meth:`_append_direct` per message, and rosbags' chunk rule (close the chunk once
        it holds more than 1 MiB) is applied after each message as there.
        """
        writer: Any = self._writer
        storage = writer.storage
        connections, counts = self._connections, self._counts
        stats, wcounts = storage.channel_stats, writer.counts
        pack = _MCAP_MESSAGE.pack
        chunk = storage.chunk
        bio = chunk.bio
        pos = bio.tell()
        parts: list[bytes | memoryview] = []
        lo, hi = _NO_START, -1  # stamp range of the records in ``parts``

        def settle() -> None:  # write the pending records, merge their time range
            bio.write(b''.join(parts))
            parts.clear()
            if hi >= 0:
                chunk.message_start_time = min(chunk.message_start_time, lo)
                chunk.message_end_time = max(chunk.message_end_time, hi)
                storage.message_start_time = min(storage.message_start_time, lo)
                storage.message_end_time = max(storage.message_end_time, hi)
                writer.min_timestamp = min(writer.min_timestamp, lo)
                writer.max_timestamp = max(writer.max_timestamp, hi)

        for topic, msgtype, stamp_ns, data in items:
            conn = connections.get(topic)
            if conn is None:  # its schema and channel records go into the chunk first
                settle()
                lo, hi = _NO_START, -1
                self.add_topic(topic, msgtype)
                conn = connections[topic]
                pos = bio.tell()
            cid = conn.id
            if stamp_ns < lo:
                lo = stamp_ns
            if stamp_ns > hi:
                hi = stamp_ns
            chunk.msgs[cid].append((stamp_ns, pos))
            size = len(data)
            parts.append(pack(0x05, 22 + size, cid, 0, stamp_ns, stamp_ns))
            parts.append(data)
            pos += _MCAP_MESSAGE.size + size
            stats[cid] += 1
            wcounts[cid] += 1
            counts[topic] += 1
            if pos > 2**20:  # rosbags' McapWriter.write closes the chunk here
                settle()
                lo, hi = _NO_START, -1
                _close_chunk(storage)
                chunk = storage.chunk
                bio = chunk.bio
                pos = 0
        settle()

    def frame(self, topics: Sequence[tuple[str, str]]) -> FrameWriter:
        """Return a :class:`FrameWriter` of ``(topic, msgtype)``: one message each per stamp.

        The topics are registered now (contract QoS), in this order.
        """
        if not topics:
            raise ValueError('frame: at least one (topic, msgtype) needed')
        for topic, msgtype in topics:
            self.add_topic(topic, msgtype)
        frame = FrameWriter(self, tuple(topics))
        self._frames.append(frame)
        return frame

    def _chunk_bio(self) -> Any:
        storage: Any = self._writer.storage  # rosbags' McapWriter (pinned 0.11.9)
        return storage.chunk.bio

    def _append_rosbags(self, conn: Any, stamp_ns: int, data: bytes | memoryview) -> None:
        self._writer.write(conn, stamp_ns, data)

    def _append_direct(self, conn: Any, stamp_ns: int, data: bytes | memoryview) -> None:
        """``Writer.write`` + ``McapWriter.write`` of rosbags 0.11.9, in one step.

        The same record bytes and the same bookkeeping (counts, time range, chunk message
        index), without the per-call ``BytesIO`` and the connection-list scan: about
        2 us a message instead of 20-50 us. The file is byte for byte the one rosbags'
        own ``write`` makes (test_bag_io.py); :meth:`_direct_ok` checks the attributes at
        construction and falls back to ``Writer.write`` if rosbags changed.
        """
        writer: Any = self._writer
        storage = writer.storage
        chunk = storage.chunk
        cid = conn.id
        bio = chunk.bio
        if stamp_ns < storage.message_start_time:
            storage.message_start_time = stamp_ns
        if stamp_ns > storage.message_end_time:
            storage.message_end_time = stamp_ns
        storage.channel_stats[cid] += 1
        if stamp_ns < chunk.message_start_time:
            chunk.message_start_time = stamp_ns
        if stamp_ns > chunk.message_end_time:
            chunk.message_end_time = stamp_ns
        chunk.msgs[cid].append((stamp_ns, bio.tell()))
        bio.write(_MCAP_MESSAGE.pack(0x05, 22 + len(data), cid, 0, stamp_ns, stamp_ns))
        bio.write(data)
        if bio.tell() > 2**20:
            _close_chunk(storage)
        writer.counts[cid] += 1
        if stamp_ns < writer.min_timestamp:
            writer.min_timestamp = stamp_ns
        if stamp_ns > writer.max_timestamp:
            writer.max_timestamp = stamp_ns

    def _direct_ok(self) -> bool:
        """Whether rosbags' writer has the attributes :meth:`_append_direct` maintains."""
        from rosbags.rosbag2 import CompressionMode
        from rosbags.rosbag2.storage_mcap import McapWriter

        writer: Any = self._writer
        storage = writer.storage
        try:
            return (type(storage) is McapWriter
                    and writer.compression_mode != CompressionMode.MESSAGE
                    and all(hasattr(writer, a) for a in ('counts', 'min_timestamp',
                                                         'max_timestamp'))
                    and all(hasattr(storage, a) for a in (
                        'message_start_time', 'message_end_time', 'channel_stats',
                        'close_chunk', 'chunks', 'compression', 'compressor', 'bio'))
                    and all(hasattr(storage.chunk, a) for a in (
                        'message_start_time', 'message_end_time', 'msgs', 'bio')))
        except AttributeError:
            return False

    def write(self, topic: str, msg: Any, stamp_ns: int | None = None) -> None:
        """Serialize an rclpy message (``rclpy.serialization``) and write it.

        The stamp is the message's ``header.stamp`` (or ``Clock.clock``) unless
        ``stamp_ns`` is given; a message without either needs ``stamp_ns``. Messages with
        an empty ``float64[]`` are refused (``ValueError`` naming the field).
        """
        from rclpy.serialization import serialize_message

        empty = empty_float64_arrays(msg)
        if empty:
            raise ValueError(
                f'{topic}: empty float64[] field(s) {empty[:5]} (rosbags cannot read them '
                'back; NaN-fill as uvms_msgs_py.convert does)'
            )
        if stamp_ns is None:
            stamp_ns = _header_stamp_ns(msg)
            if stamp_ns is None:
                raise ValueError(f'{topic}: {msgtype_of(msg)} has no header stamp; give stamp_ns')
        self.write_raw(topic, msgtype_of(msg), stamp_ns, serialize_message(msg))

    def flush(self) -> None:
        """Close the pending MCAP chunk and flush the file (survives a SIGKILL after this)."""
        storage: Any = self._writer.storage  # rosbags' McapWriter (pinned 0.11.9)
        if storage is None:
            return
        if storage.chunk.bio.tell():
            if self._append == self._append_direct:
                _close_chunk(storage)
            else:
                storage.close_chunk()
            storage.bio.flush()
        self._last_flush = time.monotonic()

    # -- closing
    def close(self) -> None:
        """Write the MCAP summary and ``metadata.yaml``; remove the sidecar. Idempotent."""
        if self._closed:
            return
        self._closed = True
        self._settle_frames()  # rosbags' close reads its message counts
        self._writer.close()
        (self.path / SIDECAR).unlink(missing_ok=True)

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` ran."""
        return self._closed

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class FrameWriter:
    """Writes a fixed set of topics, one message each, all with the same stamp (a "frame").

    The in-process loop's period: the same topics every period, each message of a fixed
    size. The frame's MCAP records are joined with precomputed record headers and written
    to the chunk at once; the file is the one :meth:`BagWriter.write_many` of the same
    messages writes (tested), which it falls back to when the sizes change, when the
    frame would cross rosbags' 1 MiB chunk rule, or without the direct append.
    """

    def __init__(self, bag: BagWriter, topics: tuple[tuple[str, str], ...]) -> None:
        self._bag = bag
        self.topics = topics
        self._conns = [bag._connections[topic] for topic, _ in topics]  # noqa: SLF001
        self._sizes: tuple[int, ...] = ()
        self._parts: list[bytes] = []
        self._rel: list[int] = []  # offset of each record in the frame (bytes)
        self._length = 0
        self._chunk: Any = None  # the chunk whose message-index lists are cached
        self._index: list[list[tuple[int, int]]] = []
        self._pending = 0  # frames written whose counts are not yet added (_settle)
        self._heads: Any = None  # write_block's buffer of frames (record heads in place)

    def _settle(self) -> None:
        """Add the frames written since the last call to the bag's and rosbags' counts."""
        n, self._pending = self._pending, 0
        if n:
            writer: Any = self._bag._writer  # noqa: SLF001
            stats, wcounts = writer.storage.channel_stats, writer.counts
            counts = self._bag._counts  # noqa: SLF001
            for conn, (topic, _) in zip(self._conns, self.topics, strict=True):
                stats[conn.id] += n
                wcounts[conn.id] += n
                counts[topic] += n

    def _layout(self, sizes: tuple[int, ...]) -> None:
        """Record headers (opcode, length, channel, sequence 0) and offsets of ``sizes``."""
        self._sizes = sizes
        self._heads = None
        self._parts = [b''] * (3 * len(sizes))
        self._parts[0::3] = [_RECORD_HEAD.pack(0x05, 22 + n, conn.id, 0)
                             for conn, n in zip(self._conns, sizes, strict=True)]
        offsets, pos = [], 0
        for n in sizes:
            offsets.append(pos)
            pos += _MCAP_MESSAGE.size + n
        self._rel = offsets
        self._length = pos

    def write(self, stamp_ns: int, payloads: Sequence[bytes]) -> None:
        """Write one frame: ``payloads`` (CDR) of :attr:`topics`, all stamped ``stamp_ns``."""
        bag = self._bag
        if len(payloads) != len(self.topics):
            raise ValueError(f'frame: {len(self.topics)} payloads expected, got {len(payloads)}')
        writer: Any = bag._writer  # noqa: SLF001
        storage = writer.storage
        chunk = storage.chunk
        bio = chunk.bio
        pos = bio.tell()
        sizes = tuple(map(len, payloads))
        if sizes != self._sizes:
            self._layout(sizes)
        if (bag._append != bag._append_direct  # noqa: SLF001
                or pos + self._rel[-1] > 2**20):  # rosbags would close the chunk inside
            bag.write_many([(topic, msgtype, stamp_ns, data) for (topic, msgtype), data
                            in zip(self.topics, payloads, strict=True)])
            return
        parts = self._parts
        parts[1::3] = [_STAMPS.pack(stamp_ns, stamp_ns)] * len(sizes)
        parts[2::3] = payloads
        bio.write(b''.join(parts))
        if chunk is not self._chunk:  # a new chunk: its message-index lists
            self._chunk = chunk
            self._index = [chunk.msgs[conn.id] for conn in self._conns]
        for entries, rel in zip(self._index, self._rel, strict=True):
            entries.append((stamp_ns, pos + rel))
        self._pending += 1  # counts: added by _settle (close, BagWriter.counts)
        if stamp_ns < chunk.message_start_time:
            chunk.message_start_time = stamp_ns
        if stamp_ns > chunk.message_end_time:
            chunk.message_end_time = stamp_ns
        if stamp_ns < storage.message_start_time:
            storage.message_start_time = stamp_ns
        if stamp_ns > storage.message_end_time:
            storage.message_end_time = stamp_ns
        if stamp_ns < writer.min_timestamp:
            writer.min_timestamp = stamp_ns
        if stamp_ns > writer.max_timestamp:
            writer.max_timestamp = stamp_ns
        if pos + self._length > 2**20:  # rosbags' rule after the frame's last message
            _close_chunk(storage)
        if (storage.chunk.bio.tell() >= bag.chunk_bytes
                or time.monotonic() - bag._last_flush >= bag.flush_period_s):  # noqa: SLF001
            bag.flush()

    def write_block(self, stamps_ns: Any, payloads: Sequence[Any]) -> None:
        """Write N frames at once: ``payloads[i]`` (N, size_i) ``uint8`` rows of topic ``i``.

        Frame ``k`` is the messages ``payloads[i][k]`` of :attr:`topics`, all stamped
        ``stamps_ns[k]`` (ns): the same messages, stamps and order per topic as N
        :meth:`write` calls. The records of the frames are laid out with numpy (the
        record headers are constant, the stamps go into their columns) and written as
        whole MCAP chunks of at most about 1 MiB (rosbags' chunk size), each with its
        message index built as an array; any chunk pending before is closed first; the
        file is flushed after the block (what a SIGKILL leaves: every block written).
        Without the direct append (another rosbags) it falls back to :meth:`write` a
        frame at a time.
        """
        import numpy as np

        bag = self._bag
        stamps = np.asarray(stamps_ns, dtype=np.int64)
        n = len(stamps)
        if len(payloads) != len(self.topics):
            raise ValueError(f'frame block: {len(self.topics)} payload arrays expected, '
                             f'got {len(payloads)}')
        rows = [np.asarray(p, dtype=np.uint8) for p in payloads]
        for (topic, _), p in zip(self.topics, rows, strict=True):
            if p.ndim != 2 or len(p) != n:
                raise ValueError(f'frame block: {topic}: ({n}, size) bytes expected, '
                                 f'got {p.shape}')
        if n == 0:
            return
        if n and stamps.min() < 0:
            raise ValueError('frame block: stamps must be >= 0 ns')
        if bag._append != bag._append_direct:  # noqa: SLF001 - fall back: frame by frame
            for k in range(n):
                self.write(int(stamps[k]), [p[k].tobytes() for p in rows])
            return
        sizes = tuple(p.shape[1] for p in rows)
        if sizes != self._sizes:
            self._layout(sizes)
        writer: Any = bag._writer  # noqa: SLF001
        storage = writer.storage
        if storage.chunk.bio.tell():  # the messages written before: their own chunk
            _close_chunk(storage)
        frame = self._length
        # the frames' buffer, kept from block to block (the file write copies it out):
        # its constant record heads are written once, the stamps and payloads each time
        if self._heads is None or len(self._heads) < n:
            heads = np.zeros(frame, dtype=np.uint8)
            for head, rel in zip(self._parts[0::3], self._rel, strict=True):
                heads[rel:rel + 15] = np.frombuffer(head, dtype=np.uint8)
            self._heads = np.empty((n, frame), dtype=np.uint8)
            self._heads[:] = heads
        block = self._heads[:n]
        stamp_pairs = np.repeat(stamps.astype('<u8'), 2).view(np.uint8).reshape(n, 16)
        for rel, p in zip(self._rel, rows, strict=True):
            block[:, rel + 15:rel + 31] = stamp_pairs
            block[:, rel + 31:rel + 31 + p.shape[1]] = p
        per_chunk = max(1, 2**20 // frame)  # frames a chunk of <= 1 MiB holds
        per_chunk = -(-n // -(-n // per_chunk))  # the block split into equal chunks
        for a in range(0, n, per_chunk):
            b = min(a + per_chunk, n)
            entries = np.empty((b - a, 2), dtype='<u8')  # (log time, offset) per message
            entries[:, 0] = stamps[a:b]
            base = np.arange(b - a, dtype='<u8') * frame
            index = []
            for conn, rel in zip(self._conns, self._rel, strict=True):
                entries[:, 1] = base + rel
                index.append((conn.id, entries.tobytes()))
            _put_chunk(storage, memoryview(block[a:b].reshape(-1)), int(stamps[a:b].min()),
                       int(stamps[a:b].max()), index)
        lo, hi = int(stamps.min()), int(stamps.max())
        storage.message_start_time = min(storage.message_start_time, lo)
        storage.message_end_time = max(storage.message_end_time, hi)
        writer.min_timestamp = min(writer.min_timestamp, lo)
        writer.max_timestamp = max(writer.max_timestamp, hi)
        stats, wcounts, counts = storage.channel_stats, writer.counts, bag._counts  # noqa: SLF001
        for conn, (topic, _) in zip(self._conns, self.topics, strict=True):
            stats[conn.id] += n
            wcounts[conn.id] += n
            counts[topic] += n
        storage.bio.flush()
        bag._last_flush = time.monotonic()  # noqa: SLF001


_RECORD_HEAD = struct.Struct('<BQHI')  # Message record: opcode, length, channel, sequence
_STAMPS = struct.Struct('<QQ')  # Message record: log time, publish time (ns)
_NO_START = 2**63 - 1  # rosbags' "no message yet" start time
_CHUNK_HEAD = struct.Struct('<BQQQQI')  # opcode, length, start, end, size, crc (0: none)
_INDEX_HEAD = struct.Struct('<BQHI')  # opcode, length, channel id, byte length of entries


def _close_chunk(storage: Any) -> None:
    """``McapWriter.close_chunk`` of rosbags 0.11.9 with the record bytes packed at once.

    Writes the pending chunk (Chunk record 0x06), one Message Index record (0x07) per
    channel and keeps the Chunk Index record for the summary: the same bytes as rosbags'
    own ``close_chunk`` (test_bag_io.py), without a ``struct`` call per message index
    entry.
    """
    from collections import defaultdict
    from io import BytesIO

    from rosbags.rosbag2.storage_mcap import PendingChunk

    chunk = storage.chunk
    index = [(cid, struct.pack(f'<{2 * len(msgs)}Q', *chain.from_iterable(msgs)))
             for cid, msgs in chunk.msgs.items()]
    _put_chunk(storage, chunk.bio.getbuffer(), chunk.message_start_time,
               chunk.message_end_time, index)
    storage.chunk = PendingChunk(_NO_START, 0, BytesIO(), defaultdict(list))


def _put_chunk(storage: Any, body: Any, start: int, end: int,
               index: Sequence[tuple[int, bytes | memoryview]]) -> None:
    """Write one MCAP chunk of ``body`` (the records) to rosbags 0.11.9's file, as its own.

    The Chunk record (0x06; compressed as the storage is, CRC 0 as rosbags), a Message
    Index record (0x07) per ``(channel id, entries)`` (``entries``: the little-endian
    uint64 pairs ``(log time, offset in body)``), and the Chunk Index record the summary
    writes (``storage.chunks``). ``start``/``end``: the messages' time range (ns).
    """
    from io import BytesIO

    size = len(body)
    # uncompressed: the buffer as it is (rosbags copies it first)
    compressed = body if storage.compression == '' else storage.compressor(bytes(body))
    name = storage.compression.encode()
    tail = struct.pack('<I', len(name)) + name + struct.pack('<Q', len(compressed))
    out = storage.bio
    chunk_start = out.tell()
    out.write(_CHUNK_HEAD.pack(0x06, 28 + len(tail) + len(compressed), start, end, size, 0))
    out.write(tail)
    out.write(compressed)
    chunk_end = out.tell()
    offsets = []
    for cid, entries in index:
        offsets.append((cid, out.tell()))
        out.write(_INDEX_HEAD.pack(0x07, 6 + len(entries), cid, len(entries)))
        out.write(entries)
    rec = BytesIO()
    rec.write(struct.pack('<QQQQI', start, end, chunk_start, chunk_end - chunk_start,
                          10 * len(offsets)))
    rec.write(b''.join(struct.pack('<HQ', cid, off) for cid, off in offsets))
    rec.write(struct.pack('<Q', out.tell() - chunk_end) + tail
              + struct.pack('<Q', size))
    storage.chunks.append(rec)
    del compressed  # release the buffer (of the chunk's BytesIO)


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + '.tmp')
    tmp.write_text(text, encoding='utf-8')
    os.replace(tmp, path)


def update_metadata(path: str | Path, values: Mapping[str, object]) -> None:
    """Add ``custom_data`` entries to a closed bag's ``metadata.yaml`` (e.g. ``wall_time_s``).

    The harness knows the wall time only after the recorder has closed the bag. Values
    are stored as strings (non-strings as JSON). The MCAP file's own copy of the
    metadata is left as written; rosbag2 tools read ``metadata.yaml``.
    """
    meta_path = Path(path) / 'metadata.yaml'
    doc = yaml.safe_load(meta_path.read_text(encoding='utf-8'))
    info = doc['rosbag2_bagfile_information']
    custom = dict(info.get('custom_data') or {})
    for key, value in values.items():
        custom[str(key)] = value if isinstance(value, str) else json.dumps(value)
    info['custom_data'] = custom
    _atomic_write(meta_path, yaml.safe_dump(doc, default_flow_style=False, sort_keys=False))


# --- reading ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class RawMessage:
    """One stored message: topic, type, stamp (ns) and CDR bytes."""

    topic: str
    msgtype: str
    stamp_ns: int
    data: bytes


@dataclass
class BagInfo:
    """What a bag holds: per-topic type and count, ``custom_data``, completeness."""

    path: Path
    topics: dict[str, str] = field(default_factory=dict)
    counts: dict[str, int] = field(default_factory=dict)
    custom_data: dict[str, str] = field(default_factory=dict)
    complete: bool = True  # False: no metadata.yaml (killed writer), read by streaming
    storage: str = 'mcap'


def _mcap_file(path: Path) -> Path:
    files = sorted(path.glob('*.mcap'))
    if not files:
        raise FileNotFoundError(f'{path}: no metadata.yaml and no .mcap file: not a bag')
    return files[0]


def _iter_stream(path: Path) -> Iterator[RawMessage]:
    """Stream an MCAP file without its summary, up to the last complete record."""
    from mcap.exceptions import McapError
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader

    channels: dict[int, tuple[str, str]] = {}
    schemas: dict[int, str] = {}
    with open(_mcap_file(path), 'rb') as stream:
        records = StreamReader(stream, record_size_limit=1 << 30).records
        while True:
            try:
                record = next(records)
            except StopIteration:
                return
            except (McapError, EOFError, struct.error, ValueError, MemoryError):
                return  # truncated tail: everything before it has been yielded
            if isinstance(record, Schema):
                schemas[record.id] = record.name
            elif isinstance(record, Channel):
                channels[record.id] = (record.topic, schemas.get(record.schema_id, ''))
            elif isinstance(record, Message) and record.channel_id in channels:
                topic, msgtype = channels[record.channel_id]
                yield RawMessage(topic, msgtype, int(record.log_time), bytes(record.data))


def bag_info(path: str | Path) -> BagInfo:
    """Return :class:`BagInfo` of a bag (complete, or left by a killed writer)."""
    path = Path(path)
    if (path / 'metadata.yaml').is_file():
        doc = yaml.safe_load((path / 'metadata.yaml').read_text(encoding='utf-8'))
        meta = doc.get('rosbag2_bagfile_information', {})
        info = BagInfo(path, storage=str(meta.get('storage_identifier', '')))
        info.custom_data = {str(k): str(v) for k, v in (meta.get('custom_data') or {}).items()}
        with Reader(path) as reader:
            for conn in reader.connections:
                info.topics[conn.topic] = conn.msgtype
                info.counts[conn.topic] = info.counts.get(conn.topic, 0) + conn.msgcount
        return info
    info = BagInfo(path, complete=False)
    for msg in _iter_stream(path):
        info.topics.setdefault(msg.topic, msg.msgtype)
        info.counts[msg.topic] = info.counts.get(msg.topic, 0) + 1
    sidecar = path / SIDECAR
    if sidecar.is_file():
        doc = yaml.safe_load(sidecar.read_text(encoding='utf-8')) or {}
        info.custom_data = {str(k): str(v) for k, v in (doc.get('custom_data') or {}).items()}
    return info


def iter_raw(path: str | Path, topics: set[str] | None = None) -> Iterator[RawMessage]:
    """Yield the stored messages (in storage order) of a bag, optionally only ``topics``.

    A complete bag is read with rosbags' reader; a bag without ``metadata.yaml`` (killed
    writer) with the ``mcap`` stream reader, up to its last complete chunk.
    """
    path = Path(path)
    if (path / 'metadata.yaml').is_file():
        with Reader(path) as reader:
            conns = [c for c in reader.connections if topics is None or c.topic in topics]
            for conn, stamp, data in reader.messages(connections=conns):
                yield RawMessage(conn.topic, conn.msgtype, int(stamp), bytes(data))
        return
    for msg in _iter_stream(path):
        if topics is None or msg.topic in topics:
            yield msg


def recover_bag(src: str | Path, dst: str | Path) -> BagInfo:
    """Re-write a bag left by a killed writer (no summary, no ``metadata.yaml``) as a complete one.

    Returns the :class:`BagInfo` of the new bag at ``dst`` (must not exist). The sidecar's
    ``custom_data`` is carried over, with ``recovered_from`` added.
    """
    src = Path(src)
    old = bag_info(src)
    with BagWriter(dst, {**old.custom_data, 'recovered_from': str(src)}) as out:
        for msg in iter_raw(src):
            out.write_raw(msg.topic, msg.msgtype, msg.stamp_ns, msg.data)
    return bag_info(dst)


def repair_bag(path: str | Path) -> str:
    """Complete, in place, a bag whose writer was killed; return what was done.

    A SIGKILLed recorder leaves an MCAP file without summary and footer and no
    ``metadata.yaml``; rosbags (and ``ros2 bag``) refuse it. ``ros2 bag reindex`` only writes
    ``metadata.yaml``, which is not enough here: rosbags' MCAP reader needs the file's
    footer. This re-writes every message up to the last complete record (same order,
    stamps and bytes) into a complete MCAP under the original file name, writes
    ``metadata.yaml`` (counts, topics, ``custom_data`` from the sidecar plus
    ``repaired_from_truncated``), removes the sidecar, and keeps the original file as
    ``<name>.mcap.truncated``. A complete bag is left untouched.

    Raises
    ------
    FileNotFoundError
        ``path`` holds neither ``metadata.yaml`` nor an ``.mcap`` file.
    ValueError
        ``path`` has a ``metadata.yaml`` that rosbags cannot open.
    """
    import shutil

    from rosbags.rosbag2 import ReaderError

    path = Path(path)
    if (path / 'metadata.yaml').is_file():
        try:
            with Reader(path):
                pass
        except ReaderError as exc:
            raise ValueError(f'has a metadata.yaml but rosbags cannot open it: {exc}') from exc
        return f'{path}: complete (metadata.yaml present, rosbags opens it): nothing to do'
    mcap_path = _mcap_file(path)
    work = path / '.uvms_repair'
    if work.exists():
        shutil.rmtree(work)
    work.mkdir()
    tmp = work / path.name
    old = bag_info(path)
    with BagWriter(tmp, {**old.custom_data, 'repaired_from_truncated': mcap_path.name}) as out:
        for msg in iter_raw(path):
            out.write_raw(msg.topic, msg.msgtype, msg.stamp_ns, msg.data)
        counts = dict(out.counts)
    kept = mcap_path.with_name(mcap_path.name + '.truncated')
    os.replace(mcap_path, kept)
    os.replace(tmp / f'{tmp.name}.mcap', mcap_path)
    doc = yaml.safe_load((tmp / 'metadata.yaml').read_text(encoding='utf-8'))
    info = doc['rosbag2_bagfile_information']
    info['relative_file_paths'] = [mcap_path.name]
    for entry in info.get('files') or []:
        entry['path'] = mcap_path.name
    _atomic_write(path / 'metadata.yaml',
                  yaml.safe_dump(doc, default_flow_style=False, sort_keys=False))
    (path / SIDECAR).unlink(missing_ok=True)
    shutil.rmtree(work)
    return (f'{path}: repaired: {sum(counts.values())} messages on {len(counts)} topics (up '
            f'to the last complete record) in {mcap_path.name}, metadata.yaml written; the '
            f'truncated original is kept as {kept.name}')
