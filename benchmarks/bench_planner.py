"""Planner benchmark: the paper's 10 s square at 1 kHz (30 harmonics, 9 dof, drag term on).

Times ``uvms_planner.plan`` (``udmp_partial``, reports included) for 1, 10 and (opt-in)
100 periods, i.e. 10 s, 100 s and 1000 s plans, and reports the time per internal
step, which is what shows whether the cost grows linearly with the plan's length.
Each length runs in its own process (a clean peak memory), after the kernel's cache has
been loaded and one untimed plan has run:

- time: minimum of repeats (other load on the shared host only adds time);
- peak memory: growth of the process's peak resident set during the timed plans
  (``ru_maxrss``), and for up to 100 s the ``tracemalloc`` peak of one more, untimed plan
  (it sees numba's arrays too, but tracing the kernel's small per-step allocations
  slows a plan about tenfold: a 1000 s plan took 464 s traced, 45 s untraced).

``make bench`` collects ``run()`` (10 s and 100 s, about 20 s); the 1000 s plan (about
a minute and 1 GB) only with ``UVMS_BENCH_PLANNER_LONG=1`` or
``python benchmarks/bench_planner.py 1 10 100``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from typing import Any

PERIOD_S = 10.0  # the paper's 2L (s)


def _child(periods: int) -> dict[str, Any]:
    """Measure one length in this process (called in a fresh interpreter)."""
    import resource
    import time
    import tracemalloc

    from uvms_model import UvmsModel
    from uvms_msgs_py.paths import model_config_path
    import uvms_planner as up

    model = UvmsModel.from_yaml(model_config_path())
    up.warm_up(model)
    base = up.PlannerConfig().to_parameters()
    # the paper's period at the configured rate (the installed default plans auto from
    # 24 s); the lead-in and lead-out (T/2 each) are part of every plan
    base.update({'time_scaling.mode': 'none', 'path.period': PERIOD_S})
    up.plan(model, up.PlannerConfig.from_parameters({**base, 'periods': 1}))  # untimed
    cfg = up.PlannerConfig.from_parameters({**base, 'periods': periods})
    repeats = 3 if periods <= 10 else 1
    best = float('inf')
    steps = 0
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux
    for _ in range(repeats):
        t0 = time.perf_counter()
        plan = up.plan(model, cfg)
        best = min(best, time.perf_counter() - t0)
        steps = plan.times.size
        del plan
    rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    traced = float('nan')
    if periods <= 10:
        # tracemalloc sees numba's arrays too, but traces each of the kernel's small
        # per-step allocations: a traced plan runs about 10x slower, so it is never timed
        tracemalloc.start()
        up.plan(model, cfg)
        traced = tracemalloc.get_traced_memory()[1] / 2**20
        tracemalloc.stop()
    return {'periods': periods, 'time_s': best, 'steps': steps,
            'rss_growth_mib': (rss1 - rss0) / 1024.0, 'traced_mib': traced,
            'repeats': repeats}


def _measure(periods: int) -> dict[str, Any]:
    out = subprocess.run([sys.executable, __file__, '--child', str(periods)],
                         capture_output=True, text=True, check=True, env=os.environ.copy())
    return dict(json.loads(out.stdout.strip().splitlines()[-1]))


def run(lengths: tuple[int, ...] | None = None) -> list[dict[str, Any]]:
    """Rows for ``benchmarks/RESULTS.md`` (``lengths`` in periods of 10 s)."""
    if lengths is None:
        lengths = (1, 10, 100) if os.environ.get('UVMS_BENCH_PLANNER_LONG') else (1, 10)
    out: list[dict[str, Any]] = []
    for periods in lengths:
        r = _measure(periods)
        plan_s = periods * PERIOD_S
        note = (f'{periods} x 10 s square + 10 s lead-in/out, udmp_partial, 1 kHz, '
                f'30 harmonics, drag on, ensemble and lag in the report; min of {r["repeats"]}')
        out.append({'name': f'planner: plan {plan_s:g} s', 'value': r['time_s'], 'unit': 's',
                    'note': note})
        out.append({'name': f'planner: per internal step ({plan_s:g} s plan)',
                    'value': r['time_s'] / r['steps'] * 1e6, 'unit': 'us',
                    'note': f'whole plan / {r["steps"]} steps'})
        out.append({'name': f'planner: peak memory growth ({plan_s:g} s plan)',
                    'value': r['rss_growth_mib'], 'unit': 'MiB',
                    'note': f'ru_maxrss growth; tracemalloc peak {r["traced_mib"]:.0f} MiB'
                    if r['traced_mib'] == r['traced_mib'] else 'ru_maxrss growth'})
    return out


if __name__ == '__main__':
    if len(sys.argv) == 3 and sys.argv[1] == '--child':
        print(json.dumps(_child(int(sys.argv[2]))))
    else:
        args = tuple(int(a) for a in sys.argv[1:]) or None
        for row in run(args):
            print(f"{row['name']:45s} {row['value']:10.4g} {row['unit']:4s} "
                  f"{row.get('note', '')}")
