"""One declaration per recorder_node parameter (``uvms_bringup.recorder_parameters``): the
docs table, the installed parameter file and the config validation all follow it."""

from __future__ import annotations

from pathlib import Path
import re

import pytest
import yaml

from uvms_bringup.recorder_parameters import (
    docs_table,
    DOUBLE,
    INTEGER,
    PARAMETERS,
    RecorderConfig,
    RecorderConfigError,
    SPECS,
)
from uvms_msgs_py import paths
from uvms_msgs_py.names import flatten_parameters

DOCS = Path(__file__).resolve().parents[2] / 'docs' / 'report.md'


def test_docs_table_is_the_declarations():
    found = re.search(r'<!-- parameters: generated[^\n]*-->\n(.*?)<!-- parameters: end -->',
                      DOCS.read_text(), re.S)
    assert found, 'docs/report.md: the generated parameter table is missing'
    assert found.group(1) == docs_table(), (
        'docs/report.md differs from the declarations: paste '
        '`python -m uvms_bringup.recorder_parameters`')


def test_installed_file_sets_every_declared_default():
    path = paths.package_config_path('uvms_bringup', 'recorder.yaml')
    flat = flatten_parameters(yaml.safe_load(path.read_text())['recorder_node'][
        'ros__parameters'])
    flat.pop('use_sim_time')
    assert set(flat) == set(SPECS), sorted(set(flat) ^ set(SPECS))
    for key, value in flat.items():
        assert value == SPECS[key].default, key


def _base(tmp_path):
    return {**{p.name: p.default for p in PARAMETERS}, 'output_dir': str(tmp_path / 'bag')}


def test_the_declared_defaults_build_a_config(tmp_path):
    cfg = RecorderConfig.from_parameters(_base(tmp_path))
    assert cfg.autostart and cfg.history_depth == 10000 and len(cfg.topics) > 10
    assert cfg.metadata == {}


def _outside(spec):
    rng = spec.range
    return [rng.lo - 1, rng.hi + 1] + ([rng.lo] if rng.lo_open else [])


@pytest.mark.parametrize('spec', [p for p in PARAMETERS if p.type in (DOUBLE, INTEGER)],
                         ids=lambda p: p.name)
def test_config_refuses_values_outside_the_declared_range(tmp_path, spec):
    base = _base(tmp_path)
    for bad in [*_outside(spec), 'often', True]:
        with pytest.raises(RecorderConfigError, match=re.escape(f'recorder_node.{spec.name}')):
            RecorderConfig.from_parameters({**base, spec.name: bad})
    RecorderConfig.from_parameters({**base, spec.name: spec.default})


@pytest.mark.parametrize('key, value', [('autostart', 'yes'), ('clock_reliable', 1),
                                        ('topics', '/clock'), ('topics', ['/nope']),
                                        ('topics', ['/clock', '/clock']),
                                        ('output_dir', 3), ('colour', 'red')])
def test_config_refuses_bad_values_naming_the_field(tmp_path, key, value):
    with pytest.raises(RecorderConfigError, match=re.escape(f'recorder_node.{key}')):
        RecorderConfig.from_parameters({**_base(tmp_path), key: value})


def test_an_existing_bag_is_never_overwritten(tmp_path):
    (tmp_path / 'bag').mkdir()
    with pytest.raises(RecorderConfigError, match='recorder_node.output_dir: .* exists'):
        RecorderConfig.from_parameters(_base(tmp_path))
