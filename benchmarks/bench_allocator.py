"""Allocator core per control step (control law + allocation), paper's 9-dof, 11 actuators.

Min, median and p99 of ``Allocator.step`` in a closed loop (model RK4 as plant, not
timed): inside the limits (weighted law) and on the infeasible L = 5 s square (strict
priority active), each healthy and after a fault (thrusters 1 and 5 failed before the
timed steps: the cached fault state and lost directions), plus the baseline allocator.
Targets (issue 17): median <= 150 us, p99 <= 300 us. The cases are interleaved step by
step in one run (same host load), with the default actuator-dynamics compensation.
"""

from __future__ import annotations

from pathlib import Path
import sys
import time
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[1]


def _loop(model: Any, allocs: list[Any], q0: np.ndarray, steps: int) -> np.ndarray:
    """Closed loops of ``allocs`` (one plant each), stepped alternately: (len, steps) us.

    Interleaving the allocators step by step gives them the same host load, which on
    the shared host drifts by tens of percent within seconds.
    """
    states = [(q0.copy(), np.zeros(model.dof)) for _ in allocs]
    T = allocs[0].config.period
    out = np.empty((len(allocs), steps))
    for k in range(steps):
        for i, alloc in enumerate(allocs):
            q, w = states[i]
            t0 = time.perf_counter()
            cmd = alloc.step(k * T, q, w).command
            out[i, k] = time.perf_counter() - t0
            states[i] = model.rk4_steps(q, w, cmd, T / 2, 2)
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
    cases = (('weighted', False), ('weighted', True), ('baseline', False))
    for label, plan in (('inside limits', smooth), ('L = 5 s square (saturated)', square)):
        def make(allocation: str, fault: bool, plan: tuple[Any, ...] = plan) -> Any:
            alloc = Allocator(model, AllocatorConfig(allocation=allocation))
            if fault:
                alloc.report_fault('thruster_1', 0.0)
                alloc.report_fault('thruster_5', 0.0)
            alloc.set_trajectory(0.0, *plan)
            return alloc
        _loop(model, [make(*c) for c in cases], q0, 50)  # warm-up
        us = _loop(model, [make(*c) for c in cases], q0, 800)
        for i, (allocation, fault) in enumerate(cases):
            path = 'after fault (thrusters 1, 5)' if fault else 'healthy'
            for stat, v in (('min', np.min(us[i])), ('median', np.median(us[i])),
                            ('p99', np.percentile(us[i], 99))):
                note = {'median': 'target <= 150 us', 'p99': 'target <= 300 us'}.get(stat, '')
                rows.append({'name': f'step {allocation}, {label}, {path}: {stat}',
                             'value': float(v), 'unit': 'us', 'note': note})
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
