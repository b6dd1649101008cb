"""The onboard fault response (uvms_planner.replan) against independent oracles.

- the phase warp against finite differences of itself and its closed-form end values;
- continuity at the splice: samples before it bit for bit, position / velocity /
  acceleration of the continuation against the published plan's at the splice (1e-9);
- the continuation is the same geometric path: FK of every new sample lies on the old
  plan's end-effector path (the old plan at the warped time);
- the re-timed remainder within the limits by the LP bound (scipy's HiGHS, no allocator
  code), and the plan at full speed beyond them;
- lost wrench directions against the rank of the thruster matrix (numpy's matrix_rank);
- a stop ends at rest on the path;
- beyond redundancy the stop's generalized forces stay in the working thrusters' range:
  the part no bounded allocation reaches (scipy's lsq_linear on ``E diag(e)`` within the
  limits, the forces by the plant kernel's inverse dynamics) is far below the longest
  stop's;
- a slower re-time after a loss (``limit_scale``) against the demand it was chosen for;
- the compiled resampling of the continuation against the numpy one it replaced
  (``replan_before``, test/support): the same continuation, bit for bit.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import replan_before
from scipy.optimize import lsq_linear
import uvms_testing as ut

from uvms_planner import replan
from uvms_planner.feasibility import generalized_forces


@pytest.fixture(scope="module")
def plan(plans):
    # a 20 s square at the paper's speed ratio: feasible healthy (the tests' base plan),
    # too fast for three horizontal thrusters
    return plans(path__period=20.0, lead__in_periods=0.25, lead__out_periods=0.25)


def _efficiency(model, lost):
    e = np.ones(model.n_actuators)
    for name in lost:
        e[model.actuator_names.index(name)] = 0.0
    return e


def test_phase_warp_derivatives_by_finite_differences():
    t = np.linspace(0.0, 10.0, 200001)
    sigma, sd, sdd, sddd = replan.phase_warp(t, 2.0, 0.4, 3.0)
    h = t[1] - t[0]
    np.testing.assert_allclose(np.gradient(sigma, h)[1:-1], sd[1:-1], atol=1e-6)
    np.testing.assert_allclose(np.gradient(sd, h)[1:-1], sdd[1:-1], atol=1e-4)
    np.testing.assert_allclose(np.gradient(sdd, h)[2:-2], sddd[2:-2], atol=2e-3)
    # closed forms: identity before the splice; rate r after the ramp, the ramp costing
    # D (1 - r) / 2 of old time
    before = t <= 2.0
    np.testing.assert_array_equal(sigma[before], t[before])
    after = t >= 5.0
    np.testing.assert_allclose(sd[after], 0.4)
    np.testing.assert_allclose(sigma[after], 2.0 + 3.0 * (1 + 0.4) / 2 + 0.4 * (t[after] - 5.0),
                               atol=1e-12)


def test_splice_is_continuous_and_the_head_unchanged(plan, paper_model):
    k_s = plan.times.size // 3
    new = replan.warped_plan(plan, k_s, 0.6, 1.0)
    for name in ("q", "qd", "qdd", "qddd", "task_path", "raw_task_path"):
        np.testing.assert_array_equal(getattr(new, name)[:k_s + 1],
                                      getattr(plan, name)[:k_s + 1])
    # the continuation's own value at the splice (the warp evaluated at t_s, not the
    # copied head sample) equals the published plan's: position, velocity, acceleration
    t_s = float(plan.times[k_s])
    sigma, sd, sdd, _ = replan.phase_warp(np.array([t_s + 1e-12]), t_s, 0.6, 1.0)
    q, qd, qdd, _ = plan.sample(sigma)
    np.testing.assert_allclose(q[0], plan.q[k_s], atol=1e-9)
    np.testing.assert_allclose(qd[0] * sd[0], plan.qd[k_s], atol=1e-9)
    np.testing.assert_allclose(qdd[0] * sd[0] ** 2 + qd[0] * sdd[0], plan.qdd[k_s], atol=1e-9)
    # and the step after the splice is as smooth as the plan's own steps
    dq_new = np.abs(new.qd[k_s + 1] - new.qd[k_s]).max()
    dq_old = np.abs(plan.qd[k_s + 1] - plan.qd[k_s]).max()
    assert dq_new <= 2.0 * dq_old + 1e-12


@pytest.mark.parametrize("rate, ramp_s", [(0.6, 1.0), (0.25, 0.5), (1.0, 1.0), (0.0, 2.0)])
def test_warped_plan_is_the_numpy_one_bit_for_bit(plan, rate, ramp_s):
    k_s = plan.times.size // 3
    new = replan.warped_plan(plan, k_s, rate, ramp_s)
    old = replan_before.warped_plan(plan, k_s, rate, ramp_s)
    if rate > 0.0:  # a continuation of a continuation (the arrays it made itself)
        k2 = k_s + (new.times.size - k_s) // 2
        new = replan.warped_plan(new, k2, 0.5, 1.0)
        old = replan_before.warped_plan(old, k2, 0.5, 1.0)
    arrays = [f.name for f in dataclasses.fields(old)
              if isinstance(getattr(old, f.name), np.ndarray)]
    assert {"q", "qddd", "band_qdd", "unrealized", "band_sigma", "path_phase"} <= set(arrays)
    for name in arrays:
        a, b = getattr(new, name), getattr(old, name)
        assert a.shape == b.shape, name
        assert a.tobytes() == b.tobytes(), name
    assert new.lead_out == old.lead_out


def test_continuation_is_the_same_path_slower(plan, paper_model):
    k_s = plan.times.size // 3
    new = replan.warped_plan(plan, k_s, 0.5, 1.0)
    assert new.duration > plan.duration
    # FK of the new joint samples against FK of the old plan at the warped times
    t_new = new.times[k_s + 1::50]
    sigma, *_ = replan.phase_warp(t_new, float(plan.times[k_s]), 0.5, 1.0)
    q_old = plan.sample(np.minimum(sigma, plan.duration))[0]
    q_new = new.q[k_s + 1::50]
    for a, b in zip(q_new, q_old, strict=True):
        np.testing.assert_allclose(paper_model.end_effector_pose(a)[0],
                                   paper_model.end_effector_pose(b)[0], atol=1e-6)
    # ends at the old plan's final pose, at rest
    np.testing.assert_allclose(new.q[-1], plan.q[-1], atol=1e-12)
    assert np.abs(new.qd[-1]).max() <= np.abs(plan.qd[-1]).max() + 1e-12


def _lp_peak(E, e, lo, hi, tau):
    """The LP bound of one sample (HiGHS, ``uvms_testing.highs_minmax``)."""
    return float(ut.highs_minmax(E, e, lo, hi, tau[None])[0])


def test_retimed_rest_is_within_the_limits_by_the_lp_bound(plan, paper_model):
    e = _efficiency(paper_model, ["thruster_1", "thruster_5"])
    cfg = replan.FaultResponseConfig()
    t_report = plan.start_time + 0.4 * plan.duration
    new, decision = replan.respond(paper_model, plan, e, t_report, cfg)
    E = np.asarray(paper_model.actuator_matrix())
    lo, hi = np.asarray(paper_model.actuator_min), np.asarray(paper_model.actuator_max)
    k_s = int(round((decision.splice_time - plan.start_time) / (plan.times[1] - plan.times[0])))
    idx = np.arange(k_s, plan.times.size, 40)
    tau_old = generalized_forces(paper_model, plan.q[idx], plan.qd[idx], plan.qdd[idx])
    peak_old = max(_lp_peak(E, e, lo, hi, tau) for tau in tau_old)
    if decision.action == "keep":
        assert peak_old <= plan.config.limit_fraction + 1e-6
        pytest.skip("this plan needs no re-timing after the loss")  # pragma: no cover
    assert decision.action == "retime", decision.reason
    assert 0.0 < decision.rate < 1.0
    assert peak_old > 1.0  # at full speed the rest is beyond what the thrusters can give
    ramp_end = decision.splice_time + cfg.ramp_s - plan.start_time
    k_r = int(math.ceil(ramp_end / (new.times[1] - new.times[0])))
    idx = np.arange(k_r, new.times.size, 40)
    tau_new = generalized_forces(paper_model, new.q[idx], new.qd[idx], new.qdd[idx])
    peak_new = max(_lp_peak(E, e, lo, hi, tau) for tau in tau_new)
    # the LP bound is below the allocator's rule the planner checks with (reserve 0.8)
    assert peak_new <= plan.config.limit_fraction + 1e-6


def test_limit_scale_retimes_slower_within_the_larger_reserve(plan, paper_model):
    e = _efficiency(paper_model, ["thruster_1", "thruster_5"])
    t_report = plan.start_time + 0.4 * plan.duration
    decisions = {}
    for scale in (1.0, 0.7):
        cfg = replan.FaultResponseConfig(limit_scale=scale)
        decisions[scale] = replan.respond(paper_model, plan, e, t_report, cfg)
    (new, d7), (_, d1) = decisions[0.7], decisions[1.0]
    assert d7.action == d1.action == "retime", (d7.reason, d1.reason)
    assert d7.rate < d1.rate
    # the LP bound (HiGHS) of the rest after the ramp within 0.7 of the plan's reserve
    E = np.asarray(paper_model.actuator_matrix())
    lo, hi = np.asarray(paper_model.actuator_min), np.asarray(paper_model.actuator_max)
    dt = new.times[1] - new.times[0]
    k_r = int(math.ceil((d7.splice_time + 1.0 - plan.start_time) / dt))
    idx = np.arange(k_r, new.times.size, 40)
    tau = generalized_forces(paper_model, new.q[idx], new.qd[idx], new.qdd[idx])
    peak = max(_lp_peak(E, e, lo, hi, t) for t in tau)
    assert peak <= 0.7 * plan.config.limit_fraction + 1e-6


def test_beyond_redundancy_stops_at_rest_on_the_path(plan, paper_model):
    e = _efficiency(paper_model, ["thruster_1", "thruster_5", "thruster_2"])
    E = np.asarray(paper_model.actuator_matrix())[:6, :paper_model.n_thrusters]
    assert np.linalg.matrix_rank(E * e[:paper_model.n_thrusters]) == 5  # one direction gone
    cfg = replan.FaultResponseConfig(stop_s=4.0)
    t_report = plan.start_time + 0.4 * plan.duration
    new, decision = replan.respond(paper_model, plan, e, t_report, cfg)
    assert decision.action == "stop" and decision.lost_directions
    assert "sway" in decision.lost_directions[0] and "yaw" in decision.lost_directions[0]
    stop_s = decision.extra["stop_s"]
    assert cfg.stop_min_s - 1e-3 <= stop_s <= cfg.stop_s + 1e-3
    np.testing.assert_allclose(new.duration, decision.splice_time - plan.start_time + stop_s,
                               atol=1.5 * (plan.times[1] - plan.times[0]))
    np.testing.assert_allclose(new.qd[-1], 0.0, atol=1e-12)
    np.testing.assert_allclose(new.qdd[-1], 0.0, atol=1e-12)
    # the pose where it stops is a pose of the old plan (on the path): where the ramp of
    # the phase rate from 1 to 0 over D leaves it, D / 2 after the splice (closed form)
    t_s = decision.splice_time - plan.start_time
    q_end = plan.sample(np.array([t_s + 0.5 * (new.duration - t_s)]))[0][0]
    np.testing.assert_allclose(new.q[-1], q_end, atol=1e-6)
    d = np.abs(plan.q - new.q[-1]).max(axis=1)
    assert d.min() <= np.abs(plan.qd).max() * (plan.times[1] - plan.times[0])


def _unreachable_impulse(model, p, e, k_s, every=10):
    """Integral (N s) of the part of ``p``'s forces after ``k_s`` no bounded allocation gives.

    Oracle: the plant kernel's inverse dynamics (``w = B^-1 qdot``, ``wdot = B^-1 (qddot -
    Bdot w)``, ``tau = M wdot + xi``) and scipy's bounded least squares over the working
    actuators within their limits.
    """
    E = np.asarray(model.actuator_matrix()) * e
    lo, hi = np.asarray(model.actuator_min, float), np.asarray(model.actuator_max, float)
    lo, hi = np.where(e > 0, lo, -1e-12), np.where(e > 0, hi, 1e-12)
    idx = np.arange(k_s, p.times.size, every)
    res = []
    for k in idx:
        Binv = model.velocity_transform_inverse(p.q[k])
        w = Binv @ p.qd[k]
        wdot = Binv @ (p.qdd[k] - model.velocity_transform_dot(p.q[k], w) @ w)
        tau = model.inverse_dynamics(p.q[k], w, wdot)
        sol = lsq_linear(E, tau, bounds=(lo, hi), method="bvls")
        res.append(np.linalg.norm(E @ sol.x - tau))
    return float(np.trapezoid(res, p.times[idx]))


def test_beyond_redundancy_stop_stays_in_the_working_thrusters_range(plan, paper_model):
    e = _efficiency(paper_model, ["thruster_1", "thruster_5", "thruster_2"])
    cfg = replan.FaultResponseConfig()
    new, decision = replan.respond(paper_model, plan, e, plan.start_time + 0.4 * plan.duration,
                                   cfg)
    assert decision.action == "stop"
    k_s = int(round((decision.splice_time - plan.start_time) / (plan.times[1] - plan.times[0])))
    longest = replan.warped_plan(plan, k_s, 0.0, cfg.stop_s)
    chosen = _unreachable_impulse(paper_model, new, e, k_s)
    slow = _unreachable_impulse(paper_model, longest, e, k_s)
    # the chosen stop asks for little the working thrusters cannot give, in their limits
    # (what the longest stop on the path asks and the vehicle would drift by)
    assert chosen <= 0.6 * slow, (chosen, slow, decision.reason)
    np.testing.assert_allclose(chosen, decision.extra["stop_unreachable_impulse"],
                               rtol=0.5, atol=5.0)


@pytest.mark.parametrize("lost, expected", [
    ([], 6), (["thruster_1"], 6), (["thruster_1", "thruster_5"], 6),
    (["thruster_1", "thruster_5", "thruster_2"], 5), (["thruster_5", "thruster_6"], 5),
    (["thruster_5", "thruster_6", "thruster_7"], 4),
])
def test_lost_directions_against_the_rank(paper_model, lost, expected):
    e = _efficiency(paper_model, lost)
    nt = paper_model.n_thrusters
    E = np.asarray(paper_model.actuator_matrix())[:6, :nt]
    rank = np.linalg.matrix_rank(E * e[:nt])
    assert rank == expected
    assert len(replan.lost_directions(paper_model, e, 1e-6)) == 6 - rank


def test_healthy_plan_is_kept(plan, paper_model):
    new, decision = replan.respond(paper_model, plan, np.ones(paper_model.n_actuators),
                                   plan.start_time + 3.0, replan.FaultResponseConfig())
    assert decision.action == "keep" and new is plan


@pytest.mark.parametrize("field, value", [
    ("fault_response.mode", "sometimes"), ("fault_response.delay_s", -1.0),
    ("fault_response.min_rate", 0.0), ("fault_response.ramp_s", float("nan")),
    ("fault_response.bogus", 1.0),
])
def test_config_errors_name_the_field(field, value):
    with pytest.raises(replan.FaultResponseConfigError, match=field.replace(".", r"\.")):
        replan.FaultResponseConfig.from_parameters({field: value})
