"""Planner benchmark: the paper's 10 s square at 1 kHz (30 harmonics, 9 dof, drag term on).

Times ``uvms_planner.plan`` (minimum of repeats: other load on the shared host only adds
time) for 1x, 10x and 100x the length (1, 10, 100 periods) and the peak memory the plan
holds (tracemalloc: numpy buffers are traced). The cost should grow linearly.
Run alone: ``python benchmarks/bench_planner.py``; ``make bench`` collects ``run()``.
"""

from __future__ import annotations

import time
import tracemalloc
from typing import Any

from uvms_model import UvmsModel
from uvms_msgs_py.paths import model_config_path
import uvms_planner as up


def _time_plan(model: UvmsModel, cfg: up.PlannerConfig, repeats: int) -> float:
    best = float('inf')
    for _ in range(repeats):
        t0 = time.perf_counter()
        up.plan(model, cfg)
        best = min(best, time.perf_counter() - t0)
    return best


def run(lengths: tuple[int, ...] = (1, 10, 100)) -> list[dict[str, Any]]:
    model = UvmsModel.from_yaml(model_config_path())
    up.warm_up(model)
    out: list[dict[str, Any]] = []
    base = up.PlannerConfig().to_parameters()
    for periods in lengths:
        cfg = up.PlannerConfig.from_parameters({**base, 'periods': periods})
        t = _time_plan(model, cfg, 3 if periods == 1 else 1)
        tracemalloc.start()
        plan = up.plan(model, cfg)
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        steps = plan.times.size
        note = f'{periods} x 10 s square, udmp_partial, 1 kHz, 30 harmonics, drag on'
        out.append({'name': f'planner: plan {periods * 10} s', 'value': t, 'unit': 's',
                    'note': note})
        out.append({'name': f'planner: per internal step ({periods * 10} s plan)',
                    'value': t / steps * 1e6, 'unit': 'us', 'note': 'whole plan / steps'})
        out.append({'name': f'planner: peak memory ({periods * 10} s plan)',
                    'value': peak / 2**20, 'unit': 'MiB', 'note': 'tracemalloc peak'})
        del plan
    return out


if __name__ == '__main__':
    import sys
    lengths = tuple(int(a) for a in sys.argv[1:]) or (1, 10, 100)
    for row in run(lengths):
        print(f"{row['name']:45s} {row['value']:10.4g} {row['unit']:4s} {row.get('note', '')}")
