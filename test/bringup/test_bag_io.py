"""The bag writer: layout readable by rosbags and by the mcap readers, metadata, crash safety."""

from __future__ import annotations

import json
import os
from pathlib import Path
import signal
import subprocess
import sys

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
import pytest
from rclpy.serialization import deserialize_message
from rosbags.rosbag2 import Reader
from rosbags.typesys import get_typestore, Stores
from sensor_msgs.msg import JointState
from visualization_msgs.msg import Marker, MarkerArray
import yaml

from uvms_bringup import bag as bagmod
from uvms_msgs_py import convert, names

ACT = names.actuator_names(3)


def write_contract_bag(path: Path, n: int = 50) -> dict[str, int]:
    meta = {'scenario': 'unit', 'method': 'cmp', 'seed': 3, 'git_revision': 'deadbeef',
            'events': [{'at': 1.0, 'inject_fault': 'thruster_1'}]}
    with bagmod.BagWriter(path, meta) as bag:
        st0 = convert.time_to_msg(0.0)
        times = np.linspace(0.0, 1.0, 5)
        q = np.zeros((5, 9))
        bag.write(names.REFERENCE_TRAJECTORY_TOPIC,
                  convert.trajectory_to_msg(names.coordinate_names(3), times, q, q, q, st0))
        bag.write(names.REFERENCE_TASK_PATH_TOPIC, convert.path_to_msg(
            times, np.zeros((5, 3)), np.repeat(np.eye(3)[None], 5, 0), st0))
        bag.write(names.REFERENCE_EXACT_TASK_PATH_TOPIC, convert.path_to_msg(
            times, np.zeros((5, 3)), np.repeat(np.eye(3)[None], 5, 0), st0))
        bag.write(names.ACTUATORS_AVAILABILITY_TOPIC, convert.availability_to_msg(
            ACT, np.r_[0.0, np.ones(10)], st0))
        for k in range(n):
            st = convert.time_to_msg(k * 0.01)
            bag.write(names.CLOCK_TOPIC, convert.clock_to_msg(k * 0.01))
            for topic in (names.STATE_ODOMETRY_TOPIC, names.GROUND_TRUTH_ODOMETRY_TOPIC):
                bag.write(topic, convert.odometry_to_msg(np.arange(6) * 0.1, np.ones(6), st))
            for topic in (names.STATE_JOINTS_TOPIC, names.GROUND_TRUTH_JOINTS_TOPIC):
                bag.write(topic, convert.joint_state_to_msg(names.joint_names(3), np.ones(3),
                                                            np.zeros(3), st))
            for topic in (names.STATE_END_EFFECTOR_TOPIC, names.GROUND_TRUTH_END_EFFECTOR_TOPIC):
                bag.write(topic, convert.ee_pose_to_msg(np.ones(3), np.eye(3), st))
            bag.write(names.REFERENCE_SETPOINT_TOPIC, convert.setpoint_to_msg(
                names.coordinate_names(3), np.zeros(9), np.zeros(9), np.zeros(9), st))
            for topic in (names.ACTUATORS_COMMAND_TOPIC, names.ACTUATORS_APPLIED_TOPIC,
                          names.ACTUATORS_DEMAND_TOPIC):
                bag.write(topic, convert.actuators_to_msg(ACT, np.full(11, float(k)), st))
            bag.write(names.WRENCH_TOPIC, convert.wrench_to_msg(np.ones(6), st))
        diag = DiagnosticArray(status=[DiagnosticStatus(
            name='/sim_node', values=[KeyValue(key='published.x', value='1')])])
        bag.write(names.DIAGNOSTICS_TOPIC, diag)
        markers = MarkerArray(markers=[Marker(ns='hull', id=0)])
        bag.write(names.VISUALIZATION_MARKERS_TOPIC, markers, stamp_ns=123)
        return dict(bag.counts)


