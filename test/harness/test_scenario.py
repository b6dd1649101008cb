"""Scenario files: the shipped ones load, every bad field is named, nothing starts."""

from pathlib import Path
import subprocess

import pytest
import uvms_testing as ut
import yaml

from uvms_bringup.scenario import load_scenario, scenario_from_dict, ScenarioError

SCENARIOS = sorted((ut.REPO / 'config' / 'scenarios').glob('*.yaml'))
ACTUATORS = tuple(f'thruster_{i}' for i in range(1, 9)) + ('joint_1', 'joint_2', 'joint_3')


def base() -> dict:
    return yaml.safe_load((ut.REPO / 'config' / 'scenarios' / 'paper_square.yaml').read_text())


@pytest.mark.parametrize('path', SCENARIOS, ids=lambda p: p.stem)
def test_shipped_scenarios_load(path: Path):
    s = load_scenario(path, ACTUATORS)
    assert s.name == path.stem
    assert s.methods
    assert s.control_rate_hz > 0


def test_paper_scenarios_are_the_paper():
    for stem in ('paper_square', 'paper_square_feasible'):
        s = load_scenario(ut.REPO / 'config' / 'scenarios' / f'{stem}.yaml', ACTUATORS)
        assert s.path['preset'] == 'square'
        assert s.path['size_m'] == 2.0 and s.path['period_s'] == 10.0
        assert s.path['harmonics'] == 30
        faults = {(e.at, e.actuator) for e in s.events if e.kind == 'inject_fault'}
        assert faults == {(6.0, 'thruster_1'), (6.0, 'thruster_5')}
        assert s.model_error_scale == pytest.approx(0.1)
        assert set(s.methods) == {'udmp_partial', 'udmp_total', 'cmp'}
    assert load_scenario(ut.REPO / 'config/scenarios/paper_square.yaml').time_scaling == 'none'
    assert load_scenario(
        ut.REPO / 'config/scenarios/paper_square_feasible.yaml').time_scaling == 'auto_common'


def _set(data: dict, dotted: str, value):
    node = data['scenario']
    *head, last = dotted.split('.')
    for key in head:
        node = node[int(key)] if isinstance(node, list) else node[key]
    if isinstance(node, list):
        node[int(last)] = value
    else:
        node[last] = value


@pytest.mark.parametrize('dotted, value, field', [
    ('methods', ['rrt'], 'scenario.methods'),
    ('timing', 'fast', 'scenario.timing'),
    ('allocation', 'qp', 'scenario.allocation'),
    ('time_scaling', 'yes', 'scenario.time_scaling'),
    ('duration_periods', 0, 'scenario.duration_periods'),
    ('duration_periods', 'one', 'scenario.duration_periods'),
    ('path.period_s', -1.0, 'scenario.path.period_s'),
    ('path.harmonics', -3, 'scenario.path.harmonics'),
    ('rates.control_hz', 0.5, 'scenario.rates.control_hz'),
    ('rates.plant_hz', 250.0, 'scenario.rates'),
    ('model_error.scale', 2.0, 'scenario.model_error.scale'),
    ('noise.seed', -1, 'scenario.noise.seed'),
    ('fault_detection_delay_s', -0.1, 'scenario.fault_detection_delay_s'),
    ('events.0.at', 6.005, 'scenario.events[0].at'),
    ('events.1', {'at': 6.0, 'inject_fault': 'thruster_9'}, 'scenario.events[1].inject_fault'),
    ('events.1', {'at': 6.0, 'explode': 'thruster_1'}, 'scenario.events[1]'),
    ('events.1', {'at': 6.0, 'efficiency': {'actuator': 'thruster_1', 'value': 1.5}},
     'scenario.events[1].efficiency.value'),
    ('planner', [1, 2], 'scenario.planner'),
    ('colour', 'blue', 'scenario.colour'),
])
def test_bad_field_is_named(dotted, value, field):
    data = base()
    _set(data, dotted, value)
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(data, 'bad', actuators=ACTUATORS)
    assert field in str(info.value)


def test_events_sorted_and_described():
    data = base()
    data['scenario']['events'] = [
        {'at': 8.0, 'restore': 'thruster_1'},
        {'at': 6.0, 'inject_fault': 'thruster_1'},
        {'at': 7.0, 'efficiency': {'actuator': 'thruster_2', 'value': 0.25}},
    ]
    s = scenario_from_dict(data, 'x', actuators=ACTUATORS)
    assert [e.at for e in s.events] == [6.0, 7.0, 8.0]
    assert s.events[1].describe() == 't=7.000 s efficiency thruster_2 0.25'
    assert s.event_times() == (6.0, 7.0, 8.0)


def test_off_detection_delay():
    data = base()
    data['scenario']['fault_detection_delay_s'] = 'off'
    assert scenario_from_dict(data, 'x').fault_detection_delay_s is None


def test_bad_scenario_fails_before_any_node_starts(tmp_path: Path):
    data = base()
    data['scenario']['events'][0]['inject_fault'] = 'thruster_42'
    bad = tmp_path / 'bad.yaml'
    bad.write_text(yaml.safe_dump(data))
    out = tmp_path / 'runs'
    env = ut.setup_bash_env(ut.install_base())
    proc = subprocess.run(['uvms', 'run', str(bad), '--out', str(out)], env=env,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert 'scenario.events[0].inject_fault' in proc.stderr
    assert 'thruster_42' in proc.stderr
    assert not out.exists(), 'nothing may be started or written for an invalid scenario'
