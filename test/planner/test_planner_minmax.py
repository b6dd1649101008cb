"""The min-max bound's closed form against scipy's HiGHS on the whole LP (the oracle).

The oracle is written here, on the whole ``E_eff`` (no block split, failed actuators
fixed at 0 by their bounds), independently of :func:`feasibility.minmax_bound`'s block
detection and closed forms. Random ``tau`` in the range of the working actuators,
random efficiencies (failed bracket pairs, single faults, partial efficiencies) and
random asymmetric limits.
"""

from __future__ import annotations

from hypothesis import given, HealthCheck, settings
from hypothesis import strategies as st
import numpy as np
import pytest
import uvms_testing as ut

from uvms_planner import feasibility as fz

_oracle = ut.highs_minmax


def _efficiency(draw, p, n_thrusters):
    kind = draw(st.sampled_from(["healthy", "bracket", "single", "partial", "mixed"]))
    e = np.ones(p)
    h = n_thrusters // 2
    if kind == "bracket":
        k = draw(st.integers(0, h - 1))
        e[[k, k + h]] = 0.0
    elif kind == "single":
        e[draw(st.integers(0, n_thrusters - 1))] = 0.0
    elif kind == "partial":
        for i in draw(st.lists(st.integers(0, p - 1), min_size=1, max_size=4)):
            e[i] = draw(st.floats(0.05, 1.0))
    elif kind == "mixed":
        e[draw(st.integers(0, n_thrusters - 1))] = 0.0
        e[draw(st.integers(0, p - 1))] = draw(st.floats(0.05, 1.0))
    return e


@st.composite
def _case(draw, E, base_lo, base_hi, n_thrusters):
    p = E.shape[1]
    e = _efficiency(draw, p, n_thrusters)
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    lo = -base_hi * rng.uniform(0.3, 1.5, p)  # asymmetric: |lo| != hi
    hi = base_hi * rng.uniform(0.3, 1.5, p)
    F = rng.normal(size=(12, p)) * base_hi * rng.uniform(0.05, 1.5)
    tau = F @ (E * e).T  # in the range of the working actuators
    return e, lo, hi, tau


def _check(E, e, lo, hi, tau):
    t, dem = fz.minmax_bound(E, e, lo, hi, tau)
    ref = _oracle(E, e, lo, hi, tau)
    assert np.all(np.isfinite(ref))
    np.testing.assert_allclose(t, ref, rtol=1e-9, atol=1e-12)
    # the allocation reported reaches the bound (its most loaded actuator is at t)
    np.testing.assert_allclose(np.nanmax(dem, axis=1), t, rtol=1e-9, atol=1e-12)
    assert np.all(dem[:, e == 0.0] == 0.0)


def _actuators(paper_model):
    return (paper_model.actuator_matrix(), np.asarray(paper_model.actuator_min),
            np.asarray(paper_model.actuator_max), paper_model.n_thrusters)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_closed_form_matches_highs_on_the_paper_vehicle(paper_model, data):
    E, lo, hi, nt = _actuators(paper_model)
    e, lo, hi, tau = data.draw(_case(E, lo, hi, nt))
    _check(E, e, lo, hi, tau)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_closed_form_matches_highs_on_the_lateral_arm_vehicle(lateral_model, data):
    E, lo, hi, nt = _actuators(lateral_model)
    e, lo, hi, tau = data.draw(_case(E, lo, hi, nt))
    _check(E, e, lo, hi, tau)


def test_the_paper_vehicle_takes_the_closed_form(paper_model, monkeypatch):
    """Healthy, bracket loss, partial: no HiGHS call (the fallback is not silently used)."""
    E, lo, hi, _ = _actuators(paper_model)

    def refuse(*_a, **_k):
        raise AssertionError("HiGHS called")

    monkeypatch.setattr(fz, "_highs_block", refuse)
    rng = np.random.default_rng(3)
    for e in (np.ones(11), np.r_[0, 1, 1, 1, 0, 1, 1, 1, 1, 1, 1.0],
              np.r_[1, 0.5, 1, 1, 1, 1, 0.3, 1, 1, 1, 1.0]):
        tau = rng.normal(size=(5, 11)) @ (E * e).T
        fz.minmax_bound(E, e, lo, hi, tau)


