"""The campaign file and its cells: parsing, fault cases, cell keys, finished cells.

:func:`load_campaign` validates a campaign file (schema in ``docs/robustness.md``) into a
:class:`CampaignSpec`, raising :class:`CampaignError` naming the field; :func:`expand`
turns it into :class:`Cell` s (fault case x method x seed), each keyed by
:func:`cell_key` (everything its result depends on); :func:`finished` tells a stored,
current result from one to run again. No ROS, no Dask.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
import copy
from dataclasses import dataclass, field
import json
import math
from pathlib import Path
from typing import Any

import yaml

from uvms_bringup.campaign_plans import code_digest
from uvms_bringup.scenario import METHODS, scenario_from_dict, ScenarioError

# A cell is given this long (s wall) before it is stopped and reported as timed out.
DEFAULT_CELL_TIMEOUT_S = 900.0
RESULT_FILE = 'result.json'
FAULT_CLASSES = ('single', 'bracket', 'partial', 'detection_delay', 'beyond_redundancy')


class CampaignError(ValueError):
    """An invalid campaign file or option; the message names the field."""


@dataclass(frozen=True)
class FaultCase:
    """One fault case: its class, a label and the events it adds to the base scenario.

    ``times`` are fractions of the run (0..1) when ``relative``, else sim time (s).
    """

    fault_class: str
    label: str
    events: tuple[dict[str, Any], ...]
    detection_delay_s: float | None = None
    seeds: tuple[int, ...] | None = None  # the class's own seeds (None: the campaign's)


@dataclass(frozen=True)
class Cell:
    """One run of a campaign: a fault case, a method and a seed."""

    cell_id: str
    fault_class: str
    case: str
    method: str
    seed: int
    scenario: dict[str, Any]  # the full scenario document ({'scenario': {...}})
    mode: str  # in_process | graph
    key: str = ''  # cell_key: a finished cell is reused only under the same key


@dataclass(frozen=True)
class CampaignSpec:
    """A validated campaign file."""

    name: str
    source: Path
    base: dict[str, Any]  # the base scenario document
    base_name: str
    methods: tuple[str, ...]
    seeds: tuple[int, ...]
    cases: tuple[FaultCase, ...]
    recovery_band_m: float
    cell_timeout_s: float
    common_period: bool
    plan_lp_bound: bool = False  # the planner's min-max LP bound in each cell's plan
    extra: dict[str, Any] = field(default_factory=dict)
    # issue 23: what the planner knows in advance and whether it answers faults
    fault_foresight: str = 'none'
    fault_response: str = 'replan'
    extra_time_s: float = 12.0


# --- the campaign file ---------------------------------------------------------------------
def _fail(where: str, what: str) -> CampaignError:
    return CampaignError(f'{where}: {what}')


def _list(data: Mapping[str, Any], key: str, where: str, kind: type | tuple[type, ...],
          default: Sequence[Any] | None = None) -> list[Any]:
    value = data.get(key, default)
    if value is None:
        raise _fail(f'{where}.{key}', 'is required')
    if not isinstance(value, list) or not value:
        raise _fail(f'{where}.{key}', 'must be a non-empty list')
    for i, v in enumerate(value):
        if isinstance(v, bool) or not isinstance(v, kind):
            raise _fail(f'{where}.{key}[{i}]', f'must be {_kind_name(kind)} (got {v!r})')
    return list(value)


def _kind_name(kind: type | tuple[type, ...]) -> str:
    kinds = kind if isinstance(kind, tuple) else (kind,)
    return ' or '.join({'int': 'an integer', 'float': 'a number', 'str': 'a string'}.get(
        k.__name__, k.__name__) for k in kinds)


def _resolve_scenario(value: str, base_dir: Path) -> Path:
    candidate = Path(value)
    if not candidate.is_absolute():
        local = base_dir / candidate
        if local.is_file():
            return local
        sibling = base_dir.parent / 'scenarios' / candidate
        for path in (sibling, sibling.with_suffix('.yaml')):
            if path.is_file():
                return path
    from uvms_bringup.run import resolve_scenario

    try:
        return resolve_scenario(value)
    except ScenarioError as exc:
        raise _fail('campaign.scenario', str(exc)) from None


def _thrusters(actuators: Sequence[str]) -> list[str]:
    return [a for a in actuators if a.startswith('thruster')]


def direction_losing_sets(model: Any, size: int = 3) -> list[tuple[str, ...]]:
    """Every set of ``size`` thrusters whose loss loses a vehicle wrench direction.

    The rank of the working thrusters' vehicle columns ``E_v diag(e)`` (numpy's
    ``matrix_rank``) below 6.
    """
    import itertools

    import numpy as np

    nt = model.n_thrusters
    E = np.asarray(model.actuator_matrix())[:6, :nt]
    names = list(model.actuator_names[:nt])
    out = []
    for combo in itertools.combinations(range(nt), size):
        e = np.ones(nt)
        e[list(combo)] = 0.0
        if np.linalg.matrix_rank(E * e) < 6:
            out.append(tuple(names[i] for i in combo))
    return out


def _class_entry(entry: Any, w: str, actuators: Sequence[str]
                 ) -> tuple[str, list[float], list[str]]:
    """Check one fault class's keys; return its class, its times and its actuators."""
    if not isinstance(entry, Mapping):
        raise _fail(w, 'must be a mapping with a `class` key')
    kind = entry.get('class')
    if kind not in FAULT_CLASSES:
        raise _fail(f'{w}.class', f'must be one of {", ".join(FAULT_CLASSES)} '
                                  f'(got {kind!r})')
    known = {'class', 'actuators', 'at', 'efficiencies', 'delays_s', 'pairs', 'size',
             'seeds'}
    unknown = sorted(set(entry) - known)
    if unknown:
        raise _fail(f'{w}.{unknown[0]}', 'unknown key')
    at = [float(v) for v in _list(entry, 'at', w, (int, float), [0.5])]
    for j, v in enumerate(at):
        if not 0.0 < v < 1.0:
            raise _fail(f'{w}.at[{j}]', f'is a fraction of the run, in (0, 1) (got {v})')
    names = entry.get('actuators', 'thrusters')
    if names == 'thrusters':
        names = _thrusters(actuators)
    names = [str(n) for n in _list({'actuators': names}, 'actuators', w, str)]
    for j, n in enumerate(names):
        if n not in actuators:
            raise _fail(f'{w}.actuators[{j}]', f'unknown actuator {n!r} (known: '
                                               f'{", ".join(actuators)})')
    return str(kind), at, names


