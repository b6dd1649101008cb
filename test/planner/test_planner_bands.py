"""Band split from bandwidths, Case I/II inverse weights, weighted pseudoinverse identities."""

from dataclasses import replace

import numpy as np
import pytest

import uvms_planner as up
from uvms_planner import kernel
from uvms_planner.bands import damping_weight, derive_bands


def _geometry(model):
    """The kinematics arrays ``(tree, axes, ee)`` of the model's public kernel arrays."""
    arrays = model.kernel_arrays()
    return arrays.tree, arrays.axes, arrays.ee


def _cfg(base, **over):
    params = base.to_parameters()
    params.update({k.replace("__", "."): v for k, v in over.items()})
    return up.PlannerConfig.from_parameters(params)


def test_paper_split_is_r1_equal_1(base_config, paper_model):
    b = derive_bands(base_config, paper_model.coordinate_names, 10.0)
    assert b.names == ("vehicle", "arm")
    assert b.harmonics_of(0) == [1]
    assert b.harmonics_of(1) == list(range(2, 31))


def test_longer_period_moves_harmonics_into_the_vehicle_band(base_config, paper_model):
    b = derive_bands(base_config, paper_model.coordinate_names, 30.0)
    # r / 30 s <= 0.15 Hz for r <= 4
    assert b.harmonics_of(0) == [1, 2, 3, 4]


def test_three_subsystems(base_config, paper_model):
    params = {k: v for k, v in base_config.to_parameters().items()
              if not k.startswith("subsystems.vehicle.")}
    params.update({
        "subsystems.names": ["translation", "rotation", "arm"],
        "subsystems.translation.coordinates": ["x", "y", "z"],
        "subsystems.translation.natural_frequency_hz": 0.15,
        "subsystems.translation.damping_ratio": 0.7,
        "subsystems.translation.kappa": 0.0,
        "subsystems.rotation.coordinates": ["roll", "pitch", "yaw"],
        "subsystems.rotation.natural_frequency_hz": 0.4,
        "subsystems.rotation.damping_ratio": 0.6,
        "subsystems.rotation.kappa": 0.0})
    cfg = up.PlannerConfig.from_parameters(params)
    b = derive_bands(cfg, paper_model.coordinate_names, 10.0)
    assert b.harmonics_of(0) == [1]
    assert b.harmonics_of(1) == [2, 3, 4]
    assert b.harmonics_of(2) == list(range(5, 31))
    # Case I: band k moves subsystems k..s-1
    assert np.all(b.inverse_weights[0] > 0)
    assert np.all(b.inverse_weights[1, :3] == 0) and np.all(b.inverse_weights[1, 3:] > 0)
    assert np.all(b.inverse_weights[2, :6] == 0) and np.all(b.inverse_weights[2, 6:] > 0)
    total = derive_bands(replace(cfg, method="udmp_total"), paper_model.coordinate_names, 10.0)
    assert total.n_bands == 3
    assert np.all(total.inverse_weights[1, [0, 1, 2, 6, 7, 8]] == 0)
    assert np.all(total.inverse_weights[1, 3:6] > 0)


def test_case_two_weights_and_damping_function(base_config, paper_model):
    b = derive_bands(_cfg(base_config, method="udmp_total"), paper_model.coordinate_names, 10.0)
    h_v, h_a = damping_weight(0.7, 1.0), damping_weight(0.5, 1.0)
    # the vehicle moves x, y, z, yaw (roll and pitch frozen: a level vehicle, issue 15)
    level = [1.0, 1.0, 1.0, 0.0, 0.0, 1.0]
    np.testing.assert_allclose(b.inverse_weights[0], [v / h_v for v in level] + [0.0] * 3)
    np.testing.assert_allclose(b.inverse_weights[1], [0.0] * 6 + [1 / h_a] * 3)
    assert damping_weight(0.7, 0.0) == 1.0  # exponent 0: the paper's unity weights
    cmp = derive_bands(_cfg(base_config, method="cmp"), paper_model.coordinate_names, 10.0)
    np.testing.assert_allclose(cmp.inverse_weights, [level + [1.0] * 3])


