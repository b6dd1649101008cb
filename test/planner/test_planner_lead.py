"""Planned start and end: the lead-in from rest, the lead-out to rest, the level vehicle."""

import numpy as np
import pytest
from scipy.integrate import quad

import uvms_planner as up
from uvms_planner.planner import phase_timing, ramp, ramp_integral, ramp_rate

METHODS = ["udmp_partial", "udmp_total", "cmp"]


def test_ramp_is_a_c2_smoothstep():
    u = np.linspace(0.0, 1.0, 2001)
    h = u[1] - u[0]
    assert ramp(np.array([0.0]))[0] == 0.0 and ramp(np.array([1.0]))[0] == pytest.approx(1.0)
    # derivative and integral against finite differences and quadrature (independent)
    np.testing.assert_allclose(ramp_rate(u)[1:-1], (ramp(u[2:]) - ramp(u[:-2])) / (2 * h),
                               atol=1e-5)
    for x in (0.3, 0.5, 1.0):
        assert ramp_integral(np.array([x]))[0] == pytest.approx(
            quad(lambda v: float(ramp(np.array([v]))[0]), 0.0, x)[0], rel=1e-10)
    # C2 at both ends: sigma' and sigma'' vanish (so sdot, sddot and the jerk are continuous)
    for end in (0.0, 1.0):
        assert ramp_rate(np.array([end]))[0] == pytest.approx(0.0, abs=1e-12)
        e = 1e-4
        second = (ramp_rate(np.array([min(end + e, 1.0)]))[0]
                  - ramp_rate(np.array([max(end - e, 0.0)]))[0]) / e
        assert abs(second) < 1e-2
    assert ramp_rate(u).max() == pytest.approx(15.0 / 8.0, rel=1e-6)


def test_phase_timing_joins_the_periodic_part(base_config):
    cfg = base_config
    tm = phase_timing(cfg, 10.0)
    s = tm.phase()
    dt = tm.dt
    sdot = np.diff(s) / dt
    assert s[0] == 0.0 and np.all(sdot >= -1e-12) and np.all(sdot <= 1.0 + 1e-9)
    # the lead-in ends at s = D/2, where the periodic part (sdot = 1) goes on
    assert tm.n_in * dt == pytest.approx(0.5 * 10.0)
    assert s[tm.n_in] == pytest.approx(tm.n_in * dt / 2)
    np.testing.assert_allclose(sdot[tm.n_in:tm.n_in + tm.n_periodic], 1.0, atol=1e-9)
    # the lead-out decelerates to rest
    assert s[-1] - s[-2] < 1e-6 * dt
    assert s[-1] == pytest.approx(tm.n_in * dt / 2 + tm.n_periodic * dt + tm.n_out * dt / 2)


@pytest.mark.parametrize("method", METHODS)
def test_plan_starts_and_ends_at_rest_and_follows_the_path(plans, paper_model, method):
    plan = plans(method=method, periods=1)
    q0 = np.asarray(plan.config.initial_q)
    np.testing.assert_allclose(plan.q[0], q0, atol=0)  # the configured initial state
    np.testing.assert_allclose(plan.qd[0], 0.0, atol=1e-12)  # at rest
    np.testing.assert_allclose(plan.qdd[0], 0.0, atol=1e-6)  # sddot(0) = 0
    np.testing.assert_allclose(plan.task_velocity[0], 0.0, atol=1e-12)
    np.testing.assert_allclose(plan.task_velocity[-1], 0.0, atol=1e-12)  # ends at rest
    jqd_end = paper_model.jacobian(plan.q[-1])[:3] @ plan.qd[-1]
    assert np.abs(jqd_end).max() < 1e-3
    # FK on the task path to 1 mm over the whole plan, lead-in and lead-out included
    idx = np.arange(0, plan.times.size, 20)
    x = np.array([paper_model.task_coordinates(plan.q[i])[:3] for i in idx])
    assert np.linalg.norm(x - plan.task_path[idx], axis=1).max() < 1e-3
    lead = plan.times[idx] < plan.lead_in
    assert lead.sum() > 10 and np.linalg.norm(x[lead] - plan.task_path[idx][lead],
                                              axis=1).max() < 1e-3


