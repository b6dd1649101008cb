#!/usr/bin/env python3
"""Run every ``benchmarks/bench_*.py`` and write the merged table to ``RESULTS.md``.

Protocol (see ``benchmarks/README.md``): each module defines ``run() -> list[dict]``;
each dict has ``name`` (str), ``value`` (number), ``unit`` (str) and optionally
``note`` (str). A module that fails is reported in the table and the run goes on:
benchmarks never gate CI, and this script exits 0 unless its own arguments are wrong.
"""

from __future__ import annotations

import argparse
from datetime import datetime, UTC
import importlib.util
import os
from pathlib import Path
import platform
import subprocess
import sys
import time
import traceback
from typing import Any

HERE = Path(__file__).resolve().parent


def _machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                cpu = line.split(':', 1)[1].strip()
                break
    except OSError:
        pass
    return f'{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}'


def _commit() -> str:
    try:
        out = subprocess.run(['git', 'rev-parse', '--short', 'HEAD'], cwd=HERE,
                             capture_output=True, text=True, timeout=10)
        dirty = subprocess.run(['git', 'status', '--porcelain'], cwd=HERE,
                               capture_output=True, text=True, timeout=10).stdout.strip()
        return out.stdout.strip() + (' (with uncommitted changes)' if dirty else '')
    except (OSError, subprocess.SubprocessError):
        return 'unknown'


def _load(path: Path) -> Any:
    spec = importlib.util.spec_from_file_location(f'uvms_bench_{path.stem}', path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f'{value:.4g}'
    return str(value)


def _check(entry: Any) -> dict[str, Any]:
    if not isinstance(entry, dict) or not {'name', 'value', 'unit'} <= entry.keys():
        raise ValueError(f'entry {entry!r} lacks name/value/unit')
    return entry


def run_module(path: Path) -> tuple[list[dict[str, Any]], str | None, float]:
    """Return ``(entries, error, seconds)`` of one benchmark module."""
    t0 = time.perf_counter()
    try:
        entries = [_check(e) for e in _load(path).run()]
        return entries, None, time.perf_counter() - t0
    except Exception:  # noqa: BLE001 - a failing benchmark is reported, never fatal
        err = traceback.format_exc().strip().splitlines()[-1]
        return [], err, time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    """Run the benchmarks and write the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--bench-dir', type=Path, default=HERE)
    parser.add_argument('--output', type=Path, default=HERE / 'RESULTS.md')
    parser.add_argument('-k', '--only', default='', help='run modules whose name contains this')
    args = parser.parse_args(argv)

    modules = sorted(p for p in args.bench_dir.glob('bench_*.py') if args.only in p.stem)
    lines = [
        '# Benchmark results',
        '',
        'Written by `make bench` (`benchmarks/run.py`); do not edit by hand.',
        '',
        f'- date: {datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")}',
        f'- machine: {_machine()}',
        f'- commit: {_commit()}',
        '',
    ]
    for path in modules:
        print(f'== {path.name}', flush=True)
        entries, error, seconds = run_module(path)
        lines += [f'## {path.stem}', '', f'({seconds:.1f} s)', '']
        if error is not None:
            print(f'   FAILED: {error}', file=sys.stderr)
            lines += [f'**failed**: `{error}`', '']
            continue
        lines += ['| benchmark | value | unit | note |', '| --- | ---: | --- | --- |']
        for e in entries:
            note = str(e.get('note', '')).replace('|', '/')
            lines.append(f'| {e["name"]} | {_fmt(e["value"])} | {e["unit"]} | {note} |')
            print(f'   {e["name"]}: {_fmt(e["value"])} {e["unit"]}')
        lines.append('')
    if not modules:
        lines += ['(no benchmark modules found)', '']
    args.output.write_text('\n'.join(lines))
    print(f'wrote {args.output}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
