"""The compiled kernels against the naive numpy reference (uvms_model.reference).

The reference builds M(q) as sum_b J_b^T I_b J_b from body Jacobians (not CRBA), the
task Jacobian from world-frame Euler axes w.r.t. qdot (not via B^-1), and the bias by a
plain RNEA with 6x6 operators; agreement to ~1e-11 relative is a cross-check of the
kernels' algorithms with added mass, drag and buoyancy on, not only of the rigid-body part
that the Pinocchio tests cover. It reads the same packed parameters (``UvmsModel._pack``),
so their assembly is checked elsewhere: closed forms and Euler-Lagrange in test_dynamics.
"""

from __future__ import annotations

from typing import Any

from model_support import (
    pinocchio_chain,
    pinocchio_mass_matrix,
    pinocchio_q,
    random_state,
    tilted_dict,
)
import numpy as np
import pinocchio as pin  # test-only oracle (requirements-dev.txt); a missing one fails
import pytest

from uvms_model import config_from_dict, UvmsModel
from uvms_model.reference import ReferenceModel

SEEDS = range(10)


@pytest.fixture(scope="module")
def tilted_model(paper_dict: dict[str, Any]) -> UvmsModel:
    # Tilted joint axes, offsets, products of inertia, an off-axis CG/CB and a rotated
    # end effector, with added mass, drag and buoyancy all ON.
    data = tilted_dict(paper_dict)
    model = UvmsModel(config_from_dict(data))
    assert model.config.added_mass_enabled
    assert np.abs(model._strip).max() > 0.0 and np.abs(model._drag6).max() > 0.0
    assert model._restoring[:, 4].min() > 0.0  # buoyancy on every body
    return model


@pytest.fixture(params=["paper", "tilted"], scope="module")
def model(request: pytest.FixtureRequest, paper_model: UvmsModel,
          tilted_model: UvmsModel) -> UvmsModel:
    return paper_model if request.param == "paper" else tilted_model


def _close(actual: np.ndarray, expected: np.ndarray, rel: float) -> None:
    scale = max(float(np.abs(expected).max()), 1e-300)
    np.testing.assert_allclose(actual, expected, rtol=0, atol=rel * scale)


def _states(model: UvmsModel, seed: int, speed: float = 0.8
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    q, w = random_state(model, rng, speed=speed)
    forces = rng.uniform(-200.0, 200.0, model.n_actuators)
    return q, w, forces


@pytest.mark.parametrize("seed", SEEDS)
def test_mass_matrix(model: UvmsModel, seed: int) -> None:
    q, _, _ = _states(model, seed)
    _close(model.mass_matrix(q), ReferenceModel(model).mass_matrix(q), 1e-11)


@pytest.mark.parametrize("seed", SEEDS)
def test_bias_and_inverse_dynamics(model: UvmsModel, seed: int) -> None:
    q, w, _ = _states(model, seed, speed=1.5)
    ref = ReferenceModel(model)
    _close(model.bias(q, w), ref.bias(q, w), 1e-11)
    # the terms that the restoring part would dominate, taken on their own
    zero = np.zeros(model.dof)
    _close(model.coriolis(q, w) + model.drag(q, w), ref.bias(q, w) - ref.bias(q, zero),
           1e-10)
    wdot = np.random.default_rng(seed + 100).uniform(-1.0, 1.0, model.dof)
    _close(model.inverse_dynamics(q, w, wdot), ref.inverse_dynamics(q, w, wdot), 1e-11)


@pytest.mark.parametrize("seed", SEEDS)
def test_forward_dynamics(model: UvmsModel, seed: int) -> None:
    q, w, forces = _states(model, seed)
    _close(model.forward_dynamics(q, w, forces),
           ReferenceModel(model).forward_dynamics(q, w, forces), 1e-10)


@pytest.mark.parametrize("seed", SEEDS)
def test_control_terms(model: UvmsModel, seed: int) -> None:
    q, w, _ = _states(model, seed)
    got = model.control_terms(q, w)
    exp = ReferenceModel(model).control_terms(q, w)
    _close(got.mass_matrix, exp.mass_matrix, 1e-11)
    _close(got.bias, exp.bias, 1e-11)
    _close(got.eta, exp.eta, 1e-10)
    _close(got.lambda_dot, exp.lambda_dot, 1e-10)


@pytest.mark.parametrize("dt", [1e-3, 0.05])
@pytest.mark.parametrize("seed", SEEDS)
def test_rk4_step(model: UvmsModel, seed: int, dt: float) -> None:
    q, w, forces = _states(model, seed)
    ref = ReferenceModel(model)
    q1, w1 = model.rk4_step(q, w, forces, dt)
    q2, w2 = ref.rk4_step(q, w, forces, dt)
    # compare the increments, so the tolerance is relative to what the step changed
    _close(q1 - q, q2 - q, 1e-10)
    _close(w1 - w, w2 - w, 1e-10)


@pytest.mark.parametrize("seed", SEEDS)
def test_jacobian_and_pose(model: UvmsModel, seed: int) -> None:
    q, _, _ = _states(model, seed)
    ref = ReferenceModel(model)
    pos, rot = model.end_effector_pose(q)
    pos_ref, rot_ref = ref.end_effector_pose(q)
    np.testing.assert_allclose(pos, pos_ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(rot, rot_ref, rtol=0, atol=1e-13)
    _close(model.jacobian(q), ref.jacobian(q), 1e-11)


def test_velocity_transforms(model: UvmsModel) -> None:
    ref = ReferenceModel(model)
    for seed in SEEDS:
        q, w, _ = _states(model, seed)
        np.testing.assert_allclose(model.velocity_transform(q), ref.velocity_transform(q),
                                   rtol=0, atol=1e-13)
        np.testing.assert_allclose(model.velocity_transform_dot(q, w),
                                   ref.velocity_transform_dot(q, w), rtol=0, atol=1e-12)


# ----------------------------------------------------------------- the reference itself
def test_reference_rigid_body_part_matches_pinocchio(tilted_model: UvmsModel) -> None:
    # The reference is only a cross-check if it is right on its own: with added mass,
    # drag and buoyancy off, its M and xi must be Pinocchio's.
    rigid = tilted_model.with_terms(added_mass=False, drag=False, buoyancy=False)
    pm = pinocchio_chain(rigid)
    data = pm.createData()
    ref = ReferenceModel(rigid)
    for seed in SEEDS:
        q, w, _ = _states(rigid, seed, speed=1.5)
        m_pin = pinocchio_mass_matrix(pm, data, q)
        _close(ref.mass_matrix(q), m_pin, 1e-11)
        _close(ref.bias(q, w), pin.nonLinearEffects(pm, data, pinocchio_q(q), w), 1e-11)


def test_reference_jacobian_matches_central_differences(tilted_model: UvmsModel) -> None:
    ref = ReferenceModel(tilted_model)
    q, _, _ = _states(tilted_model, 3)
    h = 1e-6
    numeric = np.empty((6, tilted_model.dof))
    for i in range(tilted_model.dof):
        dq = np.zeros(tilted_model.dof)
        dq[i] = h
        d = ref.task_coordinates(q + dq) - ref.task_coordinates(q - dq)
        d[3:6] = np.arctan2(np.sin(d[3:6]), np.cos(d[3:6]))
        numeric[:, i] = d / (2 * h)
    np.testing.assert_allclose(ref.jacobian(q), numeric, rtol=0, atol=2e-8)
