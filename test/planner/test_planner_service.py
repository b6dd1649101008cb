"""planner_node's decisions without ROS (``uvms_planner.service.PlannerService``): the
lifecycle gate, the initial plan, replan, the idle rule, the fault-response flow.

Planning itself is replaced by a stub (the planner's own tests cover it); the port
records what the node would publish, report and log.
"""

from __future__ import annotations

import threading
import time
from types import SimpleNamespace

import numpy as np
import pytest
import uvms_testing as ut

from uvms_model import UvmsModel
from uvms_msgs_py import paths
import uvms_planner as up
from uvms_planner import replan, service


class Port:
    def __init__(self):
        self.published, self.reports, self.logs = [], [], []

    def publish(self, plan):
        self.published.append(plan)

    def report(self, level, message, values):
        self.reports.append((level, message, values))

    def log(self, level, message):
        self.logs.append((level, message))

    def now(self):
        return 7.0


def _stub_plan(q0=None, start_time=0.0):
    feas = SimpleNamespace(worst=('thruster_1', 0.5), feasible=True)
    return SimpleNamespace(method='udmp_partial', duration=20.0, period=10.0, q0=q0,
                           start_time=start_time, level_warning='', feasibility=feas,
                           summary=lambda: {'trajectory_points': 1001.0})


@pytest.fixture
def made(monkeypatch):
    planned = []
    gate = threading.Event()
    gate.set()

    def fake_plan(model, config, q0, start_time, clock):
        gate.wait(30)
        planned.append((None if q0 is None else np.array(q0), start_time, config))
        return _stub_plan(q0, start_time)

    monkeypatch.setattr(service, 'plan_when_ready', fake_plan)
    model = UvmsModel.from_yaml(paths.model_config_path())

    def make(source='configured', idle_after_s=5.0, mode='none'):
        cfg = up.PlannerConfig(initial_state_source=source, start_time=0.0)
        port = Port()
        svc = service.PlannerService(cfg, model, replan.FaultResponseConfig(mode=mode),
                                     service.NodeSettings(idle_after_s, 0.05, ''), port,
                                     lambda name: paths.model_config_path())
        return svc, port

    return SimpleNamespace(make=make, planned=planned, gate=gate, model=model)


def _state(svc, q):
    svc.on_odometry(np.asarray(q[:6], float))
    svc.on_joints(np.asarray(q[6:], float))


def test_nothing_is_planned_or_published_while_inactive(made):
    svc, port = made.make()
    assert svc.replan(subscribed=True) == (False, 'inactive: activate the node first '
                                                  '(lifecycle)')
    _state(svc, np.zeros(9))
    assert not made.planned and not port.published
    svc.activate()  # configured q0: planned at once, in a thread
    ut.wait_for(lambda: port.published and not svc._busy, 10.0, 'the initial plan')
    assert made.planned[0][0] is None and made.planned[0][1] == 0.0
    svc.deactivate()
    assert not svc.replan(subscribed=True)[0]
    assert len(port.published) == 1


def test_a_plan_finished_after_deactivate_is_not_published(made):
    svc, port = made.make()
    made.gate.clear()
    svc.activate()
    ut.wait_for(lambda: any('planning' in r[1] for r in port.reports), 10.0, 'planning')
    svc.deactivate()
    made.gate.set()
    ut.wait_for(lambda: made.planned, 10.0, 'the plan computed')
    ut.wait_for(lambda: not svc._busy, 10.0, 'the worker done')
    assert not port.published and svc.plan is None


def test_measured_source_plans_from_the_first_finite_state(made):
    svc, port = made.make(source='measured')
    svc.activate()
    assert port.reports[-1][1] == 'waiting for the first measured state'
    _state(svc, [np.nan] + [0.0] * 8)  # NaN never becomes an initial state
    assert svc.measured_q is None and port.logs[-1][0] == 'warning'
    q = np.array([0.5, 0, 0, 0, 0, 0.1, 1.0, -1.5, -0.5])
    svc.on_joints(q[6:])  # paired with the NaN odometry: still ignored
    assert svc.measured_q is None and not made.planned
    svc.on_odometry(q[:6])
    ut.wait_for(lambda: port.published, 10.0, 'the measured plan')
    np.testing.assert_array_equal(made.planned[0][0], q)


def test_replan_needs_a_state_takes_the_accepted_parameters_and_stamps_now(made):
    svc, port = made.make()
    svc.activate()
    ut.wait_for(lambda: port.published, 10.0, 'the initial plan')
    ut.wait_for(lambda: not svc._busy, 10.0, 'the worker done')
    ok, msg = svc.replan(subscribed=True)
    assert not ok and msg.startswith('no measured state yet')
    assert svc.accept({'method': 'bogus'}).startswith('method:')
    assert svc.accept({'path.size': 0.5}) is None
    q = np.array([0.5, 0, 0, 0, 0, 0.1, 1.0, -1.5, -0.5])
    _state(svc, q)
    ok, msg = svc.replan(subscribed=True)
    assert ok and 'udmp_partial' in msg
    q0, start, cfg = made.planned[-1]
    np.testing.assert_array_equal(q0, q)
    assert start == 7.0 and cfg.path_size == 0.5 and svc.pending is None


def test_idle_after_the_plan_and_a_state_and_an_idle_replan_waits_for_one(made):
    svc, port = made.make(idle_after_s=0.0)
    assert svc.wants_state()  # no plan yet
    svc.activate()
    ut.wait_for(lambda: port.published and not svc._busy, 10.0, 'the initial plan')
    assert svc.wants_state()  # no measured state yet
    _state(svc, np.zeros(9))
    assert not svc.wants_state()  # idle: plan, state, no replan for idle.after_s
    svc.unsubscribed()
    ok, msg = svc.replan(subscribed=False)  # nobody delivers a state within 0.05 s
    assert not ok and 'no measured state within 0.05 s' in msg
    never = made.make(idle_after_s=-1.0)[0]
    never.plan, never.measured_q = object(), np.zeros(9)
    assert never.wants_state()


def test_an_availability_change_is_answered_once_while_active(made, monkeypatch):
    answers = []

    def respond(model, plan, eff, t, config):
        answers.append((t, np.array(eff)))
        decision = SimpleNamespace(action='retime', reason='slower', wall_s=0.001,
                                   summary=lambda: {'fault_response.action': 'retime'})
        return _stub_plan(), decision

    monkeypatch.setattr(replan, 'respond', respond)
    svc, port = made.make(mode='replan')
    eff = np.ones(made.model.n_actuators)
    eff[0] = 0.0
    svc.on_availability(3.0, eff)  # before a plan: kept, answered after it
    svc.activate()
    ut.wait_for(lambda: len(port.published) == 2, 10.0, 'the plan and its answer')
    assert answers[0][0] == 3.0 and port.reports[-1][0] == service.WARN
    svc.on_availability(4.0, eff.copy())  # the same availability: nothing to answer
    time.sleep(0.05)
    assert len(answers) == 1
    svc.deactivate()
    eff2 = eff.copy()
    eff2[1] = 0.5
    svc.on_availability(5.0, eff2)  # inactive: kept for the activation
    assert len(answers) == 1
    svc.activate()
    ut.wait_for(lambda: len(answers) == 2, 10.0, 'the change answered on activate')
    assert answers[1][0] == 5.0
