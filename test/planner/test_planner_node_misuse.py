"""Issue 14, cases 5 and 6 on the real planner_node: bad measured states on its two
subscribed topics, and repeated and concurrent replans.

A bad odometry (zero or non-unit quaternion, NaN, Inf) or joint state (NaN, wrong names
or lengths) is ignored with a throttled warning and never becomes a plan's initial
state: a replan after them plans from the last valid measured state. A zero quaternion
killed the node's callback before (issue 14).
"""

from concurrent.futures import ThreadPoolExecutor
import math

from nav_msgs.msg import Odometry
import numpy as np
import pytest
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from test_planner_node import _start
from trajectory_msgs.msg import JointTrajectory
import uvms_testing as ut

from uvms_msgs_py import convert, names, qos

pytestmark = [pytest.mark.slow, pytest.mark.timeout(300)]


def test_bad_measured_states_are_ignored_and_replans_are_answered(processes, probe):
    traj = probe.collect(JointTrajectory, names.REFERENCE_TRAJECTORY_TOPIC, qos.QOS_LATCHED)
    proc = _start(processes)
    odom_pub = probe.node.create_publisher(Odometry, names.STATE_ODOMETRY_TOPIC, qos.QOS_STREAM)
    joint_pub = probe.node.create_publisher(JointState, names.STATE_JOINTS_TOPIC,
                                            qos.QOS_STREAM)
    ut.wait_for(lambda: odom_pub.get_subscription_count() and joint_pub.get_subscription_count(),
                what='planner subscriptions', on_timeout=processes.report)
    ut.wait_for(lambda: traj, timeout_s=180.0, what='the first plan',
                on_timeout=processes.report)
    stamp = convert.time_to_msg(0.0)
    q_meas = np.array([0.5, -0.2, 0.1, 0.0, 0.0, 0.2, 1.0, -1.5, -0.5])

    def odom(quat=None, x=None):
        msg = convert.odometry_to_msg(q_meas[:6], np.zeros(6), stamp)
        if quat is not None:
            o = msg.pose.pose.orientation
            o.x, o.y, o.z, o.w = quat
        if x is not None:
            msg.pose.pose.position.x = x
        return msg

    def joints(names_=None, pos=None):
        return convert.joint_state_to_msg(names_ or names.joint_names(3),
                                          q_meas[6:] if pos is None else pos, np.zeros(3), stamp)

    def replan():
        return probe.call(Trigger, names.PLANNER_REPLAN_SERVICE, Trigger.Request(),
                          timeout_s=150.0)

    # the valid measured state first
    def measured():
        odom_pub.publish(odom())
        joint_pub.publish(joints())
        r = replan()
        return r if r.success else None
    ut.wait_for(measured, timeout_s=200.0, poll_s=0.5, what='a replan from the measured state',
                on_timeout=processes.report)
    ut.wait_for(lambda: len(traj) >= 2, what='the replanned plan')
    # then bad ones on both topics
    for msg in (odom(quat=(0.0, 0.0, 0.0, 0.0)), odom(quat=(0.0, 0.0, 0.0, 2.0)),
                odom(quat=(math.nan, 0.0, 0.0, 1.0)), odom(x=math.inf), odom(x=math.nan)):
        odom_pub.publish(msg)
    bad_joints = [joints(pos=[math.nan, 0.0, 0.0]), joints(names_=['a', 'b', 'c'])]
    short = joints()
    short.position = [1.0]
    bad_joints.append(short)
    for msg in bad_joints:
        joint_pub.publish(msg)
    def both_warned() -> bool:
        # a warning for each topic, in either order: the two subscriptions' callbacks run
        # in the order the executor takes them (CI saw the joint states' first)
        out = proc.output()
        return 'ignoring odometry' in out and ('ignoring joint state' in out
                                               or 'ignoring a non-finite joint state' in out)
    ut.wait_for(both_warned, what='the warnings', on_timeout=processes.report)
    assert proc.alive(), processes.report()
    # repeated and concurrent replans: each answered; the plans start at the valid state
    count = len(traj)
    with ThreadPoolExecutor(max_workers=3) as pool:
        answers = list(pool.map(lambda _: replan(), range(3)))
    assert all(a.message for a in answers)
    assert any(a.success for a in answers), [a.message for a in answers]
    for a in answers:
        assert a.success or 'being computed' in a.message, a.message
    ut.wait_for(lambda: len(traj) > count, what='a plan after the bad states')
    for msg in traj[count:]:
        _, _, q, _, _ = convert.trajectory_from_msg(msg)
        np.testing.assert_allclose(q[0], q_meas, atol=1e-6)  # never from a bad state
    warnings = proc.output().count('ignoring odometry')
    assert 1 <= warnings <= 2, warnings  # 5 bad odometry messages: throttled (5 s)
    assert proc.alive(), processes.report()
    assert 'Traceback' not in proc.output()
    assert proc.stop() in (0, -2), proc.output()
