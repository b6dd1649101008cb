"""Planning speed for an on-board response (issue 23, item 4), Case I of paper_square_feasible.

- the 54.5 s plan (``udmp_partial`` at the scenario's common period, 33.06 s): without
  and with the LP bound (closed form); the bound alone per sample, closed form against
  scipy's HiGHS on the whole LP per sample (the way it was solved before, on a
  subsample);
- ``auto`` for Case I: the model-based search (plans, time) against the scan and
  bisection it replaces (run once: about 27 plans);
- a 40 s plan (the same scenario at the period that makes the plan 40 s long): the
  proxy of "a re-plan of a 40 s remainder";
- ``auto_common`` over the scenario's three methods, re-check included (what ``uvms run``
  plans before its loop);
- the same plans with the integration kernel as it was before its step stopped
  allocating (``planner_kernel_before`` in test/support, the tests' oracle: the same
  plan bit for bit), alternated with the current kernel in the same process (A/B);
- ``auto`` with OpenBLAS's default thread count (before ``uvms_planner.blas``: every
  product split over the cores) alternated with the planner's one thread (A/B).

Times are medians of ``REPEATS`` runs in this process after a warm-up plan (wall and
process CPU time; the CPU time includes OpenBLAS's helper threads); the 2-core host is
shared, so they are upper bounds of the unloaded numbers. The load average at the start
and end is in the first row's note.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
import statistics
import sys
import time
from typing import Any

REPO = Path(__file__).resolve().parents[1]
# The HiGHS baseline (the bound as it was solved before issue 23: HiGHS on the whole LP,
# per sample) is the tests' oracle, one copy: ``uvms_testing.highs_minmax`` in the suite's
# support folder, put on the path here as pytest's ``pythonpath`` puts it for the tests.
if str(REPO / 'test' / 'support') not in sys.path:
    sys.path.insert(0, str(REPO / 'test' / 'support'))
import planner_kernel_before  # noqa: E402 - the allocating kernel (test/support)
from uvms_testing import highs_minmax  # noqa: E402 - after the path above

SCENARIO = REPO / 'config' / 'scenarios' / 'paper_square_feasible.yaml'
METHOD = 'udmp_partial'
REPEATS = 3
HIGHS_SAMPLES = 100


def _fmt(times: list[float]) -> str:
    return (f'median of {len(times)}, min {min(times):.2f}: '
            + ', '.join(f'{t:.2f}' for t in times))


def _timed(fn: Any, repeats: int = REPEATS) -> tuple[float, list[float], Any]:
    out, times = None, []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), times, out


def _ab(fn: Any, repeats: int = REPEATS) -> dict[str, tuple[list[float], list[float], Any]]:
    """``fn()`` with the allocating kernel (``before``) and the current one, alternated.

    Returns per kernel the wall times, the process CPU times and the last result.
    """
    from uvms_planner import kernel

    current = kernel.integrate
    out: dict[str, tuple[list[float], list[float], Any]] = {
        'before': ([], [], None), 'after': ([], [], None)}
    try:
        for _ in range(repeats):
            for which, integ in (('before', planner_kernel_before.integrate),
                                 ('after', current)):
                kernel.integrate = integ
                c0, t0 = time.process_time(), time.perf_counter()
                res = fn()
                wall, cpu = time.perf_counter() - t0, time.process_time() - c0
                out[which] = (out[which][0] + [wall], out[which][1] + [cpu], res)
    finally:
        kernel.integrate = current
    return out


def _ab_blas(fn: Any, repeats: int = REPEATS) -> dict[str, tuple[list[float], list[float], Any]]:
    """``fn()`` with OpenBLAS's default thread count (``before``) and with one, alternated.

    ``before`` makes :func:`uvms_planner.blas.single_threaded` find no library (a no-op
    block), as the planner was before it.
    """
    from uvms_planner import blas

    libs = blas._Count.libs
    out: dict[str, tuple[list[float], list[float], Any]] = {
        'before': ([], [], None), 'after': ([], [], None)}
    try:
        for _ in range(repeats):
            for which, found in (('before', []), ('after', libs)):
                blas._Count.libs = found
                c0, t0 = time.process_time(), time.perf_counter()
                res = fn()
                wall, cpu = time.perf_counter() - t0, time.process_time() - c0
                out[which] = (out[which][0] + [wall], out[which][1] + [cpu], res)
    finally:
        blas._Count.libs = libs
    return out


def _ab_rows(name: str, res: dict[str, tuple[list[float], list[float], Any]], target: str,
             labels: tuple[str, str] = ('allocating kernel (before)', 'current kernel')
             ) -> list[dict[str, Any]]:
    rows = []
    for which in ('before', 'after'):
        wall, cpu, _ = res[which]
        label = labels[0] if which == 'before' else labels[1]
        rows.append({'name': f'{name}, {label}', 'value': statistics.median(wall),
                     'unit': 's', 'note': (target + '; ' if which == 'after' else '')
                     + f'wall {_fmt(wall)}; CPU median {statistics.median(cpu):.2f} s'})
    return rows


def _old_search(model: Any, config: Any) -> tuple[int, float]:
    """The scan and bisection as it was (every grid point to the first feasible one)."""
    import uvms_planner as up

    T0 = config.path_period
    n = [0]

    def feasible(scale: float) -> bool:
        n[0] += 1
        return bool(up.plan_once(model, config.with_period(T0 * scale), bound=False)
                    .feasibility.feasible)

    lo, i = 1.0, 0
    if feasible(1.0):
        return n[0], T0
    while True:
        i += 1
        hi = min(config.max_scale, (1.0 + config.scan_step) ** i)
        if feasible(hi):
            break
        lo = hi
    while (hi - lo) / hi > config.scale_tolerance:
        mid = 0.5 * (lo + hi)
        if feasible(mid):
            hi = mid
        else:
            lo = mid
    up.plan_once(model, config.with_period(T0 * hi))  # the final plan
    return n[0] + 1, T0 * hi


def run() -> list[dict[str, Any]]:
    """Rows for ``benchmarks/RESULTS.md``."""
    import numpy as np

    from uvms_bringup import params as pm
    from uvms_bringup.scenario import load_scenario
    import uvms_planner as up
    from uvms_planner import feasibility as fz
    from uvms_planner import planner_node

    load0 = os.getloadavg()[0]
    sc = load_scenario(SCENARIO, pm.model_actuators_for(SCENARIO))
    rows: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    common = pm.common_period(sc)
    t_common = time.perf_counter() - t0
    config = pm.planner_config(pm._planner_with_overrides(sc, METHOD))
    model = planner_node.load_model(config.model_config)
    up.warm_up(model)
    fixed = dataclasses.replace(config.with_period(common), time_scaling='none')
    up.plan_once(model, fixed, bound=False)  # warm
    med, all_t, p0 = _timed(lambda: up.plan_once(model, fixed, bound=False))
    rows.append({'name': f'Case I {p0.duration:.1f} s plan (period {common:.2f} s), no LP '
                 'bound', 'value': med, 'unit': 's',
                 'note': _fmt(all_t)})
    med_b, all_b, p1 = _timed(lambda: up.plan_once(model, fixed, bound=True))
    rows.append({'name': f'Case I {p1.duration:.1f} s plan, with the LP bound (closed form)',
                 'value': med_b, 'unit': 's',
                 'note': 'target <= 1 s; ' + _fmt(all_b)})
    # the bound alone, on the plan's own demand, per phase
    fe = p1.feasibility
    E = model.actuator_matrix()
    lo, hi = np.asarray(model.actuator_min), np.asarray(model.actuator_max)
    k = fe.times.size
    per_closed, per_highs = [], []
    for ph in fe.phases:
        sel = (fe.times >= ph.start - 1e-9) & (fe.times < ph.end - 1e-9)
        tau = fe.tau[sel]
        med_c, _, (t_c, _) = _timed(lambda tau=tau, ph=ph: fz.minmax_bound(
            E, ph.efficiency, lo, hi, tau), 5)
        sub = tau[:: max(1, tau.shape[0] // HIGHS_SAMPLES)]
        highs_minmax(E, ph.efficiency, lo, hi, sub[:3])  # scipy/HiGHS first-call cost
        t_h0 = time.perf_counter()
        t_h = highs_minmax(E, ph.efficiency, lo, hi, sub)
        t_h1 = time.perf_counter()
        t_cs, _ = fz.minmax_bound(E, ph.efficiency, lo, hi, sub)
        per_closed.append(med_c / max(1, tau.shape[0]))
        per_highs.append((t_h1 - t_h0) / max(1, sub.shape[0]))
        rows.append({'name': f'LP bound per sample, phase {ph.name}: closed form',
                     'value': per_closed[-1] * 1e6, 'unit': 'us',
                     'note': f'{tau.shape[0]} samples, median of 5'})
        rows.append({'name': f'LP bound per sample, phase {ph.name}: HiGHS (before)',
                     'value': per_highs[-1] * 1e6, 'unit': 'us',
                     'note': f'{sub.shape[0]} samples; max relative difference to the closed '
                             f'form {np.max(np.abs(t_cs - t_h) / t_h):.1e}'})
    rows.append({'name': f'LP bound of the whole plan ({k} samples), HiGHS (before)',
                 'value': float(np.mean(per_highs)) * k, 'unit': 's',
                 'note': 'per-sample HiGHS time x samples (the old per-sample loop)'})
    # auto: new search vs the scan
    auto_cfg = config
    med_a, all_a, pa = _timed(lambda: up.plan(model, auto_cfg))
    rows.append({'name': 'Case I auto (model-based search)', 'value': med_a, 'unit': 's',
                 'note': f'target <= 3 s; {pa.time_scaling.plans} plans, period '
                         f'{pa.period:.2f} s; ' + _fmt(all_a)})
    t0 = time.perf_counter()
    n_old, period_old = _old_search(model, dataclasses.replace(auto_cfg, bound_lp=True))
    t_old = time.perf_counter() - t0
    rows.append({'name': 'Case I auto, the scan and bisection (before)', 'value': t_old,
                 'unit': 's', 'note': f'{n_old} plans (the old LP bound on the final one not '
                 f'included: closed form here), period {period_old:.2f} s; one run'})
    # the re-plan proxy: a 40 s plan
    T40 = 40.0 / (1.0 + config.lead_in_periods + config.lead_out_periods)
    c40 = dataclasses.replace(config.with_period(T40), time_scaling='none')
    for bound in (False, True):
        med4, all4, p4 = _timed(lambda b=bound: up.plan_once(model, c40, bound=b))
        rows.append({'name': f'{p4.duration:.1f} s plan (re-plan proxy), '
                     + ('with' if bound else 'without') + ' the LP bound', 'value': med4,
                     'unit': 's', 'note': 'target <= 0.3 s wall; ' + _fmt(all4)})
    # A/B in this process: the allocating kernel (before) against the current one
    rows += _ab_rows(f'A/B: Case I {p0.duration:.1f} s plan, no LP bound',
                     _ab(lambda: up.plan_once(model, fixed, bound=False)), 'target <= 1 s')
    rows += _ab_rows(f'A/B: Case I {p1.duration:.1f} s plan, with the LP bound',
                     _ab(lambda: up.plan_once(model, fixed, bound=True)), 'target <= 1 s')
    ab_auto = _ab(lambda: up.plan(model, auto_cfg))
    rows += _ab_rows(f'A/B: Case I auto ({ab_auto["after"][2].time_scaling.plans} plans)',
                     ab_auto, 'target <= 3 s')
    rows += _ab_rows('A/B: 40.0 s plan (re-plan proxy), with the LP bound',
                     _ab(lambda: up.plan_once(model, c40, bound=True)), 'target <= 0.3 s')
    rows += _ab_rows('A/B: Case I auto', _ab_blas(lambda: up.plan(model, auto_cfg)),
                     'target <= 3 s', ('default BLAS threads (before)', 'one BLAS thread'))
    rows.append({'name': 'paper_square_feasible auto_common (3 methods, re-check)',
                 'value': t_common, 'unit': 's',
                 'note': f'common period {common:.2f} s; one run, first in the process'})
    rows[0]['note'] += (f'; load average {load0:.2f} at the start, '
                        f'{os.getloadavg()[0]:.2f} at the end')
    return rows


if __name__ == '__main__':
    for row in run():
        print(f"{row['name']:70s} {row['value']:10.4g} {row['unit']:4s} {row.get('note', '')}")
