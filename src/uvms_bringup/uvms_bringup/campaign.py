"""``uvms campaign``: fault campaigns (faults x seeds x methods) on Dask, resumable.

A campaign file (``config/campaigns/*.yaml``, schema in ``docs/robustness.md``) names a
base scenario and a list of fault classes; :func:`expand` turns it into cells, one run of
one method with one seed and one fault case each. :func:`run_campaign` executes the cells
on a Dask distributed cluster: a :class:`distributed.LocalCluster` of ``--jobs`` worker
processes on the loopback interface, or the running scheduler given by ``--scheduler``
(past one machine). Each worker runs its cells in a long-lived child process of its own
(:class:`CellProcess`, ``python -m uvms_bringup.campaign serve FD``): imports, numba's
cache and the plans are loaded once per worker, not once per cell, and a cell that
crashes (even in compiled code) or hangs takes only that process with it: it is reported
as ``crashed`` and the campaign goes on; a worker that dies fails its cell the same way.
Finished cells have a ``result.json`` and are not rerun; rerunning the command resumes
(crashed and missing cells only).

The summary (``summary.csv``, ``summary.json``, ``summary.md`` with a figure) is built
from the cells' results: end-effector error and recovery per fault class and method,
limit violations, commands to failed actuators, crashes and unreadable bags.
"""

from __future__ import annotations

import argparse
import atexit
from collections.abc import Callable, Iterator, Mapping, Sequence
import contextlib
import copy
import csv
from dataclasses import dataclass, field
import functools
import json
import math
import os
from pathlib import Path
import select
import subprocess
import sys
import threading
import time
from typing import Any

import numpy as np
import yaml

from uvms_bringup.analysis import json_safe
from uvms_bringup.rundata import EXACT_TASK_PATH_TOPIC
from uvms_bringup.scenario import METHODS, scenario_from_dict, ScenarioError
from uvms_msgs_py import names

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
            names = thrusters
        names = [str(n) for n in _list({'actuators': names}, 'actuators', w, str)]
        for j, n in enumerate(names):
            if n not in actuators:
                raise _fail(f'{w}.actuators[{j}]', f'unknown actuator {n!r} (known: '
                                                   f'{", ".join(actuators)})')
        if kind == 'single':
            for n in names:
                for a in at:
                    cases.append(FaultCase('single', f'{n}@{a:g}',
                                           ({'at': a, 'inject_fault': n},)))
        elif kind == 'bracket':
            pairs = entry.get('pairs', 'k,k+4')
            if pairs != 'k,k+4':
                raise _fail(f'{w}.pairs', "only 'k,k+4' (thrusters k and k+4 share a bracket)")
            half = len(thrusters) // 2
            for k in range(half):
                a_, b_ = thrusters[k], thrusters[k + half]
                for a in at:
                    cases.append(FaultCase('bracket', f'{a_}+{b_}@{a:g}', (
                        {'at': a, 'inject_fault': a_}, {'at': a, 'inject_fault': b_})))
        elif kind == 'beyond_redundancy':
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
            for combo in direction_losing_sets(model, size):
                for a in at:
                    cases.append(FaultCase('beyond_redundancy', f'{"+".join(combo)}@{a:g}',
                                           tuple({'at': a, 'inject_fault': n} for n in combo),
                                           seeds=None if seeds is None else tuple(seeds)))
        elif kind == 'partial':
            effs = [float(v) for v in _list(entry, 'efficiencies', w, (int, float))]
            for j, e in enumerate(effs):
                if not 0.0 < e < 1.0:
                    raise _fail(f'{w}.efficiencies[{j}]', f'must be in (0, 1) (got {e})')
            for n in names:
                for e in effs:
                    for a in at:
                        # the plant loses efficiency and the allocator is told at once
                        body = {'actuator': n, 'value': e}
                        cases.append(FaultCase('partial', f'{n}={e:g}@{a:g}', (
                            {'at': a, 'efficiency': body},
                            {'at': a, 'report_efficiency': dict(body)})))
        else:  # detection_delay: the faults of `actuators` reported after each delay
            delays = [float(v) for v in _list(entry, 'delays_s', w, (int, float))]
            for j, d in enumerate(delays):
                if not (math.isfinite(d) and d >= 0.0):
                    raise _fail(f'{w}.delays_s[{j}]', f'must be >= 0 (got {d})')
            for d in delays:
                for a in at:
                    cases.append(FaultCase(
                        'detection_delay', f'{"+".join(names)} delay {d:g}s@{a:g}',
                        tuple({'at': a, 'inject_fault': n} for n in names), d))
    labels = [c.label for c in cases]
    dup = sorted({x for x in labels if labels.count(x) > 1})
    if dup:
        raise _fail(where, f'case {dup[0]!r} appears twice')
    return tuple(cases)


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
    from uvms_model import UvmsModel

    model = UvmsModel.from_yaml(params_mod.model_path(base.model))
    cases = _fault_cases(c.get('faults'), actuators or (), model)
    return CampaignSpec(p.stem, p, base_doc, base_path.stem, tuple(methods), tuple(seeds),
                        cases, float(band), float(timeout), common, lp,
                        fault_foresight=foresight, fault_response=response,
                        extra_time_s=float(extra))