def test_rotation_length_weighs_rotations_as_speeds(base_config, paper_model):
    """``weights.rotation_length`` l: every rotation's weight times l^2, translations kept."""
    ell = 0.5
    b = derive_bands(_cfg(base_config, method="udmp_total", weights__rotation_length=ell),
                     paper_model.coordinate_names, 10.0)
    ref = derive_bands(_cfg(base_config, method="udmp_total"), paper_model.coordinate_names,
                       10.0)
    assert base_config.rotation_length == 1.0  # the default: the paper's unit weights
    np.testing.assert_allclose(b.weights[:3], ref.weights[:3], rtol=0)
    np.testing.assert_allclose(b.weights[3:], ref.weights[3:] * ell ** 2, rtol=1e-15)
    np.testing.assert_allclose(b.inverse_weights[:, :3], ref.inverse_weights[:, :3], rtol=0)
    np.testing.assert_allclose(b.inverse_weights[:, 3:], ref.inverse_weights[:, 3:] / ell ** 2,
                               rtol=1e-15)
    cmp = derive_bands(_cfg(base_config, method="cmp", weights__rotation_length=ell),
                       paper_model.coordinate_names, 10.0)
    np.testing.assert_allclose(cmp.inverse_weights[0, [5, 6, 7, 8]], 1.0 / ell ** 2)
    np.testing.assert_allclose(cmp.inverse_weights[0, :3], 1.0)


@pytest.mark.parametrize("ell", [0.5, 2.0])
def test_rotation_length_band_solution_minimises_the_squared_speeds(base_config, paper_model,
                                                                     ell):
    """The band inverse with ``l`` is the least-norm solution of ``sum h (l qdot)^2``.

    Oracle: scipy's SLSQP on that cost, written in physical units (translations in m/s,
    rotations times l in m/s), subject to ``J qdot = xdot``; the frozen coordinates stay 0.
    """
    from scipy.optimize import minimize

    cfg = _cfg(base_config, method="udmp_partial", weights__rotation_length=ell)
    b = derive_bands(cfg, paper_model.coordinate_names, 10.0)
    damping = np.array([damping_weight(0.7, 1.0)] * 6 + [damping_weight(0.5, 1.0)] * 3)
    speed_scale = np.array([1.0, 1.0, 1.0, ell, ell, ell, ell, ell, ell])
    free = b.inverse_weights[0] > 0  # the slow band of Case I moves vehicle and arm
    q = np.array([0.1, -0.2, 0.3, 0.0, 0.0, 0.4, 0.3, -0.5, 0.7])
    jac = paper_model.jacobian(q)[:3]
    xdot = np.array([0.3, -0.2, 0.1])
    pinv, _ = _weighted_pinv(jac, b.inverse_weights[0])
    ours = pinv @ xdot

    def cost(v: np.ndarray) -> float:
        return float(np.sum(damping[free] * (speed_scale[free] * v) ** 2))

    res = minimize(cost, np.zeros(free.sum()), method="SLSQP", tol=1e-14,
                   constraints=[{"type": "eq", "fun": lambda v: jac[:, free] @ v - xdot}])
    assert res.success
    np.testing.assert_allclose(ours[free], res.x, atol=1e-6)
    assert np.all(ours[~free] == 0.0)


@pytest.mark.parametrize("value", [0.0, -1.0, float("nan"), "1 m", True])
def test_rotation_length_is_validated(base_config, value):
    with pytest.raises(up.PlannerConfigError, match="weights.rotation_length"):
        _cfg(base_config, weights__rotation_length=value)


