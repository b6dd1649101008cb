"""`make demo` as a user runs it after the setup: the whole command, and its phases.

The phases are the lines ``(N s since the start)`` that `make demo` prints after its runs
(the twin's, and the graph's beside them), after the graph-against-twin check and after
the report. The demo writes into a temporary folder (``DEMO_OUT``), not ``runs/demo``.
"""

from __future__ import annotations

from pathlib import Path
import re
import shutil
import subprocess
import tempfile
import time

REPO = Path(__file__).resolve().parents[1]
PHASES = ('runs (twin, and the graph check beside them)', 'graph = twin check', 'report')


def run() -> list[dict]:
    out = Path(tempfile.mkdtemp(prefix='uvms-bench-demo-'))
    try:
        t0 = time.monotonic()
        proc = subprocess.run(['make', '--no-print-directory', 'demo',
                               f'DEMO_OUT={out / "demo"}'], cwd=REPO, capture_output=True,
                              text=True, timeout=1800)
        total = time.monotonic() - t0
    finally:
        shutil.rmtree(out, ignore_errors=True)
    if proc.returncode != 0:
        raise RuntimeError(f'make demo failed ({proc.returncode}): {proc.stderr[-500:]}')
    since = [int(s) for s in re.findall(r'\((\d+) s since the start\)', proc.stdout)]
    ends = dict(zip(PHASES, since, strict=False))
    steps = [b - a for a, b in zip([0, *since], since, strict=False)]
    note = '; '.join(f'{name} {step} s' for name, step in zip(PHASES, steps, strict=False))
    rows = [{'name': 'make demo after the setup (27 runs, one also as a graph, the report)',
             'value': total, 'unit': 's', 'note': f'target <= 150 s; {note}'}]
    rows += [{'name': f'make demo: {name}, done at', 'value': float(end), 'unit': 's',
              'note': 'since the start of make demo'} for name, end in ends.items()]
    return rows
