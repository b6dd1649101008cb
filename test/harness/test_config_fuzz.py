"""Case 7 (issue 14): config and scenario fuzzing with hypothesis.

Each property mutates one field of a shipped, valid configuration (the model file, the
planner's, allocator's and simulator's parameter files, a scenario) and loads it the way
its node or the harness does. Every outcome is either a valid configuration or the
config's own error: one line, bounded, naming a field of that file; never another
exception (numpy's, a ``TypeError``, a ``ZeroDivisionError``). For scenarios the harness's
validation runs as well, with planning and node starts replaced by a trap: nothing may be
planned or started before the error. Example counts keep the file under ~30 s on a loaded
2-core machine (``deadline=None``: the machine is shared).
"""

from __future__ import annotations

import copy
import math
from pathlib import Path
import re
from typing import Any

from hypothesis import given, HealthCheck, settings
from hypothesis import strategies as st
import pytest
import uvms_testing as ut
import yaml

from uvms_allocator import AllocatorConfig, AllocatorConfigError
from uvms_bringup import params as params_mod
from uvms_bringup.scenario import scenario_from_dict, ScenarioError
from uvms_model import config as model_config
from uvms_model.config import config_from_dict, ModelConfigError
from uvms_msgs_py import names
from uvms_planner import PlannerConfig, PlannerConfigError
from uvms_sim import SimConfig
from uvms_sim.config import SimConfigError

FUZZ = settings(max_examples=120, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
CONFIG = ut.REPO / 'config'
ACTUATORS = tuple(f'thruster_{i}' for i in range(1, 9)) + ('joint_1', 'joint_2', 'joint_3')

# Values a user (or a broken tool) may write where anything else belongs.
odd_floats = st.sampled_from([math.nan, math.inf, -math.inf, 0.0, -0.0, -1.0, 1e-320,
                              1e-150, 1e308, -1e308, 1e6, 0.5])
values = st.one_of(
    odd_floats,
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-10**20, max_value=10**20),
    st.booleans(),
    st.none(),
    st.text(max_size=6),
    st.lists(st.one_of(odd_floats, st.integers(-3, 3), st.text(max_size=2)), max_size=12),
    st.dictionaries(st.text(min_size=1, max_size=4), st.integers(-2, 2), max_size=2),
)


