"""Scenarios: one YAML file describes a run (path, methods, timing, noise, faults, events).

The schema is documented in ``docs/scenarios.md``. :func:`load_scenario` validates a file
and raises :class:`ScenarioError` naming the offending field (``scenario.events[2].at``)
before any node starts. :func:`node_parameters` turns a scenario and one planner method
into the ``ros__parameters`` of every node (what the harness writes into params files and
what the in-process run builds its cores from), so both runs see the same configuration.
"""

from __future__ import annotations

from collections.abc import Mapping
import copy
from dataclasses import dataclass, field
import math
from pathlib import Path
import reprlib
from typing import Any

from uvms_msgs_py import names

METHODS: tuple[str, ...] = ('udmp_partial', 'udmp_total', 'cmp')
ALLOCATIONS: tuple[str, ...] = ('fault_saturation', 'baseline')
TIMINGS: tuple[str, ...] = ('lockstep', 'realtime')
TIME_SCALINGS: tuple[str, ...] = ('none', 'auto', 'auto_common')
FORESIGHTS: tuple[str, ...] = ('scheduled', 'none')
RESPONSES: tuple[str, ...] = ('replan', 'none')
EVENT_KINDS: tuple[str, ...] = (
    'inject_fault',  # the plant's actuator fails (simulator service)
    'restore',  # the plant's actuator recovers (simulator service)
    'report_fault',  # the allocator is told the actuator failed (allocator service)
    'clear_report',  # the allocator is told it recovered (allocator service)
    'efficiency',  # {actuator, value}: partial fault of the plant (simulator parameter)
    'report_efficiency',  # {actuator, value}: partial fault told to the allocator
)
NODE_SECTIONS: tuple[str, ...] = ('planner', 'allocator', 'sim', 'recorder')
_TOP_KEYS = frozenset({
    'description', 'model', 'methods', 'path', 'time_scaling', 'allocation',
    'duration_periods', 'timing', 'noise', 'model_error', 'rates',
    'fault_detection_delay_s', 'events', 'initial_joints', 'fault_foresight',
    'fault_response', 'extra_time_s', *NODE_SECTIONS,
})


#: Longest message a scenario error may carry (a value echoed in it is shortened first).
MAX_MESSAGE_CHARS = 400
_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxlist, _REPR.maxdict = 3, 8, 8
_REPR.maxstring = _REPR.maxother = 60


class ScenarioError(ValueError):
    """A scenario file is invalid; the message names the field (one line, bounded)."""

    def __init__(self, message: str) -> None:
        message = ' '.join(str(message).split())  # one line
        if len(message) > MAX_MESSAGE_CHARS:
            message = message[:MAX_MESSAGE_CHARS - 5] + ' ...'
        super().__init__(message)


@dataclass(frozen=True)
class Event:
    """One timeline event at sim time ``at`` (s)."""

    at: float
    kind: str
    actuator: str
    value: float = 0.0  # efficiency for 'efficiency' / 'report_efficiency' (0..1)

    def to_dict(self) -> dict[str, Any]:
        """Return the event in the scenario file's form (``{at, <kind>: ...}``)."""
        if self.kind in ('efficiency', 'report_efficiency'):
            return {'at': self.at, self.kind: {self.actuator: self.value}}
        return {'at': self.at, self.kind: self.actuator}

    def describe(self) -> str:
        """Return a one-line description, e.g. ``t=6.000 s inject_fault thruster_1``."""
        extra = f' {self.value:g}' if self.kind in ('efficiency', 'report_efficiency') else ''
        return f't={self.at:.3f} s {self.kind} {self.actuator}{extra}'


