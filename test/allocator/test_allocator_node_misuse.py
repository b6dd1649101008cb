"""Issue 14, cases 5 and 6 on the real allocator_node: bad messages on every topic it
subscribes to, floods, and misuse of its fault services and efficiency parameter.

Every bad input is refused (counted in ``refused_inputs`` on ``/diagnostics``, a warning
at most once a second), never reaches an actuator (every command is finite, within the
limits, and a refused state is answered with the safe output: the held command), and
the loop goes on: the next valid state is answered as before.
"""

import math
import time

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool
from trajectory_msgs.msg import JointTrajectory
import uvms_testing as ut

from uvms_model import UvmsModel
from uvms_msgs_py import convert, names, paths, qos

pytestmark = [pytest.mark.slow, pytest.mark.timeout(180)]

MODEL = UvmsModel.from_yaml(paths.model_config_path())
N = MODEL.dof
Q0 = np.zeros(N)
Q0[6:] = (1.0, -1.6, -0.4)
JOINTS = list(MODEL.coordinate_names[6:])
T = 0.01  # s, control_rate_hz 100 in the installed file


class Rig:
    """allocator_node with the installed parameters, and a probe feeding it."""

    def __init__(self, processes, probe) -> None:
        params = paths.package_config_path('uvms_allocator', 'allocator.yaml')
        self.processes = processes
        self.proc = processes.start([str(ut.ros2_run_resolve('uvms_allocator',
                                                             'allocator_node')),
                                     '--ros-args', '--params-file', str(params)])
        node = probe.node
        self.probe = probe
        self.plan_pub = node.create_publisher(JointTrajectory, names.REFERENCE_TRAJECTORY_TOPIC,
                                              qos.QOS_LATCHED)
        self.odom_pub = node.create_publisher(Odometry, names.STATE_ODOMETRY_TOPIC,
                                              qos.QOS_STREAM)
        self.joint_pub = node.create_publisher(JointState, names.STATE_JOINTS_TOPIC,
                                               qos.QOS_STREAM)
        self.clock_pub = node.create_publisher(Clock, '/clock', qos.QOS_STREAM)
        self.commands = probe.collect(JointState, names.ACTUATORS_COMMAND_TOPIC, qos.QOS_STREAM)
        self.diag = probe.collect(DiagnosticArray, names.DIAGNOSTICS_TOPIC,
                                  qos.QOS_DIAGNOSTICS)
        probe.wait_for_node(names.ALLOCATOR_NODE)
        ut.wait_for(lambda: all(p.get_subscription_count() for p in (
            self.plan_pub, self.odom_pub, self.joint_pub, self.clock_pub)),
            what='allocator subscriptions', on_timeout=processes.report)

    def plan(self, q=Q0, coords=None, times=(0.0,), mutate=None):
        k = len(times)
        msg = convert.trajectory_to_msg(coords or MODEL.coordinate_names, list(times),
                                        np.tile(q, (k, 1)), np.zeros((k, N)),
                                        np.zeros((k, N)), convert.time_to_msg(0.0))
        if mutate is not None:
            mutate(msg)
        self.plan_pub.publish(msg)
        return msg

    def plan_received(self):
        """Publish the default plan and wait until the allocator says it received it."""
        self.plan()
        ut.wait_for(lambda: 'plan received' in self.messages(), what='plan received',
                    on_timeout=self.processes.report)

    def state(self, t, stamp_t=None, odom=None, joints=None, clock=True):
        if clock:
            self.clock_pub.publish(Clock(clock=convert.time_to_msg(t)))
        stamp_t = t if stamp_t is None else stamp_t
        # a negative stamp (a broken clock) cannot be made by convert.time_to_msg
        stamp = convert.time_to_msg(stamp_t) if stamp_t >= 0 else Time(
            sec=math.floor(stamp_t), nanosec=0)
        o = convert.odometry_to_msg(Q0[:6], np.zeros(6), stamp)
        if odom is not None:
            odom(o)
        j = convert.joint_state_to_msg(JOINTS, Q0[6:], np.zeros(N - 6), stamp)
        if joints is not None:
            joints(j)
        self.odom_pub.publish(o)
        self.joint_pub.publish(j)

    def command_at(self, t):
        for msg in reversed(self.commands):
            if abs(convert.time_from_msg(msg.header.stamp) - t) < 1e-9:
                return convert.actuators_from_msg(msg, MODEL.actuator_names)[1]
        return None

    def answered(self, t, what):
        return ut.wait_for(lambda: (c := self.command_at(t)) is not None and [c],
                           timeout_s=10.0, what=what, on_timeout=self.processes.report)[0]

    def value(self, key):
        for m in reversed(self.diag):
            for s in m.status:
                for kv in s.values:
                    if kv.key == key:
                        return kv.value
        return None

    def refused(self):
        value = self.value('refused_inputs')
        return int(value) if value is not None else 0

    def messages(self):
        return [s.message for m in self.diag for s in m.status]

    def set_efficiency(self, values):
        p = Parameter(name='reported_efficiency', value=ParameterValue(
            type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=values))
        return self.probe.call(SetParameters, f'/{names.ALLOCATOR_NODE}/set_parameters',
                               SetParameters.Request(parameters=[p])).results[0]


