"""Scenario -> planner parameters: the fault schedule, the run's end, the common period."""

import json
from pathlib import Path

import pytest
import uvms_testing as ut
import yaml

from uvms_bringup import params
from uvms_bringup.scenario import load_scenario, scenario_from_dict
from uvms_msgs_py import names

pytestmark = pytest.mark.timeout(600)

SCEN = ut.REPO / 'config' / 'scenarios'
# cheap planner settings: the test is about the harness, not the plan's accuracy
CHEAP = {'internal_rate_hz': 200.0, 'output_rate_hz': 20.0,
         'feasibility': {'rate_hz': 20.0, 'bound_lp': False, 'ensemble': {'size': 0}}}


def test_fault_schedule_is_the_plants_availability():
    s = load_scenario(SCEN / 'smoke.yaml')
    sched = params.availability_schedule(s)
    # inject thruster_1 (0), thruster_2 at 50 % (the report_* event changes nothing in
    # the plant), restore thruster_1 (1)
    assert sched == {'feasibility.faults.times': [0.5, 1.0, 1.5],
                     'feasibility.faults.actuators': ['thruster_1', 'thruster_2', 'thruster_1'],
                     'feasibility.faults.efficiencies': [0.0, 0.5, 1.0]}
    p = params.planner_parameters(load_scenario(SCEN / 'paper_square.yaml'), 'cmp')
    assert p['feasibility.faults.times'] == [6.0, 6.0]
    assert p['feasibility.faults.efficiencies'] == [0.0, 0.0]


def test_run_end_counts_the_lead_in_and_out(tmp_path: Path):
    s = load_scenario(SCEN / 'smoke.yaml')
    node = params.node_parameters(s, 'udmp_partial', tmp_path, 'test')
    plan = node['_run']['planned'][0]
    assert plan.lead_in == pytest.approx(1.0)
    # 1 s of lead-in + 0.025 periods of 40 s
    assert params.end_time(s, node) == pytest.approx(2.0)
    assert params.run_end(plan, 1.0) == pytest.approx(plan.duration)  # a whole run: at rest


def test_auto_common_runs_every_method_at_the_longest_auto_period(tmp_path: Path):
    data = yaml.safe_load((SCEN / 'paper_square_feasible.yaml').read_text())
    sc = data['scenario']
    sc['methods'] = ['udmp_total', 'cmp']
    sc['path']['harmonics'] = 5
    sc['planner'] = CHEAP
    s = scenario_from_dict(data, 'common')
    assert s.time_scaling == 'auto_common'
    # independently of uvms_bringup's planning path (params._plan, build_planner, the
    # period memo): each method planned with `auto` by the planner core itself, from the
    # planner's defaults and the scenario's parameters
    import uvms_planner
    from uvms_planner import planner_node

    auto, core = {}, {}
    for m in s.methods:
        p = params.planner_parameters(s, m)
        p.update(params._flatten(CHEAP))
        assert p['time_scaling.mode'] == 'auto'
        values = uvms_planner.PlannerConfig().to_parameters()
        values.update({k: v for k, v in p.items() if k != 'use_sim_time'})
        config = uvms_planner.PlannerConfig.from_parameters(values)
        model = planner_node.load_model(config.model_config)
        core[m] = (model, config)
        auto[m] = float(uvms_planner.plan(model, config).period)
    common = max(auto.values())
    assert params.common_period(s) == pytest.approx(common, rel=1e-12)
    # and what the common period must be: every method's plan at that fixed period is
    # within its limits in every phase (the feasibility check, not the period search)
    for m, (model, config) in core.items():
        fixed = uvms_planner.PlannerConfig.from_parameters(
            {**config.to_parameters(), 'time_scaling.mode': 'none', 'path.period': common})
        assert fixed.time_scaling == 'none'
        plan = uvms_planner.plan(model, fixed)
        assert plan.period == pytest.approx(common)
        assert plan.feasibility.feasible, (m, plan.feasibility)
    for m in s.methods:
        node = params.node_parameters(s, m, tmp_path / m, 'test')
        planner = node[names.PLANNER_NODE]
        assert planner['time_scaling.mode'] == 'none'
        assert planner['path.period'] == pytest.approx(common)
        plan = node['_run']['planned'][0]
        assert plan.period == pytest.approx(common)
        assert node['_run']['end_time_s'] == pytest.approx(
            round(plan.duration * s.control_rate_hz) / s.control_rate_hz)
    # a run of one method gets the same period (the common period covers every method)
    one = scenario_from_dict(data, 'common')
    assert params.common_period(one) == pytest.approx(common)


def test_auto_common_rechecks_the_common_period(monkeypatch):
    """Issue 23: a method infeasible at the longest auto period lengthens the common one.

    The planner is replaced by a stub whose feasibility is known: udmp_total's own auto
    period is 30 s, cmp's 20 s, but cmp is infeasible at 30 s and feasible from 30.6 s
    (the demand is not monotonic in the period). The re-check's plans are the runs'.
    """
    from types import SimpleNamespace

    data = yaml.safe_load((SCEN / 'paper_square_feasible.yaml').read_text())
    data['scenario']['methods'] = ['udmp_total', 'cmp']
    data['scenario']['planner'] = CHEAP
    s = scenario_from_dict(data, 'recheck')
    calls = []

    def fake(_scenario, p):
        calls.append((p['method'], p['time_scaling.mode'], p.get('path.period')))
        if p['time_scaling.mode'] == 'auto':
            period = {'udmp_total': 30.0, 'cmp': 20.0}[p['method']]
            ok = True
        else:
            period = p['path.period']
            ok = p['method'] != 'cmp' or period > 30.5
        plan = SimpleNamespace(period=period, feasibility=SimpleNamespace(feasible=ok))
        return plan, None, None

    monkeypatch.setattr(params, '_plan', fake)
    monkeypatch.setattr(params, '_COMMON_CACHE', {})
    monkeypatch.setattr(params, '_COMMON_PERIOD', {})
    monkeypatch.setattr(params, '_RECHECKED', {})
    common = params.common_period(s)
    assert common == pytest.approx(30.0 * 1.02)  # the first candidate above 30.5 s
    rechecked = [c for c in calls if c[1] == 'none']
    assert {c[0] for c in rechecked} == {'udmp_total', 'cmp'}
    # node_parameters' own plan of the run is the re-check's (not planned again)
    n_before = len(calls)
    planner = params._common_run_parameters(s, 'cmp', common)
    key = json.dumps(planner, sort_keys=True, default=str)
    assert key in params._RECHECKED
    assert len(calls) == n_before