@dataclass(frozen=True)
class Scenario:
    """A validated scenario (see ``docs/scenarios.md`` for every field)."""

    name: str
    source: str
    description: str
    model: str
    methods: tuple[str, ...]
    path: dict[str, Any]
    time_scaling: str
    allocation: str
    duration_periods: float
    timing: str
    noise_enabled: bool
    noise_seed: int
    model_error_scale: float
    model_error_seed: int
    control_rate_hz: float
    plant_rate_hz: float
    fault_detection_delay_s: float | None  # None: the simulator never reports
    events: tuple[Event, ...]
    initial_joints: tuple[float, ...] | None
    overrides: dict[str, dict[str, Any]] = field(default_factory=dict)
    fault_foresight: str = 'scheduled'  # the planner is given the schedule, or nothing
    fault_response: tuple[str, ...] = ('none',)  # planner_node's answer to faults, per run
    extra_time_s: float = 0.0  # the run goes on this long after the first plan's end

    @property
    def control_period_s(self) -> float:
        """Control period (s)."""
        return 1.0 / self.control_rate_hz

    def event_times(self) -> tuple[float, ...]:
        """Distinct event times, sorted (s)."""
        return tuple(sorted({e.at for e in self.events}))

    def to_metadata(self) -> dict[str, Any]:
        """Return the scenario as plain data for a bag's metadata."""
        return {
            'scenario': self.name,
            'scenario_source': self.source,
            'events': [e.describe() for e in self.events],
            'timing': self.timing,
            'allocation': self.allocation,
            'noise_seed': self.noise_seed if self.noise_enabled else 'off',
            'model_error_scale': self.model_error_scale,
        }


def show(value: Any) -> str:
    """Return a short ``repr`` of a value for a message (nested data shortened)."""
    return _REPR.repr(value)


def read_yaml(path: str | Path) -> Any:
    """Read a YAML file; every problem is one :class:`ScenarioError` line naming the file.

    See :func:`uvms_model.config.read_yaml` (missing, binary, syntax errors with
    ``FILE:LINE:COLUMN``, duplicate keys, alias bombs).
    """
    from uvms_model.config import read_yaml as read

    return read(path, ScenarioError)


def _fail(where: str, what: str) -> ScenarioError:
    return ScenarioError(f'{where}: {what}')


def _number(data: Mapping[str, Any], key: str, where: str, default: float | None = None,
            low: float | None = None, high: float | None = None,
            low_open: bool = False) -> float:
    if key not in data:
        if default is None:
            raise _fail(f'{where}.{key}', 'is required')
        return default
    value = data[key]
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise _fail(f'{where}.{key}', f'must be a number, got {show(value)}')
    value = float(value)
    if not math.isfinite(value):
        raise _fail(f'{where}.{key}', f'must be finite, got {value}')
    if low is not None and (value < low or (low_open and value == low)):
        raise _fail(f'{where}.{key}', f'must be {">" if low_open else ">="} {low}, got {value}')
    if high is not None and value > high:
        raise _fail(f'{where}.{key}', f'must be <= {high}, got {value}')
    return value


def _int(data: Mapping[str, Any], key: str, where: str, default: int) -> int:
    value = data.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise _fail(f'{where}.{key}', f'must be a non-negative integer, got {show(value)}')
    return value


def _flag(data: Mapping[str, Any], key: str, where: str, default: bool) -> bool:
    value = data.get(key, default)
    if not isinstance(value, bool):
        raise _fail(f'{where}.{key}', f'must be true or false, got {show(value)}')
    return value


def _choice(data: Mapping[str, Any], key: str, where: str, choices: tuple[str, ...],
            default: str) -> str:
    value = data.get(key, default)
    if value not in choices:
        raise _fail(f'{where}.{key}', f'must be one of {", ".join(choices)}, got '
                    f'{show(value)}')
    return str(value)


def _mapping(data: Mapping[str, Any], key: str, where: str) -> dict[str, Any]:
    value = data.get(key, {})
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise _fail(f'{where}.{key}', f'must be a mapping, got {type(value).__name__}')
    return dict(value)


def _events(raw: Any, actuators: tuple[str, ...] | None, grid_s: float) -> tuple[Event, ...]:
    where = 'scenario.events'
    if raw is None:
        return ()
    if not isinstance(raw, list):
        raise _fail(where, f'must be a list of events, got {type(raw).__name__}')
    events = []
    for i, item in enumerate(raw):
        here = f'{where}[{i}]'
        if not isinstance(item, Mapping):
            raise _fail(here, f'must be a mapping like {{at: 6.0, inject_fault: thruster_1}}, '
                        f'got {show(item)}')
        at = _number(item, 'at', here, low=0.0)
        k = at / grid_s
        if abs(k - round(k)) > 1e-6:
            raise _fail(f'{here}.at', f'{at} s is not on the control grid ({grid_s:g} s)')
        kinds = [k for k in item if k != 'at']
        if len(kinds) != 1 or kinds[0] not in EVENT_KINDS:
            raise _fail(here, f'needs `at` and exactly one of {", ".join(EVENT_KINDS)}, '
                        f'got keys {show(sorted(map(str, item)))}')
        kind = kinds[0]
        body = item[kind]
        value = 0.0
        if kind in ('efficiency', 'report_efficiency'):
            if not isinstance(body, Mapping) or set(body) != {'actuator', 'value'}:
                raise _fail(f'{here}.{kind}', 'must be {actuator: <name>, value: <0..1>}')
            actuator = body['actuator']
            value = _number(body, 'value', f'{here}.{kind}', low=0.0, high=1.0)
        else:
            actuator = body
        if not isinstance(actuator, str) or (actuators is not None and actuator not in actuators):
            known = ', '.join(actuators) if actuators else 'an actuator name'
            raise _fail(f'{here}.{kind}', f'unknown actuator {show(actuator)} (known: {known})')
        events.append(Event(at, kind, actuator, value))
    return tuple(sorted(events, key=lambda e: e.at))