# --- cells ---------------------------------------------------------------------------------
def _cell_id(case: FaultCase, method: str, seed: int) -> str:
    safe = ''.join(ch if ch.isalnum() or ch in '._-' else '_' for ch in case.label)
    return f'{case.fault_class}/{safe}/{method}/s{seed}'


def expand(spec: CampaignSpec, run_end_s: float, period_s: float | None,
           mode: str = 'in_process') -> list[Cell]:
    """Return every cell of the campaign (cases x methods x seeds).

    ``run_end_s`` (s) turns the cases' relative times into sim times on the control grid;
    ``period_s`` (s), when given, fixes the plan's period (``time_scaling: none``), so
    every cell of every method runs at the same, already computed, speed.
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
                                  cell_key(spec, doc, mode)))
    return cells


#: The packages whose installed code (and config files) a cell's result depends on.
CELL_CODE_PACKAGES = ('uvms_model', 'uvms_planner', 'uvms_allocator', 'uvms_sim',
                      'uvms_msgs_py', 'uvms_bringup')


def cell_key(spec: CampaignSpec, scenario: Mapping[str, Any], mode: str) -> str:
    """Hash of everything a cell's result depends on (16 hex digits).

    The cell's whole scenario document (the base scenario with the case's events, the
    method, the seed, the common period), the run mode, the campaign settings that enter
    its numbers (``recovery_band_m``, ``plan_lp_bound``), the model file the scenario
    names and the installed code and config files of every workspace package. A resumed
    campaign reruns a cell whose stored result has another key (a changed spec, base
    scenario or code), instead of reusing a stale one.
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
           'code': _code_digest(CELL_CODE_PACKAGES, configs=True)}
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


class CellProcess:
    """A long-lived child process that runs cells one after another.

    ``python -m uvms_bringup.campaign serve FD`` reads the path of a cell description per
    line on its standard input, runs the cell (output into the cell's ``cell.log``) and
    answers one line on the pipe ``FD``. A Dask worker keeps one per thread (see
    :func:`execute_cell`), so the imports, numba's cache loads and the planner's memo are
    paid once per worker instead of once per cell. A cell that kills the process (a
    crash in compiled code, an exit) or runs past its time limit (the process is then
    killed) is reported as that cell's crash; the next cell starts a fresh process.
    """

    def __init__(self) -> None:
        self._proc: subprocess.Popen[bytes] | None = None
        self._reply = -1

    def _start(self) -> None:
        env = dict(os.environ)
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        r, w = os.pipe()
        try:
            self._proc = subprocess.Popen(
                [sys.executable, '-m', 'uvms_bringup.campaign', 'serve', str(w)],
                stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                env=env, pass_fds=(w,))
        except BaseException:
            os.close(r)
            raise
        finally:
            os.close(w)
        self._reply = r

    @property
    def pid(self) -> int | None:
        """Process id of the running cell process (``None`` before the first cell)."""
        return None if self._proc is None else self._proc.pid

    def run(self, desc: Path, timeout_s: float) -> tuple[int | None, str]:
        """Run the cell described in ``desc``; return ``(exit code, reason)``.

        ``(0, '')`` when the process answered (the cell wrote its result); otherwise the
        process is gone: ``(code, '')`` when it died (negative: the signal), ``(None,
        'timed out ...')`` when it was killed at ``timeout_s`` (s).
        """
        if self._proc is None or self._proc.poll() is not None:
            self.close()
            self._start()
        proc = self._proc
        assert proc is not None and proc.stdin is not None
        deadline = time.monotonic() + timeout_s
        try:
            proc.stdin.write(f'{desc}\n'.encode())
            proc.stdin.flush()
        except OSError:  # died before it read the cell: reported by the wait below
            pass
        answer = b''
        while True:
            left = deadline - time.monotonic()
            if left <= 0.0:
                self.close()
                return None, f'timed out after {timeout_s:g} s'
            ready, _, _ = select.select([self._reply], [], [], left)
            if not ready:
                continue
            chunk = os.read(self._reply, 256)
            if not chunk:  # end of file: the process died
                rc = proc.wait()
                self.close()
                return rc, ''
            answer += chunk
            if answer.endswith(b'\n'):
                return 0, ''

    def close(self) -> None:
        """Stop the process (if it runs) and release its pipes."""
        proc, self._proc = self._proc, None
        if proc is not None:
            if proc.poll() is None:
                proc.kill()
            proc.wait()
            if proc.stdin is not None:
                with contextlib.suppress(OSError):
                    proc.stdin.close()
        if self._reply >= 0:
            os.close(self._reply)
            self._reply = -1


# The idle cell processes of this (Dask worker) process; one per concurrently running task.
_IDLE: list[CellProcess] = []
_IDLE_LOCK = threading.Lock()


