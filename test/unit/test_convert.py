"""numpy <-> message conversions of the contract: round trips and known values.

No ROS graph: messages are built, serialized with rclpy's CDR and read back, and the
bag-compatibility rule (no empty float64[]) is checked by decoding with rosbags.
"""

import math

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message

from uvms_msgs_py import convert, frames, names

RNG = np.random.default_rng(7)
STAMP = convert.time_to_msg(12.345678901)
COORDS = names.coordinate_names(3)


def cdr_round_trip(msg):
    return deserialize_message(serialize_message(msg), type(msg))


def assert_rosbags_decodes(msg, type_name):
    """rosbags rejects rclpy CDR with empty float64[] fields (TOOLCHAIN.md)."""
    from rosbags.typesys import get_typestore, Stores

    store = get_typestore(Stores.ROS2_JAZZY)
    store.deserialize_cdr(serialize_message(msg), type_name)


def test_time_round_trip_ns():
    for t in [0.0, 1e-9, 0.5, 12.345678901, 1e6 + 0.123456789]:
        msg = convert.time_to_msg(t)
        assert 0 <= msg.nanosec < 1_000_000_000
        assert convert.time_from_msg(msg) == pytest.approx(t, abs=1e-9)
        # one rounding for every stamp: the message and the nodes' raw-CDR stamps agree
        assert msg.sec * 1_000_000_000 + msg.nanosec == convert.time_to_ns(t)
    assert convert.time_to_ns(1.999999999) == 1_999_999_999
    with pytest.raises(ValueError, match='t must be'):
        convert.time_to_ns(-1e-6)
    assert convert.clock_from_msg(convert.clock_to_msg(3.25)) == 3.25
    assert convert.time_from_msg(convert.duration_to_msg(0.75)) == 0.75
    with pytest.raises(ValueError, match='t must be'):
        convert.time_to_msg(-1.0)


def test_odometry_round_trip():
    for _ in range(50):
        eta = np.concatenate((RNG.uniform(-10, 10, 3), RNG.uniform(-3, 3, 1),
                              RNG.uniform(-1.5, 1.5, 1), RNG.uniform(-3, 3, 1)))
        nu = RNG.normal(size=6)
        msg = cdr_round_trip(convert.odometry_to_msg(eta, nu, STAMP))
        assert msg.header.frame_id == names.WORLD_FRAME
        assert msg.child_frame_id == names.BASE_FRAME
        eta2, nu2 = convert.odometry_from_msg(msg)
        np.testing.assert_allclose(eta2[:3], eta[:3], atol=1e-12)
        np.testing.assert_allclose(frames.wrap_angle(eta2[3:] - eta[3:]), 0, atol=1e-9)
        np.testing.assert_allclose(nu2, nu, atol=1e-15)


def test_odometry_known_values():
    # 1 m north, 2 m east, 3 m deep, heading north, surging at 1 m/s, turning starboard.
    msg = convert.odometry_to_msg([1, 2, 3, 0, 0, 0], [1, 0, 0, 0, 0, 0.1], STAMP)
    p = msg.pose.pose.position
    assert (p.x, p.y, p.z) == (2.0, 1.0, -3.0)
    assert msg.twist.twist.linear.x == 1.0
    assert msg.twist.twist.angular.z == -0.1  # FRD r > 0 (to starboard) is FLU yaw rate < 0
    o = msg.pose.pose.orientation
    yaw_enu = 2 * math.atan2(o.z, o.w)
    assert yaw_enu == pytest.approx(math.pi / 2)
    assert_rosbags_decodes(msg, 'nav_msgs/msg/Odometry')


