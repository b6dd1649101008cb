"""Fault-aware feasibility: phases of availability, the allocator's rule, the LP bound."""

import numpy as np
import pytest
from scipy.optimize import lsq_linear

import uvms_planner as up
from uvms_planner.feasibility import (
    allocate_min_norm,
    availability_phases,
    bracket_pairs,
    commanded_forces,
    demand_fraction,
    minmax_bound,
)

FAULTS = {"feasibility__faults__times": (6.0, 6.0),
          "feasibility__faults__actuators": ("thruster_1", "thruster_5"),
          "feasibility__faults__efficiencies": (0.0, 0.0)}


def test_phases_follow_the_schedule(paper_model):
    names = paper_model.actuator_names
    ph = availability_phases(names, 8, 40.0, [0.5, 1.0, 1.5], ["thruster_1", "thruster_2",
                                                                 "thruster_1"],
                             [0.0, 0.5, 1.0])
    assert [(p.start, p.end) for p in ph] == [(0.0, 0.5), (0.5, 1.0), (1.0, 1.5), (1.5, 40.0)]
    assert ph[0].efficiency.tolist() == [1.0] * 11
    assert ph[1].efficiency[0] == 0.0 and ph[2].efficiency[:2].tolist() == [0.0, 0.5]
    assert ph[3].efficiency[:2].tolist() == [1.0, 0.5]
    # sim time -> plan time (a plan stamped 1.0 s), and worst_bracket: one phase per bracket
    shifted = availability_phases(names, 8, 40.0, [6.0], ["thruster_1"], [0.0], 1.0)
    assert shifted[1].start == pytest.approx(5.0)
    wb = availability_phases(names, 8, 40.0, [], [], [], mode="worst_bracket")
    assert bracket_pairs(8) == [(0, 4), (1, 5), (2, 6), (3, 7)]
    assert len(wb) == 4 and all(np.sum(p.efficiency == 0.0) == 2 for p in wb)
    assert wb[0].efficiency[[0, 4]].tolist() == [0.0, 0.0]


@pytest.mark.parametrize("eff", [
    np.ones(11), np.r_[0.0, 1, 1, 1, 0, 1, 1, 1, 1, 1, 1],
    np.r_[1, 0.5, 1, 1, 1, 1, 1, 1, 1, 1, 1]])
def test_rule_is_the_min_norm_allocation_of_the_scaled_columns(paper_model, eff):
    rng = np.random.default_rng(3)
    E = paper_model.actuator_matrix()
    tau = rng.normal(size=(20, 9)) * 50.0
    F, res = allocate_min_norm(E, eff, tau)
    ee = E * eff
    np.testing.assert_allclose(F @ ee.T, tau, atol=1e-9)  # the effective wrench is tau
    assert res.max() < 1e-9
    assert np.all(F[:, eff == 0.0] == 0.0)  # failed actuators get nothing
    # independent: numpy's minimum-norm least squares over the working actuators
    ok = eff > 0
    ref = np.linalg.lstsq(ee[:, ok], tau.T, rcond=None)[0].T
    np.testing.assert_allclose(F[:, ok], ref, atol=1e-9)


def test_lp_bound_never_exceeds_the_rule_and_is_optimal(plans, paper_model):
    plan = plans(periods=1, path__period=20.0)
    tau = plan.feasibility.tau[::40]
    E = paper_model.actuator_matrix()
    lo, hi = paper_model.actuator_min, paper_model.actuator_max
    for eff in (np.ones(11), np.r_[1, 0.5, 1, 1, 1, 1, 1, 1, 1, 1, 1]):
        F, _ = allocate_min_norm(E, eff, tau)
        rule = demand_fraction(F, lo, hi).max(axis=1)
        t, dem = minmax_bound(E, eff, lo, hi, tau)
        assert np.all(np.isfinite(t)) and np.all(t <= rule + 1e-9)
        assert np.nanmax(np.abs(dem.max(axis=1) - t)) < 1e-6  # the LP's own allocation
        # no allocation does better: the rule moved along the null space of E_eff, by a
        # bounded least squares of its own (scipy lsq_linear), never beats t
        ee = E * eff
        k = int(np.argmax(rule - t))
        box = lsq_linear(ee, tau[k], bounds=(0.999 * t[k] * lo, 0.999 * t[k] * hi))
        assert np.linalg.norm(ee @ box.x - tau[k]) > 1e-6  # 0.1 % below t is infeasible


