"""recorder_node as a process: what the QoS guarantees is kept, losses are counted; signals; kill.

What a test may demand depends on the publisher's QoS, never on the machine's load:

- reliable with a history as deep as the burst (and the recorder's deep reader history):
  every message, whatever the load;
- the contract's stream profile (reliable, keep last 10) at 2 kHz: a publisher whose
  history overflows before the reader acknowledges drops the oldest samples, so how many
  arrive depends on the load (once 2884 of 3000 on a loaded machine). The test demands
  that what arrived is intact and in order, and that every loss is counted: the grid gaps
  in the bag's loss check and the publisher's count against the recorded one.
"""

from __future__ import annotations

import json
import math
import os
import signal
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rosbags.rosbag2 import Reader
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory
import uvms_testing as ut
from visualization_msgs.msg import Marker, MarkerArray

from uvms_bringup import bag as bagmod
from uvms_bringup import report
from uvms_bringup.rundata import load_run
from uvms_msgs_py import convert, names, qos
from uvms_msgs_py.paths import package_config_path

N = 3000  # messages published back to back
ACT = names.actuator_names(3)
pytestmark = [pytest.mark.slow, pytest.mark.timeout(300)]


def start_recorder(processes, out, extra=()):
    exe = str(ut.ros2_run_resolve('uvms_bringup', 'recorder_node'))
    args = [exe, '--ros-args', '--params-file',
            str(package_config_path('uvms_bringup', 'recorder.yaml')),
            '-p', f'output_dir:={out}', '-p', 'use_sim_time:=false',
            '-p', 'flush_period_s:=0.1', '-p', 'control_period_s:=0.001',
            '-p', 'metadata.scenario:=unit_test',
            '-p', 'metadata.method:=cmp', '-p', 'metadata.seed:=42', *extra]
    return processes.start(args)


def recorder_values(diag: list) -> dict[str, str]:
    for arr in reversed(diag):
        for st in arr.status:
            if st.name == '/recorder_node':
                return {kv.key: kv.value for kv in st.values}
    return {}


# Publisher side: QOS_STREAM keeps 10 samples; a burst faster than the middleware delivers
# overwrites samples in the *publisher's* history before they reach any reader, so the
# full-speed burst uses a deep publisher history (what the recorder can be held to), and
# the contract's own profile is driven at 2 kHz (above any control rate of the project).
DEEP = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=N,
                  reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)


WARM = convert.actuators_to_msg(ACT, np.full(11, -1.0), convert.time_to_msg(0.0))


def subscribed_and_warm(processes, diag, applied, pubs, markers=None) -> None:
    """Wait until the recorder reads ``pubs`` and has recorded a warm-up on ``applied``.

    The publisher sees the match before the recorder's reader does (volatile: samples in
    between are not delivered, TOOLCHAIN.md): warm up with stamp-0 samples until one is
    recorded, as a harness waits for matched endpoints on both sides. ``markers``, when
    given, is warmed up the same way (one sample published once the publisher saw the
    match was lost once under load in CI).
    """
    for p in pubs:
        ut.wait_for(lambda p=p: p.get_subscription_count() >= 1, what='recorder subscribed',
                    on_timeout=processes.report)
    keys = [f'recorded.{names.ACTUATORS_APPLIED_TOPIC}']
    if markers is not None:
        keys.append(f'recorded.{names.VISUALIZATION_MARKERS_TOPIC}')

    def warmed():
        applied.publish(WARM)
        if markers is not None:
            markers.publish(MarkerArray(markers=[Marker(ns='hull')]))
        values = recorder_values(diag)
        return all(int(values.get(k, '0')) > 0 for k in keys)

    ut.wait_for(warmed, timeout_s=30, poll_s=0.1, what='first sample recorded')