def _scenario_mapping(data: Any) -> Mapping[str, Any]:
    """Return the mapping under the file's one top-level key ``scenario`` (keys known)."""
    if not isinstance(data, Mapping) or set(data) != {'scenario'}:
        got = show(sorted(map(str, data))) if isinstance(data, Mapping) else \
            type(data).__name__
        raise _fail('scenario', f'the file must hold one top-level key `scenario`, got {got}')
    s = data['scenario']
    where = 'scenario'
    if not isinstance(s, Mapping):
        raise _fail(where, 'must be a mapping')
    unknown = sorted(map(str, set(s) - _TOP_KEYS))
    if unknown:
        known = ', '.join(sorted(_TOP_KEYS))
        raise _fail(f'{where}.{unknown[0]}', f'unknown field (known: {known})')
    return s


def _methods(s: Mapping[str, Any], where: str) -> list[str]:
    """``scenario.methods``: one method or a non-empty list of them."""
    methods_raw = s.get('methods', list(METHODS))
    if isinstance(methods_raw, str):
        methods_raw = [methods_raw]
    if not isinstance(methods_raw, list) or not methods_raw or any(
            m not in METHODS for m in methods_raw):
        raise _fail(f'{where}.methods', f'must be a non-empty list of {", ".join(METHODS)}, '
                    f'got {show(methods_raw)}')
    return list(methods_raw)


def _path(s: Mapping[str, Any], where: str) -> dict[str, Any]:
    """``scenario.path``: a preset or waypoints, with a period and harmonics."""
    path = _mapping(s, 'path', where)
    if not path:
        raise _fail(f'{where}.path', 'is required (preset or waypoints, period_s, harmonics)')
    if 'preset' not in path and 'waypoints' not in path:
        raise _fail(f'{where}.path', 'needs `preset` or `waypoints`')
    period = _number(path, 'period_s', f'{where}.path', low=0.0, low_open=True)
    _int(path, 'harmonics', f'{where}.path', 30)
    if 'size_m' in path:
        _number(path, 'size_m', f'{where}.path', low=0.0, low_open=True)
    del period
    return path


def _rates(rates: Mapping[str, Any], where: str) -> tuple[float, float]:
    """``scenario.rates``: the control and plant rates (Hz), a whole ratio."""
    control_hz = _number(rates, 'control_hz', f'{where}.rates', 100.0, low=10.0, high=2000.0)
    plant_hz = _number(rates, 'plant_hz', f'{where}.rates', 1000.0, low=10.0, high=20000.0)
    ratio = plant_hz / control_hz
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        raise _fail(f'{where}.rates', f'plant_hz / control_hz must be a whole number >= 1, '
                    f'got {plant_hz} / {control_hz}')
    return control_hz, plant_hz


def _detection_delay(s: Mapping[str, Any], where: str) -> float | None:
    """``scenario.fault_detection_delay_s``: seconds, or ``off`` (never reported)."""
    delay_raw = s.get('fault_detection_delay_s', 0.0)
    delay: float | None
    if delay_raw == 'off':
        delay = None
    else:
        delay = _number(s, 'fault_detection_delay_s', where, 0.0, low=0.0)
    return delay


def _initial_joints(joints: Any, where: str) -> tuple[float, ...] | None:
    """``scenario.initial_joints``: finite joint angles (rad), or none."""
    if joints is not None:
        if not isinstance(joints, list) or not joints:
            raise _fail(f'{where}.initial_joints', f'must be a list of joint angles (rad), '
                        f'got {show(joints)}')
        for i, v in enumerate(joints):
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise _fail(f'{where}.initial_joints[{i}]', f'must be a finite angle (rad), '
                            f'got {show(v)}')
        return tuple(float(v) for v in joints)
    return None


