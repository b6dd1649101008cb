"""Allocator core per control step (control law + allocation), paper's 9-dof, 11 actuators.

Median and p99 of ``Allocator.step`` in a closed loop (model RK4 as plant, not timed):
inside the limits (weighted law), on the infeasible L = 5 s square (priority
allocation active), and the baseline allocator beside them. Target: p99 < 0.5 ms.
Each case twice in the same run: the compiled step (``uvms_allocator.kernels``, the
default) and the numpy reference path (``Allocator._use_kernels = False``), the
"before" of the optimization.
"""

from __future__ import annotations

from pathlib import Path
import sys
import time
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[1]


def _loop(model: Any, alloc: Any, q0: np.ndarray, steps: int) -> np.ndarray:
    q, w = q0.copy(), np.zeros(model.dof)
    T = alloc.config.period
    out = np.empty(steps)
    for k in range(steps):
        t0 = time.perf_counter()
        cmd = alloc.step(k * T, q, w).command
        out[k] = time.perf_counter() - t0
        q, w = model.rk4_steps(q, w, cmd, T / 2, 2)
    return out * 1e6


def run() -> list[dict[str, Any]]:
    sys.path.insert(0, str(REPO / 'test' / 'allocator'))
    import allocator_support as s

    from uvms_allocator import Allocator, AllocatorConfig

    model = s.load_model()
    q0 = s.rest_pose(model)
    amp = np.array([0.5, 0.3, 0.2, 0, 0, 0.2, 0.1, -0.1, 0.1])
    smooth = s.smooth_joint_plan(q0, 20.0, amp, 20.0)
    square = s.clik_square(model, q0, 5.0, 10.0, dt=0.005, every=4)[:4]
    rows = []
    for label, plan in (('inside limits', smooth), ('L = 5 s square (saturated)', square)):
        for allocation in ('weighted', 'baseline'):
            for compiled in (True, False):
                path = 'compiled' if compiled else 'reference (numpy)'
                alloc = Allocator(model, AllocatorConfig(allocation=allocation))
                alloc._use_kernels = compiled
                alloc.set_trajectory(0.0, *plan)
                _loop(model, alloc, q0, 50)  # warm-up
                alloc = Allocator(model, AllocatorConfig(allocation=allocation))
                alloc._use_kernels = compiled
                alloc.set_trajectory(0.0, *plan)
                us = _loop(model, alloc, q0, 800)
                for stat, v in (('median', np.median(us)), ('p99', np.percentile(us, 99))):
                    rows.append({'name': f'step {allocation}, {label}, {path}: {stat}',
                                 'value': float(v), 'unit': 'us',
                                 'note': 'target p99 < 500 us' if stat == 'p99' else ''})
    # The model's control_terms in the same run: the unit against which a loaded host's
    # numbers can be read (docs/model.md: 10-14 us on a quiet host).
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from benchtools import per_call_us

    w0 = np.zeros(model.dof)
    rows.append({'name': 'model.control_terms (same run, for scale)',
                 'value': per_call_us(lambda: model.control_terms(q0, w0)), 'unit': 'us',
                 'note': 'one call; a step makes two'})
    return rows


if __name__ == '__main__':
    for row in run():
        print(row)