def record_burst(processes, probe, out, pub_qos=DEEP, rate_hz=None):
    """Start the recorder, publish N actuator messages quickly; wait until recorded."""
    node = probe.node
    # Latched plan published before the recorder exists: transient local must deliver it.
    plan_pub = node.create_publisher(JointTrajectory, names.REFERENCE_TRAJECTORY_TOPIC,
                                     qos.QOS_LATCHED)
    q = np.zeros((3, 9))
    plan_pub.publish(convert.trajectory_to_msg(names.coordinate_names(3), [0.0, 1.0, 2.0],
                                               q, q, q, convert.time_to_msg(0.5)))
    pub = node.create_publisher(JointState, names.ACTUATORS_APPLIED_TOPIC, pub_qos)
    diag_pub = node.create_publisher(DiagnosticArray, names.DIAGNOSTICS_TOPIC,
                                     qos.QOS_DIAGNOSTICS)
    marker_pub = node.create_publisher(MarkerArray, names.VISUALIZATION_MARKERS_TOPIC,
                                       qos.QOS_STREAM)
    diag = probe.collect(DiagnosticArray, names.DIAGNOSTICS_TOPIC, qos.QOS_DIAGNOSTICS)
    rec = start_recorder(processes, out)
    subscribed_and_warm(processes, diag, pub, (pub, diag_pub, marker_pub), marker_pub)
    key = f'recorded.{names.ACTUATORS_APPLIED_TOPIC}'
    msgs = [convert.actuators_to_msg(ACT, np.full(11, float(k)), convert.time_to_msg(k * 1e-3))
            for k in range(1, N + 1)]
    t0 = time.monotonic()
    for k, m in enumerate(msgs):
        if rate_hz is not None:
            while time.monotonic() < t0 + k / rate_hz:
                pass  # pace without sleeping (sleep granularity is coarser than 0.5 ms)
        pub.publish(m)

    def burst_recorded():  # recorded minus the warm-ups (stamp 0: 1 + the grid's repeats)
        values = recorder_values(diag)
        return (int(values.get(key, '0')) - 1
                - int(values.get(f'repeats.{names.ACTUATORS_APPLIED_TOPIC}', '0')))

    if pub_qos is DEEP:  # guaranteed: wait for all of them
        ut.wait_for(lambda: burst_recorded() >= N, timeout_s=120,
                    what=f'{N} messages recorded', on_timeout=lambda: str(recorder_values(diag)))
    else:  # not guaranteed: wait until the count settles (or is complete)
        seen: list[int] = []

        def settled():
            seen.append(burst_recorded())
            return seen[-1] >= N or (len(seen) > 6 and seen[-1] == seen[-7] > 0)

        ut.wait_for(settled, timeout_s=120, poll_s=0.5, what='recorded count settled',
                    on_timeout=lambda: str(recorder_values(diag)))
    # The publisher's own count on /diagnostics, as the simulator reports it.
    status = DiagnosticStatus(name='/sim_node', values=[
        KeyValue(key=f'published.{names.ACTUATORS_APPLIED_TOPIC}', value=str(N))])
    pkey = f'published.{names.ACTUATORS_APPLIED_TOPIC}'

    def published_seen():
        diag_pub.publish(DiagnosticArray(status=[status]))
        return recorder_values(diag).get(pkey) == str(N)

    ut.wait_for(published_seen, timeout_s=30, poll_s=0.3, what='published count seen')
    # The only grid stream has its publisher's count now: none left to the grid check alone.
    assert recorder_values(diag)['no_published_count'] == '-'
    return rec


