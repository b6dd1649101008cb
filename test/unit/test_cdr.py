"""Pre-built CDR (uvms_msgs_py.cdr) = rclpy's serializer of the nodes' messages, canonically.

Oracle: the message the nodes publish (``uvms_msgs_py.convert.*_to_msg``), serialized by
rclpy's C serializer, decoded by rosbags and encoded again (``serialize_cdr``: zero
padding). rclpy leaves its padding uninitialized, so its raw bytes are compared only in
that canonical form; the pre-built bytes must equal it exactly, and decode with both
rosbags and rclpy to the same field values.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import get_typestore, Stores

from uvms_msgs_py import cdr, convert, frames, names

STORE = get_typestore(Stores.ROS2_JAZZY)
RNG = np.random.default_rng(11)
# stamps: 0, a sub-second one, the 1 ns rounding edge, a large one
STAMPS_NS = [0, 10_000_000, 1_999_999_999, 1_234_567_890_123]


def canonical(data: bytes, msgtype: str) -> bytes:
    return bytes(STORE.serialize_cdr(STORE.deserialize_cdr(data, msgtype), msgtype))


def stamp(ns: int):
    from builtin_interfaces.msg import Time

    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def check(encoded: bytes, msg, msgtype: str) -> None:
    assert encoded == canonical(serialize_message(msg), msgtype)
    back = deserialize_message(encoded, type(msg))  # rclpy reads the pre-built bytes
    assert canonical(serialize_message(back), msgtype) == encoded


def euler_cases():
    """Random attitudes plus gimbal-lock, wrap and w < 0 edges."""
    yield from RNG.uniform(-math.pi, math.pi, size=(20, 3))
    yield from ([0.0, math.pi / 2, 0.3], [math.pi, 0.0, -math.pi], [0.2, -math.pi / 2, 3.1],
                [-3.0, 1.0, 2.9])


@pytest.mark.parametrize('ns', STAMPS_NS)
def test_stamp_and_clock(ns):
    from rosgraph_msgs.msg import Clock

    check(cdr.clock().encode(cdr.stamp_bytes(ns)), Clock(clock=stamp(ns)),
          'rosgraph_msgs/msg/Clock')
    with pytest.raises(ValueError, match='>= 0'):
        cdr.stamp_bytes(-1)


def test_odometry_and_round_trip():
    enc = cdr.odometry()
    for i, rpy in enumerate(euler_cases()):
        eta = np.concatenate([RNG.normal(size=3) * 10, rpy])
        nu = RNG.normal(size=6)
        ns = STAMPS_NS[i % len(STAMPS_NS)]
        msg = convert.odometry_to_msg(eta, nu, stamp(ns))
        p, q, tw = convert.odometry_values(eta, nu)
        check(enc.encode(cdr.stamp_bytes(ns), cdr.f64(p, q), cdr.f64(tw)), msg,
              'nav_msgs/msg/Odometry')
        # the loop's round trip is the node's reading of the published message, bit for bit
        want_eta, want_nu = convert.odometry_from_msg(deserialize_message(
            serialize_message(msg), type(msg)))
        got_eta, got_nu = convert.odometry_round_trip(eta, nu)
        assert got_eta.tobytes() == want_eta.tobytes()
        assert got_nu.tobytes() == want_nu.tobytes()


@pytest.mark.parametrize('n', [1, 3, 11])
def test_joint_state_and_actuators(n):
    jn = names.joint_names(n)
    enc = cdr.joint_state(jn)
    for ns in STAMPS_NS:
        pos, vel = RNG.normal(size=n), RNG.normal(size=n)
        check(enc.encode(cdr.stamp_bytes(ns), cdr.f64(pos), cdr.f64(vel),
                         cdr.f64(np.full(n, np.nan))),
              convert.joint_state_to_msg(jn, pos, vel, stamp(ns)), 'sensor_msgs/msg/JointState')
        nan = cdr.f64(np.full(n, np.nan))
        effort = RNG.normal(size=n) * 50
        check(enc.encode(cdr.stamp_bytes(ns), nan, nan, cdr.f64(effort)),
              convert.actuators_to_msg(jn, effort, stamp(ns)), 'sensor_msgs/msg/JointState')


def test_end_effector_pose_and_wrench():
    pose, wrench = cdr.pose_stamped(), cdr.wrench_stamped()
    for i, rpy in enumerate(euler_cases()):
        R = frames.rotation_from_euler(*rpy)
        pos, tau = RNG.normal(size=3), RNG.normal(size=6) * 100
        ns = STAMPS_NS[i % len(STAMPS_NS)]
        check(pose.encode(cdr.stamp_bytes(ns), cdr.f64(*convert.ee_pose_values(pos, R))),
              convert.ee_pose_to_msg(pos, R, stamp(ns)), 'geometry_msgs/msg/PoseStamped')
        check(wrench.encode(cdr.stamp_bytes(ns), cdr.f64(convert.wrench_values(tau))),
              convert.wrench_to_msg(tau, stamp(ns)), 'geometry_msgs/msg/WrenchStamped')


@pytest.mark.parametrize('n', [1, 3])
def test_setpoint(n):
    coords = names.coordinate_names(n)
    enc = cdr.setpoint(coords)
    for ns in STAMPS_NS:
        q, qd, qdd = (RNG.normal(size=6 + n) for _ in range(3))
        check(enc.encode(cdr.stamp_bytes(ns), cdr.f64(q), cdr.f64(qd), cdr.f64(qdd)),
              convert.setpoint_to_msg(coords, q, qd, qdd, stamp(ns)),
              'trajectory_msgs/msg/JointTrajectory')


def test_wrong_slot_refused():
    enc = cdr.wrench_stamped()
    with pytest.raises(ValueError, match='2 slot values expected'):
        enc.encode(cdr.stamp_bytes(0))
    with pytest.raises(ValueError, match=r'expected \(8, 48\)'):
        enc.encode(cdr.stamp_bytes(0), cdr.f64(np.zeros(5)))


def test_pack_equals_encode_and_rclpy():
    """``Encoder.pack`` (one struct call, flat floats) = ``encode`` = rclpy's canonical CDR."""
    from rosgraph_msgs.msg import Clock

    n = 3
    jn, an, coords = names.joint_names(n), names.actuator_names(n), names.coordinate_names(n)
    na = len(an)
    for i, rpy in enumerate(euler_cases()):
        ns = STAMPS_NS[i % len(STAMPS_NS)]
        sb = cdr.stamp_bytes(ns)
        eta = np.concatenate([RNG.normal(size=3) * 10, rpy])
        nu = RNG.normal(size=6)
        wire = convert.odometry_wire(eta, nu)
        p, q, tw = convert.odometry_values(eta, nu)
        assert np.array(wire).tobytes() == cdr.f64(p, q, tw)
        enc = cdr.odometry()
        assert enc.pack(ns, wire) == enc.encode(sb, cdr.f64(p, q), cdr.f64(tw))
        check(enc.pack(ns, wire), convert.odometry_to_msg(eta, nu, stamp(ns)),
              'nav_msgs/msg/Odometry')
        R = frames.rotation_from_euler(*rpy)
        pos = RNG.normal(size=3)
        ee = convert.ee_pose_wire(pos, R)
        assert np.array(ee).tobytes() == cdr.f64(*convert.ee_pose_values(pos, R))
        check(cdr.pose_stamped().pack(ns, ee), convert.ee_pose_to_msg(pos, R, stamp(ns)),
              'geometry_msgs/msg/PoseStamped')
        tau = RNG.normal(size=6) * 100
        check(cdr.wrench_stamped().pack(ns, convert.wrench_values(tau).tolist()),
              convert.wrench_to_msg(tau, stamp(ns)), 'geometry_msgs/msg/WrenchStamped')
        pos_j, vel_j = RNG.normal(size=n), RNG.normal(size=n)
        check(cdr.joint_state(jn).pack(ns, [*pos_j, *vel_j, *[math.nan] * n]),
              convert.joint_state_to_msg(jn, pos_j, vel_j, stamp(ns)),
              'sensor_msgs/msg/JointState')
        effort = RNG.normal(size=na) * 50
        check(cdr.joint_state(an).pack(ns, [*[math.nan] * (2 * na), *effort]),
              convert.actuators_to_msg(an, effort, stamp(ns)), 'sensor_msgs/msg/JointState')
        sp = [RNG.normal(size=6 + n) for _ in range(3)]
        check(cdr.setpoint(coords).pack(ns, np.concatenate(sp).tolist()),
              convert.setpoint_to_msg(coords, *sp, stamp(ns)),
              'trajectory_msgs/msg/JointTrajectory')
        check(cdr.clock().pack(ns, ()), Clock(clock=stamp(ns)), 'rosgraph_msgs/msg/Clock')