# |effort - command| <= max_lead (0.5) of the half range (config/allocator.yaml)
LEAD_CAP = 0.25 * (np.array(MODEL.actuator_max) - np.array(MODEL.actuator_min))


def _safe(command):
    return bool(np.all(np.isfinite(command)) and np.all(command >= MODEL.actuator_min)
                and np.all(command <= MODEL.actuator_max))


def _odom(field, value):
    def mutate(o):
        if field == 'quat':
            q = o.pose.pose.orientation
            q.x, q.y, q.z, q.w = value
        elif field == 'position':
            o.pose.pose.position.x = value
        else:
            o.twist.twist.angular.z = value
    return mutate


def _joints(names_=None, position=None, velocity=None):
    def mutate(j):
        if names_ is not None:
            j.name = names_
        if position is not None:
            j.position = position
        if velocity is not None:
            j.velocity = velocity
    return mutate


def _backwards(msg):
    msg.points[1].time_from_start = msg.points[0].time_from_start


def _short_point(msg):
    msg.points[0].positions = list(msg.points[0].positions)[:4]


BAD_STATES = {
    'odometry NaN position': {'odom': _odom('position', math.nan)},
    'odometry Inf twist': {'odom': _odom('twist', math.inf)},
    'odometry zero quaternion': {'odom': _odom('quat', (0.0, 0.0, 0.0, 0.0))},
    'odometry non-unit quaternion': {'odom': _odom('quat', (0.0, 0.0, 0.0, 2.0))},
    'joints NaN position': {'joints': _joints(position=[math.nan, 0.0, 0.0])},
    'joints Inf velocity': {'joints': _joints(velocity=[0.0, -math.inf, 0.0])},
    'joints too few positions': {'joints': _joints(position=[1.0, -1.6])},
    'joints too many velocities': {'joints': _joints(velocity=[0.0] * 5)},
    'joints missing names': {'joints': _joints(names_=[])},
    'joints wrong names': {'joints': _joints(names_=['a', 'b', 'c'])},
    'joints one name twice': {'joints': _joints(names_=['joint_1', 'joint_1', 'joint_3'])},
}