def _weighted_pinv(J, winv):
    sw = np.sqrt(winv)
    # damping off (threshold 0): the exact inverse and the range basis of the rank rule
    ur, apinv, apinv_d, _, lam2 = kernel.damped_band_inverse(np.ascontiguousarray(J * sw),
                                                             1e-3, 0.0, 0.0)
    assert lam2 == 0.0 and np.array_equal(apinv, apinv_d)
    return sw[:, None] * apinv, ur


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_weighted_pseudoinverse_identities(paper_model, seed):
    rng = np.random.default_rng(seed)
    q = np.array([0.1, -0.2, 0.3, 0.05, -0.1, 0.4, 1.0, -1.6, -0.4]) + 0.1 * rng.normal(size=9)
    J = paper_model.jacobian(q)[:3]
    winv = rng.uniform(0.2, 2.0, 9)
    Jp, ur = _weighted_pinv(J, winv)
    # closed form W^-1 J^T (J W^-1 J^T)^-1 (full rank here)
    Wi = np.diag(winv)
    np.testing.assert_allclose(Jp, Wi @ J.T @ np.linalg.inv(J @ Wi @ J.T), atol=1e-9)
    np.testing.assert_allclose(J @ Jp, np.eye(3), atol=1e-10)
    P = np.eye(9) - Jp @ J
    np.testing.assert_allclose(P @ P, P, atol=1e-10)
    np.testing.assert_allclose(J @ P, 0.0, atol=1e-10)
    # a zero inverse weight freezes its coordinate
    winv[[0, 7]] = 0.0
    Jp, _ = _weighted_pinv(J, winv)
    assert np.all(Jp[[0, 7]] == 0.0)
    np.testing.assert_allclose(J @ Jp, np.eye(3), atol=1e-10)


def test_rank_loss_of_the_planar_arm_is_detected(paper_model):
    q = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.3, 1.0, -1.6, -0.4])
    J = paper_model.jacobian(q)[:3]
    winv = np.array([0.0] * 6 + [1.0] * 3)
    Jp, ur = _weighted_pinv(J, winv)
    assert ur.shape == (3, 2)
    # the lost direction is the vehicle's lateral axis (body y in world_ned, yaw 0.3)
    lateral = np.array([-np.sin(0.3), np.cos(0.3), 0.0])
    np.testing.assert_allclose(ur.T @ lateral, 0.0, atol=1e-10)
    # against numpy's SVD of the same matrix
    s = np.linalg.svd(J * np.sqrt(winv), compute_uv=False)
    assert s[2] < 1e-12 * s[0]
    sw = np.sqrt(winv)
    np.testing.assert_allclose(Jp, sw[:, None] * np.linalg.pinv(J * sw, rcond=1e-6), atol=1e-10)


def _lateral_arm_matrix(lateral_model, q3):
    q = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.2, 0.3, -0.3, q3])
    J = lateral_model.jacobian(q)[:3]
    winv = np.array([0.0] * 6 + [1.0] * 3)  # the arm band: joints only, unit weights
    return np.ascontiguousarray(J * np.sqrt(winv))


def test_damping_schedule_is_continuous_and_bounded():
    eps, lam_max = 0.15, 0.1
    assert kernel.damping_schedule(eps, eps, lam_max) == 0.0
    assert kernel.damping_schedule(0.5, eps, lam_max) == 0.0
    assert kernel.damping_schedule(0.0, eps, lam_max) == pytest.approx(lam_max ** 2)
    assert kernel.damping_schedule(eps * (1 - 1e-9), eps, lam_max) < 1e-10
    assert kernel.damping_schedule(0.01, 0.0, lam_max) == 0.0  # threshold 0: off


def test_damped_inverse_is_the_exact_one_away_from_singularities(lateral_model):
    # the lateral arm bent at the elbow: sigma_min ~ 0.6, above the damping threshold
    a = _lateral_arm_matrix(lateral_model, -1.6)
    s = np.linalg.svd(a, compute_uv=False)
    assert s[2] > 0.3
    ur, apinv, apinv_d, smin, lam2 = kernel.damped_band_inverse(a, 1e-3, 0.15, 0.1)
    assert smin == pytest.approx(s[2], rel=1e-9) and lam2 == 0.0
    np.testing.assert_allclose(apinv_d, apinv, atol=1e-12)
    np.testing.assert_allclose(apinv_d, np.linalg.pinv(a), atol=1e-9)
    np.testing.assert_allclose(a @ apinv_d, np.eye(3), atol=1e-10)


