"""sim_node in a real graph: lockstep protocol, topics on sim time, faults, reset, bad
commands, determinism of two lockstep runs, and clean shutdown on SIGINT / SIGTERM."""

import math
import signal
import threading

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool, Trigger
import uvms_testing as ut
from visualization_msgs.msg import MarkerArray

from uvms_msgs_py import convert, names, qos

pytestmark = [pytest.mark.slow]

ACTUATORS = list(names.actuator_names(names.PAPER_NUM_JOINTS))
NS = 1_000_000_000
# A reader as deep as the simulator's writer (reliable, keep last 1000): the stream
# reader's depth of 10 drops states when the probe's thread falls 100 ms behind on a
# loaded machine, which a test of "one state every period" would read as a skipped period.
DEEP = qos.QOS_STREAM_WRITER


def stamp_ns(msg):
    return msg.header.stamp.sec * NS + msg.header.stamp.nanosec


def sim_values(diag):
    for msg in reversed(list(diag)):
        for status in msg.status:
            if status.name == f'/{names.SIM_NODE}':
                return status, {kv.key: kv.value for kv in status.values}
    return None, {}


class CommandEcho:
    """A minimal controller: answers each new measured-state stamp with one command."""

    def __init__(self, probe, law=None):
        self.node = probe.node
        self.pub = self.node.create_publisher(JointState, names.ACTUATORS_COMMAND_TOPIC,
                                              qos.QOS_STREAM)
        self.law = law or (lambda t, odom: np.full(len(ACTUATORS), 50.0))
        self.enabled = threading.Event()
        self.enabled.set()
        self.answered = set()
        self.node.create_subscription(Odometry, names.STATE_ODOMETRY_TOPIC, self._on_state,
                                      qos.QOS_STREAM)

    def _on_state(self, msg):
        t = stamp_ns(msg)
        if not self.enabled.is_set() or t in self.answered:
            return
        self.answered.add(t)
        self.send(msg.header.stamp, ACTUATORS, self.law(t * 1e-9, msg))

    def send(self, stamp, names_, efforts):
        cmd = JointState()
        cmd.header.stamp = stamp
        cmd.name = list(names_)
        cmd.effort = [float(v) for v in efforts]
        self.pub.publish(cmd)


def start_sim(processes, *params):
    args = [str(ut.ros2_run_resolve('uvms_sim', 'sim_node')), '--ros-args']
    for p in params:
        args += ['-p', p]
    return processes.start(args)


