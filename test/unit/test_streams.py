"""The nodes' published bytes (uvms_msgs_py.streams) = the messages the convert API builds.

The simulator and the allocator publish :class:`StreamEncoders` bytes (raw CDR) instead of
message objects. Oracle: the ``convert.*_to_msg`` message of the same values, serialized
by rclpy and put in canonical form by rosbags (rclpy leaves CDR padding uninitialized);
the published bytes must equal it exactly and read back through rclpy and the contract's
decoders to the values that went in.
"""

from __future__ import annotations

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import get_typestore, Stores

from uvms_msgs_py import convert, frames, names
from uvms_msgs_py.streams import StreamEncoders

STORE = get_typestore(Stores.ROS2_JAZZY)
RNG = np.random.default_rng(5)
ACTUATORS = names.actuator_names(3)
JOINTS = names.joint_names(3)
COORDINATES = ['x', 'y', 'z', 'roll', 'pitch', 'yaw', *JOINTS]
STAMPS_NS = [0, 10_000_000, 1_999_999_999, 54_540_000_000]


def canonical(msg) -> bytes:
    msgtype = msg.__class__.__module__.split('.')[0] + '/msg/' + type(msg).__name__
    data = serialize_message(msg)
    return bytes(STORE.serialize_cdr(STORE.deserialize_cdr(data, msgtype), msgtype))


def stamp(ns: int):
    return convert.time_to_msg(ns * 1e-9)


@pytest.fixture
def enc() -> StreamEncoders:
    return StreamEncoders(ACTUATORS, JOINTS, COORDINATES)


@pytest.mark.parametrize('ns', STAMPS_NS)
def test_state_streams_equal_the_convert_messages(enc, ns):
    from nav_msgs.msg import Odometry
    from rosgraph_msgs.msg import Clock


    assert convert.time_from_msg(stamp(ns)) == pytest.approx(ns * 1e-9, abs=1e-9)
    assert enc.clock(ns) == canonical(Clock(clock=stamp(ns)))
    eta = np.concatenate([RNG.normal(size=3), RNG.uniform(-3.0, 3.0, size=3)])
    nu = RNG.normal(size=6)
    data = enc.odometry(ns, eta, nu)
    assert data == canonical(convert.odometry_to_msg(eta, nu, stamp(ns)))
    back_eta, back_nu = convert.odometry_from_msg(deserialize_message(data, Odometry))
    np.testing.assert_allclose(back_nu, nu, atol=1e-12)
    np.testing.assert_allclose(back_eta[:3], eta[:3], atol=1e-12)
    q, w = RNG.normal(size=3), RNG.normal(size=3)
    assert enc.joints(ns, q, w) == canonical(convert.joint_state_to_msg(JOINTS, q, w,
                                                                        stamp(ns)))


@pytest.mark.parametrize('ns', STAMPS_NS)
def test_end_effector_and_actuator_streams_equal_the_convert_messages(enc, ns):
    from sensor_msgs.msg import JointState


    rot = frames.rotation_from_euler(*RNG.uniform(-3.0, 3.0, size=3))
    pos = RNG.normal(size=3)
    assert enc.ee_pose(ns, pos, rot) == canonical(convert.ee_pose_to_msg(pos, rot, stamp(ns)))
    u = RNG.normal(size=len(ACTUATORS))
    data = enc.actuators(ns, u)
    assert data == canonical(convert.actuators_to_msg(ACTUATORS, u, stamp(ns)))
    got_names, got = convert.actuators_from_msg(deserialize_message(data, JointState))
    assert got_names == list(ACTUATORS)
    np.testing.assert_array_equal(got, u)


@pytest.mark.parametrize('ns', STAMPS_NS)
def test_allocator_streams_equal_the_convert_messages(enc, ns):

    q, qd, qdd = (RNG.normal(size=len(COORDINATES)) for _ in range(3))
    assert enc.setpoint(ns, q, qd, qdd) == canonical(
        convert.setpoint_to_msg(COORDINATES, q, qd, qdd, stamp(ns)))
    tau = RNG.normal(size=6)
    assert enc.wrench(ns, tau) == canonical(convert.wrench_to_msg(tau, stamp(ns)))


def test_a_stream_refuses_values_of_the_wrong_length(enc):
    with pytest.raises(ValueError):
        enc.actuators(0, np.zeros(len(ACTUATORS) + 1))
    with pytest.raises(ValueError):
        enc.joints(0, np.zeros(2), np.zeros(3))
    with pytest.raises(ValueError, match='joint positions and velocities'):
        enc.joints(0, np.zeros(2), np.zeros(4))  # the right total, the wrong split
    with pytest.raises(ValueError, match='>= 0'):
        enc.clock(-1)