@atexit.register
def _close_idle() -> None:
    with _IDLE_LOCK:
        while _IDLE:
            _IDLE.pop().close()


def execute_cell(payload: dict[str, Any], cell_proc: CellProcess | None = None
                 ) -> dict[str, Any]:
    """Run one cell in a cell process; return its result (never raises for a run failure).

    This is the function the Dask workers run: it writes the cell's description, hands it
    to ``cell_proc`` (default: an idle :class:`CellProcess` of this worker, started on
    first use, then kept) and collects the result file the cell writes. A crash, a
    timeout or a missing result becomes ``status: crashed`` with the reason and the last
    lines of the cell's log. ``cell_pid`` is the process that ran it.
    """
    out = Path(payload['run_dir'])
    out.mkdir(parents=True, exist_ok=True)
    desc = out / 'cell.json'
    desc.write_text(json.dumps(payload, indent=1))
    (out / RESULT_FILE).unlink(missing_ok=True)
    log = out / 'cell.log'
    log.write_text('')
    start = time.monotonic()
    pooled = cell_proc is None
    if cell_proc is None:
        with _IDLE_LOCK:
            cell_proc = _IDLE.pop() if _IDLE else CellProcess()
    try:
        rc, reason = cell_proc.run(desc, float(payload['timeout_s']))
        pid = cell_proc.pid if rc == 0 else None
    finally:
        if pooled:
            with _IDLE_LOCK:
                _IDLE.append(cell_proc)
    try:
        result = json.loads((out / RESULT_FILE).read_text())
    except (OSError, ValueError):
        tail = log.read_text(errors='replace').strip().splitlines()[-5:]
        died = f'killed by signal {-rc}' if rc is not None and rc < 0 else f'exit code {rc}'
        result = {'status': 'crashed',
                  'reason': reason or f'{died}, no result: ' + ' | '.join(tail)}
    result.update({'cell_id': payload['cell_id'], 'fault_class': payload['fault_class'],
                   'case': payload['case'], 'method': payload['method'],
                   'seed': payload['seed'], 'cell_wall_s': time.monotonic() - start,
                   'cell_pid': pid})
    return result


def _serve(reply_fd: int) -> int:
    """``python -m uvms_bringup.campaign serve FD``: run the cells named on stdin, in turn.

    Each cell's output (Python's and the libraries' own, file descriptors 1 and 2) goes
    to its ``cell.log``; one line on ``FD`` tells the worker it is done. Ends at the end
    of stdin, or when the worker that started it is gone.
    """
    parent = os.getppid()

    def orphaned() -> None:  # the worker died mid-cell: do not finish it for nobody
        while True:
            time.sleep(1.0)
            if os.getppid() != parent:
                os._exit(3)

    threading.Thread(target=orphaned, daemon=True).start()
    reply = os.fdopen(reply_fd, 'wb', buffering=0)
    quiet = os.open(os.devnull, os.O_WRONLY)
    for line in sys.stdin.buffer:
        desc = Path(line.decode().strip())
        payload = json.loads(desc.read_text())
        sys.stdout.flush()
        sys.stderr.flush()
        log = os.open(Path(payload['run_dir']) / 'cell.log',
                      os.O_WRONLY | os.O_CREAT | os.O_APPEND)
        os.dup2(log, 1)
        os.dup2(log, 2)
        os.close(log)
        print(f'cell process {os.getpid()}: {payload["cell_id"]}', flush=True)
        try:
            with _plans_from(Path(payload['plans_dir']) if payload.get('plans_dir') else None):
                _run_cell_here(payload)
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
            os.dup2(quiet, 1)
            os.dup2(quiet, 2)
        reply.write(b'done\n')
    return 0


def _run_cell_here(payload: dict[str, Any]) -> None:
    """Run the cell of ``payload`` in this process; write its ``result.json``."""
    run_dir = Path(payload['run_dir'])
    from uvms_bringup import params as params_mod
    from uvms_bringup.run import run_scenario

    doc = payload['scenario']
    actuators = params_mod.model_actuators_for(Path(payload['base_source']))
    result: dict[str, Any]
    try:
        scenario = scenario_from_dict(doc, payload['scenario_name'], payload['base_source'],
                                      actuators)
        summaries = run_scenario(scenario, [payload['method']], run_dir,
                                 payload['mode'] == 'in_process', show_progress=False)
        bag = summaries[0].run_dir / 'bag'
        result = {'status': 'ok', 'bag': str(bag), 'wall_time_s': summaries[0].wall_time_s,
                  'sim_time_s': summaries[0].sim_time_s,
                  'cell_key': payload.get('cell_key', '')}
        result.update(cell_metrics(bag, payload['recovery_band_m'], scenario.events,
                                   scenario.fault_detection_delay_s,
                                   scenario.control_period_s))
    except Exception as exc:  # noqa: BLE001 - every failure of a cell is its result
        result = {'status': 'crashed', 'reason': f'{type(exc).__name__}: {exc}'}
    tmp = run_dir / (RESULT_FILE + '.tmp')
    tmp.write_text(json.dumps(json_safe(result), indent=1))
    tmp.replace(run_dir / RESULT_FILE)


