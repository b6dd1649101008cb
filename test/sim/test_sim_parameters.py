"""One declaration per sim_node parameter (``uvms_sim.parameters``): the docs table, the
installed parameter file and the config validation all follow it."""

from __future__ import annotations

import math
from pathlib import Path
import re

import pytest
import yaml

from uvms_msgs_py import paths
from uvms_msgs_py.names import flatten_parameters
from uvms_sim import SimConfig, SimConfigError
from uvms_sim.parameters import docs_table, DOUBLE, INTEGER, PARAMETERS, SPECS

DOCS = Path(__file__).resolve().parents[2] / 'docs' / 'sim.md'


def test_docs_table_is_the_declarations():
    text = DOCS.read_text()
    found = re.search(r'<!-- parameters: generated[^\n]*-->\n(.*?)<!-- parameters: end -->',
                      text, re.S)
    assert found, 'docs/sim.md: the generated parameter table is missing'
    assert found.group(1) == docs_table(), (
        'docs/sim.md differs from the declarations: paste `python -m uvms_sim.parameters`')


def test_installed_file_sets_every_declared_default():
    """config/sim.yaml (by-hand runs) and the declarations (the harness, the twin, the
    node's defaults) agree: every key declared, every value the default (the file writes
    the paper's angles to 6 digits)."""
    path = paths.package_config_path('uvms_sim', 'sim.yaml')
    flat = flatten_parameters(yaml.safe_load(path.read_text())['sim_node']['ros__parameters'])
    flat.pop('use_sim_time')
    assert set(flat) <= set(SPECS), sorted(set(flat) - set(SPECS))
    missing = set(SPECS) - set(flat) - {'lockstep.pause_times_s'}
    assert not missing, sorted(missing)
    for key, value in flat.items():
        default = SPECS[key].default
        if isinstance(default, float):
            assert value == pytest.approx(default, rel=1e-5), key
        else:
            assert value == default, key


def test_the_declared_defaults_build_a_config():
    cfg = SimConfig.from_parameters({p.name: p.default for p in PARAMETERS})
    assert cfg.lockstep_first_command_timeout_s == 600.0 and cfg.marker_wall_rate_hz == 10.0
    assert cfg.noise.angle_sd_rad == math.radians(0.05)  # exact: what the graph runs


def _outside(spec):
    rng = spec.range
    return [rng.lo - 1, rng.hi + 1] + ([rng.lo] if rng.lo_open else [])


@pytest.mark.parametrize('spec', [p for p in PARAMETERS if p.type in (DOUBLE, INTEGER)
                                  and p.range is not None], ids=lambda p: p.name)
def test_config_refuses_values_outside_the_declared_range(spec):
    base = {p.name: p.default for p in PARAMETERS}
    for bad in _outside(spec):
        with pytest.raises(SimConfigError, match=re.escape(spec.name)):
            SimConfig.from_parameters({**base, spec.name: bad})
    SimConfig.from_parameters({**base, spec.name: spec.default})


@pytest.mark.parametrize('spec', [p for p in PARAMETERS if p.choices], ids=lambda p: p.name)
def test_config_takes_every_declared_choice_and_nothing_else(spec):
    base = {p.name: p.default for p in PARAMETERS}
    for choice in spec.choices:
        SimConfig.from_parameters({**base, spec.name: choice})
    with pytest.raises(SimConfigError, match=re.escape(spec.name)):
        SimConfig.from_parameters({**base, spec.name: 'no such choice'})
