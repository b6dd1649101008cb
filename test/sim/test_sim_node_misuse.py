"""Issue 14, cases 5 and 6 on the real sim_node: bad commands on its one subscribed topic
(``/uvms/actuators/command``), a flood, and misuse of its services and parameter.

A bad command is rejected (``rejected_commands``, ``last_rejection`` on ``/diagnostics``,
a warning at most once a second), one with another stamp than the waiting state's is
ignored (``stale_commands``); neither is integrated: the plant waits at the same state,
and the next valid command moves it on. Applied efforts stay finite and within limits.
"""

import math

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool, Trigger
from test_sim_node import ACTUATORS, CommandEcho, sim_values, stamp_ns, start_sim
import uvms_testing as ut

from uvms_model import UvmsModel
from uvms_msgs_py import convert, names, paths, qos

pytestmark = [pytest.mark.slow, pytest.mark.timeout(150)]

NS = 1_000_000_000
MODEL = UvmsModel.from_yaml(paths.model_config_path())


def _set_efficiency(probe, values, kind=ParameterType.PARAMETER_DOUBLE_ARRAY):
    value = ParameterValue(type=kind)
    if kind == ParameterType.PARAMETER_DOUBLE_ARRAY:
        value.double_array_value = values
    else:
        value.string_array_value = values
    p = ParameterMsg(name='actuator_efficiency', value=value)
    return probe.call(SetParameters, f'/{names.SIM_NODE}/set_parameters',
                      SetParameters.Request(parameters=[p])).results[0]


def test_bad_commands_and_a_flood_are_never_integrated(processes, probe):
    odom = probe.collect(Odometry, names.STATE_ODOMETRY_TOPIC, qos.QOS_STREAM)
    applied = probe.collect(JointState, names.ACTUATORS_APPLIED_TOPIC, qos.QOS_STREAM)
    diag = probe.collect(DiagnosticArray, names.DIAGNOSTICS_TOPIC, qos.QOS_DIAGNOSTICS)
    echo = CommandEcho(probe)
    sim = start_sim(processes, 'lockstep.timeout_s:=60.0')
    probe.wait_for_node(names.SIM_NODE)
    ut.wait_for(lambda: odom and stamp_ns(odom[-1]) >= NS // 10, 60, 't = 0.1 s',
                on_timeout=processes.report)
    echo.enabled.clear()
    ut.wait_for(lambda: len(odom) >= 2 and stamp_ns(odom[-1]) == stamp_ns(odom[-2]), 30,
                'a re-sent state (the sim waits)')
    waiting = odom[-1].header.stamp
    t_wait = stamp_ns(odom[-1])
    zeros = [0.0] * len(ACTUATORS)
    bad = [
        (ACTUATORS, [math.inf] + zeros[1:]),
        (ACTUATORS, zeros[:-1] + [-math.inf]),
        (ACTUATORS, [math.nan] * len(ACTUATORS)),
        ([], []),  # no names
        (ACTUATORS, zeros[:5]),  # too few efforts
        (ACTUATORS, zeros + [0.0]),  # too many
        (ACTUATORS[:-1] + ['thruster_1'], zeros),  # a name twice, a joint missing
        (['x'] * len(ACTUATORS), zeros),  # unknown names
    ]
    for names_, efforts in bad:
        echo.send(waiting, names_, efforts)
    ut.wait_for(lambda: sim_values(diag)[1].get('rejected_commands') == str(len(bad)), 30,
                f'{len(bad)} rejected commands', on_timeout=processes.report)
    # stamps: the past, the future, negative: ignored (counted as stale)
    stale_before = int(sim_values(diag)[1].get('stale_commands', '0'))
    for stamp in (convert.time_to_msg(t_wait * 1e-9 - 0.05),
                  convert.time_to_msg(t_wait * 1e-9 + 1e6), Time(sec=-3, nanosec=0)):
        echo.send(stamp, ACTUATORS, zeros)
    ut.wait_for(lambda: int(sim_values(diag)[1].get('stale_commands', '0'))
                >= stale_before + 3, 30, 'stale commands counted', on_timeout=processes.report)
    # a flood: 10x the rate of valid-looking commands for other stamps, and bad ones
    for i in range(100):
        echo.send(convert.time_to_msg(t_wait * 1e-9 + (i + 1) * 1e-3), ACTUATORS, zeros)
        if i % 10 == 0:
            echo.send(waiting, ACTUATORS, [math.nan] + zeros[1:])
    # (the subscription's queue may shed part of a flood: counted are those read)
    ut.wait_for(lambda: int(sim_values(diag)[1].get('stale_commands', '0'))
                > stale_before + 3, 30, 'the flood read', on_timeout=processes.report)
    ut.wait_for(lambda: int(sim_values(diag)[1].get('rejected_commands')) > len(bad),
                30, 'bad commands of the flood rejected', on_timeout=processes.report)
    assert stamp_ns(odom[-1]) == t_wait  # nothing was integrated
    status, values = sim_values(diag)
    assert values['last_rejection'] and status.level != 0  # it says so
    warnings = sim.output().count('command rejected')
    assert warnings <= 5, warnings  # 18 rejections in well under 5 s: throttled
    # the loop goes on with the next valid command
    echo.enabled.set()
    echo.send(waiting, ACTUATORS, [10.0] * len(ACTUATORS))
    ut.wait_for(lambda: stamp_ns(odom[-1]) > t_wait + NS // 10, 30, 'running again',
                on_timeout=processes.report)
    for msg in list(applied):
        effort = np.array(convert.actuators_from_msg(msg, ACTUATORS)[1])
        assert np.all(np.isfinite(effort))
        assert np.all(effort >= MODEL.actuator_min) and np.all(effort <= MODEL.actuator_max)
    assert sim.alive(), processes.report()
    assert sim.stop() == 0, sim.output()
    assert 'Traceback' not in sim.output()


