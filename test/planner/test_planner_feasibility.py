"""Feasibility report against an independent inverse-dynamics computation; auto time scaling.

The conftest plans without the ensemble and the lag lead, so the oracle is the nominal
model's minimum-norm allocation (the allocator's rule inside the limits)."""

import numpy as np
import pytest

import uvms_planner as up


def _independent_demand(model, plan, stride=10):
    """tau = M wdot + xi with w, wdot from finite differences of q (not the plan's qd)."""
    dt = plan.times[1]
    q = plan.q
    qd = np.gradient(q, dt, axis=0)
    idx = np.arange(2, q.shape[0] - 2, stride)
    w = np.array([model.velocity_transform_inverse(q[i]) @ qd[i] for i in range(q.shape[0])])
    wdot = np.gradient(w, dt, axis=0)
    tau = np.array([model.mass_matrix(q[i]) @ wdot[i] + model.bias(q[i], w[i]) for i in idx])
    E = model.actuator_matrix()
    F = (E.T @ np.linalg.solve(E @ E.T, tau.T)).T  # the allocator's min sum F^2, E F = tau
    demand = np.where(F >= 0, F / model.actuator_max, F / model.actuator_min)
    return plan.times[idx], demand


@pytest.mark.parametrize("method", ["udmp_partial", "cmp"])
def test_report_agrees_with_inverse_dynamics(plans, paper_model, method):
    plan = plans(method=method)
    t, demand = _independent_demand(paper_model, plan)
    rep = plan.feasibility
    assert rep.actuator_names == paper_model.actuator_names
    np.testing.assert_allclose(demand.max(axis=0), rep.peak_fraction, rtol=0.05, atol=0.02)
    # the literal square at L = 5 s is far from feasible (NOTES.md: several times the limits)
    assert rep.peak_fraction.max() > 2.0 and not rep.feasible
    assert rep.time_beyond_limit.max() > 0.0


def test_auto_time_scaling_returns_a_plan_within_the_limits(plans, paper_model):
    plan = plans(time_scaling__mode="auto", periods=1)
    ts = plan.time_scaling
    cfg = plan.config
    assert ts.mode == "auto" and ts.feasible
    assert ts.period > 10.0 and plan.period == ts.period
    assert plan.feasibility.peak_fraction.max() <= cfg.limit_fraction
    # independently recomputed
    _, demand = _independent_demand(paper_model, plan)
    assert demand.max() <= cfg.limit_fraction * 1.05
    # the geometry is unchanged: same path, slower
    np.testing.assert_allclose(plan.requested_task_path[0], plans().requested_task_path[0])
    # every tried period below the result is infeasible; the result is bracketed by the
    # grid point below it (tried, infeasible) and a period within the tolerance below
    assert ts.scan_step == cfg.scan_step
    shorter = [(p, peak) for p, peak, _ in ts.trials if p < ts.period * (1 - 1e-9)]
    assert shorter and all(peak > cfg.limit_fraction for _, peak in shorter)
    grid = [10.0 * (1 + cfg.scan_step) ** i for i in range(0, 200)]
    below = max(g for g in grid if g < ts.period * (1 - 1e-9))
    tried = [p for p, _ in shorter]
    assert min(abs(below - p) for p in tried) < 1e-9
    nearest = max(tried)
    assert nearest >= ts.period * (1 - cfg.scale_tolerance) - 1e-9
    assert "shortest feasible period on a grid" in ts.reason
    # a few plans, counted (each trial once; the final plan reuses the last feasible one)
    assert ts.plans <= len({p for p, _, _ in ts.trials}) + 1 and ts.plans <= 10


def _scan_and_bisect(paper_model, cfg):
    """The search as it was (every grid point up to the first feasible, then bisection)."""
    def feasible(scale):
        return up.plan_once(paper_model, cfg.with_period(10.0 * scale), bound=False
                            ).feasibility.feasible

    lo, i = 1.0, 0
    while True:
        i += 1
        hi = min(cfg.max_scale, (1.0 + cfg.scan_step) ** i)
        if feasible(hi):
            break
        lo = hi
    while (hi - lo) / hi > cfg.scale_tolerance:
        mid = 0.5 * (lo + hi)
        if feasible(mid):
            hi = mid
        else:
            lo = mid
    return 10.0 * hi


def test_the_model_based_search_finds_the_scan_and_bisect_period(plans, paper_model):
    """Bit for bit the period of the exhaustive scan (the oracle), with far fewer plans."""
    plan = plans(time_scaling__mode="auto", periods=1)
    assert plan.period == _scan_and_bisect(paper_model, plan.config)
    assert plan.time_scaling.plans < 10


def test_a_slightly_shorter_period_is_infeasible_independently(plans, paper_model):
    """The tried period just below the chosen one, planned again and checked by hand."""
    plan = plans(time_scaling__mode="auto", periods=1)
    ts = plan.time_scaling
    below = max(p for p, _, _ in ts.trials if p < ts.period * (1 - 1e-9))
    other = plans(periods=1, path__period=below)
    assert other.period == pytest.approx(below)
    _, demand = _independent_demand(paper_model, other)
    assert demand.max() > other.config.limit_fraction  # infeasible, by inverse dynamics
    assert not other.feasibility.feasible
