"""Kinematics: B(q), Bdot, J(q) and Jdot qdot against finite differences and closed forms."""

from __future__ import annotations

from typing import Any

from model_support import random_state, tilted_dict
import numpy as np
import pytest

from uvms_model import config_from_dict, UvmsModel
from uvms_model import kernels as k

SEEDS = range(8)


def _task_difference(x1: np.ndarray, x0: np.ndarray) -> np.ndarray:
    d = x1 - x0
    d[3:6] = np.arctan2(np.sin(d[3:6]), np.cos(d[3:6]))  # Euler angles wrap at +-pi
    return d


@pytest.fixture(params=["paper", "tilted"], scope="module")
def any_model(request: pytest.FixtureRequest, paper_model: UvmsModel,
              paper_dict: dict[str, Any]) -> UvmsModel:
    """The planar paper arm, and one with general joint axes and a rotated end effector."""
    if request.param == "paper":
        return paper_model
    return UvmsModel(config_from_dict(tilted_dict(paper_dict)))


@pytest.mark.parametrize("seed", SEEDS)
def test_jacobian_matches_central_differences(any_model: UvmsModel, seed: int) -> None:
    paper_model = any_model
    rng = np.random.default_rng(seed)
    q, _ = random_state(paper_model, rng)
    jac = paper_model.jacobian(q)
    h = 1e-6
    numeric = np.empty_like(jac)
    for i in range(paper_model.dof):
        dq = np.zeros(paper_model.dof)
        dq[i] = h
        numeric[:, i] = _task_difference(paper_model.task_coordinates(q + dq),
                                         paper_model.task_coordinates(q - dq)) / (2 * h)
    # central differences: truncation O(h^2 |x'''|) ~ 1e-11, rounding ~ eps |x| / h ~ 1e-9
    np.testing.assert_allclose(jac, numeric, atol=2e-8)


@pytest.mark.parametrize("seed", SEEDS)
def test_jdot_qdot_matches_central_differences(any_model: UvmsModel, seed: int) -> None:
    # Along q(t) = q + t qdot (qddot = 0): d/dt [J(q(t)) qdot] = Jdot qdot.
    paper_model = any_model
    rng = np.random.default_rng(100 + seed)
    q, _ = random_state(paper_model, rng)
    qdot = rng.uniform(-0.7, 0.7, paper_model.dof)
    h = 1e-5
    numeric = (paper_model.jacobian(q + h * qdot) @ qdot
               - paper_model.jacobian(q - h * qdot) @ qdot) / (2 * h)
    np.testing.assert_allclose(paper_model.jacobian_dot_times_qdot(q, qdot), numeric,
                               atol=1e-7)


@pytest.mark.parametrize("seed", SEEDS)
def test_task_acceleration_identity(any_model: UvmsModel, seed: int) -> None:
    # xddot = J qddot + Jdot qdot, with xddot from the second difference of x(q(t)).
    paper_model = any_model
    rng = np.random.default_rng(200 + seed)
    q, _ = random_state(paper_model, rng)
    qdot = rng.uniform(-0.5, 0.5, paper_model.dof)
    qddot = rng.uniform(-0.5, 0.5, paper_model.dof)
    h = 1e-4

    def x(t: float) -> np.ndarray:
        return paper_model.task_coordinates(q + qdot * t + 0.5 * qddot * t * t)

    numeric = (_task_difference(x(h), x(0.0)) - _task_difference(x(0.0), x(-h))) / h**2
    kin = paper_model.end_effector_kinematics(q, qdot)
    np.testing.assert_allclose(kin.jacobian @ qddot + kin.jdot_qdot, numeric, atol=2e-6)


@pytest.mark.parametrize("seed", SEEDS)
def test_velocity_transform_and_its_derivative(paper_model: UvmsModel, seed: int) -> None:
    rng = np.random.default_rng(300 + seed)
    q, w = random_state(paper_model, rng)
    b = paper_model.velocity_transform(q)
    # R(Theta(t)) with Theta_dot = T omega must follow Rdot = R S(omega) (body rates)
    h = 1e-6
    qdot = b @ w
    r_plus = k.rotation_rpy(*(q[3:6] + h * qdot[3:6]))
    r_minus = k.rotation_rpy(*(q[3:6] - h * qdot[3:6]))
    r = k.rotation_rpy(*q[3:6])
    omega = w[3:6]
    skew = np.array([[0, -omega[2], omega[1]], [omega[2], 0, -omega[0]],
                     [-omega[1], omega[0], 0]])
    np.testing.assert_allclose((r_plus - r_minus) / (2 * h), r @ skew, atol=1e-8)
    np.testing.assert_allclose(b[0:3, 0:3], r, atol=1e-15)
    np.testing.assert_allclose(b[6:, 6:], np.eye(paper_model.n_joints))
    # Bdot along qdot = B w
    numeric = (paper_model.velocity_transform(q + h * qdot)
               - paper_model.velocity_transform(q - h * qdot)) / (2 * h)
    np.testing.assert_allclose(paper_model.velocity_transform_dot(q, w), numeric, atol=1e-7)
    np.testing.assert_allclose(paper_model.velocity_transform_inverse(q) @ b,
                               np.eye(paper_model.dof), atol=1e-12)