def test_pack_refuses_bad_input():
    enc = cdr.wrench_stamped()
    assert enc.n_values == 6
    with pytest.raises(ValueError, match='6 float64 values expected, got 5'):
        enc.pack(0, [0.0] * 5)
    with pytest.raises(ValueError, match='>= 0'):
        enc.pack(-1, [0.0] * 6)
    no_stamp = cdr.CdrLayout().doubles(2, False).encoder()
    with pytest.raises(ValueError, match='a stamp followed by float64 slots'):
        no_stamp.pack(0, [0.0, 0.0])


@pytest.mark.parametrize('n', [1, 3, 11])
def test_joint_state_with_constant_nan_fields(n):
    """NaN-filled fields baked into the layout = the NaN-filled messages of convert."""
    jn = names.joint_names(n)
    state = cdr.joint_state(jn, nan_fields=('effort',))
    act = cdr.joint_state(jn, nan_fields=('position', 'velocity'))
    assert (state.n_values, act.n_values) == (2 * n, n)
    for ns in STAMPS_NS:
        pos, vel, effort = RNG.normal(size=n), RNG.normal(size=n), RNG.normal(size=n) * 50
        check(state.pack(ns, [*pos, *vel]), convert.joint_state_to_msg(jn, pos, vel, stamp(ns)),
              'sensor_msgs/msg/JointState')
        check(act.pack(ns, effort.tolist()), convert.actuators_to_msg(jn, effort, stamp(ns)),
              'sensor_msgs/msg/JointState')
        full = cdr.joint_state(jn)
        assert act.pack(ns, effort.tolist()) == full.pack(ns, [*[math.nan] * (2 * n), *effort])
    with pytest.raises(ValueError, match=r"nan_fields: unknown JointState field\(s\) \['name'\]"):
        cdr.joint_state(jn, nan_fields=('name',))
