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

from uvms_bringup.bag_messages import (
    cdr_stamp_ns,
    contract_qos,
    empty_float64_arrays,
    header_stamp_ns,
    message_class,
    msgtype_of,
    rosbags_qos,
    stamp_first,
    typestore,
)
from uvms_bringup.bag_reader import bag_info, BagInfo, iter_raw, open_bag, RawMessage
from uvms_bringup.bag_repair import recover_bag, repair_bag
from uvms_bringup.bag_writer import (
    BagWriter,
    FrameWriter,
    METADATA_KEYS,
    SIDECAR,
    update_metadata,
)

__all__ = ['METADATA_KEYS', 'SIDECAR', 'BagInfo', 'BagWriter', 'FrameWriter', 'RawMessage',
           'bag_info', 'cdr_stamp_ns', 'contract_qos', 'empty_float64_arrays', 'header_stamp_ns',
           'iter_raw', 'message_class', 'msgtype_of', 'open_bag', 'recover_bag', 'repair_bag',
           'rosbags_qos',
           'stamp_first', 'typestore', 'update_metadata']
