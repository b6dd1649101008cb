"""The run bags' reader: a complete bag through rosbags, a killed writer's by streaming.

:func:`bag_info` (topics, counts, ``custom_data``, completeness) and :func:`iter_raw`
(the stored CDR messages): a bag with ``metadata.yaml`` through rosbags' reader, one
without (a SIGKILLed recorder) with the ``mcap`` package's stream reader, up to its last
complete record.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
import struct

from rosbags.rosbag2 import Reader
import yaml

from uvms_bringup.bag_writer import SIDECAR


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


def _complete_info(path: Path, reader: Reader) -> BagInfo:
    """:class:`BagInfo` of a bag with ``metadata.yaml``, its reader open."""
    doc = yaml.safe_load((path / 'metadata.yaml').read_text(encoding='utf-8'))
    meta = doc.get('rosbag2_bagfile_information', {})
    info = BagInfo(path, storage=str(meta.get('storage_identifier', '')))
    info.custom_data = {str(k): str(v) for k, v in (meta.get('custom_data') or {}).items()}
    for conn in reader.connections:
        info.topics[conn.topic] = conn.msgtype
        info.counts[conn.topic] = info.counts.get(conn.topic, 0) + conn.msgcount
    return info


def _stream_info(path: Path) -> BagInfo:
    """:class:`BagInfo` of a bag without ``metadata.yaml`` (read by streaming)."""
    info = BagInfo(path, complete=False)
    for msg in _iter_stream(path):
        info.topics.setdefault(msg.topic, msg.msgtype)
        info.counts[msg.topic] = info.counts.get(msg.topic, 0) + 1
    sidecar = path / SIDECAR
    if sidecar.is_file():
        doc = yaml.safe_load(sidecar.read_text(encoding='utf-8')) or {}
        info.custom_data = {str(k): str(v) for k, v in (doc.get('custom_data') or {}).items()}
    return info


def bag_info(path: str | Path) -> BagInfo:
    """Return :class:`BagInfo` of a bag (complete, or left by a killed writer)."""
    path = Path(path)
    if (path / 'metadata.yaml').is_file():
        with Reader(path) as reader:
            return _complete_info(path, reader)
    return _stream_info(path)


def _reader_messages(reader: Reader, topics: set[str] | None) -> Iterator[RawMessage]:
    conns = [c for c in reader.connections if topics is None or c.topic in topics]
    for conn, stamp, data in reader.messages(connections=conns):
        yield RawMessage(conn.topic, conn.msgtype, int(stamp), bytes(data))


@contextmanager
def open_bag(path: str | Path, topics: set[str] | None = None
             ) -> Iterator[tuple[BagInfo, Iterator[RawMessage]]]:
    """Open a bag once for :func:`bag_info` and :func:`iter_raw` alike.

    ``with open_bag(path) as (info, messages)``: a complete bag's reader is opened once
    (its ``metadata.yaml`` and MCAP summary read once), not once for each.
    """
    path = Path(path)
    if (path / 'metadata.yaml').is_file():
        with Reader(path) as reader:
            yield _complete_info(path, reader), _reader_messages(reader, topics)
        return
    yield _stream_info(path), iter_raw(path, topics)


def iter_raw(path: str | Path, topics: set[str] | None = None) -> Iterator[RawMessage]:
    """Yield the stored messages (in storage order) of a bag, optionally only ``topics``.

    A complete bag is read with rosbags' reader; a bag without ``metadata.yaml`` (killed
    writer) with the ``mcap`` stream reader, up to its last complete chunk.
    """
    path = Path(path)
    if (path / 'metadata.yaml').is_file():
        with Reader(path) as reader:
            yield from _reader_messages(reader, topics)
        return
    for msg in _iter_stream(path):
        if topics is None or msg.topic in topics:
            yield msg