def _single_cases(entry: Mapping[str, Any], w: str, at: list[float], names: list[str],
                  thrusters: list[str], model: Any) -> list[FaultCase]:
    """``single``: each named actuator fails alone at each time."""
    return [FaultCase('single', f'{n}@{a:g}', ({'at': a, 'inject_fault': n},))
            for n in names for a in at]


def _bracket_cases(entry: Mapping[str, Any], w: str, at: list[float], names: list[str],
                   thrusters: list[str], model: Any) -> list[FaultCase]:
    """``bracket``: thrusters k and k + n/2 (one bracket) fail together at each time."""
    pairs = entry.get('pairs', 'k,k+4')
    if pairs != 'k,k+4':
        raise _fail(f'{w}.pairs', "only 'k,k+4' (thrusters k and k+4 share a bracket)")
    half = len(thrusters) // 2
    cases = []
    for k in range(half):
        a_, b_ = thrusters[k], thrusters[k + half]
        for a in at:
            cases.append(FaultCase('bracket', f'{a_}+{b_}@{a:g}', (
                {'at': a, 'inject_fault': a_}, {'at': a, 'inject_fault': b_})))
    return cases


def _beyond_redundancy_cases(entry: Mapping[str, Any], w: str, at: list[float],
                             names: list[str], thrusters: list[str], model: Any
                             ) -> list[FaultCase]:
    """``beyond_redundancy``: every set of ``size`` thrusters whose loss loses a direction."""
    size = entry.get('size', 3)
    if isinstance(size, bool) or not isinstance(size, int) or not 1 <= size <= len(
            thrusters):
        raise _fail(f'{w}.size', f'must be a number of thrusters (got {size!r})')
    seeds = entry.get('seeds')
    if seeds is not None and (not isinstance(seeds, list) or not seeds or any(
            isinstance(v, bool) or not isinstance(v, int) for v in seeds)):
        raise _fail(f'{w}.seeds', f'must be a non-empty list of integers (got {seeds!r})')
    if model is None:
        raise _fail(w, 'needs the scenario\'s model (to find the lost directions)')
    return [FaultCase('beyond_redundancy', f'{"+".join(combo)}@{a:g}',
                      tuple({'at': a, 'inject_fault': n} for n in combo),
                      seeds=None if seeds is None else tuple(seeds))
            for combo in direction_losing_sets(model, size) for a in at]