def test_bad_messages_on_every_topic_never_reach_an_actuator(processes, probe):
    rig = Rig(processes, probe)
    rig.plan_received()
    k = 0
    good = None
    for k in range(1, 6):
        rig.state(k * T)
        good = rig.answered(k * T, f'command {k}')
    assert _safe(good)
    # bad states: each answered with the safe output (the held command), counted
    for what, bad in BAD_STATES.items():
        before = rig.refused()
        k += 1
        rig.state(k * T, **bad)
        held = rig.answered(k * T, f'safe output for {what}')
        assert _safe(held), what
        # zero_rate holds the law's effort (issue 24 item 5): within the lead cap of the
        # last command (max_lead 0.5 of the half range), not the command itself
        assert np.all(np.abs(held - good) <= LEAD_CAP + 1e-9), what
        k += 1
        rig.state(k * T)  # the loop goes on
        good = rig.answered(k * T, f'tracking after {what}')
        assert _safe(good)
        if what.startswith('odometry'):  # malformed in the node's callback: counted there
            ut.wait_for(lambda b=before: rig.refused() > b, what=f'{what} counted',
                        on_timeout=processes.report)
    assert any(m.startswith('safe output') for m in rig.messages())
    # stamps: in the future (refused: the safe output), in the past (older than the last
    # answered: not answered again), and the loop keeps answering the correct ones
    for stamp in (k * T + 1e9 * T, (k - 10) * T, -1.0):
        k += 1
        count = len(rig.commands)
        rig.state(k * T, stamp_t=stamp)
        k += 1
        rig.state(k * T)
        after = rig.answered(k * T, f'tracking after a state stamped {stamp}')
        for m in rig.commands[count:]:
            t = convert.time_from_msg(m.header.stamp)
            cmd = convert.actuators_from_msg(m, MODEL.actuator_names)[1]
            assert _safe(cmd)
            if abs(t - k * T) > 1e-9:  # the answer to the bad stamp: refused, held command
                # (the held thrust of the last step, which may be the half-new state's:
                # within 1 mN of the last answer)
                # since issue 24 the held effort, within the lead cap of the command
                assert np.all(np.abs(cmd - good) <= LEAD_CAP + 1e-9)
        good = after
    text = ' '.join(rig.messages())
    assert 'in the future' in text and 'old (max_state_age' in text, text
    # a flood: states at 10x the control rate, with their clock; answered at the rate
    start = k * T
    count = len(rig.commands)
    for i in range(1, 101):
        rig.state(start + i * T / 10)
    end = start + 10 * T
    rig.answered(end, 'the flood\'s last period')
    stamps = sorted({convert.time_from_msg(m.header.stamp) for m in rig.commands[count:]})
    assert len(stamps) <= 11, stamps  # at most one answer per control period
    assert all(_safe(convert.actuators_from_msg(m, MODEL.actuator_names)[1])
               for m in rig.commands)
    k = round(end / T)
    # bad plans: refused with the reason, the old plan kept (tracking, no safe output)
    for what, publish in {
        'NaN in a plan': lambda: rig.plan(q=np.full(N, math.nan)),
        'unknown coordinate names': lambda: rig.plan(coords=[f'c{i}' for i in range(N)]),
        'times not increasing': lambda: rig.plan(times=(0.0, 1.0), mutate=_backwards),
        'a point with too few positions': lambda: rig.plan(mutate=_short_point),
    }.items():
        publish()
        ut.wait_for(lambda: any(m for m in [rig.value('plan')] if m and 'refused' in m),
                    what=f'{what} refused', on_timeout=processes.report)
        k += 1
        rig.state(k * T)
        cmd = rig.answered(k * T, f'tracking after {what}')
        assert _safe(cmd)
        assert rig.value('safe_output') == 'no', (what, rig.value('safe_output'))
        rig.plan()  # a good plan again (the refused one's 'refused' stays until then)
        ut.wait_for(lambda: 'refused' not in (rig.value('plan') or 'refused'),
                    what='plan accepted again', on_timeout=processes.report)
    # the warnings are throttled: far fewer log lines than refused messages
    for _ in range(30):
        k += 1
        rig.state(k * T, odom=_odom('quat', (0.0, 0.0, 0.0, 0.0)))
    rig.answered(k * T, 'the last of 30 bad states')
    warnings = rig.proc.output().count('odometry refused')
    assert warnings <= 10, warnings  # 34 refused odometry messages in a few seconds
    assert rig.proc.alive(), processes.report()
    assert rig.proc.stop() in (0, -2), rig.proc.output()


