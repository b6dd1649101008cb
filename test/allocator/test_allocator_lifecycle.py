"""allocator_node as a managed (lifecycle) node, issue 26, through the standard
``lifecycle_msgs`` services: with ``autostart:=false`` it waits unconfigured; configure
builds it, activate tracks; deactivate answers the next state (one control period) with
the safe output (``deactivate_output: safe_output``: the effort held, the same command
every period; ``zero``: exactly 0); activate re-enters the plan from the measured state
(a blend that starts there, no jump to where the plan has moved meanwhile); a bad
parameter refuses configure naming the field; SIGINT / SIGTERM end it with status 0 in
every state. (``autostart`` true, the default, is every other allocator_node test.)"""

import signal

from diagnostic_msgs.msg import DiagnosticArray
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory
import uvms_testing as ut

from uvms_model import UvmsModel
from uvms_msgs_py import convert, names, paths, qos

pytestmark = [pytest.mark.slow, pytest.mark.timeout(180)]

T = 0.01  # control period of the installed file (100 Hz)
BENT = (1.0, -1.6, -0.4)


def _start(processes, *params):
    args = [str(ut.ros2_run_resolve('uvms_allocator', 'allocator_node')), '--ros-args',
            '--params-file', str(paths.package_config_path('uvms_allocator',
                                                           'allocator.yaml'))]
    for p in ('autostart:=false', *params):
        args += ['-p', p]
    return processes.start(args)


def _state(probe):
    return probe.call(GetState, f'/{names.ALLOCATOR_NODE}/get_state',
                      GetState.Request(), timeout_s=30.0, resend_s=2.0).current_state.label


def _change(probe, transition):
    request = ChangeState.Request(transition=Transition(id=transition))
    return probe.call(ChangeState, f'/{names.ALLOCATOR_NODE}/change_state', request,
                      timeout_s=120.0).success  # configure loads the numba kernels


def _messages(diag):
    return [s.message for m in diag for s in m.status if s.name.endswith(names.ALLOCATOR_NODE)
            or names.ALLOCATOR_NODE in s.name]


class _Rig:
    """States out by hand, the answers of each stamp collected (lockstep by hand)."""

    def __init__(self, probe, processes):
        self.model = UvmsModel.from_yaml(paths.model_config_path())
        node, self.processes = probe.node, processes
        self.odom = node.create_publisher(Odometry, names.STATE_ODOMETRY_TOPIC, qos.QOS_STREAM)
        self.joints = node.create_publisher(JointState, names.STATE_JOINTS_TOPIC,
                                            qos.QOS_STREAM)
        self.plan = node.create_publisher(JointTrajectory, names.REFERENCE_TRAJECTORY_TOPIC,
                                          qos.QOS_LATCHED)
        self.commands = probe.collect(JointState, names.ACTUATORS_COMMAND_TOPIC,
                                      qos.QOS_STREAM)
        self.setpoints = probe.collect(JointTrajectory, names.REFERENCE_SETPOINT_TOPIC,
                                       qos.QOS_STREAM)
        self.q0 = np.zeros(self.model.dof)
        self.q0[6:] = BENT

    def connected(self):
        ut.wait_for(lambda: self.odom.get_subscription_count()
                    and self.joints.get_subscription_count()
                    and self.plan.get_subscription_count(), what='allocator subscriptions',
                    on_timeout=self.processes.report)

    def publish_plan(self):
        """A 1 s move of 0.2 m in x from the held state (the plan starts there: no blend)."""
        n = self.model.dof
        target = self.q0.copy()
        target[0] += 0.2
        self.plan.publish(convert.trajectory_to_msg(
            self.model.coordinate_names, [0.0, 1.0], np.stack([self.q0, target]),
            np.zeros((2, n)), np.zeros((2, n)), convert.time_to_msg(0.0)))

    def _at(self, stream, t):
        for msg in reversed(stream):
            if abs(convert.time_from_msg(msg.header.stamp) - t) < 1e-9:
                return msg
        return None

    def answer(self, k):
        """Publish the state of period ``k`` (q0 at rest); return (command, setpoint q_d)."""
        n, stamp = self.model.dof, convert.time_to_msg(k * T)
        self.odom.publish(convert.odometry_to_msg(self.q0[:6], np.zeros(6), stamp))
        self.joints.publish(convert.joint_state_to_msg(
            list(self.model.coordinate_names[6:]), self.q0[6:], np.zeros(n - 6), stamp))
        ut.wait_for(lambda: self._at(self.commands, k * T) and self._at(self.setpoints, k * T),
                    timeout_s=20.0, what=f'answer of period {k}',
                    on_timeout=self.processes.report)
        cmd = convert.actuators_from_msg(self._at(self.commands, k * T),
                                         self.model.actuator_names)[1]
        names_, _, q, _, _ = convert.trajectory_from_msg(self._at(self.setpoints, k * T))
        order = [list(names_).index(c) for c in self.model.coordinate_names]
        return np.asarray(cmd), np.asarray(q[0])[order]


