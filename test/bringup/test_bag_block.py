"""``FrameWriter.write_block`` (the twin's bag): the messages of frame-by-frame writes.

The block path lays N frames out with numpy and writes them as whole MCAP chunks; only
the chunking may differ from :meth:`FrameWriter.write` of the same frames. Checked with
rosbags' reader and the ``mcap`` reference reader: the same messages, stamps and order
per topic, counts in ``metadata.yaml``, compressed or not, messages written before and
after a block; and a writer that is killed after a block leaves it readable.
"""

from __future__ import annotations

from collections import defaultdict
import shutil

import numpy as np
import pytest
from rosbags.rosbag2 import Reader

from uvms_bringup import bag as bagmod
from uvms_msgs_py import convert, names

TOPICS = ((names.STATE_ODOMETRY_TOPIC, 'nav_msgs/msg/Odometry'),
          (names.ACTUATORS_APPLIED_TOPIC, 'sensor_msgs/msg/JointState'),
          (names.CLOCK_TOPIC, 'rosgraph_msgs/msg/Clock'))


def blocks(rng, sizes=(700, 320, 12), n_blocks=4, rows=1000):
    """Random payload blocks (more than 1 MiB each: split into several chunks)."""
    out, k = [], 0
    for b in range(n_blocks):
        n = rows if b < n_blocks - 1 else 17  # a short last block
        stamps = (np.arange(k, k + n) * 10_000_000).astype(np.int64)
        k += n
        out.append((stamps, [rng.integers(0, 256, (n, s), dtype=np.uint8) for s in sizes]))
    return out


def per_topic_rosbags(path):
    got = defaultdict(list)
    with Reader(path) as reader:
        for conn, stamp, data in reader.messages():
            got[conn.topic].append((stamp, bytes(data)))
    return dict(got)


def per_topic_mcap(path):
    from mcap.reader import make_reader

    got = defaultdict(list)
    with open(next(path.glob('*.mcap')), 'rb') as f:
        for _schema, channel, message in make_reader(f).iter_messages(log_time_order=False):
            got[channel.topic].append((message.log_time, bytes(message.data)))
            assert message.publish_time == message.log_time
    return dict(got)


def write(path, data, compression, block: bool):
    with bagmod.BagWriter(path, {'scenario': 'x'}, compression=compression) as bag:
        bag.write(names.REFERENCE_TRAJECTORY_TOPIC, convert.trajectory_to_msg(
            names.coordinate_names(3), np.linspace(0, 1, 3), np.zeros((3, 9)),
            np.zeros((3, 9)), np.zeros((3, 9)), convert.time_to_msg(0.0)))
        frame = bag.frame(TOPICS)
        for stamps, payloads in data:
            if block:
                frame.write_block(stamps, payloads)
            else:
                for k, s in enumerate(stamps.tolist()):
                    frame.write(s, [p[k].tobytes() for p in payloads])
        bag.write(names.CLOCK_TOPIC, convert.clock_to_msg(1e3))  # after the blocks
        counts = dict(bag.counts)
    return counts


@pytest.mark.parametrize('compression', [False, True])
def test_block_bag_holds_the_frames_messages(tmp_path, compression):
    data = blocks(np.random.default_rng(4))
    counts = {name: write(tmp_path / name, data, compression, name == 'block')
              for name in ('block', 'frame')}
    assert counts['block'] == counts['frame']
    n = sum(len(s) for s, _ in data)
    assert counts['block'][names.STATE_ODOMETRY_TOPIC] == n
    assert counts['block'][names.CLOCK_TOPIC] == n + 1
    # rclpy leaves CDR padding uninitialized: the trajectory (written before) only counted
    ref = per_topic_rosbags(tmp_path / 'frame')
    assert len(ref.pop(names.REFERENCE_TRAJECTORY_TOPIC)) == 1
    for got in (per_topic_rosbags(tmp_path / 'block'), per_topic_mcap(tmp_path / 'block')):
        assert len(got.pop(names.REFERENCE_TRAJECTORY_TOPIC)) == 1
        assert got == ref
    want = [(int(s), p[k].tobytes()) for stamps, payloads in data
            for k, s in enumerate(stamps) for p in payloads[:1]]
    assert ref[names.STATE_ODOMETRY_TOPIC] == want
    info = bagmod.bag_info(tmp_path / 'block')
    assert info.complete and info.counts == counts['block']


def test_block_checks_its_input(tmp_path):
    with bagmod.BagWriter(tmp_path / 'b') as bag:
        frame = bag.frame(TOPICS)
        rows = [np.zeros((2, 8), dtype=np.uint8)] * 3
        with pytest.raises(ValueError, match='3 payload arrays expected, got 2'):
            frame.write_block(np.array([0, 1]), rows[:2])
        with pytest.raises(ValueError, match=r'/uvms/state/odometry: \(3, size\)'):
            frame.write_block(np.array([0, 1, 2]), rows)
        with pytest.raises(ValueError, match='>= 0 ns'):
            frame.write_block(np.array([-1, 0]), rows)
        frame.write_block(np.array([], dtype=np.int64), [r[:0] for r in rows])
        assert sum(bag.counts.values()) == 0


def test_killed_after_a_block_leaves_it_readable(tmp_path):
    """A copy of the open bag after a block (a SIGKILL's leftovers) holds every message."""
    data = blocks(np.random.default_rng(5), n_blocks=2, rows=40)
    writer = bagmod.BagWriter(tmp_path / 'open', {'scenario': 'killed'})
    frame = writer.frame(TOPICS)
    for stamps, payloads in data:
        frame.write_block(stamps, payloads)
    shutil.copytree(tmp_path / 'open', tmp_path / 'killed')
    writer.close()
    info = bagmod.bag_info(tmp_path / 'killed')
    assert not info.complete and info.custom_data == {'scenario': 'killed'}
    assert info.counts == dict.fromkeys((t for t, _ in TOPICS), 57)
    got = [(m.topic, m.stamp_ns, m.data) for m in bagmod.iter_raw(tmp_path / 'killed')]
    want = [(t, int(s), p[k].tobytes()) for stamps, payloads in data
            for k, s in enumerate(stamps) for (t, _), p in zip(TOPICS, payloads, strict=True)]
    assert got == want  # storage order: frame by frame, topics in order