# --- metrics of one cell -------------------------------------------------------------------
# The streams a cell's numbers need: ground-truth end effector against the exact path,
# commands and applied efforts (limits, failed actuators), diagnostics (published counts
# for the loss check; every topic's stamps are read without decoding).
CELL_TOPICS = (names.GROUND_TRUTH_END_EFFECTOR_TOPIC, EXACT_TASK_PATH_TOPIC,
               names.ACTUATORS_COMMAND_TOPIC, names.ACTUATORS_APPLIED_TOPIC,
               names.DIAGNOSTICS_TOPIC)


def cell_metrics(bag: Path, band_m: float, events: Sequence[Any],
                 detection_delay_s: float | None, control_period_s: float) -> dict[str, Any]:
    """Read a cell's bag: tracking error, recovery, limits, commands to failed actuators.

    ``events`` are the run's :class:`uvms_bringup.scenario.Event` timeline and
    ``detection_delay_s`` the simulator's fault-report delay (``None``: never reported),
    ``control_period_s`` the allocator's period (s).
    """
    from uvms_bringup import report
    from uvms_bringup.rundata import load_run

    try:
        # Only what the cell's numbers read: decoding every stream costs 4x as much.
        run = load_run(bag, topics=CELL_TOPICS)
    except Exception as exc:  # noqa: BLE001 - an unreadable bag is a finding, not a crash
        return {'bag_readable': False, 'bag_error': f'{type(exc).__name__}: {exc}'}
    model = report.load_model()
    # The report's faults and recovery (report.fault_recoveries): one definition.
    err = report.ee_errors(run)
    faults = sorted(report.fault_events(run), key=lambda f: f['time_s'])
    t_fault = faults[0]['time_s'] if faults else None
    m = report.ee_error_metrics(err, t_fault)
    out: dict[str, Any] = {'bag_readable': True, 'bag_complete': bool(run.info.complete)}
    for key in ('ee_rms_error_m', 'ee_max_error_m', 'ee_after_fault_rms_error_m',
                'ee_after_fault_max_error_m', 'ee_rms_path_distance_m'):
        out[key] = m[key]
    out['lost_messages'] = report.loss_metrics(run)['lost_messages']
    out['first_fault_s'] = t_fault
    report.fault_recoveries(err, faults, band_m, report.RECOVERY_HOLD_S)
    # the first fault's recovery (None: not recovered, or no fault, or no error)
    out['recovery_time_s'] = faults[0].get('recovery_time_s') if faults else None
    # Hard limits: every command and every applied effort inside the model's limits.
    lo = dict(zip(model.actuator_names, model.actuator_min.tolist(), strict=True))
    hi = dict(zip(model.actuator_names, model.actuator_max.tolist(), strict=True))
    violations = 0
    for series in (run.command, run.applied):
        if series is None:
            continue
        for k, name in enumerate(series.names):
            col = series.effort[:, k]
            violations += int(np.count_nonzero(~((col >= lo[name]) & (col <= hi[name]))))
    out['limit_violations'] = violations
    out['failed_actuator_max_abs_command'] = failed_commands(
        run.command, reported_failures(events, detection_delay_s),
        control_period_s)
    return out


def reported_failures(events: Sequence[Any], detection_delay_s: float | None
                      ) -> dict[str, float]:
    """Sim time (s) at which the allocator learns of each failed actuator.

    The simulator's health monitor reports an ``inject_fault`` ``detection_delay_s`` later
    (never when ``None``); a ``report_fault`` event reports at once. A ``restore`` or
    ``clear_report`` ends nothing here: the campaign's cases do not restore.
    """
    reported: dict[str, float] = {}
    for e in sorted(events, key=lambda e: e.at):
        if e.kind == 'inject_fault' and detection_delay_s is not None:
            reported.setdefault(e.actuator, e.at + detection_delay_s)
        elif e.kind == 'report_fault':
            reported.setdefault(e.actuator, e.at)
    return reported


def failed_commands(cmd: Any, reported: Mapping[str, float], control_period_s: float
                    ) -> float | None:
    """Largest |command| to an actuator from the first control step after its report.

    The report lands between two control steps, so the first command computed with it is
    stamped at most one control period after it; every command from then on must be
    exactly 0. ``None`` when nothing was reported (or no command was recorded).
    """
    if cmd is None or not reported:
        return None
    worst = 0.0
    for name, t_rep in reported.items():
        if name not in cmd.names:
            continue
        sel = cmd.t >= t_rep + control_period_s * 1.0001
        if sel.any():
            worst = max(worst, float(np.max(np.abs(cmd.effort[sel, cmd.names.index(name)]))))
    return worst


# --- plans, computed once per campaign ------------------------------------------------------
PLANS_DIR = 'plans'


