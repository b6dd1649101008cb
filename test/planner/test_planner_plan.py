"""Plans: kinematic admissibility, periodicity, band separation, realizability, drag term."""

import numpy as np
import pytest

from uvms_model import TERM_DRAG
import uvms_planner as up

METHODS = ["udmp_partial", "udmp_total", "cmp"]


def _task_of(model, q, rows):
    return np.array([model.task_coordinates(qi)[rows] for qi in q])


@pytest.mark.parametrize("method", METHODS)
def test_forward_kinematics_follows_the_task_path(plans, paper_model, method):
    plan = plans(method=method)
    assert plan.duration == pytest.approx(3 * 10.0 + plan.lead_in + plan.lead_out)
    assert plan.lead_in == pytest.approx(5.0) and plan.lead_out == pytest.approx(5.0)
    idx = np.arange(0, plan.times.size, 25)
    # independent FK through the model's Python API
    x = _task_of(paper_model, plan.q[idx], [0, 1, 2])
    err = np.linalg.norm(x - plan.task_path[idx], axis=1)
    assert err.max() < 1e-4  # requirement: better than 1 mm over three periods
    np.testing.assert_allclose(x, plan.task_fk[idx], atol=1e-12)
    # J qd_d = xd_d
    jqd = np.array([paper_model.jacobian(plan.q[i])[:3] @ plan.qd[i] for i in idx])
    assert np.abs(jqd - plan.task_velocity[idx]).max() < 1e-3
    # reassign (default): the task path is the requested one
    np.testing.assert_allclose(plan.task_path, plan.requested_task_path, atol=0)


@pytest.mark.parametrize("method", METHODS)
def test_plan_is_periodic(plans, method):
    plan = plans(method=method)
    per = int(round(plan.period / plan.times[1]))
    end = plan.periodic_end
    last = plan.q[end]
    # vehicle and arm come back to the same configuration each period (after the first)
    assert np.abs(plan.q[end - per] - last).max() < 0.01
    assert plan.periodicity_residual == pytest.approx(np.abs(plan.q[end - per] - last).max())


def test_case_two_separates_the_bands_exactly(plans):
    plan = plans(method="udmp_total")
    assert plan.bands.names == ("vehicle", "arm")
    vehicle_band, arm_band = plan.band_qd
    assert np.all(arm_band[:, :6] == 0.0)  # the vehicle never takes high-band content ...
    assert np.all(vehicle_band[:, 6:] == 0.0)  # ... nor the arm low-band content
    np.testing.assert_allclose(vehicle_band + arm_band, plan.qd, atol=1e-12)
    # except what the planar arm could not do: reassigned to the vehicle and reported
    rep = plan.realizability
    assert rep.policy == "reassign"
    y = rep.coordinates.index("y")
    assert rep.accel_peak[1, y] > 1.0  # the lateral corner content (about 4.5 m/s^2)
    assert np.all(rep.accel_peak[0] < 1e-9)  # the vehicle can realize everything
    assert np.all(rep.lost_peak < 1e-9)


def _above_band_power(values, harmonic_cut):
    """Mean-square power of the harmonics ``r > harmonic_cut`` of one period (Parseval).

    ``values`` holds exactly one period of a periodic signal, one row per sample.
    """
    spectrum = np.fft.rfft(values, axis=0) / values.shape[0]
    power = np.abs(spectrum) ** 2
    power[1:] *= 2.0  # one-sided: each harmonic r > 0 stands for +r and -r
    return power[harmonic_cut + 1:].sum(axis=0)