def test_rotation_convention_is_zyx_body_to_world() -> None:
    # yaw 90 deg: body x (forward) points East (world y in NED)
    r = k.rotation_rpy(0.0, 0.0, np.pi / 2)
    np.testing.assert_allclose(r @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-15)
    # pitch +30 deg: nose up, body x has negative world z (up in NED)
    r = k.rotation_rpy(0.0, np.radians(30), 0.0)
    assert (r @ [1.0, 0.0, 0.0])[2] == pytest.approx(-0.5)
    rpy = np.array([0.3, -0.7, 2.5])
    np.testing.assert_allclose(k.rpy_from_rotation(k.rotation_rpy(*rpy)), rpy, atol=1e-14)


def test_planar_arm_end_effector_closed_form(paper_model: UvmsModel) -> None:
    # Vehicle at the origin, level: EE = mount + sum L_i (cos s_i, 0, -sin s_i),
    # s_i = q_1 + ... + q_i (joint axes along body y, links along their x axes).
    angles = np.array([0.4, -1.1, 0.7])
    q = np.concatenate((np.zeros(6), angles))
    cum = np.cumsum(angles)
    expected = np.array([0.7, 0.0, 0.36]) + np.array(
        [np.cos(cum).sum(), 0.0, -np.sin(cum).sum()])
    pos, rot = paper_model.end_effector_pose(q)
    np.testing.assert_allclose(pos, expected, atol=1e-14)
    np.testing.assert_allclose(rot, k.rotation_rpy(0.0, cum[-1], 0.0), atol=1e-14)
    # the vehicle pose moves the whole arm rigidly
    q2 = q.copy()
    q2[0:6] = [1.0, -2.0, 3.0, 0.1, -0.2, 0.3]
    r0 = k.rotation_rpy(0.1, -0.2, 0.3)
    pos2, rot2 = paper_model.end_effector_pose(q2)
    np.testing.assert_allclose(pos2, q2[0:3] + r0 @ expected, atol=1e-13)
    np.testing.assert_allclose(rot2, r0 @ rot, atol=1e-14)


def test_link_poses_chain(paper_model: UvmsModel) -> None:
    q = np.concatenate((np.zeros(6), [0.3, 0.2, -0.1]))
    pos, rot = paper_model.link_poses(q)
    assert pos.shape == (5, 3) and rot.shape == (5, 3, 3)
    for b in range(1, 4):  # consecutive joints are one link length (1 m) apart
        assert np.linalg.norm(pos[b + 1] - pos[b]) == pytest.approx(1.0)
    np.testing.assert_allclose(pos[1], [0.7, 0.0, 0.36])


def test_shape_errors_name_the_argument(paper_model: UvmsModel) -> None:
    with pytest.raises(ValueError, match=r"q: expected shape \(9,\)"):
        paper_model.jacobian(np.zeros(8))
    with pytest.raises(ValueError, match="forces"):
        paper_model.forward_dynamics(np.zeros(9), np.zeros(9), np.zeros(9))


def test_inputs_of_any_layout_give_the_same_result(paper_model: UvmsModel) -> None:
    # strided, read-only, integer and list inputs are copied to the compiled layout
    rng = np.random.default_rng(4)
    q, w = random_state(paper_model, rng)
    expected = paper_model.forward_dynamics(q, w, np.zeros(11))
    compiled = list(k.forward_dynamics.signatures)
    strided = np.zeros(18)
    strided[::2] = q
    frozen = q.copy()
    frozen.setflags(write=False)
    for variant in (strided[::2], frozen, list(q)):
        np.testing.assert_array_equal(
            paper_model.forward_dynamics(variant, w, np.zeros(11)), expected)
    np.testing.assert_array_equal(paper_model.forward_dynamics(q, w, [0] * 11), expected)
    assert list(k.forward_dynamics.signatures) == compiled  # no run-time recompilation


@pytest.mark.parametrize("pitch", [0.0, 0.3, -1.2, 1.55])
def test_plant_qdot_from_the_rotation_matches_b_of_q(paper_model: UvmsModel,
                                                     pitch: float) -> None:
    # The RK4 kernels take qdot = B(q) w from the rotation the forward dynamics computed
    # (one square root for T(Theta) instead of six trigonometric calls): it must be the
    # explicit B(q) of Eq. 11, built from sines and cosines, up to pitch 89 deg.
    rng = np.random.default_rng(7)
    for _ in range(20):
        q, w = random_state(paper_model, rng)
        q[3] = rng.uniform(-np.pi, np.pi)
        q[4] = pitch
        q[5] = rng.uniform(-np.pi, np.pi)
        nb = paper_model.n_joints + 1
        rot_world = np.empty((nb + 1, 3, 3))
        k.kinematics(q, paper_model._tree, paper_model._axes, paper_model._ee,
                     np.empty((nb + 1, 4, 3)), rot_world, np.empty((nb + 1, 3)))
        out = np.empty(paper_model.dof)
        k._qdot_from_rotation(q, w, rot_world, out)
        expected = paper_model.velocity_transform(q) @ w
        np.testing.assert_allclose(out, expected, rtol=1e-12,
                                   atol=1e-13 / np.cos(pitch) ** 2 * np.abs(w).max())
