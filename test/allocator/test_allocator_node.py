"""allocator_node over real topics: lockstep commands at the rate, fault service, bad input."""

import math

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool
from trajectory_msgs.msg import JointTrajectory
import uvms_testing as ut

from uvms_model import UvmsModel
from uvms_msgs_py import convert, names, paths, qos

pytestmark = [pytest.mark.slow, pytest.mark.timeout(120)]

BENT = (1.0, -1.6, -0.4)


def test_node_commands_in_lockstep_fault_flips_and_bad_state_held(processes, probe):
    model = UvmsModel.from_yaml(paths.model_config_path())
    n = model.dof
    params = paths.package_config_path('uvms_allocator', 'allocator.yaml')
    proc = processes.start([str(ut.ros2_run_resolve('uvms_allocator', 'allocator_node')),
                            '--ros-args', '--params-file', str(params)])
    node = probe.node
    plan_pub = node.create_publisher(JointTrajectory, names.REFERENCE_TRAJECTORY_TOPIC,
                                     qos.QOS_LATCHED)
    odom_pub = node.create_publisher(Odometry, names.STATE_ODOMETRY_TOPIC, qos.QOS_STREAM)
    joint_pub = node.create_publisher(JointState, names.STATE_JOINTS_TOPIC, qos.QOS_STREAM)
    commands = probe.collect(JointState, names.ACTUATORS_COMMAND_TOPIC, qos.QOS_STREAM)
    setpoints = probe.collect(JointTrajectory, names.REFERENCE_SETPOINT_TOPIC, qos.QOS_STREAM)
    wrenches = probe.collect(WrenchStamped, names.WRENCH_TOPIC, qos.QOS_STREAM)
    diag = probe.collect(DiagnosticArray, names.DIAGNOSTICS_TOPIC, qos.QOS_DIAGNOSTICS)
    probe.wait_for_node(names.ALLOCATOR_NODE)
    ut.wait_for(lambda: odom_pub.get_subscription_count() and joint_pub.get_subscription_count()
                and plan_pub.get_subscription_count(), what='allocator subscriptions',
                on_timeout=processes.report)

    q0 = np.zeros(n)
    q0[6:] = BENT
    joint_names = list(model.coordinate_names[6:])

    def publish_state(t, q=q0, joint_names=joint_names, vel=None):
        stamp = convert.time_to_msg(t)
        odom_pub.publish(convert.odometry_to_msg(q[:6], np.zeros(6), stamp))
        joint_pub.publish(convert.joint_state_to_msg(
            joint_names, q[6:], np.zeros(n - 6) if vel is None else vel, stamp))

    def command_at(t):
        for msg in reversed(commands):
            if abs(convert.time_from_msg(msg.header.stamp) - t) < 1e-9:
                return convert.actuators_from_msg(msg, model.actuator_names)[1]
        return None

    def wait_cmd(t, what):
        found = ut.wait_for(lambda: (c := command_at(t)) is not None and [c], timeout_s=10.0,
                            what=what, on_timeout=processes.report)
        return found[0]

    # Before a plan (installed before_plan: hold): the first measured state is held, the
    # diagnostics still say 'waiting for plan' (the harness waits on it).
    publish_state(0.0)
    held0 = wait_cmd(0.0, 'hold command before the plan')
    ut.wait_for(lambda: any('waiting for plan (holding' in s.message for m in diag
                            for s in m.status),
                what='waiting for plan (holding)', on_timeout=processes.report)
    assert np.all(held0 >= model.actuator_min) and np.all(held0 <= model.actuator_max)
    assert np.any(held0[8:] != 0.0)  # the bent arm's weight is compensated

    target = q0.copy()
    target[0] += 0.2
    target[7] += 0.1
    plan_pub.publish(convert.trajectory_to_msg(model.coordinate_names, [0.0], target[None],
                                               np.zeros((1, n)), np.zeros((1, n)),
                                               convert.time_to_msg(0.0)))
    ut.wait_for(lambda: any('plan received' in s.message for m in diag for s in m.status),
                what='plan received', on_timeout=processes.report)

    T = 0.01  # control_rate_hz 100 in the installed file
    cmds = []
    k = 1
    for k in range(1, 41):  # lockstep: state t_k out, command t_k back
        publish_state(k * T)
        cmds.append(wait_cmd(k * T, f'command {k}'))
    stamps = sorted({convert.time_from_msg(m.header.stamp) for m in commands})
    np.testing.assert_allclose(np.diff(stamps), T, atol=1e-9)  # one command per period
    ut.wait_for(lambda: len(setpoints) >= 40 and len(wrenches) >= 40,
                what='setpoints and wrenches')
    lo, hi = model.actuator_min, model.actuator_max
    assert all(np.all(c >= lo) and np.all(c <= hi) and np.all(np.isfinite(c)) for c in cmds)
    # A resent state (same stamp) gets the same command again.
    count = len(commands)
    publish_state(k * T)
    ut.wait_for(lambda: len(commands) > count, what='resent command')
    np.testing.assert_array_equal(command_at(k * T), cmds[-1])

    # The fault service flips the allocation: thruster_1 exactly 0 from the next step.
    response = probe.call(SetBool, names.allocator_fault_report_service('thruster_1'),
                          SetBool.Request(data=True))
    assert response.success
    k += 1
    publish_state(k * T)
    faulted = wait_cmd(k * T, 'command after fault')
    assert faulted[0] == 0.0 and cmds[-1][0] != 0.0

    # Invalid state: NaN joint rates -> safe output (zero_rate: the law's last effort
    # held, not the last command with its lead: issue 24 item 5; thruster_1 still 0).
    k += 1
    publish_state(k * T, vel=np.full(n - 6, np.nan))
    held = wait_cmd(k * T, 'safe output command')
    assert held[0] == 0.0 and np.all(np.isfinite(held)) and not np.array_equal(held, faulted)
    ut.wait_for(lambda: any('safe output' in s.message and 'NaN' in s.message
                            for m in diag for s in m.status), what='safe output status')
    # Wrongly named joints -> safe output as well.
    k += 1
    publish_state(k * T, joint_names=['a', 'b', 'c'])
    assert np.array_equal(wait_cmd(k * T, 'misnamed'), held)
    # Valid state again: tracking resumes.
    k += 1
    publish_state(k * T)
    resumed = wait_cmd(k * T, 'resumed')
    assert not np.array_equal(resumed, held) and resumed[0] == 0.0

    # Partial fault by parameter; an invalid value is refused with a reason.
    def set_eff(values):
        p = Parameter(name='reported_efficiency', value=ParameterValue(
            type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=values))
        return probe.call(SetParameters, f'/{names.ALLOCATOR_NODE}/set_parameters',
                          SetParameters.Request(parameters=[p])).results[0]

    bad = set_eff([1.0] * 10 + [2.0])
    assert not bad.successful and "[0, 1]" in bad.reason and "reported_efficiency" in bad.reason
    good = set_eff([0.0] + [1.0] * 9 + [0.5])
    assert good.successful
    k += 1
    publish_state(k * T)
    partial = wait_cmd(k * T, 'partial fault command')
    assert abs(partial[10]) <= 50.0 + 1e-9 and math.isfinite(partial[10])  # limits kept
    assert proc.alive(), processes.report()
    assert proc.stop() in (0, -2), proc.output()