def test_lp_and_rule_agree_where_the_allocation_is_unique(plans, paper_model):
    """Thrusters 1 and 5 failed: each group has as many thrusters as degrees of freedom."""
    plan = plans(periods=1, path__period=26.0, feasibility__bound_lp=True, **FAULTS)
    rep = plan.feasibility
    healthy, faulted = rep.phases
    assert healthy.efficiency.min() == 1.0 and faulted.efficiency[[0, 4]].tolist() == [0, 0]
    assert faulted.start == pytest.approx(6.0)
    assert faulted.peak_bound == pytest.approx(faulted.peak_rule.max(), rel=0.01)
    assert healthy.peak_bound <= healthy.peak_rule.max() + 1e-9
    sel = rep.times >= 6.0
    assert np.all(rep.efforts[sel][:, [0, 4]] == 0.0)
    np.testing.assert_allclose(rep.bound[sel], rep.demand[sel].max(axis=1), rtol=0.01,
                               atol=1e-6)
    s = plan.summary()
    assert s["feasibility.phase1.name"].startswith("6.0-")
    assert s["feasibility.phase1.thruster_1.peak_rule"] == 0.0


def test_auto_is_feasible_in_every_phase(plans):
    plan = plans(time_scaling__mode="auto", periods=1, **FAULTS)
    ts, rep, cfg = plan.time_scaling, plan.feasibility, plan.config
    assert ts.feasible and rep.feasible and len(rep.phases) == 2
    for ph in rep.phases:
        assert ph.peak_rule.max() <= cfg.limit_fraction
    # the same period is feasible without the fault, and the fault-free auto is shorter
    free = plans(time_scaling__mode="auto", periods=1)
    assert free.period < plan.period
    # every shorter trial failed in some phase (the search's guarantee)
    shorter = [p for p, _, _ in ts.trials if p < ts.period * (1 - 1e-9)]
    assert shorter and max(shorter) >= ts.period * (1 - cfg.scale_tolerance) - 1e-9
    below = plans(periods=1, path__period=max(shorter), **FAULTS)
    assert not below.feasibility.feasible


def test_ensemble_and_lag_only_add_demand(plans):
    base = plans(periods=1, path__period=20.0)
    more = plans(periods=1, path__period=20.0, feasibility__ensemble__size=2,
                 feasibility__lag__thruster_time_constant=0.1)
    assert np.all(more.feasibility.peak_fraction >= base.feasibility.peak_fraction - 1e-12)
    assert more.feasibility.peak_fraction.max() > base.feasibility.peak_fraction.max()


def test_lag_lead_is_tc_times_the_rate_and_bounded_at_a_step():
    dt, tc = 0.01, 0.1
    t = np.arange(0.0, 20.0, dt)
    w = 2 * np.pi / 5.0
    smooth = np.stack([np.sin(w * t), np.zeros_like(t)], axis=-1)
    out = commanded_forces(smooth, dt, np.array([tc, 0.0]))
    # a slow sine: tau + T_c dtau/dt (closed form), the second row (T_c = 0) untouched
    inner = slice(50, -50)
    np.testing.assert_allclose(out[inner, 0], np.sin(w * t[inner]) + tc * w * np.cos(
        w * t[inner]), atol=2e-3)
    np.testing.assert_array_equal(out[:, 1], 0.0)
    # a step of 1: the lead adds at most the step itself, not the step over one sample
    step = np.where(t >= 10.0, 1.0, 0.0)[:, None]
    lead = commanded_forces(step, dt, np.array([tc]))[:, 0] - step[:, 0]
    assert 0.4 < lead.max() <= 1.0 + 1e-9


def test_fault_schedule_is_validated(base_config, paper_model):
    params = base_config.to_parameters()
    params.update({"feasibility.faults.times": [6.0], "feasibility.faults.actuators": [],
                   "feasibility.faults.efficiencies": [0.0]})
    with pytest.raises(up.PlannerConfigError, match="feasibility.faults.actuators"):
        up.PlannerConfig.from_parameters(params)
    params["feasibility.faults.actuators"] = ["thruster_1"]
    params["feasibility.faults.efficiencies"] = [1.5]
    with pytest.raises(up.PlannerConfigError, match=r"feasibility.faults.efficiencies\[0\]"):
        up.PlannerConfig.from_parameters(params)
    params["feasibility.faults.efficiencies"] = [0.0]
    params["feasibility.faults.actuators"] = ["thruster_9"]
    params.update({"time_scaling.mode": "none", "periods": 1, "harmonics": 5})
    with pytest.raises(up.PlanningError, match=r"feasibility.faults.actuators\[0\]"):
        up.plan(paper_model, up.PlannerConfig.from_parameters(params))


