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


# --- issue 14's scenario holes (each reproduced before it was fixed) ----------------------
def _write(tmp_path: Path, data: dict, name: str = 'bad.yaml') -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


def _one_line(message: str) -> str:
    assert '\n' not in message, message
    assert len(message) <= 400, len(message)
    return message


def test_binary_scenario_file_is_one_clear_line(tmp_path: Path):
    path = tmp_path / 'binary.yaml'
    path.write_bytes(bytes(range(256)) * 4)  # was a UnicodeDecodeError traceback
    with pytest.raises(ScenarioError) as info:
        load_scenario(path, ACTUATORS)
    assert 'not a text' in _one_line(str(info.value)) and str(path) in str(info.value)
    path.write_bytes(b'scenario:\x00 {}\n')  # valid UTF-8, but binary
    with pytest.raises(ScenarioError, match='NUL'):
        load_scenario(path, ACTUATORS)


def test_yaml_syntax_error_is_one_line_with_file_and_line(tmp_path: Path):
    path = tmp_path / 'syntax.yaml'
    path.write_text('scenario:\n  methods: [cmp\n  path: {preset: square}\n')
    with pytest.raises(ScenarioError) as info:
        load_scenario(path, ACTUATORS)  # was 8 lines of PyYAML's report
    message = _one_line(str(info.value))
    assert message.startswith(f'{path}:3:7: not valid YAML'), message
    assert 'line 2' in message  # the unclosed flow sequence it was parsing


def test_duplicate_key_is_refused_with_its_line(tmp_path: Path):
    path = tmp_path / 'twice.yaml'
    path.write_text('scenario:\n  timing: lockstep\n  timing: realtime\n')
    with pytest.raises(ScenarioError, match=r'twice.yaml:3:3: .*given twice'):
        load_scenario(path, ACTUATORS)


def _alias_bomb(levels: int) -> str:
    """``methods:`` as nested aliases: 9**levels strings from a one-line file."""
    anchors = ['&l0 [' + ', '.join(['lol'] * 9) + ']']
    anchors += [f'&l{k} [' + ', '.join([f'*l{k - 1}'] * 9) + ']' for k in range(1, levels)]
    return 'scenario: {methods: [' + ', '.join(anchors) + ']}\n'


def test_yaml_alias_bomb_gives_a_short_message(tmp_path: Path):
    path = tmp_path / 'bomb.yaml'
    path.write_text(_alias_bomb(5))  # 9^5 = 59,049 strings: the message was ~160,000 chars
    assert len(path.read_text()) < 400
    with pytest.raises(ScenarioError) as info:
        load_scenario(path, ACTUATORS)
    assert 'scenario.methods' in _one_line(str(info.value))
    path.write_text(_alias_bomb(7))  # 9^7 = 4.8 million strings: refused while reading
    with pytest.raises(ScenarioError) as info:
        load_scenario(path, ACTUATORS)
    assert 'expands to more than' in _one_line(str(info.value))


def test_string_for_a_bool_is_refused():
    data = base()
    data['scenario']['noise'] = {'enabled': 'sometimes'}  # was read as True
    with pytest.raises(ScenarioError, match=r"scenario\.noise\.enabled: must be true or false"):
        scenario_from_dict(data, 'bad', actuators=ACTUATORS)


@pytest.mark.parametrize('joints, field', [
    ([float('nan'), 0.0, 0.0], 'scenario.initial_joints[0]'),
    ([0.0, 'up', 0.0], 'scenario.initial_joints[1]'),
    ([], 'scenario.initial_joints'),
])
def test_initial_joints_named_as_written(joints, field):
    data = base()
    data['scenario']['initial_joints'] = joints
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(data, 'bad', actuators=ACTUATORS)
    assert str(info.value).startswith(field + ':'), str(info.value)


def test_derived_parameter_messages_name_the_users_field():
    from uvms_bringup import validate

    data = base()
    data['scenario']['initial_joints'] = [0.1, 0.2, 0.3]
    data['scenario']['planner'] = {'clik': {'frequency': 3.0}}
    data['scenario']['sim'] = {'thrusters': {'model': 'ideal'}}
    s = scenario_from_dict(data, 'x', actuators=ACTUATORS)
    assert validate.scenario_field(s, 'planner', 'initial_q', '[7]') == \
        'scenario.initial_joints[1]'
    assert validate.scenario_field(s, 'sim', 'initial_q') == 'scenario.initial_joints'
    assert validate.scenario_field(s, 'planner', 'path.period') == 'scenario.path.period_s'
    assert validate.scenario_field(s, 'planner', 'clik.frequency') == \
        'scenario.planner.clik.frequency'
    assert validate.scenario_field(s, 'allocator', 'actuator_dynamics.thrusters.model') == \
        'scenario.sim.thrusters.model'
    assert validate.scenario_field(s, 'sim', 'plant_rate_hz') == 'scenario.rates.plant_hz'
    error = validate.as_scenario_error(
        s, 'sim', ValueError('sim_node.initial_q: pitch at +-90 deg (Euler-angle singularity)'))
    assert str(error) == 'scenario.initial_joints: pitch at +-90 deg (Euler-angle singularity)'


