"""planner_node over real topics: the plan arrives with the contract's types, a bad
parameter is refused with a reason, replan plans from the measured state."""

from nav_msgs.msg import Odometry, Path
import numpy as np
import pytest
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory
import uvms_testing as ut

from uvms_msgs_py import convert, names, paths, qos

pytestmark = [pytest.mark.slow, pytest.mark.timeout(240)]

FAST = ['-p', 'periods:=1', '-p', 'internal_rate_hz:=500.0', '-p', 'feasibility.rate_hz:=20.0',
        '-p', 'time_scaling.mode:=none', '-p', 'path.period:=10.0']


def _start(processes, *extra):
    params = paths.package_config_path('uvms_planner', 'planner.yaml')
    return processes.start([str(ut.ros2_run_resolve('uvms_planner', 'planner_node')),
                            '--ros-args', '--params-file', str(params), *FAST, *extra])


def _double(name, value):
    return ParameterMsg(name=name, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                                        double_value=value))


def _string(name, value):
    return ParameterMsg(name=name, value=ParameterValue(type=ParameterType.PARAMETER_STRING,
                                                        string_value=value))


def test_plan_arrives_bad_parameter_is_refused_replan_works(processes, probe):
    traj = probe.collect(JointTrajectory, names.REFERENCE_TRAJECTORY_TOPIC, qos.QOS_LATCHED)
    path = probe.collect(Path, names.REFERENCE_TASK_PATH_TOPIC, qos.QOS_LATCHED)
    exact = probe.collect(Path, names.REFERENCE_EXACT_TASK_PATH_TOPIC, qos.QOS_LATCHED)
    proc = _start(processes)
    ut.wait_for(lambda: traj and path and exact, timeout_s=180.0, what='the latched plan',
                on_timeout=processes.report)
    msg = traj[0]
    assert list(msg.joint_names) == list(names.coordinate_names(3))
    assert convert.time_from_msg(msg.header.stamp) == 0.0  # start_time, sim time
    n_points = len(msg.points)
    # lead-in 5 s + one period of 10 s + lead-out 5 s at output_rate_hz 50
    assert n_points == 20 * 50 + 1
    _, times, q, qd, qdd = convert.trajectory_from_msg(msg)
    np.testing.assert_allclose(q[0], [0, 0, 0, 0, 0, 0, 1.0, -1.6, -0.4], atol=1e-12)
    assert np.all(np.isfinite(qdd)) and times[-1] == pytest.approx(20.0)
    np.testing.assert_allclose(qd[0], 0.0, atol=1e-12)  # the plan starts at rest
    pt, pos, _ = convert.path_from_msg(path[0])
    assert path[0].header.frame_id == names.WORLD_FRAME and pos.shape == (n_points, 3)
    span = pos.max(axis=0) - pos.min(axis=0)
    np.testing.assert_allclose(span[:2], 2.0, atol=0.03)  # the 2 m square (ENU axes)
    # the exact path: the square itself (its corners reached), at the same stamps
    et, epos, _ = convert.path_from_msg(exact[0])
    assert exact[0].header.frame_id == names.WORLD_FRAME and epos.shape == (n_points, 3)
    np.testing.assert_allclose(et, pt)
    np.testing.assert_allclose(epos.max(axis=0)[:2] - epos.min(axis=0)[:2], 2.0, atol=1e-3)

    # a bad parameter is refused with a reason naming the field; a good one is accepted
    res = probe.call(SetParameters, f'/{names.PLANNER_NODE}/set_parameters',
                     SetParameters.Request(parameters=[_string('method', 'bogus'),
                                                       _double('path.size', 0.5)]))
    assert not res.results[0].successful and 'method' in res.results[0].reason
    res = probe.call(SetParameters, f'/{names.PLANNER_NODE}/set_parameters',
                     SetParameters.Request(parameters=[_double('path.size', 0.5)]))
    assert res.results[0].successful, res.results[0].reason

    # replan needs a measured state
    res = probe.call(Trigger, names.PLANNER_REPLAN_SERVICE, Trigger.Request(), timeout_s=60.0)
    assert not res.success and 'no measured state' in res.message
    odom_pub = probe.node.create_publisher(Odometry, names.STATE_ODOMETRY_TOPIC, qos.QOS_STREAM)
    joint_pub = probe.node.create_publisher(JointState, names.STATE_JOINTS_TOPIC,
                                            qos.QOS_STREAM)
    ut.wait_for(lambda: odom_pub.get_subscription_count() and joint_pub.get_subscription_count(),
                what='planner subscriptions', on_timeout=processes.report)
    stamp = convert.time_to_msg(0.0)
    q_meas = np.array([0.5, -0.2, 0.1, 0.0, 0.0, 0.2, 1.0, -1.5, -0.5])

    def replanned():
        odom_pub.publish(convert.odometry_to_msg(q_meas[:6], np.zeros(6), stamp))
        joint_pub.publish(convert.joint_state_to_msg(names.joint_names(3), q_meas[6:],
                                                     np.zeros(3), stamp))
        r = probe.call(Trigger, names.PLANNER_REPLAN_SERVICE, Trigger.Request(), timeout_s=120.0)
        return r if r.success else None

    res = ut.wait_for(replanned, timeout_s=150.0, what='a successful replan', poll_s=0.5,
                      on_timeout=processes.report)
    assert 'udmp_partial' in res.message
    ut.wait_for(lambda: len(traj) >= 2 and len(path) >= 2, what='the replanned plan')
    _, _, q2, _, _ = convert.trajectory_from_msg(traj[-1])
    np.testing.assert_allclose(q2[0], q_meas, atol=1e-6)  # planned from the measured state
    _, pos2, _ = convert.path_from_msg(path[-1])
    span2 = pos2.max(axis=0) - pos2.min(axis=0)
    np.testing.assert_allclose(span2[:2], 1.0, atol=0.03)  # the new path.size took effect
    assert proc.alive(), processes.report()
    assert proc.stop() in (0, -2), proc.output()


def test_invalid_parameter_stops_the_node_naming_the_field(processes):
    proc = _start(processes, '-p', 'realizability.policy:=drop')
    rc = proc.proc.wait(60)
    assert rc == 1
    assert 'realizability.policy' in proc.output()
    assert 'Traceback' not in proc.output()