def test_services_and_parameter_misuse_are_answered(processes, probe):
    diag = probe.collect(DiagnosticArray, names.DIAGNOSTICS_TOPIC, qos.QOS_DIAGNOSTICS)
    odom = probe.collect(Odometry, names.STATE_ODOMETRY_TOPIC, qos.QOS_STREAM)
    sim = start_sim(processes, 'lockstep.timeout_s:=60.0', 'fault_report:=false')
    probe.wait_for_node(names.SIM_NODE)
    # before the first command (the sim waits with no deadline): answered
    resume = probe.call(Trigger, names.SIM_RESUME_SERVICE, Trigger.Request())
    assert not resume.success and resume.message == 'not paused'
    reset = probe.call(Trigger, names.SIM_RESET_SERVICE, Trigger.Request())
    assert reset.success and reset.message
    inject = names.sim_fault_inject_service('thruster_3')
    first = probe.call(SetBool, inject, SetBool.Request(data=True))
    again = probe.call(SetBool, inject, SetBool.Request(data=True))
    assert first.success and again.success and 'already' in again.message  # idempotent
    # invalid efficiencies: refused with the reason
    n = len(ACTUATORS)
    for values in ([1.5] + [1.0] * (n - 1), [-0.1] + [1.0] * (n - 1),
                   [math.nan] + [1.0] * (n - 1), [math.inf] + [1.0] * (n - 1),
                   [1.0] * 3, []):
        result = _set_efficiency(probe, values)
        assert not result.successful and 'actuator_efficiency' in result.reason, values
    wrong_type = _set_efficiency(probe, ['a'] * n, ParameterType.PARAMETER_STRING_ARRAY)
    assert not wrong_type.successful and wrong_type.reason
    tiny = _set_efficiency(probe, [1e-320] + [1.0] * (n - 1))  # denormal, in [0, 1]
    assert tiny.successful, tiny.reason
    # concurrent fault injections and restores from four clients
    requests = [('thruster_1', True), ('thruster_1', False), ('thruster_1', True),
                ('joint_2', True)] * 3
    answers = ut.concurrent_set_bool_calls(probe, names.sim_fault_inject_service, requests)
    assert all(a.success and a.message for a in answers)
    assert probe.call(SetBool, names.sim_fault_inject_service('thruster_1'),
                      SetBool.Request(data=False)).success
    ut.wait_for(lambda: sim_values(diag)[1].get('failed_actuators') == 'thruster_3, joint_2',
                30, 'the failed set in diagnostics', on_timeout=processes.report)
    efficiency = [float(v) for v in sim_values(diag)[1]['actuator_efficiency'].split(',')]
    assert 0.0 < efficiency[0] < 1e-300 and efficiency[1:3] == [1.0, 0.0]  # thruster_3 off
    # nothing ran without a command (the reset gave its state the next stamp, t = T)
    assert not odom or stamp_ns(odom[-1]) <= NS // 100
    assert sim.alive(), processes.report()
    assert sim.stop() == 0, sim.output()
    assert 'Traceback' not in sim.output()