@pytest.mark.parametrize('output', ['safe_output', 'zero'])
def test_deactivate_holds_the_safe_output_activate_resumes(processes, probe, output):
    rig = _Rig(probe, processes)
    diag = probe.collect(DiagnosticArray, names.DIAGNOSTICS_TOPIC, qos.QOS_DIAGNOSTICS)
    node = _start(processes, f'deactivate_output:={output}')
    assert _state(probe) == 'unconfigured'
    assert _change(probe, Transition.TRANSITION_CONFIGURE), processes.report()
    assert _state(probe) == 'inactive'
    assert _change(probe, Transition.TRANSITION_ACTIVATE)
    assert _state(probe) == 'active'
    rig.connected()
    rig.publish_plan()
    ut.wait_for(lambda: any('plan received' in m for m in _messages(diag)), 30,
                'plan received', on_timeout=processes.report)
    tracked = [rig.answer(k) for k in range(1, 21)]
    assert tracked[-1][1][0] > rig.q0[0] + 1e-4  # the reference moves along the plan
    assert not np.array_equal(tracked[-1][0], tracked[-2][0])  # the law's command moves

    assert _change(probe, Transition.TRANSITION_DEACTIVATE)
    assert _state(probe) == 'inactive'
    held = [rig.answer(k) for k in range(21, 26)]  # the very next state: one period
    for cmd, q_d in held:
        np.testing.assert_array_equal(q_d, tracked[-1][1])  # the setpoint stops
        if output == 'zero':
            assert np.all(cmd == 0.0)
        else:  # the effort held: one command every period, inside the limits
            np.testing.assert_array_equal(cmd, held[0][0])
            assert np.all(cmd >= rig.model.actuator_min) and np.all(
                cmd <= rig.model.actuator_max) and np.any(cmd != 0.0)
    ut.wait_for(lambda: any('inactive' in m and 'safe output' in m for m in _messages(diag)),
                30, 'inactive on /diagnostics', on_timeout=processes.report)

    assert _change(probe, Transition.TRANSITION_ACTIVATE)
    resumed = [rig.answer(k) for k in range(26, 31)]
    # The plan went on while inactive (plan(0.26 s) is well ahead of x0): the reference
    # re-enters it from the measured state, so the first setpoint is that state.
    np.testing.assert_allclose(resumed[0][1], rig.q0, atol=1e-9)
    assert resumed[-1][1][0] > resumed[0][1][0]  # and follows the plan from there
    assert not np.array_equal(resumed[0][0], resumed[1][0])  # the law commands again
    assert _change(probe, Transition.TRANSITION_DEACTIVATE)
    assert _change(probe, Transition.TRANSITION_CLEANUP)
    assert _state(probe) == 'unconfigured'
    assert node.stop(sig=signal.SIGTERM) == 0, node.output()
    assert 'Traceback' not in node.output()


def test_bad_parameter_refuses_configure_naming_the_field(processes, probe):
    diag = probe.collect(DiagnosticArray, names.DIAGNOSTICS_TOPIC, qos.QOS_DIAGNOSTICS)
    node = _start(processes, 'safe_output:=explode')
    assert not _change(probe, Transition.TRANSITION_CONFIGURE)
    assert _state(probe) == 'unconfigured'
    ut.wait_for(lambda: any('safe_output' in m for m in _messages(diag)), 30,
                'the field on /diagnostics', on_timeout=processes.report)
    assert 'safe_output' in node.output()
    assert node.stop(sig=signal.SIGINT) == 0, node.output()


@pytest.mark.parametrize('transitions', [(), (Transition.TRANSITION_CONFIGURE,)],
                         ids=['unconfigured', 'inactive'])
def test_signal_ends_every_state_with_status_zero(processes, probe, transitions):
    node = _start(processes)
    assert _state(probe) == 'unconfigured'
    for t in transitions:
        assert _change(probe, t)
    assert node.stop(sig=signal.SIGTERM) == 0, node.output()
    assert 'Traceback' not in node.output()