def test_case_two_vehicle_band_carries_only_the_reassigned_share_above_its_band(
        plans, paper_model):
    """Issue 15: above its own harmonics, the vehicle moves only what the arm handed it.

    Independent of the planner's internals: the vehicle band's task velocity
    ``J_vehicle(q) qdot_vehicle`` from the model's Jacobian, its acceleration spectrum over
    one steady period, against the spectrum of the reassigned acceleration that the plan
    reports (``plan.unrealized[arm]``, summarised in ``realizability.accel_rms``).
    """
    plan = plans(method="udmp_total")
    dt = float(plan.times[1] - plan.times[0])
    per = int(round(plan.period / dt))
    window = slice(plan.periodic_end - per, plan.periodic_end)
    vehicle, arm = 0, 1
    cut = max(plan.bands.harmonics_of(vehicle))  # the vehicle band's top harmonic
    qd_vehicle = plan.band_qd[vehicle][window]
    jac = np.array([paper_model.jacobian(q)[:3] for q in plan.q[window]])
    v_vehicle = np.einsum("nij,nj->ni", jac, qd_vehicle)
    # d/dt of a periodic signal multiplies harmonic r by 2 pi r / T
    omega = 2.0 * np.pi * np.arange(per // 2 + 1) / plan.period
    spectrum = np.fft.rfft(v_vehicle, axis=0) / per
    power = np.abs(spectrum * omega[:, None]) ** 2
    power[1:] *= 2.0
    vehicle_above = power[cut + 1:].sum(axis=0)
    vehicle_total = power[1:].sum(axis=0)
    reassigned = plan.unrealized[arm][window]
    reassigned_above = _above_band_power(reassigned, cut)
    # the report summarises the same reassigned acceleration
    np.testing.assert_allclose(np.sqrt((plan.unrealized[arm] ** 2).mean(axis=0)),
                               plan.realizability.accel_rms[arm], rtol=1e-9, atol=1e-12)
    xy = [0, 1]  # the planar arm hands the vehicle corner content in x and y, none in z
    # the vehicle band really does carry a share above its band (this plan: 72 % / 92 % of
    # its acceleration power), and it is no more than the reassigned share (+5 %: CLIK and
    # band-exchange feedback also enter the bands, NOTES.md; the integrator's 1 ms steps)
    assert np.all(vehicle_above[xy] > 0.5 * vehicle_total[xy])
    assert np.all(vehicle_above[xy] <= 1.05 * reassigned_above[xy])
    assert np.all(vehicle_above[xy] >= 0.95 * reassigned_above[xy])


def test_case_two_vehicle_band_stays_in_band_when_the_arm_realizes_everything(plans,
                                                                              lateral_model):
    """The lateral arm realizes the sideways corners: little is left above the vehicle band."""
    plan = plans("lateral", method="udmp_total")
    dt = float(plan.times[1] - plan.times[0])
    per = int(round(plan.period / dt))
    window = slice(plan.periodic_end - per, plan.periodic_end)
    cut = max(plan.bands.harmonics_of(0))
    jac = np.array([lateral_model.jacobian(q)[:3] for q in plan.q[window]])
    v_vehicle = np.einsum("nij,nj->ni", jac, plan.band_qd[0][window])
    above = _above_band_power(v_vehicle, cut)
    total = _above_band_power(v_vehicle, 0)
    assert np.all(plan.realizability.accel_rms[1] < 1e-9)  # nothing was reassigned
    xy = [0, 1]  # (z: the vehicle band moves no z on this path)
    assert np.all(total[xy] > 1e-3)
    # what is left above the band is the CLIK and band-exchange feedback (about 1e-7)
    assert np.all(above[xy] <= 1e-4 * total[xy])


def test_filter_removes_the_unrealizable_part_and_shows_it(plans):
    plan = plans(method="udmp_total", realizability__policy="filter")
    rep = plan.realizability
    y = rep.coordinates.index("y")
    # every subsystem stays in its band: the arm band carries no vehicle motion and the
    # vehicle moves only with its own harmonics
    assert np.all(plan.band_qd[1][:, :6] == 0.0)
    # the published path is the realizable one, and the drop is visible and reported
    dev = plan.task_path - plan.requested_task_path
    assert np.abs(dev[:, y]).max() > 0.05
    np.testing.assert_allclose(np.abs(plan.task_fk - plan.requested_task_path).max(axis=0),
                               rep.deviation_peak, rtol=1e-12)
    assert np.abs(plan.task_fk - plan.task_path).max() < 1e-4


def test_lateral_joint_realizes_the_sideways_corners(plans):
    planar = plans(method="udmp_total")
    lateral = plans("lateral", method="udmp_total")
    y = planar.realizability.coordinates.index("y")
    assert lateral.realizability.accel_rms[1, y] < 0.1 * planar.realizability.accel_rms[1, y]
    assert np.abs(lateral.task_fk - lateral.task_path).max() < 1e-4


def _drag_power(model, plan):
    out = []
    for i in range(0, plan.times.size, 20):
        w = model.velocity_transform_inverse(plan.q[i]) @ plan.qd[i]
        out.append(w @ model.bias(plan.q[i], w, TERM_DRAG))
    return np.mean(out)


def test_drag_term_lowers_drag_power_without_moving_the_path(plans, paper_model):
    with_drag = plans(subsystems__vehicle__kappa=2e-3, subsystems__arm__kappa=2e-3)
    without = plans(drag__enabled=False)
    p1, p0 = _drag_power(paper_model, with_drag), _drag_power(paper_model, without)
    assert p1 < 0.97 * p0
    np.testing.assert_allclose(with_drag.task_path, without.task_path)
    assert np.abs(with_drag.task_fk - with_drag.task_path).max() < 1e-4


def _arm_sigma_min(model, plan, idx):
    """Smallest singular value of the arm band's J W^-1/2, by numpy's SVD (independent)."""
    sw = np.sqrt(plan.bands.inverse_weights[-1])
    return np.array([np.linalg.svd(model.jacobian(plan.q[i])[:3] * sw, compute_uv=False)[2]
                     for i in idx])


def test_case_one_on_the_lateral_arm_is_admissible_and_periodic(plans, lateral_model):
    """Case I used to drive this arm into its elbow singularity (PlanningError)."""
    plan = plans("lateral", method="udmp_partial")
    cfg = plan.config
    idx = np.arange(0, plan.times.size, 25)
    x = _task_of(lateral_model, plan.q[idx], [0, 1, 2])
    assert np.linalg.norm(x - plan.task_path[idx], axis=1).max() < 1e-4  # issue: 1 mm
    np.testing.assert_allclose(plan.task_path, plan.requested_task_path, atol=0)
    jqd = np.array([lateral_model.jacobian(plan.q[i])[:3] @ plan.qd[i] for i in idx])
    assert np.abs(jqd - plan.task_velocity[idx]).max() < 1e-3
    per = int(round(plan.period / plan.times[1]))
    end = plan.periodic_end
    assert np.abs(plan.q[end] - plan.q[end - per]).max() < 1e-3
    assert np.abs(plan.q[end - per] - plan.q[end - 2 * per]).max() < 1e-3
    # the avoidance keeps the arm clear of the singularity (checked by numpy's SVD) ...
    sig = _arm_sigma_min(lateral_model, plan, idx)
    np.testing.assert_allclose(sig, plan.band_sigma[-1, idx], rtol=1e-6, atol=1e-9)
    assert sig.min() > cfg.singularity_damping_threshold
    rep = plan.realizability
    assert rep.sigma_min[-1] == pytest.approx(plan.band_sigma[-1].min())
    # ... so nothing was damped, and the lateral arm realizes the whole high band
    assert np.all(rep.damping_time == 0.0) and np.all(rep.damped_peak == 0.0)
    assert np.all(rep.accel_peak < 1e-9) and np.all(rep.lost_peak < 1e-9)


def test_damping_alone_carries_case_one_through_and_reports_what_it_withheld(plans,
                                                                             lateral_model):
    # without the avoidance term the arm reaches its elbow singularity: undamped, the
    # plan diverges (with the drag term off, to a finite but absurd q: refused as well)
    for drag in (True, False):
        with pytest.raises(up.PlanningError, match="diverged"):
            plans("lateral", method="udmp_partial", singularity__avoidance_gain=0.0,
                  singularity__damping_threshold=0.0, periods=1, drag__enabled=drag)
    # ... and the damped inverse keeps the plan finite and on the path
    plan = plans("lateral", method="udmp_partial", singularity__avoidance_gain=0.0)
    rep = plan.realizability
    arm = rep.band_names.index("arm")
    assert rep.sigma_min[arm] < plan.config.singularity_damping_threshold
    assert rep.damping_time[arm] > 0.0
    assert rep.damping_peak[arm] <= plan.config.singularity_max_damping + 1e-12
    # what damping withheld is reported, and it is part of what the arm band handed on
    assert rep.damped_peak[arm].max() > 0.1
    assert np.all(rep.accel_peak[arm] >= rep.damped_peak[arm] - 1e-12)
    assert np.all(rep.lost_peak < 1e-9)  # the vehicle band realized it
    # independently: the arm band's own task acceleration falls short where it was damped
    idx = np.flatnonzero(plan.band_sigma[arm] < 0.5 * plan.config.singularity_damping_threshold)
    assert idx.size > 0
    idx = idx[::max(1, idx.size // 50)]
    x = _task_of(lateral_model, plan.q[idx], [0, 1, 2])
    assert np.linalg.norm(x - plan.task_path[idx], axis=1).max() < 1e-3  # still admissible
    np.testing.assert_allclose(plan.band_qd.sum(axis=0), plan.qd, atol=1e-12)
    assert np.abs(plan.unrealized[arm, idx]).max() > 0.0
