"""The run bags' writer: a rosbag2 (MCAP storage) bag, flushed chunk by chunk.

:class:`BagWriter` (raw CDR bytes, or rclpy messages), its :class:`FrameWriter` (the
in-process twin: one frame of fixed topics a control period, or blocks of frames) and
:func:`update_metadata` of a closed bag. The records go into rosbags' MCAP storage
directly (:mod:`uvms_bringup.bag_mcap`) where rosbags allows it, through rosbags'
``Writer.write`` otherwise; the layout is described in :mod:`uvms_bringup.bag`.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
import json
import os
from pathlib import Path
import time
from typing import Any

from rosbags.interfaces import Qos
from rosbags.rosbag2 import StoragePlugin, Writer
import yaml

from uvms_bringup.bag_mcap import (
    close_chunk,
    MCAP_MESSAGE,
    NO_START,
    put_chunk,
    RECORD_HEAD,
    STAMPS,
)
from uvms_bringup.bag_messages import (
    contract_qos,
    empty_float64_arrays,
    header_stamp_ns,
    msgtype_of,
    typestore,
)

SIDECAR = 'uvms_metadata.yaml'
#: Custom-data keys the project writes (values are strings in rosbag2's ``custom_data``).
METADATA_KEYS = ('scenario', 'method', 'seed', 'git_revision', 'wall_time_s', 'sim_time_s',
                 'events')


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
        pack = MCAP_MESSAGE.pack
        chunk = storage.chunk
        bio = chunk.bio
        pos = bio.tell()
        parts: list[bytes | memoryview] = []
        lo, hi = NO_START, -1  # stamp range of the records in ``parts``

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
                lo, hi = NO_START, -1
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
            pos += MCAP_MESSAGE.size + size
            stats[cid] += 1
            wcounts[cid] += 1
            counts[topic] += 1
            if pos > 2**20:  # rosbags' McapWriter.write closes the chunk here
                settle()
                lo, hi = NO_START, -1
                close_chunk(storage)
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
        bio.write(MCAP_MESSAGE.pack(0x05, 22 + len(data), cid, 0, stamp_ns, stamp_ns))
        bio.write(data)
        if bio.tell() > 2**20:
            close_chunk(storage)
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
            stamp_ns = header_stamp_ns(msg)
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
                close_chunk(storage)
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
        self._parts[0::3] = [RECORD_HEAD.pack(0x05, 22 + n, conn.id, 0)
                             for conn, n in zip(self._conns, sizes, strict=True)]
        offsets, pos = [], 0
        for n in sizes:
            offsets.append(pos)
            pos += MCAP_MESSAGE.size + n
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
        parts[1::3] = [STAMPS.pack(stamp_ns, stamp_ns)] * len(sizes)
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
            close_chunk(storage)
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
            close_chunk(storage)
        block = self._block_records(stamps, rows)
        self._put_block_chunks(storage, block, stamps)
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

    def _block_records(self, stamps: Any, rows: Sequence[Any]) -> Any:
        """Lay out the MCAP records of ``len(stamps)`` frames: ``(n, frame bytes)`` uint8.

        The buffer is kept from block to block (the file write copies it out): its
        constant record heads are written once, the stamps and payloads each time.
        """
        import numpy as np

        n, frame = len(stamps), self._length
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
        return block

    def _put_block_chunks(self, storage: Any, block: Any, stamps: Any) -> None:
        """Write ``block`` as equal MCAP chunks of at most about 1 MiB, each with its index."""
        import numpy as np

        n, frame = len(stamps), self._length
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
            put_chunk(storage, memoryview(block[a:b].reshape(-1)), int(stamps[a:b].min()),
                      int(stamps[a:b].max()), index)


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