@pytest.mark.timeout(150)
def test_lockstep_streams_faults_reset_pause_and_bad_commands(processes, probe):
    odom = probe.collect(Odometry, names.STATE_ODOMETRY_TOPIC, qos.QOS_STREAM)
    truth = probe.collect(Odometry, names.GROUND_TRUTH_ODOMETRY_TOPIC, qos.QOS_STREAM)
    applied = probe.collect(JointState, names.ACTUATORS_APPLIED_TOPIC, qos.QOS_STREAM)
    clock = probe.collect(Clock, names.CLOCK_TOPIC, qos.QOS_CLOCK)
    markers = probe.collect(MarkerArray, names.VISUALIZATION_MARKERS_TOPIC, qos.QOS_STREAM)
    diag = probe.collect(DiagnosticArray, names.DIAGNOSTICS_TOPIC, qos.QOS_DIAGNOSTICS)
    reports = []

    def on_report(request, response):  # a stand-in allocator's fault-report service
        reports.append(request.data)
        response.success = True
        response.message = 'thruster_1 reported faulty' if request.data else 'healthy'
        return response

    probe.node.create_service(SetBool, names.allocator_fault_report_service('thruster_1'),
                              on_report)
    echo = CommandEcho(probe)
    sim = start_sim(processes, 'lockstep.pause_times_s:=[0.5]', 'noise.seed:=3',
                    'lockstep.timeout_s:=60.0')
    probe.wait_for_node(names.SIM_NODE)

    # the sim pauses at t = 0.5 s (a scenario event) before it publishes that state; the
    # echo answered every period before
    def paused():
        status, values = sim_values(diag)
        return odom and stamp_ns(odom[-1]) == 49 * NS // 100 and \
            values.get('sim_time_s') == '0.500' and 'paused' in status.message
    ut.wait_for(paused, 60, 'pause at t = 0.5 s', on_timeout=processes.report)
    # its /diagnostics are on sim time like every other stamp of a run (a wall-clock stamp
    # would be about 1.8e9 s)
    sim_diag = [m for m in list(diag) if any(st.name == f'/{names.SIM_NODE}'
                                             for st in m.status)]
    assert sim_diag and all(stamp_ns(m) <= 60 * NS for m in sim_diag)
    assert stamp_ns(sim_diag[-1]) == 50 * NS // 100
    stamps = sorted({stamp_ns(m) for m in odom})
    assert stamps == [k * NS // 100 for k in range(len(stamps))]  # every period, on sim time
    assert stamps[-1] == 49 * NS // 100
    assert {stamp_ns(m) for m in truth} == set(stamps)
    ticks = sorted({convert.clock_from_msg(c) for c in clock})
    assert ticks and all(abs(t * 100 - round(t * 100)) < 1e-9 for t in ticks)
    assert markers and len(markers[-1].markers) == 1 + 3 + 8
    _, a_effort = convert.actuators_from_msg(applied[-1], ACTUATORS)
    assert a_effort[0] > 0.0  # thrusters follow the 50 N command (Yoerger rise)
    resume_early = probe.call(Trigger, names.SIM_RESUME_SERVICE, Trigger.Request())
    assert resume_early.success  # it is paused
    assert probe.call(Trigger, names.SIM_RESUME_SERVICE, Trigger.Request()).success is False

    # inject a fault: the thruster's applied thrust is zero from the next state on, and the
    # health monitor (delay 0) reports it to the allocator's service
    ut.wait_for(lambda: stamp_ns(odom[-1]) >= int(0.6 * NS), 30, 't = 0.6 s')
    response = probe.call(SetBool, names.sim_fault_inject_service('thruster_1'),
                          SetBool.Request(data=True))
    assert response.success and response.message == 'thruster_1 failed'
    ut.wait_for(lambda: reports == [True], 30, 'fault report', on_timeout=processes.report)
    n = len(applied)
    ut.wait_for(lambda: len(applied) > n + 2, 30, 'applied efforts after the fault')
    _, effort = convert.actuators_from_msg(applied[-1], ACTUATORS)
    assert effort[0] == 0.0 and effort[1] > 0.0

    # partial fault by parameter: a bad value is refused with a reason, a good one applies
    bad = ParameterMsg(name='actuator_efficiency', value=ParameterValue(
        type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=[0.5, 2.0]))
    result = probe.call(SetParameters, f'/{names.SIM_NODE}/set_parameters',
                        SetParameters.Request(parameters=[bad])).results[0]
    assert not result.successful and '11 doubles' in result.reason
    good = ParameterMsg(name='actuator_efficiency', value=ParameterValue(
        type=ParameterType.PARAMETER_DOUBLE_ARRAY,
        double_array_value=[1.0, 0.5] + [1.0] * 9))
    result = probe.call(SetParameters, f'/{names.SIM_NODE}/set_parameters',
                        SetParameters.Request(parameters=[good])).results[0]
    assert result.successful, result.reason
    ut.wait_for(lambda: sim_values(diag)[1].get('actuator_efficiency', '').startswith(
        '0, 0.5, 1'), 30, 'efficiency in diagnostics')

    # bad commands: stop the echo, answer the waiting state with bad commands only
    echo.enabled.clear()
    ut.wait_for(lambda: len(odom) >= 2 and stamp_ns(odom[-1]) == stamp_ns(odom[-2]), 30,
                'a re-sent state (the sim waits)')
    waiting = odom[-1].header.stamp
    t_wait = stamp_ns(odom[-1])
    echo.send(waiting, ACTUATORS, [float('nan')] + [0.0] * 10)
    echo.send(waiting, ACTUATORS[:-1], [0.0] * 10)
    echo.send(waiting, ACTUATORS[:-1] + ['joint_9'], [0.0] * 11)
    ut.wait_for(lambda: sim_values(diag)[1].get('rejected_commands') == '3', 30,
                '3 rejected commands', on_timeout=processes.report)
    status, values = sim_values(diag)
    assert 'joint_9' in values['last_rejection']
    assert stamp_ns(odom[-1]) == t_wait  # none of them was integrated
    assert status.level == DiagnosticStatus.WARN  # says so

    # reset: back to the initial state (vehicle at the origin, level), time kept; the
    # restored state has a stamp of its own (one period on: a controller would answer the
    # stamp it has seen with its cached pre-reset command), the old stamp is stale
    moved = truth[-1].pose.pose.position
    assert math.hypot(moved.x, moved.y) > 1e-4
    answer = probe.call(Trigger, names.SIM_RESET_SERVICE, Trigger.Request())
    assert answer.success and 'time and faults kept' in answer.message
    t_reset = t_wait + NS // 100
    ut.wait_for(lambda: stamp_ns(truth[-1]) == t_reset, 30, 'the reset state, next stamp')
    echo.send(waiting, ACTUATORS, [0.0] * 11)  # an answer to the pre-reset state: stale
    echo.enabled.set()
    ut.wait_for(lambda: stamp_ns(truth[-1]) > t_reset, 30, 'running again')
    after = [m for m in truth if stamp_ns(m) == t_reset][-1].pose.pose.position
    assert abs(after.x) < 1e-12 and abs(after.y) < 1e-12 and abs(after.z) < 1e-12

    # per-topic published counts for a recorder
    _, values = sim_values(diag)
    assert int(values[f'published.{names.STATE_ODOMETRY_TOPIC}']) >= len(stamps)
    assert values['missed_deadlines'] == '0'
    assert sim.alive(), processes.report()
    assert sim.stop() == 0, sim.output()
    assert 'Traceback' not in sim.output()


def _ground_truth_run(processes, probe, seconds=1.0):
    truth = probe.collect(Odometry, names.GROUND_TRUTH_ODOMETRY_TOPIC, qos.QOS_STREAM)

    def law(t, odom):  # a feedback law on the noisy measurement: noise must be reproduced
        p = odom.pose.pose.position
        u = np.zeros(len(ACTUATORS))
        u[:8] = 80.0 * np.sin(3.0 * t + np.arange(8)) - 400.0 * p.x
        u[8:] = [20.0, -10.0, 5.0]
        return u

    CommandEcho(probe, law)
    sim = start_sim(processes, 'noise.seed:=11', 'current.velocity_ned:=[0.2, 0.1, 0.0]')
    end = round(seconds * NS)
    ut.wait_for(lambda: truth and stamp_ns(truth[-1]) >= end, 60, 'the run',
                on_timeout=processes.report)
    assert sim.stop() == 0, sim.output()
    out = {}
    for m in list(truth):
        t = stamp_ns(m)
        if t <= end:
            p, o = m.pose.pose.position, m.pose.pose.orientation
            v, w = m.twist.twist.linear, m.twist.twist.angular
            out[t] = (p.x, p.y, p.z, o.x, o.y, o.z, o.w, v.x, v.y, v.z, w.x, w.y, w.z)
    return out


@pytest.mark.timeout(150)
def test_two_lockstep_runs_give_identical_ground_truth(processes, ros_domain):
    runs = []
    for i in range(2):
        with ut.GraphProbe(ros_domain, name=f'det_probe_{i}') as probe:
            runs.append(_ground_truth_run(processes, probe))
    assert len(runs[0]) == 101 and runs[0].keys() == runs[1].keys()
    assert runs[0] == runs[1]  # bit for bit
    first = runs[0][0]
    last = runs[0][NS]
    assert first != last  # the vehicle moved


@pytest.mark.timeout(240)
@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_stops_cleanly_repeatedly(processes, probe, sig):
    """5 stops per signal, while the node publishes fast (real time x20, markers on)."""
    clock = probe.collect(Clock, names.CLOCK_TOPIC, qos.QOS_CLOCK)
    CommandEcho(probe)
    for i in range(5):
        n = len(clock)
        mode = 'timing_mode:=realtime' if i % 2 == 0 else 'timing_mode:=lockstep'
        sim = start_sim(processes, mode, 'realtime_factor:=20.0', 'marker_rate_hz:=100.0')
        ut.wait_for(lambda n=n: len(clock) > n + 20, 60, 'clock running',
                    on_timeout=processes.report)
        rc = sim.stop(sig=sig)
        out = sim.output()
        assert rc == 0, out
        assert 'Traceback' not in out and 'RCLError' not in out, out


@pytest.mark.timeout(60)
def test_invalid_config_stops_at_start_naming_the_field(processes):
    sim = start_sim(processes, 'thrusters.model:=healey')
    ut.wait_for(lambda: not sim.alive(), 40, 'exit')
    assert sim.proc.returncode == 2
    assert 'thrusters.model' in sim.output() and 'Traceback' not in sim.output()


@pytest.mark.timeout(90)
def test_realtime_mode_streams_every_period_and_holds_the_latest_command(processes, probe):
    odom = probe.collect(Odometry, names.STATE_ODOMETRY_TOPIC, DEEP)
    applied = probe.collect(JointState, names.ACTUATORS_APPLIED_TOPIC, qos.QOS_STREAM)
    CommandEcho(probe, lambda t, msg: np.full(len(ACTUATORS), 30.0))
    sim = start_sim(processes, 'timing_mode:=realtime', 'thrusters.model:=ideal',
                    'joints.model:=ideal')
    ut.wait_for(lambda: len(odom) >= 60, 60, '60 states', on_timeout=processes.report)
    stamps = [stamp_ns(m) for m in list(odom)[5:60]]
    assert all(b - a == NS // 100 for a, b in zip(stamps, stamps[1:], strict=False))
    ut.wait_for(lambda: convert.actuators_from_msg(applied[-1], ACTUATORS)[1][0] == 30.0, 30,
                'the latest command applied (ideal thrusters)')
    assert sim.stop(sig=signal.SIGTERM) == 0, sim.output()


@pytest.mark.timeout(90)
def test_realtime_start_paused_holds_time_zero_until_resumed(processes, probe):
    """``realtime.start_paused``: no state and no /clock while held at t = 0 (the harness
    plans meanwhile), the status says so; ``~/resume`` starts the clock at the state of
    t = 0, then one state a period; a second resume is refused."""
    odom = probe.collect(Odometry, names.STATE_ODOMETRY_TOPIC, DEEP)
    clock = probe.collect(Clock, names.CLOCK_TOPIC, qos.QOS_CLOCK)
    diag = probe.collect(DiagnosticArray, names.DIAGNOSTICS_TOPIC, qos.QOS_DIAGNOSTICS)
    CommandEcho(probe, lambda t, msg: np.full(len(ACTUATORS), 30.0))
    sim = start_sim(processes, 'timing_mode:=realtime', 'realtime.start_paused:=true',
                    'thrusters.model:=ideal', 'joints.model:=ideal')
    ut.wait_for(lambda: sim_values(diag)[1].get('paused_at_s') == '0.0', 60,
                'the status paused at t = 0', on_timeout=processes.report)
    status, values = sim_values(diag)
    assert 'realtime: paused at t = 0.0 s' in status.message
    # the probe has discovered the state publisher (so it would hear a state), and two
    # status reports (1 Hz) later the node is still held: nothing went out
    ut.wait_for(lambda: probe.node.count_publishers(names.STATE_ODOMETRY_TOPIC) >= 1, 30,
                'the state publisher discovered')
    seen = len(diag)
    ut.wait_for(lambda: len(diag) >= seen + 2, 30, 'two more status reports')
    assert len(odom) == 0 and len(clock) == 0
    assert values['sim_time_s'] == '0.000'
    res = probe.call(Trigger, names.SIM_RESUME_SERVICE, Trigger.Request())
    assert res.success, res.message
    ut.wait_for(lambda: len(odom) >= 30, 60, '30 states after the resume',
                on_timeout=processes.report)
    stamps = [stamp_ns(m) for m in list(odom)[:30]]
    assert stamps[0] == 0  # the run starts at the plan's t = 0
    assert all(b - a == NS // 100 for a, b in zip(stamps, stamps[1:], strict=False))
    again = probe.call(Trigger, names.SIM_RESUME_SERVICE, Trigger.Request())
    assert not again.success and 'not paused' in again.message
    assert sim.stop(sig=signal.SIGINT) == 0, sim.output()


@pytest.mark.timeout(120)
@pytest.mark.parametrize('mode', ['realtime', 'lockstep'])
def test_silent_controller_zeroes_the_actuators_when_configured(processes, probe, mode):
    """The controller stops answering (a killed allocator): with command_timeout.action
    zero the plant runs on zero efforts after the timeout, says so, and takes commands
    again when they return."""
    applied = probe.collect(JointState, names.ACTUATORS_APPLIED_TOPIC, qos.QOS_STREAM)
    diag = probe.collect(DiagnosticArray, names.DIAGNOSTICS_TOPIC, qos.QOS_DIAGNOSTICS)
    echo = CommandEcho(probe, lambda t, msg: np.full(len(ACTUATORS), 30.0))
    sim = start_sim(processes, f'timing_mode:={mode}', 'thrusters.model:=ideal',
                    'joints.model:=ideal', 'command_timeout.action:=zero',
                    'lockstep.timeout_s:=0.3', 'command_timeout.realtime_s:=0.2')

    def efforts():
        return convert.actuators_from_msg(applied[-1], ACTUATORS)[1] if applied else None

    ut.wait_for(lambda: efforts() is not None and efforts()[0] == 30.0, 60,
                'the command applied', on_timeout=processes.report)
    echo.enabled.clear()  # the controller falls silent
    ut.wait_for(lambda: np.all(efforts() == 0.0), 30, 'zero efforts after the timeout',
                on_timeout=processes.report)
    ut.wait_for(lambda: int(sim_values(diag)[1].get('missed_deadlines', '0')) >= 1, 30,
                'the missed deadline counted')
    assert sim_values(diag)[1]['command_timeout_action'] == 'zero'
    # The status that says so is the next one published after the timeout (1 Hz): the
    # one read above may be older, and a late answer before the silence already counts
    # a missed deadline in real time. Lockstep says so too (issue 24: it never did).
    ut.wait_for(lambda: sim_values(diag)[1].get('controller_silent') == 'yes', 30,
                'controller_silent on /diagnostics',
                on_timeout=lambda: str(sim_values(diag)[1]))
    echo.enabled.set()
    ut.wait_for(lambda: efforts()[0] == 30.0, 30, 'commands taken again',
                on_timeout=processes.report)
    assert sim.stop(sig=signal.SIGTERM) == 0, sim.output()