def _partial_cases(entry: Mapping[str, Any], w: str, at: list[float], names: list[str],
                   thrusters: list[str], model: Any) -> list[FaultCase]:
    """``partial``: each actuator loses efficiency, the allocator is told at once."""
    effs = [float(v) for v in _list(entry, 'efficiencies', w, (int, float))]
    for j, e in enumerate(effs):
        if not 0.0 < e < 1.0:
            raise _fail(f'{w}.efficiencies[{j}]', f'must be in (0, 1) (got {e})')
    cases = []
    for n in names:
        for e in effs:
            for a in at:
                body = {'actuator': n, 'value': e}
                cases.append(FaultCase('partial', f'{n}={e:g}@{a:g}', (
                    {'at': a, 'efficiency': body},
                    {'at': a, 'report_efficiency': dict(body)})))
    return cases


def _detection_delay_cases(entry: Mapping[str, Any], w: str, at: list[float],
                           names: list[str], thrusters: list[str], model: Any
                           ) -> list[FaultCase]:
    """``detection_delay``: the faults of ``actuators`` reported after each delay."""
    delays = [float(v) for v in _list(entry, 'delays_s', w, (int, float))]
    for j, d in enumerate(delays):
        if not (math.isfinite(d) and d >= 0.0):
            raise _fail(f'{w}.delays_s[{j}]', f'must be >= 0 (got {d})')
    return [FaultCase('detection_delay', f'{"+".join(names)} delay {d:g}s@{a:g}',
                      tuple({'at': a, 'inject_fault': n} for n in names), d)
            for d in delays for a in at]


_CASES: dict[str, Callable[..., list[FaultCase]]] = {
    'single': _single_cases, 'bracket': _bracket_cases,
    'beyond_redundancy': _beyond_redundancy_cases, 'partial': _partial_cases,
    'detection_delay': _detection_delay_cases}


def _fault_cases(raw: Any, actuators: Sequence[str], model: Any = None
                 ) -> tuple[FaultCase, ...]:
    """Expand ``campaign.faults`` into cases (see ``docs/robustness.md``)."""
    where = 'campaign.faults'
    if not isinstance(raw, list) or not raw:
        raise _fail(where, 'must be a non-empty list of fault classes')
    thrusters = _thrusters(actuators)
    cases: list[FaultCase] = []
    for i, entry in enumerate(raw):
        w = f'{where}[{i}]'
        kind, at, names = _class_entry(entry, w, actuators)
        cases += _CASES[kind](entry, w, at, names, thrusters, model)
    labels = [c.label for c in cases]
    dup = sorted({x for x in labels if labels.count(x) > 1})
    if dup:
        raise _fail(where, f'case {dup[0]!r} appears twice')
    return tuple(cases)


def _settings(c: Mapping[str, Any]) -> dict[str, Any]:
    """Validate the campaign's scalar settings (band, time limit, plan and fault options)."""
    band = c.get('recovery_band_m', 0.05)
    if isinstance(band, bool) or not isinstance(band, int | float) or not band > 0.0:
        raise _fail('campaign.recovery_band_m', f'must be a number > 0 (got {band!r})')
    timeout = c.get('cell_timeout_s', DEFAULT_CELL_TIMEOUT_S)
    if isinstance(timeout, bool) or not isinstance(timeout, int | float) or not timeout > 0:
        raise _fail('campaign.cell_timeout_s', f'must be a number > 0 (got {timeout!r})')
    common = c.get('common_period', True)
    if not isinstance(common, bool):
        raise _fail('campaign.common_period', f'must be true or false (got {common!r})')
    lp = c.get('plan_lp_bound', False)
    if not isinstance(lp, bool):
        raise _fail('campaign.plan_lp_bound', f'must be true or false (got {lp!r})')
    foresight = c.get('fault_foresight', 'none')
    if foresight not in ('scheduled', 'none'):
        raise _fail('campaign.fault_foresight', f'must be scheduled or none (got {foresight!r})')
    response = c.get('fault_response', 'replan')
    if response not in ('replan', 'none'):
        raise _fail('campaign.fault_response', f'must be replan or none (got {response!r})')
    extra = c.get('extra_time_s', 12.0)
    if isinstance(extra, bool) or not isinstance(extra, int | float) or not extra >= 0.0:
        raise _fail('campaign.extra_time_s', f'must be a number >= 0 (got {extra!r})')
    return {'band': float(band), 'timeout': float(timeout), 'common': common, 'lp': lp,
            'foresight': foresight, 'response': response, 'extra': float(extra)}


