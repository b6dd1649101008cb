"""The one declaration of every ``recorder_node`` parameter, and its config (no ROS imports).

:data:`PARAMETERS` (:class:`~uvms_msgs_py.parameter_spec.ParameterSpec` rows) is the single
source of the node's ``declare_parameter`` calls (``recorder_node.RecorderNode``), of the
single-field checks of :class:`RecorderConfig` (``SpecReader``) and of the parameter table
of ``docs/report.md`` (``test_recorder_parameters.py`` checks the page holds exactly
:func:`docs_table`). ``python -m uvms_bringup.recorder_parameters`` prints that table.
"""

from __future__ import annotations

from dataclasses import dataclass
import datetime
import os
from typing import Any

from uvms_msgs_py import names, parameter_spec
from uvms_msgs_py.parameter_spec import (
    BOOL,
    DOUBLE,
    INTEGER,
    ParameterSpec,
    Range,
    SpecReader,
    STRING,
    STRING_ARRAY,
)

NODE_KEY = names.RECORDER_NODE
CONTRACT_TYPES: dict[str, str] = {t.name: t.type for t in names.TOPICS}
#: custom_data of the bag: any YAML scalar a user writes (``seed: 42``) is kept as text.
METADATA = 'string | any'
METADATA_KEYS = ('scenario', 'method', 'seed', 'git_revision', 'events')
_S = ParameterSpec

PARAMETERS: tuple[ParameterSpec, ...] = (
    _S('autostart', True, BOOL, '', None,
       'configure and activate at start (a managed node: false waits for the lifecycle '
       'transitions)'),
    _S('output_dir', '', STRING, '', None,
       'bag directory to create at configure (must not exist); empty: '
       'runs/record_<UTC time> in the working directory'),
    _S('topics', [''], STRING_ARRAY, '', None,
       'contract topics to record; [""]: all of uvms_msgs_py.names.TOPICS'),
    _S('flush_period_s', 1.0, DOUBLE, 's', Range(0.01, 60.0),
       'wall-clock period of closing and flushing an MCAP chunk: the most a SIGKILL can lose'),
    _S('history_depth', 10000, INTEGER, 'messages', Range(1, 1_000_000),
       'reader history depth of every subscription: deep, so the middleware keeps samples '
       'while a callback runs late'),
    _S('control_period_s', 0.0, DOUBLE, 's', Range(0.0, 10.0),
       'control period of the grid-continuity check; 0: inferred from the stamps (median '
       'positive step)'),
    _S('clock_reliable', False, BOOL, '', None,
       'subscribe to /clock reliable: every tick of a reliable /clock publisher (uvms '
       'sim_node; uvms run sets it); false: best effort, which matches any /clock '
       'publisher (ROS convention) and counts its losses'),
    _S('metadata.scenario', '', METADATA, '', None, 'scenario name (bag custom_data)'),
    _S('metadata.method', '', METADATA, '', None,
       'planner method (udmp_partial, udmp_total, cmp)'),
    _S('metadata.seed', '', METADATA, '', None, 'noise seed of the run'),
    _S('metadata.git_revision', '', METADATA, '', None,
       'git revision of the project; empty: git describe of the working directory'),
    _S('metadata.events', '', METADATA, '', None,
       'scenario timeline as JSON, e.g. [{"at": 6.0, "inject_fault": "thruster_1"}]'),
)
SPECS: dict[str, ParameterSpec] = {p.name: p for p in PARAMETERS}
_NOT_CHECKED = ('use_sim_time',)  # declared by rclpy itself


def docs_table() -> str:
    """Return the markdown table of :data:`PARAMETERS` (``docs/report.md``)."""
    return parameter_spec.docs_table(PARAMETERS)


class RecorderConfigError(ValueError):
    """Invalid recorder configuration (the message names the field)."""


@dataclass(frozen=True)
class RecorderConfig:
    """Validated parameters of the recorder (see ``config/recorder.yaml``)."""

    output_dir: str
    topics: tuple[str, ...]
    metadata: dict[str, str]
    flush_period_s: float  # s, wall clock
    history_depth: int  # messages
    control_period_s: float  # s; 0: inferred
    clock_reliable: bool = False
    autostart: bool = True

    @classmethod
    def from_parameters(cls, params: dict[str, Any]) -> RecorderConfig:
        """Build from the node's parameter values; ``RecorderConfigError`` names a bad field.

        ``params`` is flat (``metadata.seed``) as the node reads it; a nested ``metadata``
        mapping is taken too. Keys the table does not declare are refused.
        """
        flat = dict(params)
        for key, value in dict(flat.pop('metadata', None) or {}).items():
            flat.setdefault(f'metadata.{key}', value)
        r = SpecReader(flat, SPECS, NODE_KEY, RecorderConfigError)
        unknown = sorted(set(flat) - set(SPECS) - set(_NOT_CHECKED))
        if unknown:
            raise r.fail(unknown[0], f'unknown parameter (known: {", ".join(SPECS)})')
        out = r.get('output_dir')
        if not isinstance(out, str):
            raise r.fail('output_dir', f'must be a path (got {out!r})')
        out = out.strip() or os.path.join('runs', 'record_' + datetime.datetime.now(
            datetime.UTC).strftime('%Y%m%d_%H%M%S'))
        if os.path.exists(out):
            raise r.fail('output_dir', f'{out} exists already (a bag is never overwritten)')
        topics = _topics(r)
        meta = {key: str(r.get(f'metadata.{key}')) for key in METADATA_KEYS}
        return cls(out, topics, {k: v for k, v in meta.items() if v != ''},
                   r.number('flush_period_s'), r.integer('history_depth'),
                   r.number('control_period_s'), r.flag('clock_reliable'),
                   r.flag('autostart'))


def _topics(r: SpecReader) -> tuple[str, ...]:
    """Return the topics to record (``['']`` or none: every contract topic)."""
    raw = r.get('topics')
    if isinstance(raw, str) or not isinstance(raw, list | tuple) \
            or not all(isinstance(t, str) for t in raw):
        raise r.fail('topics', f'must be a list of topic names (got {raw!r})')
    topics = tuple(t for t in raw if t) or tuple(CONTRACT_TYPES)
    unknown = [t for t in topics if t not in CONTRACT_TYPES]
    if unknown:
        raise r.fail('topics', f'{unknown} are not contract topics (uvms_msgs_py.names.TOPICS)')
    if len(set(topics)) != len(topics):
        raise r.fail('topics', f'duplicates in {list(topics)}')
    return topics


if __name__ == '__main__':
    print(docs_table(), end='')
