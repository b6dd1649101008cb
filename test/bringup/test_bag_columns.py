"""The columnar read of a bag's fixed-layout streams = the per-message path, bit for bit.

Oracle: each message deserialized by rclpy and converted by :mod:`uvms_msgs_py.convert`
(the path ``load_run`` takes for every message the fast decoders leave out, and took for
all of them before). The messages are serialized by rclpy, whose padding bytes are
uninitialized, so the layout comparison's tolerance of padding is exercised too.
"""

from __future__ import annotations

import math

from geometry_msgs.msg import PoseStamped, WrenchStamped
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
import synthbag
from trajectory_msgs.msg import JointTrajectory

from uvms_bringup import bag_columns
from uvms_bringup.bag_columns import Stream
from uvms_bringup.rundata import load_run
from uvms_msgs_py import cdr, convert, names

RNG = np.random.default_rng(5)
TOL = convert.QUATERNION_NORM_TOLERANCE
JOINTS = names.joint_names(3)


def stream_of(msgs: list, cls: type, topic: str = '/x') -> Stream:
    s = Stream(topic, 'x/msg/X', cls)
    for k, m in enumerate(msgs):
        s.append(1_000_000 * k, serialize_message(m), cls)
    return s


def bits(*arrays) -> bytes:
    return b''.join(np.asarray(a, dtype=np.float64).tobytes() for a in arrays)


def per_message(stream: Stream, decode) -> dict[int, bytes | None]:
    """Oracle: index -> the converted values' bytes (None: refused)."""
    out: dict[int, bytes | None] = {}
    for k in range(len(stream)):
        msg = deserialize_message(stream.data[k], stream.cls)
        try:
            out[k] = bits(*decode(msg))
        except (ValueError, KeyError, TypeError, IndexError, AttributeError):
            out[k] = None
    return out


def check_block(block, stream: Stream, decode, stamp) -> int:
    """Every message read fast has the oracle's values and stamp; none is one it refuses."""
    oracle = per_message(stream, decode)
    for pos, k in enumerate(block.index.tolist()):
        assert oracle[k] is not None, k
        assert bits(*(v[pos] for v in block.values)) == oracle[k], k
        msg = deserialize_message(stream.data[k], stream.cls)
        assert block.t[pos] == stamp(msg, k)
    return block.index.size


def header_stamp(msg, _k):
    return convert.time_from_msg(msg.header.stamp)


