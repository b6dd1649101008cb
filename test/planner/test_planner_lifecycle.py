"""planner_node as a managed (lifecycle) node, issue 26, through the standard
``lifecycle_msgs`` services: with ``autostart:=false`` it waits unconfigured; a bad
parameter refuses configure naming the field (answer, log and ``/diagnostics``);
configure + activate plans and publishes; SIGTERM ends it with status 0 in every state.
(``autostart`` true, the default, is every other planner_node test.)"""

import signal

from diagnostic_msgs.msg import DiagnosticArray
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
import pytest
from test_planner_node import _start
from trajectory_msgs.msg import JointTrajectory
import uvms_testing as ut

from uvms_msgs_py import names, qos

pytestmark = [pytest.mark.slow, pytest.mark.timeout(240)]
NODE = f'/{names.PLANNER_NODE}'


def _state(probe):
    return probe.call(GetState, f'{NODE}/get_state', GetState.Request(),
                      timeout_s=60.0, resend_s=2.0).current_state.label


def _change(probe, transition):
    request = ChangeState.Request(transition=Transition(id=transition))
    return probe.call(ChangeState, f'{NODE}/change_state', request, timeout_s=120.0).success


def _planner_message(diag):
    for msg in reversed(diag):
        for status in msg.status:
            if status.name == NODE:
                return status.message
    return ''


def test_configure_refuses_a_bad_parameter_naming_the_field(processes, probe):
    diag = probe.collect(DiagnosticArray, names.DIAGNOSTICS_TOPIC, qos.QOS_DIAGNOSTICS)
    proc = _start(processes, '-p', 'autostart:=false', '-p', 'realizability.policy:=drop')
    assert _state(probe) == 'unconfigured', processes.report()
    assert not _change(probe, Transition.TRANSITION_CONFIGURE)
    assert _state(probe) == 'unconfigured'
    ut.wait_for(lambda: 'realizability.policy' in _planner_message(diag), 30,
                'the field on /diagnostics', on_timeout=processes.report)
    assert 'realizability.policy' in proc.output()
    assert proc.stop(sig=signal.SIGTERM) == 0, proc.output()


def test_activate_plans_and_publishes_deactivate_and_cleanup(processes, probe):
    traj = probe.collect(JointTrajectory, names.REFERENCE_TRAJECTORY_TOPIC, qos.QOS_LATCHED)
    proc = _start(processes, '-p', 'autostart:=false')
    assert _state(probe) == 'unconfigured', processes.report()
    assert _change(probe, Transition.TRANSITION_CONFIGURE), processes.report()
    assert _state(probe) == 'inactive'
    assert not traj  # configured, not active: nothing planned or published
    assert _change(probe, Transition.TRANSITION_ACTIVATE)
    ut.wait_for(lambda: traj, 180.0, 'the latched plan', on_timeout=processes.report)
    assert len(traj[0].points) == 20 * 50 + 1
    assert _change(probe, Transition.TRANSITION_DEACTIVATE)
    assert _change(probe, Transition.TRANSITION_CLEANUP)
    assert _state(probe) == 'unconfigured'
    assert proc.stop(sig=signal.SIGTERM) == 0, proc.output()
    assert 'Traceback' not in proc.output()


@pytest.mark.parametrize('transitions', [(), (Transition.TRANSITION_CONFIGURE,)],
                         ids=['unconfigured', 'inactive'])
def test_sigterm_ends_every_state_with_status_zero(processes, probe, transitions):
    proc = _start(processes, '-p', 'autostart:=false')
    assert _state(probe) == 'unconfigured', processes.report()
    for t in transitions:
        assert _change(probe, t)
    assert proc.stop(sig=signal.SIGTERM) == 0, proc.output()
    assert 'Traceback' not in proc.output()