@pytest.mark.parametrize("q3", [0.05, 1e-3, 1e-5])
def test_damped_inverse_near_the_elbow_singularity(lateral_model, q3):
    """Against the closed form A^T (A A^T + lambda^2 I)^-1 and bounded by 1/(2 lambda)."""
    eps, lam_max = 0.15, 0.1
    a = _lateral_arm_matrix(lateral_model, q3)  # almost straight elbow
    s = np.linalg.svd(a, compute_uv=False)
    ur, apinv, apinv_d, smin, lam2 = kernel.damped_band_inverse(a, 1e-6, eps, lam_max)
    assert s[2] < eps
    lam2_expected = (1 - (s[2] / eps) ** 2) * lam_max ** 2  # Chiaverini (1997)
    assert smin == pytest.approx(s[2], rel=1e-5, abs=1e-9)
    assert lam2 == pytest.approx(lam2_expected, rel=1e-6)
    closed = a.T @ np.linalg.inv(a @ a.T + lam2_expected * np.eye(3))
    np.testing.assert_allclose(apinv_d, closed, atol=1e-8)
    # bounded: the largest gain of the damped inverse is max s/(s^2 + lambda^2) <= 1/(2 lambda)
    assert np.linalg.norm(apinv_d, 2) <= 1.0 / (2.0 * np.sqrt(lam2_expected)) + 1e-9
    # the undamped one grows like 1/sigma_min
    assert np.linalg.norm(np.linalg.pinv(a), 2) == pytest.approx(1 / s[2], rel=1e-6)
    # what damping realizes: a a^# = U S^2 / (S^2 + lambda^2) U^T (the rest is reported)
    u, _, _ = np.linalg.svd(a)
    np.testing.assert_allclose(a @ apinv_d, u @ np.diag(s ** 2 / (s ** 2 + lam2_expected)) @ u.T,
                               atol=1e-8)


def test_singularity_gradient_against_finite_differences_of_numpy_svd(lateral_model):
    q = np.array([0.1, 0.0, 0.0, 0.05, -0.05, 0.2, 0.3, -0.3, -0.4])
    rows = np.array([0, 1, 2], np.int64)
    sw = np.array([0.0] * 6 + [1.0] * 3)
    m = lateral_model
    g = kernel.singularity_gradient(q, rows, sw, 1e-3, *_geometry(m))

    def smin(qq):
        return np.linalg.svd(m.jacobian(qq)[:3] * sw, compute_uv=False)[2]

    h = 1e-5
    ref = np.zeros(9)
    for i in range(6, 9):
        e = np.zeros(9)
        e[i] = h
        ref[i] = (smin(q + e) - smin(q - e)) / (2 * h)
    np.testing.assert_allclose(g, ref, atol=1e-6)
    assert g[8] < 0  # bending the elbow further (q3 more negative) moves away from sigma = 0


@pytest.mark.parametrize("which", ["paper", "lateral"])
@pytest.mark.parametrize("seed", [0, 1])
def test_fused_task_kinematics_equal_the_model(paper_model, lateral_model, which, seed):
    model = paper_model if which == "paper" else lateral_model
    rng = np.random.default_rng(seed)
    q = rng.uniform(-1.0, 1.0, model.dof)
    q[4] *= 0.5  # pitch away from the Euler singularity
    for rows in ([0, 1, 2], [0, 1, 2, 3, 4, 5], [1, 5]):
        r = np.array(rows, np.int64)
        x, jr = kernel.task_kinematics(q, r, *_geometry(model))
        np.testing.assert_allclose(x, model.task_coordinates(q)[r], atol=1e-12)
        np.testing.assert_allclose(jr, model.jacobian(q)[r], atol=1e-12)
    with pytest.raises(ValueError, match="finite"):
        q[7] = np.nan
        kernel.task_kinematics(q, np.array([0, 1, 2], np.int64), *_geometry(model))