def test_every_contract_topic_readable_by_rosbags_and_mcap(tmp_path):
    path = tmp_path / 'bag'
    counts = write_contract_bag(path)
    assert set(counts) == {t.name for t in names.TOPICS}
    assert not (path / bagmod.SIDECAR).exists()  # removed on a clean close
    # rosbags: reader and its own CDR decoder (independent of rclpy) for every message.
    ts = get_typestore(Stores.ROS2_JAZZY)
    seen: dict[str, int] = {}
    with Reader(path) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        assert types == {t.name: t.type for t in names.TOPICS}
        for conn, stamp, data in reader.messages():
            msg = ts.deserialize_cdr(data, conn.msgtype)
            seen[conn.topic] = seen.get(conn.topic, 0) + 1
            hdr = getattr(msg, 'header', None)
            if hdr is not None:  # stored stamp = the message's header stamp
                assert stamp == hdr.stamp.sec * 10**9 + hdr.stamp.nanosec
    assert seen == counts
    # mcap: the reference Python reader with the ROS 2 decoder.
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    mseen: dict[str, int] = {}
    with open(path / 'bag.mcap', 'rb') as f:
        for _, channel, _message, decoded in make_reader(
                f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            mseen[channel.topic] = mseen.get(channel.topic, 0) + 1
            if channel.topic == names.ACTUATORS_APPLIED_TOPIC:
                assert list(decoded.name) == list(ACT)
    assert mseen == counts
    meta = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['storage_identifier'] == 'mcap'
    custom = meta['custom_data']
    assert custom['scenario'] == 'unit' and custom['seed'] == '3'
    assert json.loads(custom['events']) == [{'at': 1.0, 'inject_fault': 'thruster_1'}]
    qos = {t['topic_metadata']['name']: t['topic_metadata']['offered_qos_profiles'][0]
           for t in meta['topics_with_message_count']}
    assert qos[names.REFERENCE_TRAJECTORY_TOPIC]['durability'] == 'transient_local'
    assert qos[names.CLOCK_TOPIC]['reliability'] == 'best_effort'


def test_empty_float64_array_refused(tmp_path):
    with bagmod.BagWriter(tmp_path / 'b') as bag:
        with pytest.raises(ValueError, match=r'empty float64\[\].*velocity'):
            bag.write('/x', JointState(name=['a'], position=[1.0]))
        with pytest.raises(ValueError, match='no header stamp'):
            bag.write('/m', MarkerArray())
    assert bagmod.empty_float64_arrays(convert.trajectory_to_msg(
        ['x'], [0.0], [[0.0]], [[0.0]], [[0.0]], convert.time_to_msg(0.0))) == []


def test_cdr_stamp_matches_header():
    msg = convert.actuators_to_msg(ACT, np.zeros(11), convert.time_to_msg(12.345678901))
    from rclpy.serialization import serialize_message

    assert bagmod.cdr_stamp_ns(serialize_message(msg)) == 12_345_678_901
    assert bagmod.stamp_first('sensor_msgs/msg/JointState')
    assert bagmod.stamp_first('rosgraph_msgs/msg/Clock')
    assert not bagmod.stamp_first('visualization_msgs/msg/MarkerArray')


def test_direct_append_writes_the_bytes_of_rosbags_write(tmp_path):
    """The writer's direct MCAP append = rosbags' ``Writer.write``, byte for byte.

    Same messages (several topics, sizes, out-of-order stamps, more than one 1 MiB chunk
    so rosbags' own chunk rule is exercised) through both paths into bags of the same
    name: the .mcap files and metadata.yaml must be identical.
    """
    rng = np.random.default_rng(5)
    topics = [(names.ACTUATORS_APPLIED_TOPIC, 'sensor_msgs/msg/JointState'),
              (names.STATE_ODOMETRY_TOPIC, 'nav_msgs/msg/Odometry'),
              (names.CLOCK_TOPIC, 'rosgraph_msgs/msg/Clock')]
    msgs = []
    for k in range(6000):
        topic, msgtype = topics[k % 3]
        stamp = k * 1_000_000 + int(rng.integers(-3, 3)) * 1_000_000 + 5_000_000
        msgs.append((topic, msgtype, stamp, rng.bytes(int(rng.integers(12, 700)))))
    files = []
    for name, direct in (('direct', True), ('rosbags', False)):
        path = tmp_path / name / 'bag'
        # chunk_bytes above rosbags' 1 MiB: rosbags' chunk rule closes the chunks
        with bagmod.BagWriter(path, {'scenario': 'x'}, flush_period_s=3600.0,
                              chunk_bytes=1 << 22) as bag:
            assert (bag._append == bag._append_direct) is True  # noqa: SLF001
            if not direct:
                bag._append = bag._append_rosbags  # noqa: SLF001 - the reference path
            bag.write_many(msgs[:10])
            for m in msgs[10:]:
                bag.write_raw(*m)
        files.append(((path / 'bag.mcap').read_bytes(),
                      (path / 'metadata.yaml').read_text()))
    assert files[0][0] == files[1][0]
    assert files[0][1] == files[1][1]
    with Reader(tmp_path / 'direct' / 'bag') as reader:
        got = [(c.topic, s, bytes(d)) for c, s, d in reader.messages()]
    assert sorted(got) == sorted((t, s, d) for t, _, s, d in msgs)


@pytest.mark.parametrize(('chunk_bytes', 'compression'),
                         [(1 << 22, False), (1 << 16, False), (1 << 16, True)])
def test_frame_writer_writes_the_bytes_of_rosbags_write(tmp_path, chunk_bytes, compression):
    """``BagWriter.frame`` (the in-process loop's path) = rosbags' ``Writer.write``.

    Frames of four topics, all stamped alike, with fixed sizes that change once (the
    frame's layout is rebuilt), more than 1 MiB of them (rosbags' chunk rule inside and
    at the end of a frame), and with ``chunk_bytes`` below it (our flush closes the
    chunks; also zstd-compressed): the .mcap and metadata.yaml are those of rosbags' own
    write of the same messages one by one, and the counts are right before and after the
    close.
    """
    rng = np.random.default_rng(6)
    topics = [(names.STATE_ODOMETRY_TOPIC, 'nav_msgs/msg/Odometry'),
              (names.ACTUATORS_APPLIED_TOPIC, 'sensor_msgs/msg/JointState'),
              (names.CLOCK_TOPIC, 'rosgraph_msgs/msg/Clock'),
              (names.WRENCH_TOPIC, 'geometry_msgs/msg/WrenchStamped')]
    frames = []
    for k in range(3000):
        sizes = (700, 320, 12, 90) if k < 1500 else (701, 300, 12, 91)
        frames.append((k * 10_000_000, [rng.bytes(n) for n in sizes]))
    files = []
    for name in ('frame', 'rosbags'):
        path = tmp_path / name / 'bag'
        with bagmod.BagWriter(path, {'scenario': 'x'}, flush_period_s=3600.0,
                              chunk_bytes=chunk_bytes, compression=compression) as bag:
            frame = bag.frame(topics)
            if name == 'rosbags':
                bag._append = bag._append_rosbags  # noqa: SLF001 - the reference path
            for stamp, payloads in frames:
                frame.write(stamp, payloads)
            # the frame path ran (its counts are deferred) or, for rosbags, did not
            assert (frame._pending > 0) is (name == 'frame')  # noqa: SLF001
            assert bag.counts == dict.fromkeys((t for t, _ in topics), len(frames))
        assert bag.counts == dict.fromkeys((t for t, _ in topics), len(frames))
        files.append(((path / 'bag.mcap').read_bytes(),
                      (path / 'metadata.yaml').read_text()))
    assert len(files[0][0]) > 2 * 2**20  # random payloads: zstd cannot shrink them
    assert files[0][0] == files[1][0]
    assert files[0][1] == files[1][1]
    got = [(m.topic, m.stamp_ns, m.data) for m in bagmod.iter_raw(tmp_path / 'frame' / 'bag')]
    want = [(t, s, d) for s, payloads in frames
            for (t, _), d in zip(topics, payloads, strict=True)]
    assert sorted(got) == sorted(want)
    info = bagmod.bag_info(tmp_path / 'frame' / 'bag')
    assert info.counts == dict.fromkeys((t for t, _ in topics), len(frames))
    with pytest.raises(ValueError, match='4 payloads expected, got 3'):
        with bagmod.BagWriter(tmp_path / 'bad') as bag:
            bag.frame(topics).write(0, frames[0][1][:3])


def test_update_metadata_after_close(tmp_path):
    path = tmp_path / 'b'
    write_contract_bag(path, n=2)
    bagmod.update_metadata(path, {'wall_time_s': 1.5, 'note': 'x'})
    info = bagmod.bag_info(path)
    assert info.custom_data['wall_time_s'] == '1.5' and info.custom_data['scenario'] == 'unit'
    with Reader(path) as reader:  # still a valid rosbag2 directory
        assert reader.message_count == sum(info.counts.values())


WRITER_SCRIPT = r'''
import sys, time
import numpy as np
from uvms_bringup.bag import BagWriter
from uvms_msgs_py import convert, names
bag = BagWriter(sys.argv[1], {'scenario': 'killed'}, flush_period_s=0.05)
acts = names.actuator_names(3)
k = 0
while True:
    bag.write(names.ACTUATORS_APPLIED_TOPIC,
              convert.actuators_to_msg(acts, np.full(11, float(k)), convert.time_to_msg(k * 1e-3)))
    k += 1
    if k == 2000:
        bag.flush()
        print('FLUSHED', k, flush=True)
    if k > 2000:
        time.sleep(0.001)
'''


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_killed_writer_leaves_a_readable_bag(tmp_path):
    path = tmp_path / 'killed'
    proc = subprocess.Popen([sys.executable, '-c', WRITER_SCRIPT, str(path)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)
    try:
        line = proc.stdout.readline()
        assert line.startswith('FLUSHED 2000'), line + proc.stdout.read()
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(10)
    assert not (path / 'metadata.yaml').exists()  # killed: no summary, no metadata
    info = bagmod.bag_info(path)
    assert not info.complete
    assert info.custom_data == {'scenario': 'killed'}
    msgs = list(bagmod.iter_raw(path))
    assert len(msgs) >= 2000  # everything up to the last flushed chunk
    for k, raw in enumerate(msgs):  # in order, intact, decodable
        assert raw.stamp_ns == k * 10**6
        effort = np.array(deserialize_message(raw.data, JointState).effort)
        assert np.all(effort == k)
    fixed = bagmod.recover_bag(path, tmp_path / 'fixed')
    assert fixed.complete and fixed.counts == {names.ACTUATORS_APPLIED_TOPIC: len(msgs)}
    assert fixed.custom_data['scenario'] == 'killed'
    with Reader(tmp_path / 'fixed') as reader:
        assert reader.message_count == len(msgs)


def killed_copy(src_dir: Path, dst: Path, n: int = 300, chop: int = 7) -> int:
    """Write ``n`` messages, flush, and copy the open bag (a SIGKILL's leftovers) to ``dst``.

    ``chop`` bytes are cut off the copy's end (a record half written). Returns ``n``.
    """
    import shutil

    writer = bagmod.BagWriter(src_dir, {'scenario': 'killed', 'method': 'cmp'})
    for k in range(n):
        st = convert.time_to_msg(k * 0.01)
        writer.write(names.ACTUATORS_APPLIED_TOPIC,
                     convert.actuators_to_msg(ACT, np.full(11, float(k)), st))
        writer.write(names.CLOCK_TOPIC, convert.clock_to_msg(k * 0.01))
    writer.flush()
    writer.write(names.CLOCK_TOPIC, convert.clock_to_msg(n * 0.01))  # pending, not flushed
    shutil.copytree(src_dir, dst)
    writer.close()
    mcap = next(dst.glob('*.mcap'))
    data = mcap.read_bytes()
    mcap.write_bytes(data[:-chop] if chop else data)
    return n


def test_repair_a_truncated_bag_in_place(tmp_path, capsys):
    from rosbags.rosbag2 import ReaderError

    from uvms_bringup import cli, report
    from uvms_bringup.rundata import load_run

    bag = tmp_path / 'run'
    n = killed_copy(tmp_path / 'live' / 'run', bag)
    assert not (bag / 'metadata.yaml').exists()
    with pytest.raises(FileNotFoundError):  # what rosbags says of it before the repair
        with Reader(bag):
            pass
    m = report.compute_metrics(load_run(bag), report.load_model())
    assert m['bag_complete'] is False and 'TRUNCATED' in m['bag_note']
    assert f'uvms bag repair {bag}' in m['bag_note']

    assert cli.main(['bag', 'repair', str(bag)]) == 0
    assert 'repaired' in capsys.readouterr().out
    assert (bag / 'metadata.yaml').is_file() and not (bag / bagmod.SIDECAR).exists()
    assert (bag / 'run.mcap.truncated').is_file()  # the original is kept
    with Reader(bag) as reader:  # every rosbags tool opens it now
        counts = {c.topic: c.msgcount for c in reader.connections}
        stamps = [s for c, s, _ in reader.messages()
                  if c.topic == names.ACTUATORS_APPLIED_TOPIC]
    custom = yaml.safe_load((bag / 'metadata.yaml').read_text())[
        'rosbag2_bagfile_information']['custom_data']
    assert custom['scenario'] == 'killed' and custom['repaired_from_truncated'] == 'run.mcap'
    assert counts[names.ACTUATORS_APPLIED_TOPIC] == n  # everything up to the last flush
    assert stamps == [k * 10**7 for k in range(n)]
    info = bagmod.bag_info(bag)
    assert info.complete and info.custom_data['method'] == 'cmp'
    assert load_run(bag).info.complete
    # A metadata.yaml alone (what `ros2 bag reindex` writes) does not make rosbags open the
    # killed file: its MCAP has no footer. Hence the repair re-writes the file too.
    import shutil

    other = tmp_path / 'other' / 'run'
    killed_copy(tmp_path / 'live2' / 'run', other)
    shutil.copy(bag / 'metadata.yaml', other / 'metadata.yaml')
    with pytest.raises(ReaderError):
        with Reader(other):
            pass
    # A complete bag is left alone.
    assert 'nothing to do' in bagmod.repair_bag(bag)
    assert cli.main(['bag', 'repair', str(tmp_path / 'nope')]) == 1


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_repair_a_sigkilled_writers_bag(tmp_path):
    path = tmp_path / 'killed'
    proc = subprocess.Popen([sys.executable, '-c', WRITER_SCRIPT, str(path)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)
    try:
        line = proc.stdout.readline()
        assert line.startswith('FLUSHED 2000'), line + proc.stdout.read()
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(10)
    n = len(list(bagmod.iter_raw(path)))
    bagmod.repair_bag(path)
    with Reader(path) as reader:
        assert reader.message_count == n >= 2000
    assert bagmod.bag_info(path).custom_data['scenario'] == 'killed'
