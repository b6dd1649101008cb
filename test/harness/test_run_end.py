"""The run's end before planning (fixed period): equal to the planned end, and an event
after it refused before anything is planned (``uvms run`` planned 17 s first)."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest
import uvms_testing as ut
import yaml

from uvms_bringup import params
from uvms_bringup import run as run_mod
from uvms_bringup.scenario import scenario_from_dict, ScenarioError

SMOKE = ut.REPO / 'config' / 'scenarios' / 'smoke.yaml'
CHEAP = {'internal_rate_hz': 200.0, 'output_rate_hz': 20.0,
         'feasibility': {'rate_hz': 20.0, 'bound_lp': False, 'ensemble': {'size': 0}}}


def _smoke(**changes) -> dict:
    doc = yaml.safe_load(SMOKE.read_text())
    sc = doc['scenario']
    sc['path']['harmonics'] = 5
    sc['planner'] = copy.deepcopy({**sc.get('planner', {}), **CHEAP})
    sc.update(changes)
    return doc


@pytest.mark.parametrize('changes', [
    {},  # 1 s of lead-in and 0.025 periods: a part of the plan
    {'duration_periods': 1.0, 'events': []},  # every period: the lead-out is in the run
    {'duration_periods': 0.3, 'planner': {**CHEAP, 'lead': {'in_periods': 0.1}}},
])
def test_end_before_planning_is_the_planned_end(tmp_path: Path, changes: dict):
    s = scenario_from_dict(_smoke(**changes), 'smoke', str(SMOKE))
    assert s.time_scaling == 'none'
    before = run_mod.end_before_planning(s, 'udmp_partial')
    node = params.node_parameters(s, 'udmp_partial', tmp_path, 'test')
    assert before is not None
    assert before == pytest.approx(params.end_time(s, node), abs=1e-12)


def test_an_event_after_the_end_is_refused_before_planning(tmp_path: Path, monkeypatch):
    doc = _smoke()
    doc['scenario']['events'].append({'at': 2.5, 'restore': 'thruster_1'})
    s = scenario_from_dict(doc, 'smoke', str(SMOKE))

    def planned(*_a, **_k):
        raise AssertionError('planned before the late event was refused')

    monkeypatch.setattr(params, 'build_planner', planned)
    with pytest.raises(ScenarioError, match=r'after the run ends at t = 2\.000 s .*before '
                       'planning'):
        run_mod.run_scenario(s, ['udmp_partial'], tmp_path, in_process=True,
                             show_progress=False, log=lambda _m: None)


def test_auto_periods_are_not_known_before_planning():
    doc = _smoke(time_scaling='auto')
    s = scenario_from_dict(doc, 'smoke', str(SMOKE))
    assert run_mod.end_before_planning(s, 'udmp_partial') is None


def test_plan_cache_plans_once_and_gives_the_same_run(tmp_path: Path, monkeypatch):
    """``uvms run --plan-cache DIR``: the second run plans nothing and records the same bag."""
    from uvms_bringup import bag_compare, cli

    scenario = tmp_path / 'smoke.yaml'
    scenario.write_text(yaml.safe_dump(_smoke()))
    cache = tmp_path / 'plans'
    args = ['run', str(scenario), '--in-process', '--no-progress', '--plan-cache', str(cache)]
    assert cli.main([*args, '--out', str(tmp_path / 'a')]) == 0
    assert list(cache.rglob('*.pickle')), 'no plan kept'

    def planned(*_a, **_k):
        raise AssertionError('planned again although the plan was kept')

    monkeypatch.setattr(params, '_build_planner', planned)
    assert cli.main([*args, '--out', str(tmp_path / 'b')]) == 0
    topics = bag_compare.compare_bags(tmp_path / 'a' / 'smoke' / 'udmp_partial' / 'bag',
                                      tmp_path / 'b' / 'smoke' / 'udmp_partial' / 'bag')
    assert topics and [t.line() for t in topics if not t.equal] == []