@pytest.mark.parametrize("method", ["udmp_partial", "cmp"])
def test_lead_in_is_the_path_at_the_ramped_phase(plans, method):
    """x_ref = x(s(t)) and its velocity is the finite difference of x_ref (independent)."""
    plan = plans(method=method, periods=1)
    s = plan.path_phase
    if method == "cmp":
        ref = plan.polygon.evaluate(s, 0)
    else:
        ref = plan.series.evaluate(s)
    np.testing.assert_allclose(plan.requested_task_path, ref, atol=1e-12)
    dt = plan.times[1]
    fd = np.gradient(plan.requested_task_path, dt, axis=0)
    # the series is smooth: central differences to O(dt^2 x'''); CMP's blends are C1
    tol = 2e-3 if method == "cmp" else 1e-4
    assert np.abs(fd[1:-1] - plan.task_velocity[1:-1]).max() < tol
    # q, qd, qdd continuous where the lead-in joins the periodic orbit: the step across
    # the junction is no larger than the steps around it (a jump would stand out)
    k = int(round(plan.lead_in / dt))
    for arr in (plan.q, plan.qd, plan.qdd):
        jump = np.abs(arr[k] - arr[k - 1])
        around = np.abs(np.diff(arr[k - 50:k + 50], axis=0))
        others = np.delete(around, 49, axis=0).max(axis=0)
        assert np.all(jump <= 1.5 * others + 1e-9)
    # the exact path is the literal square at the same phase (corners reached)
    raw = plan.raw_task_path
    assert np.ptp(raw[:, 0]) == pytest.approx(2.0, abs=1e-6)
    assert np.ptp(raw[:, 1]) == pytest.approx(2.0, abs=1e-6)


def test_feasibility_covers_the_whole_published_plan(plans):
    plan = plans(periods=1)
    t = plan.feasibility.times
    assert t[0] == 0.0 and t[-1] == pytest.approx(plan.duration)
    times, _, _, _ = plan.trajectory_points()
    assert times[-1] == pytest.approx(plan.duration)


def test_vehicle_stays_level_and_the_bound_is_enforced(plans, base_config, paper_model):
    plan = plans(periods=1)
    s = plan.summary()
    assert s["plan_roll_peak_rad"] <= plan.config.level_max_angle
    assert s["plan_pitch_peak_rad"] <= plan.config.level_max_angle
    assert s["level_ok"] == "true" and not plan.level_warning
    np.testing.assert_allclose(plan.q[:, 3:5], 0.0, atol=1e-12)  # zero inverse weight
    # with roll and pitch given to the vehicle again, the plan rolls it beyond 3 deg
    rolling = plans(periods=1, subsystems__vehicle__coordinates=(
        "x", "y", "z", "roll", "pitch", "yaw"))
    peak = max(rolling.summary()["plan_roll_peak_rad"],
               rolling.summary()["plan_pitch_peak_rad"])
    assert peak > plan.config.level_max_angle
    assert rolling.summary()["level_ok"] == "false" and "level.max_roll_pitch" in (
        rolling.level_warning)
    params = base_config.to_parameters()
    params.update({"time_scaling.mode": "none", "periods": 1, "feasibility.bound_lp": False,
                   "subsystems.vehicle.coordinates": ["x", "y", "z", "roll", "pitch", "yaw"],
                   "level.policy": "refuse", "harmonics": 10})
    with pytest.raises(up.PlanningError, match="level.max_roll_pitch"):
        up.plan(paper_model, up.PlannerConfig.from_parameters(params))


def test_level_check_checks_what_the_configuration_claims(plans):
    """Issue 23, item 7: the level check must be able to fail with the default subsystems.

    The default bands give roll and pitch zero inverse weight (the vehicle is kept
    level): a plan that moves them, even well within level.max_roll_pitch, breaks that
    claim and is flagged; a tilted initial state held by the plan is said as such.
    """
    from dataclasses import replace

    from uvms_planner.planner import _level_check, level_held

    plan = plans(periods=1)
    assert level_held(plan) and not plan.level_warning
    assert plan.summary()["plan_roll_pitch_motion_rad"] == 0.0
    moved = plan.q.copy()
    moved[:, 3] += 0.005 * np.sin(np.linspace(0.0, np.pi, moved.shape[0]))  # 0.3 deg < 3 deg
    flagged = _level_check(replace(plan, q=moved))
    assert "zero inverse weight" in flagged.level_warning
    assert flagged.summary()["level_ok"] == "false"
    with pytest.raises(up.PlanningError, match="zero inverse weight"):
        _level_check(replace(plan, q=moved, config=replace(plan.config, level_policy="refuse")))
    tilted = plan.q.copy()
    tilted[:, 4] = 0.1  # held 5.7 deg from the start, no motion
    held = _level_check(replace(plan, q=tilted))
    assert "initial state is tilted" in held.level_warning
    assert "zero inverse weight" not in held.level_warning
    # roll and pitch freed: no longer claimed level, only the bound applies
    rolling = plans(periods=1, subsystems__vehicle__coordinates=(
        "x", "y", "z", "roll", "pitch", "yaw"))
    assert not level_held(rolling) and "rolls/pitches the vehicle" in rolling.level_warning
