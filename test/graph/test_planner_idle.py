"""The planner leaves the control loop once it has planned, and comes back for a replan.

With a plan and a measured state, and no replan for ``idle.after_s``, ``planner_node``
drops its state subscriptions: the test's state publishers see their subscriber go
(the DDS match itself, not the node's word), and its status says so. An idle ``~/replan``
subscribes again and plans from the next state (the plan's first point is that state);
with no state to come it answers with the reason instead of planning from an old one.
"""

from __future__ import annotations

import threading
import time

from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory
import uvms_testing as ut

from uvms_msgs_py import convert, names, paths, qos

pytestmark = [pytest.mark.slow, pytest.mark.timeout(300)]

FAST = ['-p', 'periods:=1', '-p', 'internal_rate_hz:=500.0', '-p', 'feasibility.rate_hz:=20.0',
        '-p', 'time_scaling.mode:=none', '-p', 'path.period:=10.0', '-p', 'idle.after_s:=0.5',
        '-p', 'idle.replan_state_wait_s:=1.0']


class StatePublisher:
    """Publishes one measured state (odometry + joints) every 20 ms while enabled."""

    def __init__(self, probe) -> None:
        self.odom = probe.node.create_publisher(Odometry, names.STATE_ODOMETRY_TOPIC,
                                                qos.QOS_STREAM)
        self.joints = probe.node.create_publisher(JointState, names.STATE_JOINTS_TOPIC,
                                                  qos.QOS_STREAM)
        self.q = np.array([0.0] * 6 + [1.0, -1.6, -0.4])
        self.enabled = threading.Event()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(0.02):
            if self.enabled.is_set():
                stamp = convert.time_to_msg(0.0)
                self.odom.publish(convert.odometry_to_msg(self.q[:6], np.zeros(6), stamp))
                self.joints.publish(convert.joint_state_to_msg(
                    names.joint_names(3), self.q[6:], np.zeros(3), stamp))

    def subscribers(self) -> int:
        return min(self.odom.get_subscription_count(), self.joints.get_subscription_count())

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5.0)


def planner_status(diag):
    for msg in reversed(list(diag)):
        for status in msg.status:
            if status.name == f'/{names.PLANNER_NODE}':
                return status.message, {kv.key: kv.value for kv in status.values}
    return None


def test_planner_goes_idle_and_replans_from_a_fresh_state(processes, probe):
    traj = probe.collect(JointTrajectory, names.REFERENCE_TRAJECTORY_TOPIC, qos.QOS_LATCHED)
    diag = probe.collect(DiagnosticArray, names.DIAGNOSTICS_TOPIC, qos.QOS_DIAGNOSTICS)
    states = StatePublisher(probe)
    try:
        params = paths.package_config_path('uvms_planner', 'planner.yaml')
        proc = processes.start([str(ut.ros2_run_resolve('uvms_planner', 'planner_node')),
                                '--ros-args', '--params-file', str(params), *FAST])
        ut.wait_for(lambda: states.subscribers() >= 1, 60, 'the state subscriptions',
                    on_timeout=processes.report)
        ut.wait_for(lambda: traj, 240, 'the plan', on_timeout=processes.report)
        states.enabled.set()  # a measured state: with the plan, the node may go idle
        ut.wait_for(lambda: states.subscribers() == 0, 60, 'the planner to unsubscribe',
                    on_timeout=processes.report)
        ut.wait_for(lambda: (planner_status(diag) or ('', {}))[1].get('state_subscription')
                    == 'off', 30, 'the idle status')
        # the process: planner_node (events executor) keeps the sim clock; its worker
        # node (~/replan and the state subscriptions, multi-threaded executor) has none
        def clock_readers():
            return {f'{i.node_namespace.rstrip("/")}/{i.node_name}' for i in
                    probe.node.get_subscriptions_info_by_topic(names.CLOCK_TOPIC)}

        ut.wait_for(lambda: f'/{names.PLANNER_NODE}' in clock_readers(), 30,
                    'planner_node on /clock')
        assert f'/{names.PLANNER_NODE}_replan' in probe.node_names()
        assert f'/{names.PLANNER_NODE}_replan' not in clock_readers()

        # idle replan: subscribes again, plans from the next state it receives
        states.q = np.array([0.4, -0.2, 0.1, 0.0, 0.0, 0.2, 1.0, -1.5, -0.5])
        res = probe.call(Trigger, names.PLANNER_REPLAN_SERVICE, Trigger.Request(),
                         timeout_s=180.0)
        assert res.success, res.message
        ut.wait_for(lambda: len(traj) >= 2, 30, 'the replanned plan')
        _, _, q2, _, _ = convert.trajectory_from_msg(traj[-1])
        np.testing.assert_allclose(q2[0], states.q, atol=1e-6)

        # idle again; with no state to come, the replan says why and plans nothing
        ut.wait_for(lambda: states.subscribers() == 0, 60, 'idle after the replan')
        states.enabled.clear()
        time.sleep(0.2)  # the last state in flight is delivered before the request
        res = probe.call(Trigger, names.PLANNER_REPLAN_SERVICE, Trigger.Request(),
                         timeout_s=60.0)
        assert not res.success and 'no measured state within' in res.message, res.message
        assert len(traj) == 2
        assert proc.alive(), processes.report()
        assert proc.stop() == 0, proc.output()
    finally:
        states.close()