@functools.lru_cache(maxsize=8)
def _code_digest(packages: tuple[str, ...] = ('uvms_model', 'uvms_planner', 'uvms_msgs_py'),
                 configs: bool = False) -> str:
    """Hash of the installed code of ``packages``.

    Default: what a plan depends on (model, planner, message conversions); ``configs``:
    their installed config files too.
    """
    import hashlib
    import importlib.util

    from uvms_msgs_py import paths

    digest = hashlib.sha256()
    for package in packages:
        spec = importlib.util.find_spec(package)
        for folder in (spec.submodule_search_locations or []) if spec else []:
            for path in sorted(Path(folder).glob('*.py')):
                digest.update(path.name.encode())
                digest.update(path.read_bytes())
        if configs:
            try:
                config_dir = paths.package_config_dir(package)
            except paths.ConfigNotFoundError:
                continue
            for path in sorted(config_dir.rglob('*')):
                if path.is_file():
                    digest.update(str(path.relative_to(config_dir)).encode())
                    digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


class PlanStore:
    """The plans of a campaign, on disk (``OUT/plans/<code>/<key>.pickle``).

    A :class:`uvms_bringup.params.PlanCache`: the cells of a campaign differ in their
    noise seed, which the plan does not depend on, so each distinct set of planner
    parameters (a fault case and a method) is planned once by whichever worker needs it
    first and read back by the others (with a remote scheduler ``OUT`` is storage every
    worker shares). Keyed by :func:`uvms_bringup.params.plan_key` below a hash of the
    installed model, planner and conversion code, so a changed planner never reuses an
    old plan. Each ``get`` unpickles a fresh copy: no run sees another's objects.
    """

    def __init__(self, folder: Path) -> None:
        self.folder = Path(folder) / _code_digest()

    def get(self, key: str) -> tuple[Any, Any, Any] | None:
        import pickle

        try:
            data = (self.folder / f'{key}.pickle').read_bytes()
        except OSError:
            return None
        try:
            planned = pickle.loads(data)  # noqa: S301 - the campaign's own files
        except Exception:  # noqa: BLE001 - a torn or foreign file: plan again
            return None
        return planned if isinstance(planned, tuple) and len(planned) == 3 else None

    def put(self, key: str, planned: tuple[Any, Any, Any]) -> None:
        import pickle

        data = pickle.dumps(planned, protocol=pickle.HIGHEST_PROTOCOL)
        self.folder.mkdir(parents=True, exist_ok=True)
        tmp = self.folder / f'.{key}.{os.getpid()}.tmp'
        tmp.write_bytes(data)
        tmp.replace(self.folder / f'{key}.pickle')  # atomic: readers see all or nothing


@contextlib.contextmanager
def _plans_from(folder: Path | None) -> Iterator[None]:
    """Use the :class:`PlanStore` in ``folder`` for this process's plans while inside."""
    from uvms_bringup import params as params_mod

    if folder is None:
        yield
        return
    params_mod.use_plan_cache(PlanStore(folder))
    try:
        yield
    finally:
        params_mod.use_plan_cache(None)


# --- driver --------------------------------------------------------------------------------
def _payload(spec: CampaignSpec, out: Path, cell: Cell) -> dict[str, Any]:
    return {'cell_id': cell.cell_id, 'fault_class': cell.fault_class, 'case': cell.case,
            'method': cell.method, 'seed': cell.seed, 'scenario': cell.scenario,
            'scenario_name': spec.base_name, 'base_source': str(spec.source),
            'mode': cell.mode, 'run_dir': str(cell_dir(out, cell)),
            'plans_dir': str(out / PLANS_DIR),
            'recovery_band_m': spec.recovery_band_m, 'timeout_s': spec.cell_timeout_s,
            'cell_key': cell.key}


@dataclass
class CampaignResult:
    """What :func:`run_campaign` did."""

    out: Path
    results: list[dict[str, Any]]
    ran: int
    skipped: int

    @property
    def crashed(self) -> list[dict[str, Any]]:
        return [r for r in self.results if r.get('status') != 'ok']


def _client(jobs: int, scheduler: str | None) -> tuple[Any, Any]:
    from distributed import Client, LocalCluster

    if scheduler:
        return Client(scheduler, timeout='30s'), None
    import dask

    # processes, one thread each (each runs its cells in its own CellProcess); the
    # loopback only. A worker that dies fails the cell it ran at once (no retry on
    # another worker: a cell that kills workers would kill them all).
    with dask.config.set({'distributed.scheduler.allowed-failures': 0}):
        cluster = LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True,
                               host='127.0.0.1', dashboard_address=None, silence_logs=40)
    return Client(cluster), cluster


