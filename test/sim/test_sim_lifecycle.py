"""sim_node as a managed (lifecycle) node, issue 26: with ``autostart:=false`` it waits
unconfigured; configure builds it (nothing published while inactive), activate runs it,
deactivate pauses the simulator, activate resumes it, cleanup releases it; a bad
parameter refuses configure naming the field; SIGINT / SIGTERM end it with status 0 in
every state. (``autostart`` true, the default, is every other sim_node test.)"""

import signal

from diagnostic_msgs.msg import DiagnosticArray
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from nav_msgs.msg import Odometry
import pytest
from rosgraph_msgs.msg import Clock
from test_sim_node import CommandEcho, sim_values, stamp_ns, start_sim
import uvms_testing as ut

from uvms_msgs_py import names, qos

pytestmark = [pytest.mark.slow, pytest.mark.timeout(180)]


def _state(probe):
    return probe.call(GetState, f'/{names.SIM_NODE}/get_state',
                      GetState.Request(), timeout_s=30.0, resend_s=2.0).current_state.label


def _change(probe, transition):
    request = ChangeState.Request(transition=Transition(id=transition))
    return probe.call(ChangeState, f'/{names.SIM_NODE}/change_state', request,
                      timeout_s=120.0).success  # configure loads the numba kernels


def _quiet_for_two_reports(diag, stream):
    """Return whether ``stream`` got nothing over two status reports (1 Hz)."""
    seen, n = len(diag), len(stream)
    ut.wait_for(lambda: len(diag) >= seen + 2, 30, 'two more status reports')
    return len(stream) == n


def test_managed_node_runs_only_while_active(processes, probe):
    clock = probe.collect(Clock, names.CLOCK_TOPIC, qos.QOS_CLOCK)
    odom = probe.collect(Odometry, names.STATE_ODOMETRY_TOPIC, qos.QOS_STREAM)
    diag = probe.collect(DiagnosticArray, names.DIAGNOSTICS_TOPIC, qos.QOS_DIAGNOSTICS)
    CommandEcho(probe)
    sim = start_sim(processes, 'autostart:=false')
    assert _state(probe) == 'unconfigured'
    assert _change(probe, Transition.TRANSITION_CONFIGURE), processes.report()
    assert _state(probe) == 'inactive'
    assert _quiet_for_two_reports(diag, clock) and not clock
    assert _change(probe, Transition.TRANSITION_ACTIVATE)
    ut.wait_for(lambda: odom and stamp_ns(odom[-1]) >= 10**8, 60, 'lockstep running',
                on_timeout=processes.report)
    assert _change(probe, Transition.TRANSITION_DEACTIVATE)
    assert _state(probe) == 'inactive'
    ut.wait_for(lambda: 'inactive' in sim_values(diag)[0].message, 30, 'status inactive')
    assert _quiet_for_two_reports(diag, clock)  # the simulator pauses
    t_paused = stamp_ns(odom[-1])
    assert _change(probe, Transition.TRANSITION_ACTIVATE)
    ut.wait_for(lambda: stamp_ns(odom[-1]) > t_paused + 10**8, 60, 'running again')
    assert sim_values(diag)[1].get('missed_deadlines', '0') == '0'  # the pause is no miss
    assert _change(probe, Transition.TRANSITION_DEACTIVATE)
    assert _change(probe, Transition.TRANSITION_CLEANUP)
    assert _state(probe) == 'unconfigured'
    assert sim.stop(sig=signal.SIGTERM) == 0, sim.output()
    assert 'Traceback' not in sim.output()


def test_bad_parameter_refuses_configure_naming_the_field(processes, probe):
    diag = probe.collect(DiagnosticArray, names.DIAGNOSTICS_TOPIC, qos.QOS_DIAGNOSTICS)
    sim = start_sim(processes, 'autostart:=false', 'thrusters.model:=healey')
    assert not _change(probe, Transition.TRANSITION_CONFIGURE)
    assert _state(probe) == 'unconfigured'
    ut.wait_for(lambda: 'thrusters.model' in (sim_values(diag)[0].message
                                             if sim_values(diag)[0] else ''),
                30, 'the field on /diagnostics', on_timeout=processes.report)
    assert 'thrusters.model' in sim.output()
    assert sim.stop(sig=signal.SIGINT) == 0, sim.output()


@pytest.mark.parametrize('transitions', [(), (Transition.TRANSITION_CONFIGURE,)],
                         ids=['unconfigured', 'inactive'])
def test_signal_ends_every_state_with_status_zero(processes, probe, transitions):
    sim = start_sim(processes, 'autostart:=false')
    assert _state(probe) == 'unconfigured'
    for t in transitions:
        assert _change(probe, t)
    assert sim.stop(sig=signal.SIGTERM) == 0, sim.output()
    assert 'Traceback' not in sim.output()