def test_a_block_with_a_two_dimensional_null_space_falls_back_to_highs(paper_model,
                                                                        monkeypatch):
    """A fifth horizontal thruster: the X, Y, N block has a 2-d null space -> HiGHS."""
    E, lo, hi, _ = _actuators(paper_model)
    extra = np.zeros((E.shape[0], 1))
    extra[[0, 1, 5], 0] = [0.3, 0.9, 0.4]
    E5 = np.hstack([E[:, :8], extra, E[:, 8:]])
    lo5, hi5 = np.insert(lo, 8, -300.0), np.insert(hi, 8, 250.0)
    calls = []
    real = fz._highs_block

    def spy(ee, *a):
        calls.append(ee.shape)
        return real(ee, *a)

    monkeypatch.setattr(fz, "_highs_block", spy)
    rng = np.random.default_rng(5)
    e = np.ones(12)
    e[6] = 0.4
    tau = rng.normal(size=(8, 12)) * 150.0 @ (E5 * e).T
    _check(E5, e, lo5, hi5, tau)
    assert calls and all(s == (3, 5) for s in calls)  # only the 2-d block went to HiGHS
    t_h, _ = fz.minmax_bound(E5, e, lo5, hi5, tau, method="highs")
    np.testing.assert_allclose(t_h, _oracle(E5, e, lo5, hi5, tau), rtol=1e-9)


def test_out_of_range_tau_is_infeasible(paper_model):
    """Thrusters 1, 2, 5 lost: 3 and 4 cannot make every X, Y, N: inf, NaN demand."""
    E, lo, hi, _ = _actuators(paper_model)
    e = np.ones(11)
    e[[0, 1, 4]] = 0.0
    rng = np.random.default_rng(7)
    tau = rng.normal(size=(6, 9)) * 100.0
    inside = rng.normal(size=(6, 11)) * 100.0 @ (E * e).T
    tau_all = np.vstack([tau, inside])
    t, dem = fz.minmax_bound(E, e, lo, hi, tau_all)
    ref = _oracle(E, e, lo, hi, tau_all)
    assert np.all(np.isinf(t[:6])) and np.all(np.isinf(ref[:6]))
    assert np.all(np.isnan(dem[:6]))
    np.testing.assert_allclose(t[6:], ref[6:], rtol=1e-9)
    # every horizontal thruster lost: X, Y, N reached by none (dead rows)
    e = np.ones(11)
    e[:4] = 0.0
    inside = rng.normal(size=(6, 11)) * 100.0 @ (E * e).T
    t, _ = fz.minmax_bound(E, e, lo, hi, np.vstack([tau, inside]))
    assert np.all(np.isinf(t[:6])) and np.all(np.isinf(_oracle(E, e, lo, hi, tau)))
    np.testing.assert_allclose(t[6:], _oracle(E, e, lo, hi, inside), rtol=1e-9)


@pytest.mark.filterwarnings("error")
def test_an_unreachable_phase_warns_nothing_and_reports_nan(paper_model):
    """The report of a phase with no feasible sample: NaN bound demand, no RuntimeWarning."""
    times = np.linspace(0.0, 1.0, 11)
    q = np.zeros((11, paper_model.dof))
    qd = np.zeros_like(q)
    qdd = np.zeros_like(q)
    qdd[:, 1] = 0.5  # sway acceleration: thrusters 3 and 4 alone couple it to yaw
    e = np.ones(11)
    e[[0, 1, 4]] = 0.0
    rep = fz.feasibility(paper_model, times, q, qd, qdd, 0.8,
                         [fz.Phase("lost", 0.0, 1.0, e)], bound=True)
    ph = rep.phases[0]
    assert ph.residual > 1e-6 and rep.unreachable
    assert np.isinf(ph.peak_bound) and np.all(np.isnan(ph.bound_demand))
