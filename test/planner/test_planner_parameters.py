"""One declaration per planner_node parameter (``uvms_planner.parameters``): the docs
table, the config's range and choice checks and the node's declarations all follow it."""

from __future__ import annotations

from pathlib import Path
import re

import pytest

from uvms_planner import PlannerConfig, PlannerConfigError
from uvms_planner.config import parameter_specs
from uvms_planner.parameters import docs_table, PARAMETERS
from uvms_planner.replan import FAULT_RESPONSE_SPECS, FaultResponseConfig, FaultResponseConfigError

DOCS = Path(__file__).resolve().parents[2] / 'docs' / 'planner.md'
CORE = parameter_specs()


def test_docs_table_is_the_declarations():
    text = DOCS.read_text()
    found = re.search(r'<!-- parameters: generated[^\n]*-->\n(.*?)<!-- parameters: end -->',
                      text, re.S)
    assert found, 'docs/planner.md: the generated parameter table is missing'
    assert found.group(1) == docs_table(), (
        'docs/planner.md differs from the declarations: paste `python -m uvms_planner.parameters`')


def test_the_core_declarations_are_the_config_parameters():
    """Every key of ``to_parameters`` is declared once, with the config's default."""
    params = PlannerConfig().to_parameters()
    assert [p.name for p in CORE] == list(dict.fromkeys(p.name for p in CORE))
    assert {p.name for p in CORE} == set(params)
    for p in CORE:
        assert p.default == params[p.name], p.name
    assert PlannerConfig.from_parameters({p.name: p.default for p in CORE}) == PlannerConfig()


def _outside(spec):
    rng = spec.range
    return [rng.lo - 1, rng.hi + 1] + ([rng.lo] if rng.lo_open else [])


def _ranged(table):
    return [p for p in table if p.type in ('double', 'integer') and p.range is not None
            and abs(p.range.hi) != float('inf')]


@pytest.mark.parametrize('spec', _ranged(CORE), ids=lambda p: p.name)
def test_config_refuses_values_outside_the_declared_range(spec):
    base = PlannerConfig().to_parameters()
    for bad in _outside(spec):
        with pytest.raises(PlannerConfigError, match=re.escape(spec.name)):
            PlannerConfig.from_parameters({**base, spec.name: bad})


@pytest.mark.parametrize('spec', [p for p in CORE if p.choices], ids=lambda p: p.name)
def test_config_takes_every_declared_choice_and_nothing_else(spec):
    base = PlannerConfig().to_parameters()
    for choice in spec.choices:
        try:
            PlannerConfig.from_parameters({**base, spec.name: choice})
        except PlannerConfigError as exc:  # a choice may need other fields (waypoints)
            assert spec.name not in str(exc).split(':')[0], exc
    with pytest.raises(PlannerConfigError, match=re.escape(spec.name)):
        PlannerConfig.from_parameters({**base, spec.name: 'no such choice'})


@pytest.mark.parametrize('spec', _ranged(FAULT_RESPONSE_SPECS), ids=lambda p: p.name)
def test_fault_response_refuses_values_outside_the_declared_range(spec):
    for bad in _outside(spec):
        with pytest.raises(FaultResponseConfigError, match=re.escape(spec.name)):
            FaultResponseConfig.from_parameters({spec.name: bad})
    FaultResponseConfig.from_parameters({spec.name: spec.default})


def test_every_parameter_is_declared_once_with_a_description():
    seen = [p.name for p in PARAMETERS]
    assert len(seen) == len(set(seen))
    assert all(p.description for p in PARAMETERS)
