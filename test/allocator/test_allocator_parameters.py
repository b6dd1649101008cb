"""One declaration per allocator_node parameter (``uvms_allocator.parameters``): the docs
table, the installed parameter file, the config's defaults and its single-field checks
all follow it (no ROS)."""

from __future__ import annotations

import math
from pathlib import Path
import re

import pytest
import yaml

from uvms_allocator import AllocatorConfig, AllocatorConfigError
from uvms_allocator.loop import LoopConfig
from uvms_allocator.parameters import (
    ATTRIBUTES,
    docs_table,
    DOUBLE,
    DOUBLE_ARRAY,
    DOUBLE_OR_ARRAY,
    INTEGER,
    NODE_KEYS,
    PARAMETERS,
    SPECS,
)
from uvms_msgs_py import paths
from uvms_msgs_py.names import flatten_parameters

DOCS = Path(__file__).resolve().parents[2] / 'docs' / 'allocator.md'
CORE = [p for p in PARAMETERS if p.name not in NODE_KEYS]


def test_docs_table_is_the_declarations():
    text = DOCS.read_text()
    found = re.search(r'<!-- parameters: generated[^\n]*-->\n(.*?)<!-- parameters: end -->',
                      text, re.S)
    assert found, 'docs/allocator.md: the generated parameter table is missing'
    assert found.group(1) == docs_table(), (
        'docs/allocator.md differs from the declarations: paste '
        '`python -m uvms_allocator.parameters`')


def test_installed_file_sets_every_declared_default():
    """config/allocator.yaml (by-hand runs) holds every core key at its declared default."""
    path = paths.package_config_path('uvms_allocator', 'allocator.yaml')
    flat = flatten_parameters(yaml.safe_load(path.read_text())['allocator_node'][
        'ros__parameters'])
    flat.pop('use_sim_time')
    assert set(flat) == {p.name for p in CORE}
    for key, value in flat.items():
        assert value == SPECS[key].default, key


def test_the_config_defaults_are_the_declarations():
    """Every field of AllocatorConfig() is its declaration's default, bit for bit (the
    actuator names excepted: the class takes the model's; the node declares the paper's)."""
    params = AllocatorConfig().parameters()
    assert list(params) == list(ATTRIBUTES)
    for spec in CORE:
        if spec.name != 'actuator_names':
            assert params[spec.name] == spec.default, spec.name
    assert params['actuator_names'] == []
    assert AllocatorConfig().k0[-1] == 0.1 * 8.0 ** 4  # the 0.1 omega^4 of the docs


def _outside(spec):
    rng = spec.range
    bad = [rng.lo - 1.0] + ([rng.lo] if rng.lo_open else [])
    return bad + ([rng.hi + 1.0] if math.isfinite(rng.hi) else [])


@pytest.mark.parametrize('spec', [p for p in CORE if p.range is not None],
                         ids=lambda p: p.name)
def test_config_refuses_values_outside_the_declared_range(spec):
    base = AllocatorConfig().parameters()
    for bad in _outside(spec):
        if spec.type == INTEGER:
            value = int(bad)
        elif spec.type in (DOUBLE_ARRAY, DOUBLE_OR_ARRAY):
            value = [bad] * len(base[spec.name])
        else:
            value = bad
        with pytest.raises(AllocatorConfigError, match='^' + re.escape(spec.name) + ':'):
            AllocatorConfig.from_parameters({**base, spec.name: value})
    if spec.type == DOUBLE:
        AllocatorConfig.from_parameters({**base, spec.name: spec.default})


@pytest.mark.parametrize('spec', [p for p in CORE if p.choices], ids=lambda p: p.name)
def test_config_takes_every_declared_choice_and_nothing_else(spec):
    base = AllocatorConfig().parameters()
    for choice in spec.choices:
        AllocatorConfig.from_parameters({**base, spec.name: choice})
    with pytest.raises(AllocatorConfigError, match='^' + re.escape(spec.name) + ':'):
        AllocatorConfig.from_parameters({**base, spec.name: 'no such choice'})


def test_node_keys_are_the_loops_and_named_when_wrong():
    """The node's own keys pass the core's config untouched and are checked by LoopConfig."""
    own = {'fault_response.await_plan_s': 5.0, 'deactivate_output': 'zero',
           'autostart': False}
    assert AllocatorConfig.from_parameters(own) == AllocatorConfig()
    assert LoopConfig.from_parameters(own) == LoopConfig(5.0, 'zero', False)
    for key, bad in (('fault_response.await_plan_s', 61.0), ('deactivate_output', 'x'),
                     ('autostart', 'yes')):
        with pytest.raises(AllocatorConfigError, match='^' + re.escape(key) + ':'):
            LoopConfig.from_parameters({key: bad})
