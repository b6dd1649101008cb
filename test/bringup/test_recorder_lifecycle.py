"""recorder_node as a managed (lifecycle) node, issue 26: with ``autostart:=false`` it
waits unconfigured (no bag); configure opens the bag (nothing recorded while inactive),
activate records, deactivate stops recording, cleanup closes the bag (readable, the loss
check in its metadata); a bad parameter refuses configure naming the field; SIGINT /
SIGTERM end it with status 0 in every state. (``autostart`` true, the default, is
test_recorder_node.py.)"""

import signal
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
import numpy as np
import pytest
from rosbags.rosbag2 import Reader
from sensor_msgs.msg import JointState
from test_recorder_node import ACT, recorder_values, start_recorder
import uvms_testing as ut

from uvms_bringup import bag as bagmod
from uvms_msgs_py import convert, names, qos

pytestmark = [pytest.mark.slow, pytest.mark.timeout(180)]
NODE = names.RECORDER_NODE
KEY = f'recorded.{names.ACTUATORS_APPLIED_TOPIC}'


def _state(probe):
    return probe.call(GetState, f'/{NODE}/get_state', GetState.Request(), timeout_s=30.0,
                      resend_s=2.0).current_state.label


def _change(probe, transition):
    request = ChangeState.Request(transition=Transition(id=transition))
    return probe.call(ChangeState, f'/{NODE}/change_state', request, timeout_s=60.0).success


def _status(diag):
    for arr in reversed(diag):
        for st in arr.status:
            if st.name == f'/{NODE}':
                return st.message
    return ''


def test_managed_recorder_records_only_while_active(processes, probe, tmp_path):
    out = tmp_path / 'bag'
    diag = probe.collect(DiagnosticArray, names.DIAGNOSTICS_TOPIC, qos.QOS_DIAGNOSTICS)
    pub = probe.node.create_publisher(JointState, names.ACTUATORS_APPLIED_TOPIC,
                                      qos.QOS_STREAM_WRITER)
    rec = start_recorder(processes, out, ['-p', 'autostart:=false'])
    assert _state(probe) == 'unconfigured'
    assert not out.exists()
    assert _change(probe, Transition.TRANSITION_CONFIGURE), processes.report()
    assert _state(probe) == 'inactive' and out.is_dir()
    assert pub.get_subscription_count() == 0  # inactive: not subscribed

    def send(k):
        pub.publish(convert.actuators_to_msg(ACT, np.full(11, float(k)),
                                             convert.time_to_msg(k * 1e-3)))

    assert _change(probe, Transition.TRANSITION_ACTIVATE)
    ut.wait_for(lambda: pub.get_subscription_count() >= 1, 30, 'recorder subscribed')
    k = 0

    def recorded():
        nonlocal k
        k += 1
        send(k)
        return int(recorder_values(diag).get(KEY, '0')) >= 5

    ut.wait_for(recorded, timeout_s=60, poll_s=0.05, what='five samples recorded',
                on_timeout=processes.report)
    # deactivate while samples stream in: some are still queued for the subscriptions it
    # destroys (the executor delivered one to a destroyed handle once: the node died)
    stop = threading.Event()

    def stream():
        n = 2000
        while not stop.is_set():
            n += 1
            send(n)  # back to back: samples are queued when deactivate runs

    streamer = threading.Thread(target=stream, daemon=True)
    streamer.start()
    try:
        time.sleep(0.5)
        assert _change(probe, Transition.TRANSITION_DEACTIVATE)
        time.sleep(0.5)
    finally:
        stop.set()
        streamer.join(5)
    assert rec.proc.poll() is None, rec.output()
    assert _state(probe) == 'inactive'
    ut.wait_for(lambda: pub.get_subscription_count() == 0, 30, 'recorder unsubscribed')
    ut.wait_for(lambda: 'inactive' in _status(diag), 30, 'status inactive')
    for extra in range(1000, 1010):  # not recorded: nobody subscribed (stamps 1 s+)
        send(extra)
    assert _change(probe, Transition.TRANSITION_CLEANUP)
    assert _state(probe) == 'unconfigured'
    assert rec.stop(sig=signal.SIGTERM) == 0, rec.output()
    assert 'Traceback' not in rec.output()
    with Reader(out) as reader:  # closed by cleanup: readable, the loss check inside
        stamps = [t for c, t, _ in reader.messages() if c.topic == names.ACTUATORS_APPLIED_TOPIC]
        assert len(stamps) >= 5  # none sent after the deactivation (1.000-1.009 s)
        assert not [t for t in stamps if 1_000_000_000 <= t < 1_010_000_000]
    info = bagmod.bag_info(out)
    assert info.complete and 'recorder.loss_check' in info.custom_data


def test_bad_parameter_refuses_configure_naming_the_field(processes, probe, tmp_path):
    diag = probe.collect(DiagnosticArray, names.DIAGNOSTICS_TOPIC, qos.QOS_DIAGNOSTICS)
    (tmp_path / 'bag').mkdir()  # a bag is never overwritten
    rec = start_recorder(processes, tmp_path / 'bag', ['-p', 'autostart:=false'])
    assert not _change(probe, Transition.TRANSITION_CONFIGURE)
    assert _state(probe) == 'unconfigured'
    ut.wait_for(lambda: 'output_dir' in _status(diag), 30, 'the field on /diagnostics',
                on_timeout=processes.report)
    assert 'recorder_node.output_dir' in rec.output()
    assert rec.stop(sig=signal.SIGINT) == 0, rec.output()


@pytest.mark.parametrize('transitions', [(), (Transition.TRANSITION_CONFIGURE,),
                                         (Transition.TRANSITION_CONFIGURE,
                                          Transition.TRANSITION_ACTIVATE)],
                         ids=['unconfigured', 'inactive', 'active'])
def test_signal_ends_every_state_with_status_zero(processes, probe, tmp_path, transitions):
    rec = start_recorder(processes, tmp_path / 'bag', ['-p', 'autostart:=false'])
    assert _state(probe) == 'unconfigured'
    for t in transitions:
        assert _change(probe, t)
    assert rec.stop(sig=signal.SIGTERM) == 0, rec.output()
    assert 'Traceback' not in rec.output()
    if transitions:  # the bag closed on the way out: complete, the loss check inside
        info = bagmod.bag_info(tmp_path / 'bag')
        assert info.complete and 'recorder.loss_check' in info.custom_data