def load_campaign(path: str | Path) -> CampaignSpec:
    """Load and validate a campaign file; raise :class:`CampaignError` naming the field."""
    p = Path(path)
    try:
        data = yaml.safe_load(p.read_text())
    except OSError as exc:
        raise CampaignError(f'{p}: cannot read ({exc.strerror or exc})') from None
    except UnicodeDecodeError:
        raise CampaignError(f'{p}: not a text (YAML) file') from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        at = f' (line {mark.line + 1}, column {mark.column + 1})' if mark else ''
        raise CampaignError(f'{p}: not valid YAML{at}') from None
    if not isinstance(data, Mapping) or not isinstance(data.get('campaign'), Mapping):
        raise CampaignError(f'{p}: needs one top-level key `campaign` (a mapping)')
    c = data['campaign']
    known = {'description', 'scenario', 'methods', 'seeds', 'faults', 'recovery_band_m',
             'cell_timeout_s', 'common_period', 'plan_lp_bound', 'fault_foresight',
             'fault_response', 'extra_time_s'}
    unknown = sorted(set(c) - known)
    if unknown:
        raise _fail(f'campaign.{unknown[0]}', f'unknown key (known: {", ".join(sorted(known))})')
    if not isinstance(c.get('scenario'), str):
        raise _fail('campaign.scenario', 'is required: a scenario file or installed name')
    base_path = _resolve_scenario(c['scenario'], p.parent)
    from uvms_bringup import params as params_mod

    actuators = params_mod.model_actuators_for(base_path)
    try:
        base_doc = yaml.safe_load(base_path.read_text())
        base = scenario_from_dict(base_doc, base_path.stem, str(base_path), actuators)
    except (ScenarioError, yaml.YAMLError, OSError) as exc:
        raise _fail('campaign.scenario', f'{base_path}: {exc}') from None
    methods = [str(m) for m in _list(c, 'methods', 'campaign', str, list(base.methods))]
    for j, m in enumerate(methods):
        if m not in METHODS:
            raise _fail(f'campaign.methods[{j}]', f'must be one of {", ".join(METHODS)}')
    seeds = [int(s) for s in _list(c, 'seeds', 'campaign', int, [base.noise_seed])]
    st = _settings(c)
    from uvms_model import UvmsModel

    model = UvmsModel.from_yaml(params_mod.model_path(base.model))
    cases = _fault_cases(c.get('faults'), actuators or (), model)
    return CampaignSpec(p.stem, p, base_doc, base_path.stem, tuple(methods), tuple(seeds),
                        cases, st['band'], st['timeout'], st['common'], st['lp'],
                        fault_foresight=st['foresight'], fault_response=st['response'],
                        extra_time_s=st['extra'])


# --- cells ---------------------------------------------------------------------------------
def _cell_id(case: FaultCase, method: str, seed: int) -> str:
    safe = ''.join(ch if ch.isalnum() or ch in '._-' else '_' for ch in case.label)
    return f'{case.fault_class}/{safe}/{method}/s{seed}'