def quaternions(n: int) -> np.ndarray:
    """Unit quaternions, ones near and beyond the tolerance, zeros, signed zeros, NaN."""
    q = RNG.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1)[:, None]
    q[: n // 4] *= 1.0 + RNG.uniform(-2 * TOL, 2 * TOL, size=(n // 4, 1))
    q[n // 4: n // 2] = RNG.choice([0.0, -0.0, 1.0, -1.0, math.sqrt(0.5)], size=(n // 4, 4))
    q[-3:] = [[0.0, 0.0, 0.0, 0.0], [np.nan, 0.0, 0.0, 1.0], [0.0, 0.0, np.inf, 1.0]]
    return q


def test_odometry_and_poses_read_fast_are_the_convert_values():
    q = quaternions(400)
    odo, poses = [], []
    for k, qk in enumerate(q):
        m = convert.odometry_to_msg(RNG.normal(size=6), RNG.normal(size=6),
                                    convert.time_to_msg(0.01 * k))
        o = m.pose.pose.orientation
        o.x, o.y, o.z, o.w = (float(v) for v in qk)
        odo.append(m)
        p = convert.ee_pose_to_msg(RNG.normal(size=3), np.eye(3), convert.time_to_msg(0.01 * k))
        p.pose.orientation = o
        poses.append(p)
    odo[7].child_frame_id = 'elsewhere'  # another layout: the per-message path reads it
    s_odo, s_pose = stream_of(odo, Odometry), stream_of(poses, PoseStamped)
    block = bag_columns.odometry(s_odo)
    assert 7 not in block.index
    n_odo = check_block(block, s_odo, convert.odometry_from_msg_checked, header_stamp)
    n_pose = check_block(bag_columns.pose(s_pose), s_pose, convert.ee_pose_from_msg,
                         header_stamp)
    unit = set(range(200, 397))  # the unit quaternions are all read fast
    assert unit <= set(block.index.tolist()) and n_odo < 397 and n_pose > 350


def test_joint_states_setpoints_wrenches_and_clock_read_fast():
    n = 60
    joints = [convert.joint_state_to_msg(JOINTS, RNG.normal(size=3), RNG.normal(size=3),
                                         convert.time_to_msg(0.02 * k)) for k in range(n)]
    joints[5].name = ['elbow', 'wrist', 'x']  # other names: left to the per-message path
    s_j = stream_of(joints, JointState)
    common, block = bag_columns.joint_state(s_j, (0, 1))
    assert common == tuple(JOINTS) and 5 not in block.index
    assert check_block(block, s_j, lambda m: convert.joint_state_from_msg(m, common)[1:3],
                       header_stamp) == n - 1
    coords = names.coordinate_names(3)
    sps = [convert.setpoint_to_msg(coords, *RNG.normal(size=(3, 9)),
                                   convert.time_to_msg(0.02 * k)) for k in range(n)]
    s_sp = stream_of(sps, JointTrajectory)
    common, block = bag_columns.setpoint(s_sp)
    assert common == tuple(coords)
    assert check_block(block, s_sp, lambda m: convert.setpoint_from_msg(m)[2:],
                       header_stamp) == n
    taus = [convert.wrench_to_msg(RNG.normal(size=6), convert.time_to_msg(0.02 * k))
            for k in range(n)]
    s_w = stream_of(taus, WrenchStamped)
    assert check_block(bag_columns.wrench(s_w), s_w, lambda m: (convert.wrench_from_msg(m),),
                       header_stamp) == n
    s_c = stream_of([convert.clock_to_msg(0.02 * k + 1e-9 * k) for k in range(n)], Clock)
    assert check_block(bag_columns.clock(s_c), s_c, lambda m: (convert.clock_from_msg(m),),
                       lambda _m, k: s_c.stamps_ns[k] * 1e-9) == n


def test_the_common_names_are_those_most_messages_carry():
    """When most messages name other joints than the first, none is read fast."""
    msgs = [convert.joint_state_to_msg(JOINTS if k == 0 else ['a', 'b', 'c'],
                                       np.zeros(3), None, convert.time_to_msg(0.1 * k))
            for k in range(5)]
    common, block = bag_columns.joint_state(stream_of(msgs, JointState), (0,))
    assert common == ('a', 'b', 'c') and block.index.size == 0


def test_unpack_ignores_padding_and_refuses_other_constants():
    enc = cdr.odometry('world', 'base_link')
    vals = RNG.normal(size=(3, enc.n_values))
    vals[0, 0] = np.nan
    rows = enc.pack_block([0, 5, 2_000_000_001], vals).copy()
    assert enc.padding  # the strings leave padding before the doubles
    rows[1, list(enc.padding)] = 0xAB  # padding: any value
    rows[2, 20] ^= 0xFF  # a byte of a frame id
    match, sec, nsec, got = enc.unpack_block(rows)
    assert match.tolist() == [True, True, False]
    assert (sec[:, 0] * 1_000_000_000 + nsec[:, 0])[:2].tolist() == [0, 5]
    assert got[:2].tobytes() == vals[:2].tobytes()  # NaN payload included


def test_paths_read_fast_are_path_from_msg():
    from nav_msgs.msg import Path

    n = 257
    R = np.stack([convert.ee_pose_from_msg(convert.ee_pose_to_msg(
        np.zeros(3), np.eye(3), convert.time_to_msg(0.0)))[1]] * n)
    R[5] = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
    msg = convert.path_to_msg(np.arange(n) * 0.1, RNG.normal(size=(n, 3)), R,
                              convert.time_to_msg(12.345678901))
    data = serialize_message(msg)
    start, times, positions, rotations = bag_columns.path(data)
    back = deserialize_message(data, Path)
    want = convert.path_from_msg(back)
    assert start == convert.time_from_msg(back.header.stamp)
    assert bits(times, positions, rotations) == bits(*want)
    msg.poses[3].header.frame_id = 'elsewhere'  # another layout
    assert bag_columns.path(serialize_message(msg)) is None
    msg.poses[3].header.frame_id = msg.header.frame_id
    msg.poses[4].pose.orientation.w = 0.0  # ee_pose_from_msg refuses a zero quaternion
    msg.poses[4].pose.orientation.x = msg.poses[4].pose.orientation.y = 0.0
    msg.poses[4].pose.orientation.z = 0.0
    assert bag_columns.path(serialize_message(msg)) is None


@pytest.mark.parametrize('effort', [False, True])
def test_plans_read_fast_are_trajectory_from_msg(effort):
    coords = names.coordinate_names(3)
    n = 101
    q, qd, qdd = RNG.normal(size=(3, n, 9))
    msg = convert.trajectory_to_msg(coords, np.arange(n) * 0.05 + 1e-9, q, qd, qdd,
                                    convert.time_to_msg(3.25),
                                    RNG.normal(size=(n, 9)) if effort else None)
    data = serialize_message(msg)
    start, tnames, times, q1, qd1, qdd1 = bag_columns.trajectory(data)
    back = deserialize_message(data, JointTrajectory)
    want_names, *want = convert.trajectory_from_msg(back)
    assert start == convert.time_from_msg(back.header.stamp) and tnames == want_names
    assert bits(times, q1, qd1, qdd1) == bits(*want)
    msg.points[7].velocities = [0.0] * 8  # a point of another length: another layout
    assert bag_columns.trajectory(serialize_message(msg)) is None


def _no_fast(stream, encoder):
    return np.empty(0, dtype=np.int64), np.empty(0), np.empty((0, encoder.n_values))


def _arrays(run) -> dict[str, bytes]:
    out = {}
    for key in ('ground_truth', 'state', 'command', 'applied', 'setpoint', 'wrench', 'demand'):
        series = getattr(run, key)
        if series is None:
            out[key] = b''
            continue
        for f in ('t', 'eta', 'nu', 'joint_position', 'joint_velocity', 'ee_position',
                  'ee_rotation', 'effort', 'q', 'qd', 'qdd', 'tau'):
            if f in type(series).__dataclass_fields__:
                out[f'{key}.{f}'] = np.asarray(getattr(series, f)).tobytes()
        out[f'{key}.repeats'] = str(series.repeats).encode()
    out['clock'] = run.clock.tobytes()
    for key in ('task_paths', 'plans'):
        for k, item in enumerate(getattr(run, key)):
            out[f'{key}[{k}]'] = repr(item.start_time).encode() + bits(
                *(getattr(item, f) for f in type(item).__dataclass_fields__
                  if f not in ('start_time', 'names')))
    if run.exact_path is not None:
        out['exact'] = bits(run.exact_path.times, run.exact_path.positions,
                            run.exact_path.rotations)
    out.update({f'stamps{k}': v.tobytes() for k, v in run.stamps.items()})
    return out


@pytest.mark.parametrize('bad', [False, True])
def test_load_run_equals_its_per_message_path(tmp_path, monkeypatch, bad):
    """The whole run with and without the fast decoders (``unpack`` reading nothing)."""
    from test_bad_input_recorded import bad_messages

    extra = tuple(bad_messages()[0]) if bad else ()
    synthbag.write_synthetic_bag(tmp_path / 'bag', extra=extra)
    fast = load_run(tmp_path / 'bag')
    monkeypatch.setattr(bag_columns, 'unpack', _no_fast)
    monkeypatch.setattr(bag_columns, 'path', lambda data: None)
    monkeypatch.setattr(bag_columns, 'trajectory', lambda data: None)
    slow = load_run(tmp_path / 'bag')
    assert _arrays(fast) == _arrays(slow)
    assert fast.malformed.counts == slow.malformed.counts
    assert fast.malformed.reasons == slow.malformed.reasons
    assert bool(fast.malformed.counts) == bad


def test_a_foreign_type_on_a_contract_topic_is_refused_message_by_message():
    from uvms_bringup import rundata

    poses = [convert.ee_pose_to_msg(np.zeros(3), np.eye(3), convert.time_to_msg(0.1 * k))
             for k in range(4)]
    bad = rundata.Malformed()
    block = rundata._rows(stream_of(poses, PoseStamped, '/odo'), bad, bag_columns.odometry,
                          lambda m: convert.odometry_from_msg_checked(m))
    assert block.index.size == 0 and bad.counts == {'/odo': 4}
    assert bag_columns.path(b'\x00\x01\x00\x00' + bytes(12) + b'\xff' * 8) is None  # garbage