def run_campaign(spec: CampaignSpec, out: Path, *, jobs: int = 1, scheduler: str | None = None,
                 mode: str = 'in_process', limit: int | None = None,
                 progress: Callable[[int, int, dict[str, Any]], None] | None = None,
                 execute: Callable[[dict[str, Any]], dict[str, Any]] = execute_cell
                 ) -> CampaignResult:
    """Run every unfinished cell of ``spec`` on Dask; write the summary; return the results.

    Parameters
    ----------
    spec : the campaign.
    out : output folder (cells under ``out/cells/``, summary files in ``out``). With a
        remote ``scheduler`` it must be a folder every worker can write (shared storage).
    jobs : worker processes of the local cluster (ignored with ``scheduler``).
    scheduler : address of a running Dask scheduler (``tcp://host:8786``).
    mode : ``in_process`` (the twin) or ``graph`` (the ROS graph, one domain per run).
    limit : run at most this many (unfinished) cells (a smoke run of a large campaign).
    progress : called with ``(done, total, result)`` after each cell.
    execute : what a worker runs for one cell's payload (:func:`execute_cell`).

    Plans go through the :class:`PlanStore` in ``out/plans``: the base scenario's period
    search is done once per campaign folder (a resumed campaign does not repeat it) and
    each cell's plan once per fault case and method. Cells are submitted seed by seed,
    so the workers plan different cases at a time and the later seeds find their plans.
    """
    out.mkdir(parents=True, exist_ok=True)
    with _plans_from(out / PLANS_DIR):
        period, end = common_plan(spec) if spec.common_period else (None, _base_end(spec))
    cells = expand(spec, end, period, mode)
    (out / 'campaign.json').write_text(json.dumps({
        'campaign': spec.name, 'source': str(spec.source), 'scenario': spec.base_name,
        'period_s': period, 'run_end_s': end, 'cells': len(cells), 'mode': mode},
        indent=1))
    results: dict[str, dict[str, Any]] = {}
    todo = []
    for cell in cells:
        done = finished(out, cell)
        if done is not None:
            results[cell.cell_id] = done
        else:
            todo.append(cell)
    skipped = len(results)
    if limit is not None:
        todo = todo[:max(0, limit)]
    seed_rank = {seed: i for i, seed in enumerate(spec.seeds)}
    todo.sort(key=lambda c: seed_rank.get(c.seed, 0))  # stable: case order within a seed
    ran = 0
    if todo:
        from distributed import as_completed

        client, cluster = _client(jobs, scheduler)
        try:
            # At most one cell per worker thread is in flight: a worker that dies then
            # takes only the cell it ran with it (Dask blames every task it held).
            queue = iter(todo)
            futures: dict[Any, Cell] = {}
            flow = as_completed()

            def top_up() -> None:
                slots = max(1, sum(client.nthreads().values()))
                while len(futures) < slots:
                    c = next(queue, None)
                    if c is None:
                        return
                    fut = client.submit(execute, _payload(spec, out, c),
                                        key=f'cell-{c.cell_id}', pure=False)
                    futures[fut] = c
                    flow.add(fut)

            top_up()
            for fut in flow:
                cell = futures.pop(fut)
                try:
                    res = fut.result()
                except Exception as exc:  # noqa: BLE001 - a worker that died fails its cell
                    res = {'status': 'crashed', 'reason': f'worker: {type(exc).__name__}: {exc}',
                           'cell_id': cell.cell_id, 'fault_class': cell.fault_class,
                           'case': cell.case, 'method': cell.method, 'seed': cell.seed}
                path = cell_dir(out, cell) / RESULT_FILE
                path.parent.mkdir(parents=True, exist_ok=True)
                path.write_text(json.dumps(json_safe(res), indent=1))
                results[cell.cell_id] = res
                ran += 1
                if progress is not None:
                    progress(skipped + ran, skipped + len(todo), res)
                top_up()
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    ordered = [results[c.cell_id] for c in cells if c.cell_id in results]
    write_summary(out, spec, ordered, len(cells))
    return CampaignResult(out, ordered, ran, skipped)


def _base_end(spec: CampaignSpec) -> float:
    return common_plan(spec)[1]


# --- summary -------------------------------------------------------------------------------
SUMMARY_COLUMNS = ('cell_id', 'fault_class', 'case', 'method', 'seed', 'status',
                   'ee_rms_error_m', 'ee_after_fault_rms_error_m', 'ee_max_error_m',
                   'recovery_time_s', 'limit_violations', 'failed_actuator_max_abs_command',
                   'lost_messages', 'bag_readable', 'bag_complete', 'wall_time_s',
                   'sim_time_s', 'reason')


