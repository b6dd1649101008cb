"""One declaration per node parameter: the types every package's parameter table uses.

A node's table is a tuple of :class:`ParameterSpec` (name, default, type, unit, range or
choices, description, read-only). From that table alone come the node's
``declare_parameter`` calls (:mod:`uvms_msgs_py.ros_parameters`), the single-field checks
of its config class (:class:`SpecReader`) and its docs table (:func:`docs_table`). No ROS
import here: the cores validate with it.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
import math
from typing import Any, NamedTuple

# The parameter types (the ROS type; ``|`` marks a dynamically typed parameter).
STRING, DOUBLE, INTEGER, BOOL = 'string', 'double', 'integer', 'bool'
DOUBLE_ARRAY, STRING_ARRAY = 'double[]', 'string[]'
DOUBLE_OR_ARRAY = 'double | double[]'  # one value for all, or one per actuator
DOUBLE_OR_OFF = "double | 'off'"


class Range(NamedTuple):
    """Closed numeric range ``[lo, hi]``; ``lo_open``: ``lo`` itself is refused."""

    lo: float
    hi: float
    lo_open: bool = False

    def text(self) -> str:
        """Return the range as the docs write it (``(0, 1e+06]``)."""
        def num(v: float) -> str:
            return str(v) if isinstance(v, int) else f'{v:g}'
        return f'{"(" if self.lo_open else "["}{num(self.lo)}, {num(self.hi)}]'


class ParameterSpec(NamedTuple):
    """One node parameter: the single source of its declaration, validation and docs row.

    A tuple (``spec[0]`` is the name, ``spec[1]`` the default).
    """

    name: str
    default: Any
    type: str
    unit: str
    range: Range | None
    description: str
    read_only: bool = True
    choices: tuple[str, ...] = ()

    @property
    def dynamic(self) -> bool:
        """Whether ROS must allow more than one type (``double | double[]``)."""
        return '|' in self.type

    def ros_description(self) -> str:
        """Return the descriptor's text: the description, the unit and the choices."""
        unit = f' ({self.unit})' if self.unit and self.unit != '-' else ''
        choices = f': {" | ".join(self.choices)}' if self.choices else ''
        return self.description + unit + choices



def defaults(table: Iterable[ParameterSpec]) -> dict[str, Any]:
    """Return ``{name: default}`` of every parameter of ``table`` (lists copied)."""
    return {p.name: list(p.default) if isinstance(p.default, list) else p.default
            for p in table}