def expand(spec: CampaignSpec, run_end_s: float, period_s: float | None,
           mode: str = 'in_process', digest: Callable[..., str] | None = None
           ) -> list[Cell]:
    """Return every cell of the campaign (cases x methods x seeds).

    ``run_end_s`` (s) turns the cases' relative times into sim times on the control grid;
    ``period_s`` (s), when given, fixes the plan's period (``time_scaling: none``), so
    every cell of every method runs at the same, already computed, speed. ``digest``:
    the installed-code hash of :func:`cell_key` (default
    :func:`uvms_bringup.campaign_plans.code_digest`).
    """
    base = spec.base['scenario']
    hz = float((base.get('rates') or {}).get('control_hz', 100.0))
    cells = []
    for case in spec.cases:
        events = []
        for ev in case.events:
            e = dict(ev)
            e['at'] = round(float(ev['at']) * run_end_s * hz) / hz
            e = copy.deepcopy(e)
            events.append(e)
        for method in spec.methods:
            for seed in case.seeds or spec.seeds:
                doc = copy.deepcopy(spec.base)
                s = doc['scenario']
                s['methods'] = [method]
                s['events'] = events
                s['fault_foresight'] = spec.fault_foresight
                s['fault_response'] = spec.fault_response
                s['extra_time_s'] = spec.extra_time_s
                s['noise'] = {**(s.get('noise') or {}), 'seed': int(seed)}
                if case.detection_delay_s is not None:
                    s['fault_detection_delay_s'] = case.detection_delay_s
                if period_s is not None:
                    s['time_scaling'] = 'none'
                    s['path'] = {**s['path'], 'period_s': float(period_s)}
                if not spec.plan_lp_bound:
                    # The LP bound is a number of the plan's report (about 90 % of a
                    # plan's time, 13 s here); no cell number reads it.
                    planner = dict(s.get('planner') or {})
                    planner['feasibility'] = {**(planner.get('feasibility') or {}),
                                              'bound_lp': False}
                    s['planner'] = planner
                cells.append(Cell(_cell_id(case, method, seed), case.fault_class, case.label,
                                  method, int(seed), doc, mode,
                                  cell_key(spec, doc, mode, digest)))
    return cells


#: The packages whose installed code (and config files) a cell's result depends on.
CELL_CODE_PACKAGES = ('uvms_model', 'uvms_planner', 'uvms_allocator', 'uvms_sim',
                      'uvms_msgs_py', 'uvms_bringup')


def cell_key(spec: CampaignSpec, scenario: Mapping[str, Any], mode: str,
             digest: Callable[..., str] | None = None) -> str:
    """Hash of everything a cell's result depends on (16 hex digits).

    The cell's whole scenario document (the base scenario with the case's events, the
    method, the seed, the common period), the run mode, the campaign settings that enter
    its numbers (``recovery_band_m``, ``plan_lp_bound``), the model file the scenario
    names and the installed code and config files of every workspace package. A resumed
    campaign reruns a cell whose stored result has another key (a changed spec, base
    scenario or code), instead of reusing a stale one. ``digest``: the code hash
    (default :func:`uvms_bringup.campaign_plans.code_digest`).
    """
    import hashlib

    from uvms_bringup import params as params_mod

    model = str((scenario.get('scenario') or {}).get('model', 'uvms.yaml'))
    try:
        model_text = params_mod.model_path(model).read_bytes().hex()
    except (OSError, ValueError, LookupError):
        model_text = model
    doc = {'scenario': scenario, 'mode': mode, 'recovery_band_m': spec.recovery_band_m,
           'plan_lp_bound': spec.plan_lp_bound, 'model': model_text,
           'code': (digest or code_digest)(CELL_CODE_PACKAGES, configs=True)}
    text = json.dumps(doc, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def common_plan(spec: CampaignSpec) -> tuple[float, float]:
    """Return ``(period_s, run_end_s)`` of the base scenario as its first method plans it.

    With the base's time scaling (``auto`` or the common period of its methods) this is
    the speed every cell then runs at (computed once here, not once per cell).
    """
    from uvms_bringup import params as params_mod

    actuators = params_mod.model_actuators_for(spec.source)
    doc = copy.deepcopy(spec.base)
    # the speed is planned with what the cells' planner knows in advance (unforeseen: no
    # fault), the run's end without the cells' extra time (the faults' relative times)
    doc['scenario']['fault_foresight'] = spec.fault_foresight
    base = scenario_from_dict(doc, spec.base_name, str(spec.source), actuators)
    node_params = params_mod.node_parameters(base, spec.methods[0], Path('/nonexistent'),
                                             'campaign')
    plan = node_params['_run']['planned'][0]
    return float(plan.period), float(params_mod.end_time(base, node_params))


def cell_dir(out: Path, cell: Cell) -> Path:
    """Folder of one cell's run and result."""
    return out / 'cells' / cell.cell_id


def finished(out: Path, cell: Cell) -> dict[str, Any] | None:
    """Return the cell's stored result if it is finished and current, else ``None``.

    Finished: status ``ok``; current: stored under the cell's key (:func:`cell_key`).
    ``None``: not run, crashed, or stale (run it again).
    """
    path = cell_dir(out, cell) / RESULT_FILE
    try:
        result = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if result.get('status') != 'ok' or result.get('cell_key') != cell.key:
        return None
    return result