def aggregate(results: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per fault class and method: medians/maxima over cases and seeds."""
    rows = []
    keys = sorted({(r['fault_class'], r['method']) for r in results},
                  key=lambda k: (FAULT_CLASSES.index(k[0]) if k[0] in FAULT_CLASSES else 99,
                                 k[1]))
    for fc, method in keys:
        rs = [r for r in results if r['fault_class'] == fc and r['method'] == method]
        ok = [r for r in rs if r.get('status') == 'ok']

        def vals(key: str, rows_: list[dict[str, Any]] = ok) -> np.ndarray:
            return np.array([float(r[key]) for r in rows_ if r.get(key) is not None])

        err = vals('ee_after_fault_rms_error_m')
        rec = [r.get('recovery_time_s') for r in ok]
        rec_v = np.array([float(v) for v in rec if v is not None])
        failed_cmd = vals('failed_actuator_max_abs_command')
        rows.append({
            'fault_class': fc, 'method': method, 'cells': len(rs), 'crashed': len(rs) - len(ok),
            'after_fault_rms_error_median_m': float(np.median(err)) if err.size else None,
            'after_fault_rms_error_max_m': float(np.max(err)) if err.size else None,
            'recovery_median_s': float(np.median(rec_v)) if rec_v.size else None,
            'recovery_max_s': float(np.max(rec_v)) if rec_v.size else None,
            'not_recovered': sum(1 for v in rec if v is None),
            'limit_violations': int(vals('limit_violations').sum()),
            'failed_actuator_max_abs_command': (float(np.max(failed_cmd)) if failed_cmd.size
                                                else None),
            'unreadable_bags': sum(1 for r in ok if not r.get('bag_readable', False)),
            'lost_messages': int(vals('lost_messages').sum()),
        })
    return rows


def write_summary(out: Path, spec: CampaignSpec, results: Sequence[dict[str, Any]],
                  total: int) -> None:
    """Write ``summary.csv`` (one row per cell), ``summary.json`` and ``summary.md``."""
    with (out / 'summary.csv').open('w', newline='') as fh:
        w = csv.DictWriter(fh, fieldnames=SUMMARY_COLUMNS, extrasaction='ignore')
        w.writeheader()
        for r in results:
            w.writerow({k: json_safe(r.get(k)) for k in SUMMARY_COLUMNS})
    rows = aggregate(results)
    (out / 'summary.json').write_text(json.dumps(json_safe({
        'campaign': spec.name, 'scenario': spec.base_name, 'cells_total': total,
        'cells_done': len(results), 'recovery_band_m': spec.recovery_band_m,
        'by_class': rows, 'cells': list(results)}), indent=1))
    figure = _figure(out, rows, spec.recovery_band_m)
    (out / 'summary.md').write_text(summary_markdown(spec, rows, len(results), total, figure))


def _fmt(v: Any, unit: float = 1.0, digits: int = 3) -> str:
    if v is None:
        return '-'
    if isinstance(v, float):
        return f'{v * unit:.{digits}g}'
    return str(v)


def summary_markdown(spec: CampaignSpec, rows: Sequence[dict[str, Any]], done: int,
                     total: int, figure: str | None) -> str:
    """Return the markdown summary (a table per fault class and method, the figure)."""
    lines = [f'# Fault campaign `{spec.name}` on `{spec.base_name}`', '',
             f'{done} of {total} cells finished; methods {", ".join(spec.methods)}; seeds '
             f'{", ".join(map(str, spec.seeds))}. Error: end-effector RMS after the first '
             f'fault (time-indexed, ground truth); recovery: time until the error first '
             f'enters {spec.recovery_band_m * 100:g} cm and stays there 1 s (the report\'s '
             'definition, docs/report.md).', '',
             '| fault class | method | cells | crashed | RMS error after fault, median / max '
             '(cm) | recovery median / max (s) | not recovered | limit violations | '
             'max command to a failed actuator | unreadable bags | lost messages |',
             '|---|---|---|---|---|---|---|---|---|---|---|']
    for r in rows:
        lines.append(
            f"| {r['fault_class']} | {r['method']} | {r['cells']} | {r['crashed']} | "
            f"{_fmt(r['after_fault_rms_error_median_m'], 100)} / "
            f"{_fmt(r['after_fault_rms_error_max_m'], 100)} | "
            f"{_fmt(r['recovery_median_s'])} / {_fmt(r['recovery_max_s'])} | "
            f"{r['not_recovered']} | {r['limit_violations']} | "
            f"{_fmt(r['failed_actuator_max_abs_command'])} | {r['unreadable_bags']} | "
            f"{r['lost_messages']} |")
    if figure:
        lines += ['', f'![error and recovery per fault class]({figure})']
    return '\n'.join(lines) + '\n'


def _figure(out: Path, rows: Sequence[dict[str, Any]], band_m: float) -> str | None:
    if not rows:
        return None
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    classes = list(dict.fromkeys(r['fault_class'] for r in rows))
    methods = list(dict.fromkeys(r['method'] for r in rows))
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), constrained_layout=True)
    width = 0.8 / max(1, len(methods))
    x = np.arange(len(classes))
    for k, method in enumerate(methods):
        for ax, med, top, scale in ((axes[0], 'after_fault_rms_error_median_m',
                                     'after_fault_rms_error_max_m', 100.0),
                                    (axes[1], 'recovery_median_s', 'recovery_max_s', 1.0)):
            m = [next((r[med] for r in rows if r['fault_class'] == c and r['method'] == method),
                      None) for c in classes]
            t = [next((r[top] for r in rows if r['fault_class'] == c and r['method'] == method),
                      None) for c in classes]
            mv = np.array([np.nan if v is None else v * scale for v in m])
            tv = np.array([np.nan if v is None else v * scale for v in t])
            ax.bar(x + (k - (len(methods) - 1) / 2) * width, mv, width, label=method,
                   yerr=np.vstack([np.zeros_like(mv), np.nan_to_num(tv - mv)]), capsize=3)
    axes[0].set_ylabel('end-effector RMS error after fault (cm)')
    axes[0].axhline(band_m * 100.0, color='k', lw=0.8, ls='--')
    axes[1].set_ylabel(f'recovery to {band_m * 100:g} cm (s)')
    for ax in axes:
        ax.set_xticks(x, classes)
        ax.set_xlabel('fault class (bar: median, whisker: max over cases and seeds)')
        ax.grid(axis='y', alpha=0.3)
    axes[0].legend(fontsize=8)
    name = 'summary.png'
    fig.savefig(out / name, dpi=120)
    plt.close(fig)
    return name


# --- command line --------------------------------------------------------------------------
def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``uvms campaign``."""
    p.add_argument('spec', help='campaign file (config/campaigns/*.yaml) or installed name')
    p.add_argument('--out', default=None, help='output folder (default: runs/campaign/<name>)')
    p.add_argument('--jobs', type=int, default=os.cpu_count() or 1,
                   help='cells in parallel on this machine (a Dask LocalCluster of this many '
                        'worker processes; default: the CPU count)')
    p.add_argument('--scheduler', default=None,
                   help='address of a running Dask scheduler (tcp://host:8786) to run the '
                        'cells on instead of a local cluster')
    p.add_argument('--graph', action='store_true',
                   help='run each cell as a ROS graph (own ROS_DOMAIN_ID) instead of the '
                        'in-process twin')
    p.add_argument('--limit', type=int, default=None, help='run at most N unfinished cells')
    p.add_argument('--no-progress', action='store_true', help='no progress bar')


def resolve_campaign(value: str) -> Path:
    """Return the campaign file: a path, or the name of an installed one."""
    from uvms_bringup.run import resolve_installed

    return resolve_installed(value, 'campaigns', 'campaign', CampaignError)


def campaign_cli(args: argparse.Namespace) -> str | None:
    """``uvms campaign``: returns an error string or None."""
    if args.jobs < 1:
        return f'--jobs must be >= 1 (got {args.jobs})'
    try:
        spec = load_campaign(resolve_campaign(args.spec))
    except CampaignError as exc:
        return str(exc)
    out = Path(args.out) if args.out else Path('runs') / 'campaign' / spec.name
    show = not args.no_progress and sys.stderr.isatty()
    try:
        if show:
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                TextColumn,
                TimeElapsedColumn,
            )

            with Progress(TextColumn('[bold]campaign'), BarColumn(), MofNCompleteColumn(),
                          TextColumn('{task.description}'), TimeElapsedColumn()) as bar:
                task = bar.add_task('', total=None)

                def update(done: int, total: int, res: dict[str, Any]) -> None:
                    bar.update(task, completed=done, total=total,
                               description=f"{res.get('cell_id', '')} {res.get('status', '')}")

                result = run_campaign(spec, out, jobs=args.jobs, scheduler=args.scheduler,
                                      mode='graph' if args.graph else 'in_process',
                                      limit=args.limit, progress=update)
        else:
            def log(done: int, total: int, res: dict[str, Any]) -> None:
                print(f"[{done}/{total}] {res.get('cell_id')}: {res.get('status')}",
                      flush=True)

            result = run_campaign(spec, out, jobs=args.jobs, scheduler=args.scheduler,
                                  mode='graph' if args.graph else 'in_process',
                                  limit=args.limit, progress=log)
    except (CampaignError, ScenarioError, ValueError, OSError) as exc:
        return str(exc)
    print(f'campaign {spec.name}: {len(result.results)} cells done ({result.ran} run now, '
          f'{result.skipped} already finished), {len(result.crashed)} crashed; summary '
          f'{out / "summary.md"}')
    return None


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m uvms_bringup.campaign cell FILE`` (one cell) or ``serve FD`` (a worker's)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if len(argv) == 2 and argv[0] == 'cell':
        _run_cell_here(json.loads(Path(argv[1]).read_text()))
        return 0
    if len(argv) == 2 and argv[0] == 'serve' and argv[1].isdigit():
        return _serve(int(argv[1]))
    print('usage: python -m uvms_bringup.campaign cell CELL.json | serve FD '
          '(use `uvms campaign` to run a campaign)', file=sys.stderr)
    return 2


__all__ = ['CampaignError', 'CampaignSpec', 'Cell', 'CellProcess', 'FaultCase', 'PlanStore',
           'aggregate', 'cell_metrics',
           'expand', 'execute_cell', 'load_campaign', 'run_campaign',
           'write_summary']

if __name__ == '__main__':
    sys.exit(main())
