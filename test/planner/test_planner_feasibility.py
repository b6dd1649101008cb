"""Feasibility report against an independent inverse-dynamics computation; auto time scaling."""

import numpy as np
import pytest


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
    L2 = np.diag(np.maximum(np.abs(model.actuator_min), np.abs(model.actuator_max)) ** 2)
    F = (L2 @ E.T @ np.linalg.solve(E @ L2 @ E.T, tau.T)).T  # min sum (F/L)^2, E F = tau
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
    assert ts.mode == "auto" and ts.feasible
    assert ts.period > 10.0 and plan.period == ts.period
    assert plan.feasibility.peak_fraction.max() <= plan.config.limit_fraction
    # independently recomputed
    _, demand = _independent_demand(paper_model, plan)
    assert demand.max() <= plan.config.limit_fraction * 1.05
    # the geometry is unchanged: same path, slower
    np.testing.assert_allclose(plan.requested_task_path[0], plans().requested_task_path[0])
    # a clearly shorter period was tried and found infeasible
    margin = 1 - 2 * plan.config.scale_tolerance
    shorter = [p for p, peak, _ in ts.trials if p < ts.period * margin]
    assert shorter and all(peak > plan.config.limit_fraction
                           for p, peak, _ in ts.trials if p in shorter)
    assert "shortest feasible period" in ts.reason
