"""Real-time mode counts every period that ran on a stale command.

A test-side controller answers each state of ``sim_node`` (``timing_mode: realtime``,
ideal actuators, so the applied effort is the held command) with a command whose value
encodes the state's index; every 7th answer it sends 35 ms (3.5 periods) late, on
purpose. The oracle is the plant's own output: the applied effort at ``t_k`` is the
command held over ``[t_k-1, t_k]``, so a period ran on a stale command exactly when the
applied effort at ``t_k`` is not the answer to the state of ``t_k-1``. The simulator's
``missed_deadlines`` must equal that count, and ``periods_after_first_command`` the
number of periods with a command held, over the same window (up to the status's
``sim_time_s``). No assertion depends on how loaded the machine is: late answers of a
slow machine are stale in both counts alike.
"""

from __future__ import annotations

import threading

from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
import pytest
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
import uvms_testing as ut

from uvms_msgs_py import names, qos

pytestmark = [pytest.mark.slow, pytest.mark.timeout(180)]

ACTUATORS = list(names.actuator_names(names.PAPER_NUM_JOINTS))
PERIOD_NS = 10_000_000
LATE_EVERY = 7
LATE_S = 0.035
KEEP_ALL = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)


def stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def law(k: int) -> float:
    """The command answering the state of ``t_k`` (N, N m): never 0, differs per period."""
    return 1.0 + 0.1 * (k % 20)


class LateController:
    """Answers every state; every ``LATE_EVERY``-th one ``LATE_S`` late."""

    def __init__(self, probe) -> None:
        node = probe.node
        self.pub = node.create_publisher(JointState, names.ACTUATORS_COMMAND_TOPIC,
                                         qos.QOS_STREAM)
        self.answered: set[int] = set()
        self.late: list[int] = []
        self.lock = threading.Lock()
        node.create_subscription(Odometry, names.STATE_ODOMETRY_TOPIC, self._on_state,
                                 qos.QOS_STREAM)

    def _send(self, stamp, k: int) -> None:
        cmd = JointState(name=ACTUATORS, effort=[law(k)] * len(ACTUATORS))
        cmd.header.stamp = stamp
        self.pub.publish(cmd)

    def _on_state(self, msg: Odometry) -> None:
        t = stamp_ns(msg)
        k = round(t / PERIOD_NS)
        with self.lock:
            if k in self.answered:
                return
            self.answered.add(k)
            late = len(self.answered) % LATE_EVERY == 0
            if late:
                self.late.append(k)
        if late:
            threading.Timer(LATE_S, self._send, (msg.header.stamp, k)).start()
        else:
            self._send(msg.header.stamp, k)


def sim_values(diag):
    for msg in reversed(list(diag)):
        for status in msg.status:
            if status.name == f'/{names.SIM_NODE}':
                return {kv.key: kv.value for kv in status.values}
    return None


def test_late_answers_are_counted_as_missed_deadlines(processes, probe):
    applied = probe.collect(JointState, names.ACTUATORS_APPLIED_TOPIC, KEEP_ALL)
    diag = probe.collect(DiagnosticArray, names.DIAGNOSTICS_TOPIC, qos.QOS_DIAGNOSTICS)
    ctl = LateController(probe)
    sim = processes.start([str(ut.ros2_run_resolve('uvms_sim', 'sim_node')), '--ros-args',
                           '-p', 'timing_mode:=realtime', '-p', 'thrusters.model:=ideal',
                           '-p', 'joints.model:=ideal', '-p', 'noise.enabled:=false'])
    ut.wait_for(lambda: len(ctl.late) >= 30, 120, '30 late answers',
                on_timeout=processes.report)

    def snapshot():
        values = sim_values(diag)
        if values is None or int(values.get('periods_after_first_command', '0')) < 200:
            return None
        return values

    values = ut.wait_for(snapshot, 60, 'a status after 200 periods', on_timeout=processes.report)
    end_ns = round(float(values['sim_time_s']) * 1e9)
    ut.wait_for(lambda: applied and stamp_ns(applied[-1]) > end_ns + 10 * PERIOD_NS, 60,
                'the applied efforts past the status')
    i = ACTUATORS.index('thruster_1')
    held = stale = 0
    by_stamp = {}
    for msg in list(applied):
        by_stamp.setdefault(stamp_ns(msg), msg)  # a re-send repeats a stamp
    for t, msg in sorted(by_stamp.items()):
        if t > end_ns:
            break
        effort = msg.effort[i]
        if effort == 0.0:  # no command held yet (the sim holds zeros until the first)
            continue
        held += 1
        if effort != law(round(t / PERIOD_NS) - 1):
            stale += 1
    late_in_window = sum(1 for k in ctl.late if (k + 1) * PERIOD_NS <= end_ns)
    detail = (f'sim: {values}; oracle: {held} periods with a command, {stale} stale; '
              f'{late_in_window} answers sent late on purpose')
    assert int(values['periods_after_first_command']) == held, detail
    assert int(values['missed_deadlines']) == stale, detail
    assert int(values['states_answered_in_period']) == held - stale, detail
    assert stale >= late_in_window // 2 > 0, detail  # the late answers did miss
    p50, p99 = float(values['control_latency_p50_ms']), float(values['control_latency_p99_ms'])
    assert 0.0 < p50 <= p99, detail
    assert sim.alive(), processes.report()
    assert sim.stop() == 0, sim.output()