def check_bag(out, complete=True):
    """Check the bag; return the number of warm-up samples and the burst's recorded steps."""
    with Reader(out) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections if c.msgcount}
        conns = [c for c in reader.connections if c.topic == names.ACTUATORS_APPLIED_TOPIC]
        rows = [(s, deserialize_message(bytes(d), JointState).effort[0])
                for _, s, d in reader.messages(conns)]
    assert counts[names.REFERENCE_TRAJECTORY_TOPIC] == 1
    assert counts[names.VISUALIZATION_MARKERS_TOPIC] >= 1  # the warm-up's, recorded
    n_warm = sum(1 for s, _ in rows if s == 0)
    assert n_warm >= 1 and rows[:n_warm] == [(0, -1.0)] * n_warm  # warm-ups first, t = 0
    burst = rows[n_warm:]
    steps = [s // 10**6 for s, _ in burst]
    # every recorded message intact: its header stamp (ms) is its payload, in order
    assert all(s == k * 10**6 and e == float(k) for (s, e), k in zip(burst, steps, strict=True))
    assert steps == sorted(set(steps)) and set(steps) <= set(range(1, N + 1))
    if complete:
        assert steps == list(range(1, N + 1))  # none lost
    return n_warm, steps


@pytest.mark.parametrize(('sig', 'pub_qos', 'rate_hz'), [
    (signal.SIGINT, DEEP, None), (signal.SIGTERM, qos.QOS_STREAM, 2000.0)],
    ids=['sigint-burst', 'sigterm-contract-qos-2kHz'])
def test_records_what_the_qos_guarantees_and_stops_cleanly(processes, probe, tmp_path, sig,
                                                          pub_qos, rate_hz):
    out = tmp_path / 'bag'
    rec = record_burst(processes, probe, out, pub_qos, rate_hz)
    os.killpg(rec.proc.pid, sig)
    assert rec.proc.wait(30) == 0, rec.output()
    assert 'Traceback' not in rec.output(), rec.output()
    n_warm, steps = check_bag(out, complete=pub_qos is DEEP)
    info = bagmod.bag_info(out)
    assert info.complete
    md = info.custom_data
    assert (md['scenario'], md['method'], md['seed']) == ('unit_test', 'cmp', '42')
    assert md['git_revision'] and 'header.stamp' in md['stamps']
    check = json.loads(md['recorder.loss_check'])[names.ACTUATORS_APPLIED_TOPIC]
    # Every loss is counted: a missing step before the last recorded one is a grid gap,
    # and the publisher's count (the probe reported N after the warm-up) minus the
    # recorded burst is every missing step, trailing ones included.
    missing_inside = steps[-1] - len(steps)
    assert check == {'recorded': len(steps) + n_warm, 'published': N,
                     'grid_gaps': missing_inside, 'repeats': n_warm - 1}
    assert check['published'] - (check['recorded'] - n_warm) == N - len(steps)
    # The mcap reference reader reads the recorder's bag too.
    from mcap.reader import make_reader

    with open(next(out.glob('*.mcap')), 'rb') as f:
        summary = make_reader(f).get_summary()
    assert summary.statistics.message_count == sum(info.counts.values())


def test_killed_recorder_leaves_a_readable_bag(processes, probe, tmp_path):
    out = tmp_path / 'bag'
    rec = record_burst(processes, probe, out)

    def streamed():  # the recorder's flush timer puts the last chunk on disk
        return sum(1 for m in bagmod.iter_raw(out)
                   if m.topic == names.ACTUATORS_APPLIED_TOPIC and m.stamp_ns > 0)

    ut.wait_for(lambda: streamed() == N, timeout_s=60, what='chunks flushed')
    n_warm = sum(1 for m in bagmod.iter_raw(out)
                 if m.topic == names.ACTUATORS_APPLIED_TOPIC and m.stamp_ns == 0)
    os.killpg(rec.proc.pid, signal.SIGKILL)
    rec.proc.wait(10)
    assert not (out / 'metadata.yaml').exists()
    assert bagmod.bag_info(out).custom_data['scenario'] == 'unit_test'
    run = load_run(out)  # the analysis API reads the killed bag as it is
    assert not run.info.complete and run.metadata['method'] == 'cmp'
    assert len(run.applied) == N + 1 and run.applied.repeats == n_warm - 1  # warm-ups: t = 0
    np.testing.assert_array_equal(run.applied.effort[1:, 0], np.arange(1, N + 1))
    assert run.plan is not None and run.plan.start_time == 0.5
    fixed = tmp_path / 'fixed'
    bagmod.recover_bag(out, fixed)
    assert check_bag(fixed)[0] == n_warm
    raws = [m for m in bagmod.iter_raw(fixed) if m.topic == names.ACTUATORS_APPLIED_TOPIC]
    assert deserialize_message(raws[-1].data, JointState).effort[0] == N


def test_existing_output_dir_refused(processes, tmp_path):
    out = tmp_path / 'exists'
    out.mkdir()
    rec = start_recorder(processes, out)
    rc = rec.proc.wait(30)
    assert rc != 0
    assert 'output_dir' in rec.output() and 'Traceback' not in rec.output(), rec.output()


def test_bad_messages_are_recorded_as_they_came_and_flagged(processes, probe, tmp_path):
    """Case 5 on the recorder (issue 14): it records bad input as it came, flags what it can.

    NaN values, a zero quaternion, wrong lengths, a stamp 1e7 s in the future and a flood
    of 10 copies in one period, between on-time messages: every one is recorded intact
    (reliable, deep publishers), the future stamp is an outlier of the live loss check
    (a WARN saying so, no grid gaps), the recorder stops cleanly, and the report's reader
    skips and counts what the contract's decoder refuses.
    """
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Odometry

    out = tmp_path / 'bag'
    node = probe.node
    applied = node.create_publisher(JointState, names.ACTUATORS_APPLIED_TOPIC, DEEP)
    odo = node.create_publisher(Odometry, names.GROUND_TRUTH_ODOMETRY_TOPIC, DEEP)
    ee = node.create_publisher(PoseStamped, names.GROUND_TRUTH_END_EFFECTOR_TOPIC, DEEP)
    diag = probe.collect(DiagnosticArray, names.DIAGNOSTICS_TOPIC, qos.QOS_DIAGNOSTICS)
    rec = start_recorder(processes, out)
    subscribed_and_warm(processes, diag, applied, (applied, odo, ee))
    key = f'recorded.{names.ACTUATORS_APPLIED_TOPIC}'
    n_warm = int(recorder_values(diag)[key])
    K = 200
    sent: dict[str, list] = {names.ACTUATORS_APPLIED_TOPIC: [], names.GROUND_TRUTH_ODOMETRY_TOPIC:
                             [], names.GROUND_TRUTH_END_EFFECTOR_TOPIC: []}

    def send(pub, topic, msg):
        pub.publish(msg)
        sent[topic].append(msg)

    for k in range(1, K + 1):
        st = convert.time_to_msg(k * 1e-3)
        send(applied, names.ACTUATORS_APPLIED_TOPIC,
             convert.actuators_to_msg(ACT, np.full(11, float(k)), st))
        eta = np.array([0.1 * k, 0, 0, 0, 0, 0])
        send(odo, names.GROUND_TRUTH_ODOMETRY_TOPIC, convert.odometry_to_msg(eta, eta, st))
        pose = convert.ee_pose_to_msg(np.array([1.0, 0.0, float(k)]), np.eye(3), st)
        for _ in range(10 if k == 150 else 1):  # a flood: ten copies in one period
            send(ee, names.GROUND_TRUTH_END_EFFECTOR_TOPIC, pose)
        if k == 100:
            future = convert.actuators_to_msg(ACT, np.zeros(11), convert.time_to_msg(1e7))
            short = JointState(name=ACT, position=[math.nan], velocity=[math.nan],
                               effort=[1.0])
            short.header.stamp = st
            send(applied, names.ACTUATORS_APPLIED_TOPIC, future)
            send(applied, names.ACTUATORS_APPLIED_TOPIC, short)
            zero_q = convert.odometry_to_msg(eta, eta, st)
            zero_q.pose.pose.orientation.w = 0.0
            nan_pose = convert.ee_pose_to_msg(np.array([math.nan, 0.0, 0.0]), np.eye(3), st)
            send(odo, names.GROUND_TRUTH_ODOMETRY_TOPIC, zero_q)
            send(ee, names.GROUND_TRUTH_END_EFFECTOR_TOPIC, nan_pose)

    def all_recorded():
        v = recorder_values(diag)
        return all(int(v.get(f'recorded.{t}', '0')) >= len(m) + (n_warm if t == names.
                   ACTUATORS_APPLIED_TOPIC else 0) for t, m in sent.items())

    from rosgraph_msgs.msg import Clock

    clock = node.create_publisher(Clock, names.CLOCK_TOPIC, qos.QOS_CLOCK)
    ut.wait_for(lambda: clock.get_subscription_count() >= 1, what='recorder on /clock')
    end = Clock(clock=convert.time_to_msg(K * 1e-3))  # the run's clock, as the simulator's

    def clock_recorded():
        clock.publish(end)
        return int(recorder_values(diag).get(f'recorded.{names.CLOCK_TOPIC}', '0')) > 0

    ut.wait_for(clock_recorded, timeout_s=30, poll_s=0.2, what='/clock recorded')
    ut.wait_for(all_recorded, timeout_s=120, what='every message recorded',
                on_timeout=lambda: str(recorder_values(diag)))

    def flagged():
        v = recorder_values(diag)
        return v.get(f'outliers.{names.ACTUATORS_APPLIED_TOPIC}') == '1'

    ut.wait_for(flagged, timeout_s=30, what='future stamp flagged',
                on_timeout=lambda: str(recorder_values(diag)))
    v = recorder_values(diag)
    assert v[f'grid_gaps.{names.ACTUATORS_APPLIED_TOPIC}'] == '0', v
    status = next(st for arr in reversed(diag) for st in arr.status
                  if st.name == '/recorder_node')
    assert 'stamps out of sequence' in status.message, status.message
    os.killpg(rec.proc.pid, signal.SIGINT)
    assert rec.proc.wait(30) == 0, rec.output()
    assert 'Traceback' not in rec.output(), rec.output()

    # Every message as it was sent, in canonical CDR (rclpy leaves padding bytes
    # uninitialized; NaN compares unequal as a value, equal as bytes).
    from rclpy.serialization import serialize_message
    from rosbags.typesys import get_typestore, Stores

    store = get_typestore(Stores.ROS2_JAZZY)
    with Reader(out) as reader:

        def canonical(data: bytes, msgtype: str) -> bytes:
            return bytes(store.serialize_cdr(store.deserialize_cdr(data, msgtype), msgtype))

        for topic, msgs in sent.items():
            (conn,) = [c for c in reader.connections if c.topic == topic]
            got = [canonical(bytes(d), conn.msgtype) for _, _, d in reader.messages([conn])]
            want = [canonical(serialize_message(m), conn.msgtype) for m in msgs]
            zero = canonical(serialize_message(WARM), conn.msgtype) \
                if topic == names.ACTUATORS_APPLIED_TOPIC else None
            assert sorted(g for g in got if g != zero) == sorted(want), topic
    run = load_run(out)
    assert run.malformed.counts == {names.ACTUATORS_APPLIED_TOPIC: 1,
                                    names.GROUND_TRUTH_ODOMETRY_TOPIC: 1}
    assert run.applied.t.max() == 1e7  # recorded, and an outlier of the report's check too
    check = report.message_check(run)[names.ACTUATORS_APPLIED_TOPIC]
    assert (check['grid_gaps'], check['outliers']) == (0, 1), check


def test_clock_reliable_records_every_tick_of_a_reliable_clock(processes, probe, tmp_path):
    """``clock_reliable``: against sim_node's reliable, deep ``/clock`` writer
    (``QOS_CLOCK_WRITER``) every tick of a back-to-back burst within the writer's history
    is recorded (what reliable keep-last QoS guarantees, whatever the load: a longer burst
    may overwrite unacknowledged ticks, 414 of 3000 here once); a best-effort ``/clock``
    writer does not match."""
    from rosgraph_msgs.msg import Clock

    out = tmp_path / 'bag'
    diag = probe.collect(DiagnosticArray, names.DIAGNOSTICS_TOPIC, qos.QOS_DIAGNOSTICS)
    rec = start_recorder(processes, out, ('-p', 'clock_reliable:=true'))
    clock = probe.node.create_publisher(Clock, names.CLOCK_TOPIC, qos.QOS_CLOCK_WRITER)
    ut.wait_for(lambda: clock.get_subscription_count() >= 1, what='recorder on /clock',
                on_timeout=processes.report)
    key = f'recorded.{names.CLOCK_TOPIC}'

    def warmed():  # stamp-0 ticks until one is recorded (the reader's side of the match)
        clock.publish(Clock(clock=convert.time_to_msg(0.0)))
        return int(recorder_values(diag).get(key, '0')) > 0

    ut.wait_for(warmed, timeout_s=30, poll_s=0.1, what='first tick recorded')
    best_effort = probe.node.create_publisher(Clock, names.CLOCK_TOPIC, qos.QOS_CLOCK)
    warm = int(recorder_values(diag).get(key, '0'))
    burst = qos.QOS_CLOCK_WRITER.depth // 2  # room for the warm-up ticks still held
    assert warm < burst
    for k in range(1, burst + 1):
        clock.publish(Clock(clock=convert.time_to_msg(k * 1e-3)))
    ut.wait_for(lambda: int(recorder_values(diag).get(key, '0')) >= burst + 1, timeout_s=120,
                what=f'{burst} ticks recorded', on_timeout=lambda: str(recorder_values(diag)))
    # The recorder's own /clock reader is reliable, so a best-effort writer cannot match it
    # (asked of the graph by node name: a count on the best-effort writer also counted a
    # stale participant of an earlier test in the same domain on a loaded host).
    readers = [i for i in probe.node.get_subscriptions_info_by_topic(names.CLOCK_TOPIC)
               if i.node_name == names.RECORDER_NODE]
    assert readers and all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE
                           for i in readers), readers
    assert best_effort.get_subscription_count() <= len(
        probe.node.get_subscriptions_info_by_topic(names.CLOCK_TOPIC)) - len(readers)
    os.killpg(rec.proc.pid, signal.SIGINT)
    assert rec.proc.wait(30) == 0, rec.output()
    with Reader(out) as reader:
        conns = [c for c in reader.connections if c.topic == names.CLOCK_TOPIC]
        stamps = [s for _, s, _ in reader.messages(conns)]
    ticks = [s for s in stamps if s > 0]
    assert ticks == [k * 10**6 for k in range(1, burst + 1)]  # every tick, in order, once
