"""What the planning-speed changes of issue 23, item 4 must keep (docs/planner.md).

- the period's Fourier basis from one table of phases against the exact values (long
  double numpy, evaluated independently) and against the direct basis;
- one BLAS thread (uvms_planner.blas): set inside the block, restored after it (nested
  blocks too), and the feasibility report the same bits as with the default threads;
- the period search keeps only each trial's motion and its feasibility: its final plan,
  reports made afterwards, is the plan that ``plan_once`` gives at the chosen period,
  bit for bit (a scheduled fault, so that the final plan is a trial's; LP bound off and
  on), and a trial at another period is not taken for it.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import uvms_planner as up
from uvms_planner import blas
from uvms_planner import feasibility as fz
from uvms_planner.paths import FourierPath


@pytest.mark.parametrize("per, p1", [(29984, 30), (1001, 7), (12, 30)])
def test_periodic_basis_is_the_exact_one(per, p1):
    T = 29.983922379197693
    fp = FourierPath(T, np.zeros(1), np.zeros((p1, 1)), np.zeros((p1, 1)))
    cs = fp.periodic_stacked_basis(per)
    r = np.arange(1, p1 + 1)
    j = np.arange(per)
    ph = (2 * np.longdouble(np.pi) / per) * ((j[:, None] * r[None, :]) % per)
    assert cs.shape == (per, 2 * p1)
    np.testing.assert_allclose(cs[:, :p1], np.cos(ph).astype(np.float64), rtol=0, atol=2e-15)
    np.testing.assert_allclose(cs[:, p1:], np.sin(ph).astype(np.float64), rtol=0, atol=2e-15)
    # the direct basis of the same phases rounds j dt w_r first: equal to ~1e-13
    direct = fp.stacked_basis(j * (T / per))
    np.testing.assert_allclose(cs, direct, rtol=0, atol=1e-12)


def test_single_threaded_blas_restores_the_count():
    before = blas.thread_counts()
    if not before:
        pytest.skip("no OpenBLAS with a thread-count entry in this process")
    with blas.single_threaded():
        assert blas.thread_counts() == [1] * len(before)
        with blas.single_threaded():
            assert blas.thread_counts() == [1] * len(before)
        assert blas.thread_counts() == [1] * len(before)
    assert blas.thread_counts() == before


def test_feasibility_report_is_the_same_with_one_blas_thread(plans, paper_model):
    p = plans(feasibility__faults__times=(3.0,), feasibility__faults__actuators=("thruster_1",),
              feasibility__faults__efficiencies=(0.0,))
    fe = p.feasibility
    idx = np.searchsorted(p.times, fe.times)
    args = (paper_model, fe.times, p.q[idx], p.qd[idx], p.qdd[idx], 0.8,
            [fz.Phase(ph.name, ph.start, ph.end, ph.efficiency) for ph in fe.phases],
            [paper_model.perturbed(0.1, 3)], np.full(paper_model.dof, 0.05), True)
    one = fz.feasibility(*args)
    threads = fz._feasibility(*args)  # outside the block: the default thread count
    for f in dataclasses.fields(one):
        a, b = getattr(one, f.name), getattr(threads, f.name)
        if isinstance(a, np.ndarray):
            assert a.tobytes() == b.tobytes(), f.name
    for pa, pb in zip(one.phases, threads.phases, strict=True):
        assert pa.peak_rule.tobytes() == pb.peak_rule.tobytes()
        assert pa.residual == pb.residual


@pytest.mark.parametrize("bound", [False, True])
def test_search_final_plan_is_plan_once_at_its_period(paper_model, base_config, bound):
    params = base_config.to_parameters()
    params.update({"time_scaling.mode": "auto", "path.period": 6.0, "periods": 1,
                   "harmonics": 10, "internal_rate_hz": 250.0, "lead.in_periods": 0.5,
                   "feasibility.ensemble.size": 1, "feasibility.bound_lp": bound,
                   "feasibility.faults.times": [4.0],
                   "feasibility.faults.actuators": ["thruster_1"],
                   "feasibility.faults.efficiencies": [0.0]})
    cfg = up.PlannerConfig.from_parameters(params)
    p = up.plan(paper_model, cfg)
    assert p.time_scaling.plans >= 3 and p.period > 6.0 and p.feasibility.feasible
    ref = up.plan_once(paper_model, dataclasses.replace(cfg.with_period(p.period),
                                                        time_scaling="none"))
    for f in dataclasses.fields(ref):
        a, b = getattr(p, f.name), getattr(ref, f.name)
        if isinstance(a, np.ndarray):
            assert a.tobytes() == b.tobytes(), f.name
    for f in dataclasses.fields(ref.feasibility):
        a, b = getattr(p.feasibility, f.name), getattr(ref.feasibility, f.name)
        if isinstance(a, np.ndarray):
            assert a.tobytes() == b.tobytes(), f.name
    assert (p.truncation_peak, p.realizability.deviation_rms.tobytes()) == (
        ref.truncation_peak, ref.realizability.deviation_rms.tobytes())
    assert p.feasibility.bound is not None
    assert np.isfinite(p.feasibility.bound).any() == bound
    # a trial at another period is another plan (the search keeps each trial's own)
    other = [T for T, _, _ in p.time_scaling.trials if T != p.period][-1]
    q = up.plan_once(paper_model, dataclasses.replace(cfg.with_period(other),
                                                      time_scaling="none"))
    assert q.q.shape != p.q.shape or q.q.tobytes() != p.q.tobytes()