def _leaves(data: Any, path: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    """Every path to a scalar or list of scalars in nested YAML data."""
    if isinstance(data, dict):
        return [p for k, v in data.items() for p in _leaves(v, (*path, k))]
    if isinstance(data, list) and any(isinstance(v, dict | list) for v in data):
        return [p for i, v in enumerate(data) for p in _leaves(v, (*path, i))]
    out = [path]
    if isinstance(data, list):
        out += [(*path, i) for i in range(len(data))]
    return out


def _mutate(data: Any, path: tuple[Any, ...], value: Any) -> Any:
    data = copy.deepcopy(data)
    node = data
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return data


def _dotted(path: tuple[Any, ...]) -> str:
    out = ''
    for key in path:
        out += f'[{key}]' if isinstance(key, int) else (f'.{key}' if out else str(key))
    return out


def _one_line(message: str) -> str:
    assert '\n' not in message and 0 < len(message) <= 400, message
    return message


# --- model file -------------------------------------------------------------------------
MODEL = yaml.safe_load((CONFIG / 'uvms.yaml').read_text())
MODEL_LEAVES = _leaves(MODEL)


@FUZZ
@given(where=st.sampled_from(MODEL_LEAVES), value=values)
def test_model_fuzz(where, value):
    data = _mutate(MODEL, where, value)
    try:
        cfg = config_from_dict(data)
    except ModelConfigError as exc:
        message = _one_line(str(exc))
        field = message.split(':')[0]
        # the error names the mutated field, one of its parents, or a field checked
        # against it (diameter <= length, CG inside the hull, unique names)
        assert field.startswith('uvms_model'), message
        return
    # accepted: the model built from it is usable (no numpy error later)
    from uvms_model import UvmsModel

    model = UvmsModel(cfg)
    assert model.config is cfg or model.config == cfg


def _get(data: Any, path: tuple[Any, ...]) -> Any:
    for key in path:
        data = data[key]
    return data


NUMBER_LEAVES = [p for p in MODEL_LEAVES if isinstance(_get(MODEL, p), int | float)
                 and not isinstance(_get(MODEL, p), bool)]


@FUZZ
@given(where=st.sampled_from(NUMBER_LEAVES), value=st.one_of(
    st.text(min_size=1, max_size=5), st.booleans(), st.dictionaries(
        st.text(min_size=1, max_size=3), st.integers(), min_size=1, max_size=2)))
def test_model_wrong_type_names_exactly_that_field(where, value):
    data = _mutate(MODEL, where, value)
    with pytest.raises(ModelConfigError) as info:
        config_from_dict(data)
    assert _one_line(str(info.value)).startswith(_dotted(where) + ':'), (where, info.value)


def test_model_file_read_errors_are_one_line(tmp_path: Path):
    cases = {'missing.yaml': None, 'binary.yaml': bytes(range(256)),
             'syntax.yaml': b'uvms_model:\n  vehicle: {mass: [1\n  arm: 2\n'}
    for name, content in cases.items():
        path = tmp_path / name
        if content is not None:
            path.write_bytes(content)
        with pytest.raises(ModelConfigError) as info:
            model_config.load_config(path)
        assert _one_line(str(info.value)).startswith(str(path)), info.value


# --- planner, allocator, simulator parameters ------------------------------------------
def _node_params(file: str, node: str) -> dict[str, Any]:
    data = yaml.safe_load((CONFIG / file).read_text())[node]['ros__parameters']
    return names.flatten_parameters(data)


PLANNER = {**PlannerConfig().to_parameters(), **_node_params('planner.yaml', 'planner_node')}
ALLOCATOR = {**AllocatorConfig().parameters(),
             **_node_params('allocator.yaml', 'allocator_node')}
SIM = _node_params('sim.yaml', 'sim_node')
_FIELD = re.compile(r'^(?P<name>[A-Za-z_][\w.]*?)(\[\d+\])?: ')


def _names_a_parameter(message: str, known: set[str], prefix: str = '') -> None:
    """The message starts with a parameter of the file (or an entry, a key below it)."""
    body = message.removeprefix(prefix)
    if any(body.startswith(k) and body[len(k):len(k) + 1] in (':', '.', '[') for k in known):
        return
    match = _FIELD.match(body)  # a group of parameters (`subsystems.vehicle`)
    assert match is not None, message
    assert any(k.startswith(match['name'] + '.') for k in known), message


NODE_CONFIGS = {  # node: (installed parameters, config class, its error, message prefix)
    'planner': (PLANNER, PlannerConfig, PlannerConfigError, ''),
    'allocator': (ALLOCATOR, AllocatorConfig, AllocatorConfigError, ''),
    'sim': (SIM, SimConfig, SimConfigError, 'sim_node.'),
}


@pytest.mark.parametrize('node', sorted(NODE_CONFIGS))
@FUZZ
@given(data=st.data(), value=values)
def test_node_parameters_fuzz(node, data, value):
    """One parameter of a node's installed set replaced: accepted, or one line naming it."""
    params, config_class, error, prefix = NODE_CONFIGS[node]
    key = data.draw(st.sampled_from(sorted(k for k in params if k != 'use_sim_time')))
    try:
        config_class.from_parameters({**params, key: value})
    except error as exc:
        _names_a_parameter(_one_line(str(exc)), set(params), prefix)


# --- scenarios, through the harness's validation ----------------------------------------
SCENARIO = yaml.safe_load((CONFIG / 'scenarios' / 'paper_square.yaml').read_text())
SCENARIO_LEAVES = [p for p in _leaves(SCENARIO) if p[:2] != ('scenario', 'description')]
# node overrides a user may write (one per node section): known and unknown parameters
OVERRIDES = st.one_of(
    st.tuples(st.just('planner'), st.sampled_from(sorted(PLANNER)), values),
    st.tuples(st.just('allocator'), st.sampled_from(sorted(ALLOCATOR)), values),
    st.tuples(st.just('sim'), st.sampled_from(sorted(SIM)), values),
    st.tuples(st.just('recorder'), st.sampled_from(
        ['flush_period_s', 'history_depth', 'control_period_s', 'topics', 'colour']), values),
)


@pytest.fixture(scope='module')
def no_planning():
    """Planning (and so any node start) is a failure while parameters are checked."""
    original = params_mod.build_planner

    class PlannedError(Exception):
        pass

    def trap(_params):
        raise PlannedError

    params_mod.build_planner = trap
    yield PlannedError
    params_mod.build_planner = original


def _check_scenario(data: Any, planned: type[Exception], tmp: Path) -> None:
    try:
        s = scenario_from_dict(data, 'fuzz', actuators=ACTUATORS)
        params_mod.node_parameters(s, s.methods[0], tmp, 'fuzz')
    except ScenarioError as exc:
        assert _one_line(str(exc)).startswith('scenario'), str(exc)
    except planned:
        pass  # every check passed: the next step would plan (a valid configuration)


@settings(FUZZ, max_examples=80)
@given(where=st.sampled_from(SCENARIO_LEAVES), value=values)
def test_scenario_fuzz(no_planning, tmp_path_factory, where, value):
    _check_scenario(_mutate(SCENARIO, where, value), no_planning,
                    tmp_path_factory.getbasetemp() / 'fuzz')


@settings(FUZZ, max_examples=100)
@given(override=OVERRIDES)
def test_scenario_node_override_fuzz(no_planning, tmp_path_factory, override):
    section, key, value = override
    data = copy.deepcopy(SCENARIO)
    data['scenario'][section] = {key: value}
    _check_scenario(data, no_planning, tmp_path_factory.getbasetemp() / 'fuzz')