def _format_value(value: Any) -> str:
    """Return a default as the docs table writes it."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, str):
        return f'`{value}`'
    if isinstance(value, list):
        if not value:
            return 'none'
        if len(value) > 4 and all(v == value[0] for v in value):
            return f'{len(value)} x {_format_value(value[0])}'
        if len(value) > 9:
            return f'{_format_value(value[0])} ... {_format_value(value[-1])} ({len(value)})'
        return '[' + ', '.join(_format_value(v) for v in value) + ']'
    if isinstance(value, float):
        return f'{value:.6g}'
    return str(value)


def _allowed(spec: ParameterSpec) -> str:
    if spec.choices:
        return ' \\| '.join(f'`{c}`' for c in spec.choices)
    return spec.range.text() if spec.range is not None else ''


def docs_table(table: Iterable[ParameterSpec]) -> str:
    """Return the markdown table of every parameter of ``table`` (a docs page's table)."""
    rows = ['| key | default | type | unit | range | meaning |',
            '|---|---|---|---|---|---|']
    for p in table:
        meaning = p.description + ('' if p.read_only else ' (**not** read-only)')
        rows.append(f'| `{p.name}` | {_format_value(p.default)} | {p.type.replace("|", "/")} '
                    f'| {p.unit} | {_allowed(p)} | {meaning} |')
    return '\n'.join(rows) + '\n'



class SpecReader:
    """Reads a config's flat parameters against its table: defaults, types, ranges, choices.

    ``fail`` errors are ``error(f'{prefix}.{key}: {why}')``, so the message names the field
    as the user wrote it; a config class subclasses this for its cross-field groups.
    ``used`` collects the keys read (the caller refuses the others).
    """

    def __init__(self, flat: dict[str, Any], specs: Mapping[str, ParameterSpec], prefix: str,
                 error: type[Exception]) -> None:
        self.flat = flat
        self.specs = specs
        self.prefix = prefix
        self.error = error
        self.used: set[str] = set()

    def fail(self, key: str, why: str) -> Exception:
        """Return the config's error naming ``prefix.key``."""
        return self.error(f'{self.prefix}.{key}: {why}')

    def spec(self, key: str) -> ParameterSpec:
        """Return the declaration of ``key``."""
        return self.specs[key]

    def get(self, key: str, default: Any = None) -> Any:
        self.used.add(key)
        if key in self.flat:
            return self.flat[key]
        return self.spec(key).default if default is None else default

    def _bounds(self, key: str, hi: float | None) -> tuple[float | None, float | None, bool]:
        rng = self.spec(key).range
        if rng is None:
            return None, hi, False
        return rng.lo, rng.hi if hi is None else min(hi, rng.hi), rng.lo_open

    def _check(self, key: str, val: float, hi: float | None, entries: bool = False) -> None:
        lo, top, lo_open = self._bounds(key, hi)
        what = 'entries must be' if entries else 'must be'
        if lo is not None and (val < lo or (lo_open and val == lo)):
            raise self.fail(key, f'{what} {">" if lo_open else ">="} {lo} (got {val})')
        if top is not None and val > top:
            raise self.fail(key, f'{what} <= {top} (got {val})')

    def number(self, key: str, hi: float | None = None) -> float:
        """Return a finite double in the declared range (``hi``: a tighter cross-field bound)."""
        raw = self.get(key)
        if isinstance(raw, bool) or not isinstance(raw, int | float):
            raise self.fail(key, f'must be a number (got {raw!r})')
        val = float(raw)
        if not math.isfinite(val):
            raise self.fail(key, f'must be finite (got {val})')
        self._check(key, val, hi)
        return val

    def integer(self, key: str) -> int:
        raw = self.get(key)
        rng = self.spec(key).range
        lo, hi = (int(rng.lo), int(rng.hi)) if rng is not None else (0, None)
        if isinstance(raw, bool) or not isinstance(raw, int) or raw < lo \
                or (hi is not None and raw > hi):
            raise self.fail(key, f'must be an integer in [{lo}, {hi}] (got {raw!r})')
        return int(raw)

    def flag(self, key: str) -> bool:
        raw = self.get(key)
        if not isinstance(raw, bool):
            raise self.fail(key, f'must be true or false (got {raw!r})')
        return raw

    def choice(self, key: str) -> str:
        raw = self.get(key)
        options = self.spec(key).choices
        if raw not in options:
            raise self.fail(key, f'must be one of {", ".join(options)} (got {raw!r})')
        return str(raw)

    def array(self, key: str, size: int | None, default: Sequence[float] | None = None,
              broadcast: bool = False) -> tuple[float, ...]:
        """Return finite doubles in the declared range; ``size`` entries (one broadcasts)."""
        raw = self.get(key, default)
        if broadcast and isinstance(raw, int | float) and not isinstance(raw, bool):
            raw = [raw] * (size or 1)
        if isinstance(raw, str | bytes) or not isinstance(raw, Sequence):
            raise self.fail(key, f'must be an array of numbers (got {raw!r})')
        vals = []
        for v in raw:
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise self.fail(key, f'entries must be finite numbers (got {list(raw)!r})')
            vals.append(float(v))
        if broadcast and size is not None and len(vals) == 1:
            vals = vals * size
        if size is not None and len(vals) != size:
            raise self.fail(key, f'needs {size} entries (got {len(vals)})')
        for v in vals:
            self._check(key, v, None, entries=True)
        return tuple(vals)