def test_joint_state_round_trip_and_nan_fill():
    jn = names.joint_names(3)
    pos, vel, eff = RNG.normal(size=(3, 3))
    msg = cdr_round_trip(convert.joint_state_to_msg(jn, pos, vel, STAMP, eff))
    got = convert.joint_state_from_msg(msg)
    assert got[0] == list(jn)
    for a, b in zip(got[1:], (pos, vel, eff), strict=True):
        np.testing.assert_array_equal(a, b)
    measured = convert.joint_state_to_msg(jn, pos, vel, STAMP)
    assert len(measured.effort) == 3 and all(math.isnan(e) for e in measured.effort)
    assert_rosbags_decodes(measured, 'sensor_msgs/msg/JointState')


def test_joint_state_reorder_and_missing():
    msg = convert.joint_state_to_msg(['b', 'a'], [2.0, 1.0], [20.0, 10.0], STAMP)
    n, p, v, _ = convert.joint_state_from_msg(msg, ['a', 'b'])
    assert n == ['a', 'b']
    np.testing.assert_array_equal(p, [1.0, 2.0])
    np.testing.assert_array_equal(v, [10.0, 20.0])
    with pytest.raises(KeyError, match='c'):
        convert.joint_state_from_msg(msg, ['a', 'c'])


def test_joint_state_from_foreign_message_with_empty_fields():
    from sensor_msgs.msg import JointState

    msg = JointState(name=['joint_1'], position=[0.5])
    _, p, v, e = convert.joint_state_from_msg(msg)
    assert p[0] == 0.5 and math.isnan(v[0]) and math.isnan(e[0])


def test_actuators_round_trip():
    an = names.actuator_names(3)
    effort = RNG.uniform(-400, 400, len(an))
    msg = cdr_round_trip(convert.actuators_to_msg(an, effort, STAMP))
    assert len(msg.position) == len(msg.velocity) == len(an)
    got_names, got = convert.actuators_from_msg(msg)
    assert got_names == list(an)
    np.testing.assert_array_equal(got, effort)
    assert_rosbags_decodes(msg, 'sensor_msgs/msg/JointState')


def test_wrench_round_trip_and_known_value():
    tau = RNG.normal(size=6)
    msg = cdr_round_trip(convert.wrench_to_msg(tau, STAMP))
    assert msg.header.frame_id == names.BASE_FRAME
    np.testing.assert_array_equal(convert.wrench_from_msg(msg), tau)
    down = convert.wrench_to_msg([0, 0, 10.0, 0, 0, 0], STAMP)
    assert down.wrench.force.z == -10.0  # a downward (FRD +z) force is FLU -z


def test_ee_pose_round_trip():
    for _ in range(50):
        p = RNG.normal(size=3)
        R = frames.rotation_from_euler(*RNG.uniform(-1.5, 1.5, 3))
        msg = cdr_round_trip(convert.ee_pose_to_msg(p, R, STAMP))
        assert msg.header.frame_id == names.WORLD_FRAME
        p2, R2 = convert.ee_pose_from_msg(msg)
        np.testing.assert_allclose(p2, p, atol=1e-15)
        np.testing.assert_allclose(R2, R, atol=1e-12)


def test_path_round_trip():
    n = 25
    t = np.linspace(0.0, 10.0, n)
    p = RNG.normal(size=(n, 3))
    R = np.stack([frames.rotation_from_euler(0.0, 0.0, a) for a in np.linspace(-3, 3, n)])
    msg = cdr_round_trip(convert.path_to_msg(t, p, R, STAMP))
    assert len(msg.poses) == n
    t2, p2, R2 = convert.path_from_msg(msg)
    np.testing.assert_allclose(t2, t, atol=2e-9)
    np.testing.assert_allclose(p2, p, atol=1e-15)
    np.testing.assert_allclose(R2, R, atol=1e-12)
    assert_rosbags_decodes(msg, 'nav_msgs/msg/Path')
    with pytest.raises(ValueError, match='times'):
        convert.path_to_msg([], np.zeros((0, 3)), np.zeros((0, 3, 3)), STAMP)


