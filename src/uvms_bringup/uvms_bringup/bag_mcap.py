"""MCAP records written straight into rosbags 0.11.9's MCAP storage (the bag writer's fast path).

rosbags has no call to write a whole chunk, nor a cheap "close chunk": these functions
write the same bytes rosbags' own ``McapWriter`` writes (``test_bag_io.py`` compares
them), packed at once. :data:`MCAP_MESSAGE` is a Message record's header;
:func:`close_chunk` closes the pending chunk, :func:`put_chunk` writes a chunk of
ready records with its message index.
"""

from __future__ import annotations

from collections.abc import Sequence
from itertools import chain
import struct
from typing import Any

#: MCAP Message record header: opcode, record length, channel id, sequence, log and
#: publish time (ns); the record length counts the 22 bytes after it plus the data.
MCAP_MESSAGE = struct.Struct('<BQHIQQ')
RECORD_HEAD = struct.Struct('<BQHI')  # Message record: opcode, length, channel, sequence
STAMPS = struct.Struct('<QQ')  # Message record: log time, publish time (ns)
NO_START = 2**63 - 1  # rosbags' "no message yet" start time
_CHUNK_HEAD = struct.Struct('<BQQQQI')  # opcode, length, start, end, size, crc (0: none)
_INDEX_HEAD = struct.Struct('<BQHI')  # opcode, length, channel id, byte length of entries


def close_chunk(storage: Any) -> None:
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
    put_chunk(storage, chunk.bio.getbuffer(), chunk.message_start_time,
               chunk.message_end_time, index)
    storage.chunk = PendingChunk(NO_START, 0, BytesIO(), defaultdict(list))


def put_chunk(storage: Any, body: Any, start: int, end: int,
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