def test_service_and_parameter_misuse_is_answered_and_idempotent(processes, probe):
    rig = Rig(processes, probe)
    service = names.allocator_fault_report_service('thruster_2')
    # before the node has a plan or a state: answered, and in force from the first step
    first = probe.call(SetBool, service, SetBool.Request(data=True))
    assert first.success and 'thruster_2' in first.message
    again = probe.call(SetBool, service, SetBool.Request(data=True))
    assert again.success and 'already' in again.message  # idempotent
    ok = rig.set_efficiency([1.0] * 11)  # before ready: a valid write is taken
    assert ok.successful
    # invalid efficiencies: refused with the reason, nothing changed
    for values, words in (([1.0] * 10 + [1.5], '[0, 1]'), ([-0.1] + [1.0] * 10, '[0, 1]'),
                          ([math.nan] + [1.0] * 10, '[0, 1]'),
                          ([math.inf] + [1.0] * 10, '[0, 1]'),
                          ([1.0] * 3, 'needs 11 values'), ([], 'needs 11 values')):
        result = rig.set_efficiency(values)
        assert not result.successful, values
        assert 'reported_efficiency' in result.reason and words in result.reason, result.reason
    # 1e-320 (denormal): accepted, counts as failed (below min_efficiency)
    tiny = rig.set_efficiency([1.0, 1.0, 1.0, 1e-320] + [1.0] * 7)
    assert tiny.successful
    # concurrent calls from four clients (the same and different actuators)
    requests = [('thruster_1', True), ('thruster_1', True), ('thruster_1', False),
                ('thruster_5', True)] * 3
    answers = ut.concurrent_set_bool_calls(probe, names.allocator_fault_report_service, requests)
    assert all(a.success and a.message for a in answers)
    probe.call(SetBool, names.allocator_fault_report_service('thruster_1'),
               SetBool.Request(data=False))  # a known end state
    rig.plan_received()
    rig.state(T)
    cmd = rig.answered(T, 'first command')
    assert _safe(cmd)
    assert cmd[1] == 0.0 and cmd[3] == 0.0 and cmd[4] == 0.0  # thruster 2, 4 (1e-320), 5
    assert cmd[0] != 0.0  # thruster 1 healthy again
    faults = rig.value('reported_faults')
    assert faults is not None and 'thruster_2' in faults and 'thruster_5' in faults
    assert rig.proc.alive(), processes.report()
    assert 'Traceback' not in rig.proc.output()
    assert rig.proc.stop() in (0, -2), rig.proc.output()


def test_clock_jumping_backwards_is_bounded(processes, probe):
    """Case 5 on ``/clock`` (issue 14): the clock jumps back once, then for good (a reset).

    A state stamped ahead of a clock that jumped back is refused as from the future (the
    safe output, the held command); the loop tracks again when the clock is right again.
    A clock that goes back for good (the simulator reset to t = 0) is a new time line:
    after the state timeout the allocator answers states of the new line.
    """
    rig = Rig(processes, probe)
    rig.plan_received()
    k = 0
    good = None
    for k in range(6000, 6006):  # at 60 s
        rig.state(k * T)
        good = rig.answered(k * T, f'command {k}')
    # one jump back of 50 s between two correct clocks
    k += 1
    rig.clock_pub.publish(Clock(clock=convert.time_to_msg(k * T - 50.0)))
    rig.state(k * T, clock=False)
    held = rig.answered(k * T, 'the state ahead of the clock that jumped back')
    assert np.all(np.abs(held - good) <= LEAD_CAP + 1e-9)  # the effort held (issue 24)
    assert 'in the future' in ' '.join(rig.messages())
    for _ in range(3):
        k += 1
        rig.state(k * T)
        good = rig.answered(k * T, 'tracking with the clock right again')
        assert _safe(good)
    assert rig.value('safe_output') == 'no' or rig.value('safe_output') is None
    # the clock goes back to 0 for good (a reset): a new time line from there on
    answered_at = None
    for i in range(1, 400):  # 4 s of states at the control rate (the timeout is 0.5 s)
        rig.state(i * T)
        time.sleep(T)
        if rig.command_at(i * T) is not None:
            answered_at = i
            break
    assert answered_at is not None, processes.report()
    cmd = rig.command_at(answered_at * T)
    assert _safe(cmd)
    assert rig.proc.alive(), processes.report()
    assert rig.proc.stop() in (0, -2), rig.proc.output()