def test_worst_bracket_checks_the_plan_without_each_bracket(plans):
    plan = plans(periods=1, path__period=30.0, feasibility__availability="worst_bracket")
    rep = plan.feasibility
    assert len(rep.phases) == 4
    for k, ph in enumerate(rep.phases):
        assert ph.start == 0.0 and ph.end == pytest.approx(plan.duration)
        assert ph.efficiency[[k, k + 4]].tolist() == [0.0, 0.0]
        assert ph.residual < 1e-6  # three thrusters per group still span the wrench
    # every sample is checked against the worst bracket loss: the whole-plan demand is
    # the maximum over the four cases, and no case is below the healthy plan's
    healthy = plans(periods=1, path__period=30.0)
    worst = np.max([ph.peak_rule for ph in rep.phases], axis=0)
    np.testing.assert_allclose(rep.peak_fraction, worst)
    assert worst.max() >= healthy.feasibility.peak_fraction.max()
    assert rep.feasible == bool(worst.max() <= plan.config.limit_fraction)


def test_start_when_ready_keeps_the_schedule_in_sim_time(plans, paper_model):
    """``start_time: -1`` (issue 23, item 7): a fault at sim 106 s, the plan ready at 101 s.

    The phases must change at plan time 5 s (106 - 101), as in a plan started at 101 s;
    the bug placed them from sim time 0 and restamped the plan, so the fault fell at
    plan time 106 s (beyond this 20 s plan: no fault phase at all).
    """
    base = plans(periods=1, **FAULTS)
    cfg = base.config.with_period(10.0)
    cfg = up.PlannerConfig.from_parameters({
        **cfg.to_parameters(), "start_time": -1.0,
        "feasibility.faults.times": [106.0, 106.0]})
    clock = iter([100.0, 101.0])  # when planning starts, when the plan is ready
    p = up.plan_when_ready(paper_model, cfg, None, -1.0, lambda: next(clock))
    assert p.start_time == 101.0
    assert len(p.feasibility.phases) == 2
    assert p.feasibility.phases[1].start == pytest.approx(5.0)
    assert p.feasibility.phases[1].efficiency[[0, 4]].tolist() == [0.0, 0.0]
    ref = up.plan(paper_model, cfg, start_time=101.0)  # the same plan, started at 101 s
    np.testing.assert_array_equal(p.q, ref.q)
    np.testing.assert_array_equal(p.feasibility.demand, ref.feasibility.demand)
    assert p.feasibility.feasible == ref.feasibility.feasible == p.time_scaling.feasible
    # a fixed start is planned as it was
    fixed = up.plan_when_ready(paper_model, cfg, None, 3.0, lambda: 1e9)
    assert fixed.start_time == 3.0 and len(fixed.feasibility.phases) == 1  # 106 s: after it


def test_an_infeasible_plan_is_said_in_one_line(plans):
    """Issue 23, item 7: the phase and the actuators, one line (what ``uvms run`` prints)."""
    from uvms_planner.planner import infeasibility_line

    plan = plans(periods=1, **FAULTS)  # the literal square at L = 5 s: far beyond the limits
    line = infeasibility_line(plan)
    assert "\n" not in line and line.startswith("udmp_partial plan INFEASIBLE")
    worst, _ = plan.feasibility.worst
    assert "phase 6.0-" in line and f"{worst} " in line
    beyond = plans(periods=1, feasibility__faults__times=(6.0, 6.0, 6.0),
                   feasibility__faults__actuators=("thruster_1", "thruster_5", "thruster_2"),
                   feasibility__faults__efficiencies=(0.0, 0.0, 0.0), feasibility__bound_lp=True)
    line = infeasibility_line(beyond)
    assert "\n" not in line and "cannot produce the demand" in line
    assert "thruster_2 0" in line  # the phase's name lists the failed thrusters
    assert infeasibility_line(plans(periods=1, path__period=60.0)) == ""


def test_auto_final_plan_is_the_plan_at_its_period(plans, paper_model):
    """The final plan reuses the last feasible trial (faults scheduled: a whole plan) and
    adds the bound: identical to planning the chosen period afresh."""
    plan = plans(time_scaling__mode="auto", periods=1, feasibility__bound_lp=True, **FAULTS)
    ref = up.plan_once(paper_model, plan.config)  # the chosen period, the bound configured
    np.testing.assert_array_equal(plan.q, ref.q)
    np.testing.assert_array_equal(plan.feasibility.demand, ref.feasibility.demand)
    np.testing.assert_array_equal(plan.feasibility.bound, ref.feasibility.bound)
    assert np.all(np.isfinite(plan.feasibility.bound))
    assert plan.time_scaling.plans == len(plan.time_scaling.trials)  # no extra plan
