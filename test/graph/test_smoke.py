"""Two-process smoke test: a real node process and a test-side node, real topic + service.

``sim_node`` is started from the install tree (resolved like ``ros2 run``); the test
node (private context) receives ``/clock`` and ``/diagnostics`` and calls the
fault-injection services.
"""

from diagnostic_msgs.msg import DiagnosticArray
import pytest
from rosgraph_msgs.msg import Clock
from std_srvs.srv import SetBool
import uvms_testing as ut

from uvms_msgs_py import convert, names, qos

pytestmark = [pytest.mark.slow, pytest.mark.timeout(90)]


def status_values(array_msgs, node):
    """Key/values of the latest status of ``node`` among received DiagnosticArrays."""
    for msg in reversed(array_msgs):
        for status in msg.status:
            if status.name == f'/{node}':
                return status, {kv.key: kv.value for kv in status.values}
    return None


def test_sim_node_clock_topic_and_fault_service(processes, probe):
    clock = probe.collect(Clock, names.CLOCK_TOPIC, qos.QOS_CLOCK)
    diag = probe.collect(DiagnosticArray, names.DIAGNOSTICS_TOPIC, qos.QOS_DIAGNOSTICS)
    # real-time mode: sim time advances with the wall clock without a controller
    sim = processes.start([str(ut.ros2_run_resolve('uvms_sim', 'sim_node')), '--ros-args',
                           '-p', 'timing_mode:=realtime'])
    probe.wait_for_node(names.SIM_NODE)

    # Topic: /clock ticks arrive and sim time advances monotonically.
    ut.wait_for(lambda: len(clock) >= 5, what='5 /clock messages', on_timeout=processes.report)
    times = [convert.clock_from_msg(m) for m in list(clock)]
    assert all(b > a for a, b in zip(times, times[1:], strict=False))

    # Diagnostics: the node says what it does now, level OK, with its role.
    found = ut.wait_for(lambda: status_values(diag, names.SIM_NODE), what='sim status')
    status, values = found
    assert status.level == convert_level_ok()
    assert status.message == 'realtime: running'
    assert 'role' in values and values['failed_actuators'] == 'none'

    # Service: inject a fault, see it in the status, inject again, recover.
    inject = names.sim_fault_inject_service('thruster_1')
    response = probe.call(SetBool, inject, SetBool.Request(data=True))
    assert response.success and response.message == 'thruster_1 failed'
    ut.wait_for(lambda: (status_values(diag, names.SIM_NODE) or (None, {}))[1]
                .get('failed_actuators') == 'thruster_1', what='fault in diagnostics')
    again = probe.call(SetBool, inject, SetBool.Request(data=True))
    assert again.success and again.message == 'thruster_1 already failed'
    recovered = probe.call(SetBool, inject, SetBool.Request(data=False))
    assert recovered.success and recovered.message == 'thruster_1 healthy'

    # Every actuator of the paper's system has its service.
    service_names = {n for n, _ in probe.node.get_service_names_and_types()}
    for actuator in names.actuator_names(names.PAPER_NUM_JOINTS):
        assert names.sim_fault_inject_service(actuator) in service_names

    assert sim.alive(), processes.report()
    assert sim.stop() == 0, sim.output()  # clean exit on SIGINT: status 0 only


def convert_level_ok():
    from diagnostic_msgs.msg import DiagnosticStatus

    return DiagnosticStatus.OK