def test_trajectory_round_trip():
    n, k = 40, len(COORDS)
    t = np.linspace(0.0, 4.0, n)
    q, qd, qdd = RNG.normal(size=(3, n, k))
    msg = cdr_round_trip(convert.trajectory_to_msg(COORDS, t, q, qd, qdd, STAMP))
    assert msg.joint_names == list(COORDS)
    assert all(len(pt.effort) == k for pt in msg.points)  # NaN-filled, never empty
    names_, t2, q2, qd2, qdd2 = convert.trajectory_from_msg(msg)
    assert names_ == list(COORDS)
    np.testing.assert_allclose(t2, t, atol=1e-9)
    for a, b in ((q2, q), (qd2, qd), (qdd2, qdd)):
        np.testing.assert_array_equal(a, b)
    assert_rosbags_decodes(msg, 'trajectory_msgs/msg/JointTrajectory')


def test_trajectory_rejects_bad_input():
    k = len(COORDS)
    with pytest.raises(ValueError, match='qd'):
        convert.trajectory_to_msg(COORDS, [0.0], np.zeros((1, k)), np.zeros((1, k - 1)),
                                  np.zeros((1, k)), STAMP)
    with pytest.raises(ValueError, match='non-decreasing'):
        z = np.zeros((2, k))
        convert.trajectory_to_msg(COORDS, [1.0, 0.5], z, z, z, STAMP)
    with pytest.raises(ValueError, match='duplicates'):
        z = np.zeros((1, 2))
        convert.trajectory_to_msg(['x', 'x'], [0.0], z, z, z, STAMP)


def test_setpoint_round_trip():
    k = len(COORDS)
    q, qd, qdd = RNG.normal(size=(3, k))
    msg = cdr_round_trip(convert.setpoint_to_msg(COORDS, q, qd, qdd, STAMP))
    assert len(msg.points) == 1
    assert convert.time_from_msg(msg.points[0].time_from_start) == 0.0
    names_, t, q2, qd2, qdd2 = convert.setpoint_from_msg(msg)
    assert names_ == list(COORDS)
    assert t == pytest.approx(convert.time_from_msg(STAMP))
    np.testing.assert_array_equal(q2, q)
    np.testing.assert_array_equal(qd2, qd)
    np.testing.assert_array_equal(qdd2, qdd)
    assert_rosbags_decodes(msg, 'trajectory_msgs/msg/JointTrajectory')


def test_odometry_wire_and_its_inverse():
    """13 flat wire values = the arrays of odometry_values; from_wire = the node's reading."""
    from nav_msgs.msg import Odometry

    rng = np.random.default_rng(8)
    for _ in range(50):
        eta = np.concatenate([rng.normal(size=3) * 20, rng.uniform(-3.1, 3.1, 3) * [1, 0.5, 1]])
        nu = rng.normal(size=6)
        wire = convert.odometry_wire(eta, nu)
        assert len(wire) == convert.ODOMETRY_WIRE_SIZE
        assert all(type(v) is float for v in wire)
        p, q, tw = convert.odometry_values(eta, nu)
        assert np.array(wire).tobytes() == np.concatenate([p, q, tw]).tobytes()
        # closed form of the twist: FRD -> FLU negates y and z of both 3-vectors
        assert wire[7:] == (nu[0], -nu[1], -nu[2], nu[3], -nu[4], -nu[5])
        msg = deserialize_message(serialize_message(
            convert.odometry_to_msg(eta, nu, convert.time_to_msg(1.0))), Odometry)
        want_eta, want_nu = convert.odometry_from_msg(msg)
        got_eta, got_nu = convert.odometry_from_wire(wire)
        assert got_eta.tobytes() == want_eta.tobytes()
        assert got_nu.tobytes() == want_nu.tobytes()
        np.testing.assert_allclose(got_eta[:3], eta[:3], atol=1e-12)
        np.testing.assert_allclose(got_nu, nu, atol=0)
    with pytest.raises(ValueError, match='13 floats expected, got 12'):
        convert.odometry_from_wire([0.0] * 12)
    with pytest.raises(ValueError, match='nu'):
        convert.odometry_wire(np.zeros(6), np.zeros(5))