def _responses(response_raw: Any, where: str) -> list[str]:
    """``scenario.fault_response``: one response or a list of distinct ones."""
    if isinstance(response_raw, str):
        response_raw = [response_raw]
    if not isinstance(response_raw, list) or not response_raw or any(
            r not in RESPONSES for r in response_raw) or len(set(response_raw)) != len(
            response_raw):
        raise _fail(f'{where}.fault_response', f'must be one of {", ".join(RESPONSES)} or a '
                    f'list of distinct ones, got {show(response_raw)}')
    return list(response_raw)


def scenario_from_dict(data: Any, name: str, source: str = '<dict>',
                       actuators: tuple[str, ...] | None = None) -> Scenario:
    """Validate the content of a scenario file (the mapping under ``scenario:``).

    Parameters
    ----------
    data : mapping
        The file's YAML content, with a top-level ``scenario:`` key.
    name : str
        Scenario name (the file's stem).
    source : str
        Where it came from (for messages and metadata).
    actuators : tuple of str, optional
        Known actuator names (from the model); events naming others are refused.
    """
    s = _scenario_mapping(data)
    where = 'scenario'
    methods_raw = _methods(s, where)
    path = _path(s, where)
    noise = _mapping(s, 'noise', where)
    model_error = _mapping(s, 'model_error', where)
    control_hz, plant_hz = _rates(_mapping(s, 'rates', where), where)
    delay = _detection_delay(s, where)
    events = _events(s.get('events'), actuators, 1.0 / control_hz)
    joints = _initial_joints(s.get('initial_joints'), where)
    overrides = {sec: _mapping(s, sec, where) for sec in NODE_SECTIONS}
    model = s.get('model', 'uvms.yaml')
    if not isinstance(model, str) or not model:
        raise _fail(f'{where}.model', 'must be a model file name or path')
    response_raw = _responses(s.get('fault_response', 'none'), where)
    description = s.get('description', '')
    if not isinstance(description, str):
        raise _fail(f'{where}.description', 'must be a string')
    return Scenario(
        name=name,
        source=source,
        description=description.strip(),
        model=model,
        methods=tuple(methods_raw),
        path=path,
        time_scaling=_choice(s, 'time_scaling', where, TIME_SCALINGS, 'none'),
        allocation=_choice(s, 'allocation', where, ALLOCATIONS, 'fault_saturation'),
        duration_periods=_number(s, 'duration_periods', where, 1.0, low=0.0, low_open=True),
        timing=_choice(s, 'timing', where, TIMINGS, 'lockstep'),
        noise_enabled=_flag(noise, 'enabled', f'{where}.noise', True),
        noise_seed=_int(noise, 'seed', f'{where}.noise', 1),
        model_error_scale=_number(model_error, 'scale', f'{where}.model_error', 0.0,
                                  low=0.0, high=0.5),
        model_error_seed=_int(model_error, 'seed', f'{where}.model_error', 7),
        control_rate_hz=control_hz,
        plant_rate_hz=plant_hz,
        fault_detection_delay_s=delay,
        events=events,
        initial_joints=joints,
        overrides=overrides,
        fault_foresight=_choice(s, 'fault_foresight', where, FORESIGHTS, 'scheduled'),
        fault_response=tuple(response_raw),
        extra_time_s=_number(s, 'extra_time_s', where, 0.0, low=0.0),
    )


def load_scenario(path: str | Path, actuators: tuple[str, ...] | None = None) -> Scenario:
    """Read and validate a scenario file (raises :class:`ScenarioError` naming the field)."""
    p = Path(path)
    data = read_yaml(p)
    try:
        return scenario_from_dict(data, p.stem, str(p), actuators)
    except ScenarioError as exc:
        raise ScenarioError(f'{p}: {exc}') from None


def deep_merge(base: dict[str, Any], extra: Mapping[str, Any]) -> dict[str, Any]:
    """Return ``base`` updated recursively with ``extra`` (neither is modified)."""
    out = copy.deepcopy(base)
    for key, value in extra.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), dict):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def default_actuators() -> tuple[str, ...]:
    """Return the paper's actuator names (used when no model is at hand)."""
    return names.actuator_names(names.PAPER_NUM_JOINTS)