def test_invalid_parameter_stops_the_node_naming_the_field(processes):
    # x: K1 K2 = 6 * 12 = 72 < K3 = 100 (the default K1, K2): not Hurwitz
    proc = processes.start([str(ut.ros2_run_resolve('uvms_allocator', 'allocator_node')),
                            '--ros-args', '-p', 'gains.k3:=[100.0, 8.0, 8.0, 8.0, 8.0, 8.0, '
                            '512.0, 512.0, 512.0]'])
    rc = proc.proc.wait(60)
    assert rc == 1, proc.output()
    assert 'gains' in proc.output() and 'Hurwitz' in proc.output()
    assert 'Traceback' not in proc.output()


def test_sigterm_stops_cleanly(processes, probe):
    import signal

    proc = processes.start([str(ut.ros2_run_resolve('uvms_allocator', 'allocator_node'))])
    probe.wait_for_node(names.ALLOCATOR_NODE)
    proc.proc.send_signal(signal.SIGTERM)
    assert proc.proc.wait(20) == 0, proc.output()
    assert 'Traceback' not in proc.output()


def test_node_survives_bad_odometry_future_stamps_and_stale_state(processes, probe):
    """Issue 14: a NaN / zero-norm quaternion killed the node; one future stamp blocked
    every later state; no watchdog. Now: refused with a diagnostic, the loop goes on; the
    watchdog gives the safe output while states stop and tracking resumes after."""
    from rosgraph_msgs.msg import Clock

    model = UvmsModel.from_yaml(paths.model_config_path())
    n = model.dof
    params = paths.package_config_path('uvms_allocator', 'allocator.yaml')
    proc = processes.start([str(ut.ros2_run_resolve('uvms_allocator', 'allocator_node')),
                            '--ros-args', '--params-file', str(params)])
    node = probe.node
    plan_pub = node.create_publisher(JointTrajectory, names.REFERENCE_TRAJECTORY_TOPIC,
                                     qos.QOS_LATCHED)
    odom_pub = node.create_publisher(Odometry, names.STATE_ODOMETRY_TOPIC, qos.QOS_STREAM)
    joint_pub = node.create_publisher(JointState, names.STATE_JOINTS_TOPIC, qos.QOS_STREAM)
    clock_pub = node.create_publisher(Clock, '/clock', qos.QOS_STREAM)
    commands = probe.collect(JointState, names.ACTUATORS_COMMAND_TOPIC, qos.QOS_STREAM)
    demands = probe.collect(JointState, names.ACTUATORS_DEMAND_TOPIC, qos.QOS_STREAM)
    diag = probe.collect(DiagnosticArray, names.DIAGNOSTICS_TOPIC, qos.QOS_DIAGNOSTICS)
    probe.wait_for_node(names.ALLOCATOR_NODE)
    ut.wait_for(lambda: odom_pub.get_subscription_count() and joint_pub.get_subscription_count()
                and plan_pub.get_subscription_count() and clock_pub.get_subscription_count(),
                what='allocator subscriptions', on_timeout=processes.report)
    q0 = np.zeros(n)
    q0[6:] = BENT
    joint_names = list(model.coordinate_names[6:])
    plan_pub.publish(convert.trajectory_to_msg(model.coordinate_names, [0.0], q0[None],
                                               np.zeros((1, n)), np.zeros((1, n)),
                                               convert.time_to_msg(0.0)))
    ut.wait_for(lambda: any('plan received' in s.message for m in diag for s in m.status),
                what='plan received', on_timeout=processes.report)

    def publish_state(t, stamp_t=None, quat=None):
        clock_pub.publish(Clock(clock=convert.time_to_msg(t)))
        stamp = convert.time_to_msg(t if stamp_t is None else stamp_t)
        odom = convert.odometry_to_msg(q0[:6], np.zeros(6), stamp)
        if quat is not None:
            o = odom.pose.pose.orientation
            o.x, o.y, o.z, o.w = quat
        odom_pub.publish(odom)
        joint_pub.publish(convert.joint_state_to_msg(joint_names, q0[6:], np.zeros(n - 6),
                                                     stamp))

    def command_at(t):
        for msg in reversed(commands):
            if abs(convert.time_from_msg(msg.header.stamp) - t) < 1e-9:
                return convert.actuators_from_msg(msg, model.actuator_names)[1]
        return None

    def answered(t, what):
        return ut.wait_for(lambda: (c := command_at(t)) is not None and [c], timeout_s=10.0,
                           what=what, on_timeout=processes.report)[0]

    T = 0.01
    k = 1
    for k in range(1, 6):
        publish_state(k * T)
        answered(k * T, f'command {k}')
    for quat in ((float('nan'), 0.0, 0.0, 1.0), (0.0, 0.0, 0.0, 0.0)):
        k += 1
        publish_state(k * T, quat=quat)
        answered(k * T, 'safe output for a bad quaternion')
    ut.wait_for(lambda: any('safe output' in s.message for m in diag for s in m.status),
                what='safe output diagnostic', on_timeout=processes.report)
    # one state stamped in the future (a wall-clock stamp in a sim-time graph)
    k += 1
    publish_state(k * T, stamp_t=1.7e9)
    for j in range(k + 1, k + 4):
        publish_state(j * T)
        answered(j * T, 'a correct state after the future stamp')
    k += 3
    assert proc.alive(), processes.report()
    # the states stop: the watchdog (state_timeout 0.5 s) publishes the safe output
    count = len(commands)
    ut.wait_for(lambda: any('watchdog' in s.message for m in diag for s in m.status),
                timeout_s=10.0, what='watchdog diagnostic', on_timeout=processes.report)
    ut.wait_for(lambda: len(commands) > count, what='watchdog safe output')
    k += 1
    publish_state(k * T)
    answered(k * T, 'tracking resumed')
    ut.wait_for(lambda: len(demands) >= 5, what='demand stream')
    ut.wait_for(lambda: any(kv.key == f'published.{names.ACTUATORS_DEMAND_TOPIC}'
                            for m in diag for s in m.status for kv in s.values),
                what='published counts in diagnostics')
    # issue 24 item 3: the strict priority's convergence is on /diagnostics
    keys = {kv.key: kv.value for m in diag for s in m.status for kv in s.values}
    assert keys.get('allocation_converged') in ('yes', 'no'), keys
    assert keys.get('non_converged_steps', '').isdigit(), keys
    assert proc.alive(), processes.report()
    assert proc.stop() in (0, -2), proc.output()