def _no_planning(monkeypatch: pytest.MonkeyPatch) -> None:
    from uvms_bringup import params

    def refuse(_params):
        raise AssertionError('planned before the parameters were validated')

    monkeypatch.setattr(params, 'build_planner', refuse)


@pytest.mark.parametrize('section, override, field', [
    ('sim', {'integrator': 'rk5'}, 'scenario.sim.integrator'),
    ('sim', {'noise': {'seed': -4}}, 'scenario.sim.noise.seed'),
    ('sim', {'thrusters': {'yoerger': {'alpha': [0.1, 0.2]}}},
     'scenario.sim.thrusters.yoerger.alpha'),
    ('recorder', {'flush_period_s': -1}, 'scenario.recorder.flush_period_s'),
    ('recorder', {'flush_period_s': 'often'}, 'scenario.recorder.flush_period_s'),
    ('recorder', {'colour': 'red'}, 'scenario.recorder.colour'),
    ('allocator', {'k1': [1.0, 2.0]}, 'scenario.allocator.k1'),
    ('allocator', {'safe_output': 'explode'}, 'scenario.allocator.safe_output'),
    ('allocator', {'gain': 3}, 'scenario.allocator.gain'),
    ('planner', {'internal_rate_hz': -5.0}, 'scenario.planner.internal_rate_hz'),
    ('planner', {'no_such': 1}, 'scenario.planner.no_such'),
])
def test_node_overrides_are_validated_before_planning(monkeypatch, tmp_path, section, override,
                                                      field):
    from uvms_bringup import params

    _no_planning(monkeypatch)
    data = base()
    data['scenario'][section] = override
    s = scenario_from_dict(data, 'bad', actuators=ACTUATORS)
    with pytest.raises(ScenarioError) as info:
        params.node_parameters(s, 'udmp_partial', tmp_path / 'run', 'test')
    assert _one_line(str(info.value)).startswith(field + ':'), str(info.value)


@pytest.mark.parametrize('model, words', [
    ('no_such_model.yaml', 'no_such_model.yaml'),
    ('/nonexistent/dir/uvms.yaml', '/nonexistent/dir/uvms.yaml'),
    ('BINARY', 'not a text'),
])
def test_missing_or_binary_model_is_named(monkeypatch, tmp_path, model, words):
    from uvms_bringup import params

    _no_planning(monkeypatch)
    if model == 'BINARY':
        model = str(tmp_path / 'model.yaml')
        Path(model).write_bytes(b'\xff\xfe' + bytes(range(256)))
    data = base()
    data['scenario']['model'] = model
    s = scenario_from_dict(data, 'bad', actuators=ACTUATORS)
    with pytest.raises(ScenarioError) as info:
        params.node_parameters(s, 'udmp_partial', tmp_path / 'run', 'test')
    message = _one_line(str(info.value))
    assert message.startswith('scenario.model:') and words in message, message


def test_wrong_number_of_initial_joints_is_named(monkeypatch, tmp_path):
    from uvms_bringup import params

    _no_planning(monkeypatch)
    data = base()
    data['scenario']['initial_joints'] = [0.1, 0.2, 0.3, 0.4]
    s = scenario_from_dict(data, 'bad', actuators=ACTUATORS)
    with pytest.raises(ScenarioError, match=r'^scenario\.initial_joints: needs 3 joint angles'):
        params.node_parameters(s, 'udmp_partial', tmp_path / 'run', 'test')


@pytest.mark.parametrize('mode', ['graph', 'in_process'])
@pytest.mark.parametrize('section, override, field', [
    ('sim', {'integrator': 'rk5'}, 'scenario.sim.integrator'),
    ('recorder', {'flush_period_s': -1}, 'scenario.recorder.flush_period_s'),
])
def test_bad_override_starts_nothing(tmp_path: Path, mode, section, override, field):
    data = base()
    data['scenario'][section] = override
    bad = _write(tmp_path, data)
    out = tmp_path / 'runs'
    env = ut.setup_bash_env(ut.install_base())
    extra = ['--in-process'] if mode == 'in_process' else []
    proc = subprocess.run(['uvms', 'run', str(bad), '--out', str(out), *extra], env=env,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert field in proc.stderr, proc.stderr
    assert 'Traceback' not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert not out.exists(), 'nothing may be started or written for an invalid override'
