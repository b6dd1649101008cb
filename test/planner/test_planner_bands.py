"""Band split from bandwidths, Case I/II inverse weights, weighted pseudoinverse identities."""

from dataclasses import replace

import numpy as np
import pytest

import uvms_planner as up
from uvms_planner import kernel
from uvms_planner.bands import damping_weight, derive_bands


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
    np.testing.assert_allclose(b.inverse_weights[0], [1 / h_v] * 6 + [0.0] * 3)
    np.testing.assert_allclose(b.inverse_weights[1], [0.0] * 6 + [1 / h_a] * 3)
    assert damping_weight(0.7, 0.0) == 1.0  # exponent 0: the paper's unity weights
    cmp = derive_bands(_cfg(base_config, method="cmp"), paper_model.coordinate_names, 10.0)
    np.testing.assert_allclose(cmp.inverse_weights, np.ones((1, 9)))


def _weighted_pinv(J, winv):
    sw = np.sqrt(winv)
    ur, apinv = kernel.range_basis(np.ascontiguousarray(J * sw), 1e-3)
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
