"""Dynamics: M(q), xi(q, w), forward dynamics, against Pinocchio, energy and closed forms."""

from __future__ import annotations

import copy
from typing import Any

from model_support import (
    neutral_dict,
    pinocchio_chain,
    pinocchio_mass_matrix,
    pinocchio_q,
    random_state,
    tilted_dict,
)
import numpy as np
import pinocchio as pin  # test-only oracle (requirements-dev.txt); a missing one fails
import pytest

from uvms_model import config_from_dict, TERM_CORIOLIS, TERM_DRAG, UvmsModel

SEEDS = range(10)


# ----------------------------------------------------------------- structure of M
@pytest.mark.parametrize("seed", range(50))
def test_mass_matrix_is_symmetric_positive_definite(paper_model: UvmsModel,
                                                    seed: int) -> None:
    q, _ = random_state(paper_model, np.random.default_rng(seed))
    m = paper_model.mass_matrix(q)
    np.testing.assert_allclose(m, m.T, atol=1e-12)
    assert np.linalg.eigvalsh(m).min() > 0.0


def test_mass_matrix_depends_only_on_the_joint_angles(paper_model: UvmsModel) -> None:
    rng = np.random.default_rng(7)
    q, _ = random_state(paper_model, rng)
    q2 = q.copy()
    q2[0:6] = rng.uniform(-1, 1, 6)
    np.testing.assert_allclose(paper_model.mass_matrix(q), paper_model.mass_matrix(q2),
                               atol=1e-12)


@pytest.mark.parametrize("seed", SEEDS)
def test_coriolis_power_identity(paper_model: UvmsModel, seed: int) -> None:
    # With T = 1/2 w^T M w and no external forces, dT/dt = 0 gives
    # w^T (C(q, w) w) = 1/2 w^T Mdot w, Mdot along qdot = B w (skew-symmetry of
    # Mdot - 2C in the quadratic form, valid for quasi-velocities too).
    q, w = random_state(paper_model, np.random.default_rng(seed))
    qdot = paper_model.velocity_transform(q) @ w
    h = 1e-6
    mdot = (paper_model.mass_matrix(q + h * qdot) - paper_model.mass_matrix(q - h * qdot)) / (
        2 * h)
    cw = paper_model.coriolis(q, w)
    scale = float(w @ paper_model.mass_matrix(q) @ w)
    assert float(w @ cw) == pytest.approx(0.5 * float(w @ mdot @ w), abs=1e-7 * scale)


# ----------------------------------------------------------------- Pinocchio oracle
@pytest.fixture(scope="module")
def rigid_model(paper_dict: dict[str, Any]) -> UvmsModel:
    # An asymmetric arm (tilted joints, offsets, products of inertia) exercises every
    # term that the planar paper arm leaves at zero.
    full = UvmsModel(config_from_dict(tilted_dict(paper_dict)))
    return full.with_terms(added_mass=False, drag=False, buoyancy=False)


@pytest.mark.parametrize("seed", SEEDS)
def test_rigid_body_mass_matrix_matches_pinocchio(rigid_model: UvmsModel, seed: int) -> None:
    pm = pinocchio_chain(rigid_model)
    data = pm.createData()
    q, _ = random_state(rigid_model, np.random.default_rng(seed))
    m_pin = pinocchio_mass_matrix(pm, data, q)
    m = rigid_model.mass_matrix(q)
    np.testing.assert_allclose(m, m_pin, rtol=0, atol=1e-11 * np.abs(m_pin).max())


@pytest.mark.parametrize("seed", SEEDS)
def test_rigid_body_bias_matches_pinocchio(rigid_model: UvmsModel, seed: int) -> None:
    # Pinocchio's free-flyer velocity is [v; omega] in the body (LOCAL) frame: our w.
    pm = pinocchio_chain(rigid_model)
    data = pm.createData()
    q, w = random_state(rigid_model, np.random.default_rng(seed), speed=1.5)
    nle = pin.nonLinearEffects(pm, data, pinocchio_q(q), w)
    xi = rigid_model.bias(q, w)
    np.testing.assert_allclose(xi, nle, rtol=0, atol=1e-11 * np.abs(nle).max())
    # and the full inverse dynamics with an acceleration
    wdot = np.random.default_rng(seed + 50).uniform(-1, 1, rigid_model.dof)
    tau_pin = pin.rnea(pm, data, pinocchio_q(q), w, wdot)
    np.testing.assert_allclose(rigid_model.inverse_dynamics(q, w, wdot), tau_pin, rtol=0,
                               atol=1e-11 * np.abs(tau_pin).max())


# ----------------------------------------------------------------- energy and rest
def _energy_run(model: UvmsModel, q: np.ndarray, w: np.ndarray, dt: float,
                steps: int) -> np.ndarray:
    forces = np.zeros(model.n_actuators)
    energy = np.empty(steps + 1)
    energy[0] = model.kinetic_energy(q, w) + model.potential_energy(q)
    for i in range(steps):
        q, w = model.rk4_step(q, w, forces, dt)
        energy[i + 1] = model.kinetic_energy(q, w) + model.potential_energy(q)
    return energy


def test_energy_is_conserved_without_drag_and_actuators(neutral_model: UvmsModel) -> None:
    # Buoyancy equals weight body by body, drag off, zero actuation: T + U is a constant
    # of motion (Kirchhoff's equations in ideal fluid, added mass included). RK4 with
    # dt = 1 ms has a local error O(dt^5): the drift stays far below 1e-6.
    model = neutral_model.with_terms(drag=False)
    rng = np.random.default_rng(11)
    q, w = random_state(model, rng, speed=0.6)
    q[4] = 0.2
    energy = _energy_run(model, q, w, 1e-3, 10_000)
    kinetic0 = model.kinetic_energy(q, w)
    drift = np.abs(energy - energy[0]).max() / kinetic0
    assert drift < 1e-8, f"relative energy drift {drift:.3g}"


def test_drag_only_dissipates(paper_model: UvmsModel, neutral_model: UvmsModel) -> None:
    rng = np.random.default_rng(3)
    for _ in range(50):
        q, w = random_state(paper_model, rng, speed=2.0)
        assert float(w @ paper_model.drag(q, w)) >= 0.0
    # with drag on and no thrust, T + U of a coasting system decreases monotonically
    q, w = random_state(neutral_model, rng, speed=0.5)
    energy = _energy_run(neutral_model, q, w, 1e-3, 2000)
    assert np.all(np.diff(energy) <= 1e-9 * energy[0]) and energy[-1] < energy[0]


def test_neutrally_buoyant_system_at_rest_stays_at_rest(neutral_model: UvmsModel) -> None:
    q = np.concatenate((np.array([2.0, -1.0, 10.0, 0.0, 0.0, 0.8]), [-0.4, 0.9, 0.3]))
    w = np.zeros(neutral_model.dof)
    forces = np.zeros(neutral_model.n_actuators)
    wdot = neutral_model.forward_dynamics(q, w, forces)
    np.testing.assert_allclose(wdot, 0.0, atol=1e-12)
    q1, w1 = q, w
    for _ in range(10_000):  # 10 s
        q1, w1 = neutral_model.rk4_step(q1, w1, forces, 1e-3)
    np.testing.assert_allclose(w1, 0.0, atol=1e-10)
    np.testing.assert_allclose(q1, q, atol=1e-10)


def test_paper_system_is_close_to_neutrally_buoyant(paper_model: UvmsModel) -> None:
    # Paper Sec. 3.2: hull 1073 kg (rho V = 1073.4 kg), oil-filled links 32/21/16 kg
    # (rho pi r^2 L = 32.2/20.6/15.8 kg). The paper's masses are whole kilograms, so the
    # links are neutral to within 2 %; the hull to 0.05 %.
    margins = paper_model.buoyancy_margins()
    assert abs(margins["vehicle"]) < 5e-4
    for name in ("link_1", "link_2", "link_3"):
        assert abs(margins[name]) < 0.02, name
    # so at rest the paper's system barely moves: accelerations below 0.02 g
    q = np.concatenate((np.zeros(6), [-0.4, 0.9, 0.3]))
    wdot = paper_model.forward_dynamics(q, np.zeros(9), np.zeros(11))
    assert np.abs(wdot[0:3]).max() < 0.02 * 9.81


# ----------------------------------------------------------------- closed forms
def _hull_only(paper_dict: dict[str, Any], **vehicle: Any) -> UvmsModel:
    data = copy.deepcopy(paper_dict)
    data["uvms_model"]["arm"] = {"links": [], "end_effector": {}}
    data["uvms_model"]["vehicle"].update(vehicle)
    return UvmsModel(config_from_dict(data))


def test_munk_moment_of_the_hull(paper_dict: dict[str, Any]) -> None:
    # Pure translation (u, w): the added-mass Coriolis term gives the pitch moment
    # (m11 - m33) u w in xi (Fossen 2011 Eq. 6.45; destabilizing Munk moment).
    model = _hull_only(paper_dict, quadratic_drag=[0.0] * 6)
    u, wv = 1.2, -0.4
    xi = model.coriolis(np.zeros(6), np.array([u, 0.0, wv, 0.0, 0.0, 0.0]))
    # expected from the config numbers, not from the loaded model: Lamb's published 2:1
    # factors k1 = 0.2100, k2 = 0.7042 on the displaced mass of the semi-axes a = L/2,
    # b = D/2 (a model fed the full axes is 8x off; see test_parameters_reach_the_model)
    a, b = 2.0 / 2, 1.0 / 2
    displaced = 1025.0 * 4.0 / 3.0 * np.pi * a * b * b
    # rigid-body part vanishes for omega = 0
    np.testing.assert_allclose(xi[[0, 1, 2, 3, 5]], 0.0, atol=1e-12)
    assert xi[4] == pytest.approx((0.2100 - 0.7042) * displaced * u * wv, rel=3e-4)


def test_restoring_moment_of_the_hull(paper_dict: dict[str, Any]) -> None:
    # Neutral hull, CG below CB by zg: G = [0, 0, 0, W zg cos(theta) sin(phi),
    # W zg sin(theta), 0] (Fossen 2011 Eq. 4.6 with W = B, x_g = y_g = 0).
    model = _hull_only(paper_dict, displaced_volume=1073.0 / 1025.0)
    weight = 1073.0 * 9.81
    zg = 0.05
    for roll, pitch in [(0.3, 0.0), (0.0, -0.4), (0.2, 0.5)]:
        g = model.restoring(np.array([0, 0, 5.0, roll, pitch, 1.0]))
        expected = [0, 0, 0, weight * zg * np.cos(pitch) * np.sin(roll),
                    weight * zg * np.sin(pitch), 0]
        np.testing.assert_allclose(g, expected, atol=1e-9)


def test_hull_quadratic_drag_is_diagonal(paper_dict: dict[str, Any]) -> None:
    model = _hull_only(paper_dict)
    w = np.array([0.5, -0.2, 0.1, 0.3, -0.1, 0.2])
    quad = np.array(model.config.vehicle.quadratic_drag)
    np.testing.assert_allclose(model.drag(np.zeros(6), w), quad * np.abs(w) * w, atol=1e-12)


def test_link_strip_drag_against_quadrature(paper_model: UvmsModel) -> None:
    # Link 3 alone rotating about its joint at rate r3 with the vehicle and the other
    # joints still: cross-flow speed s |r3| at s; joint torque = c int_0^L s^3 ds r3|r3|
    # with c = 1/2 rho C_D d (Gauss-Legendre with n >= 2 nodes integrates s^3 exactly).
    q = np.concatenate((np.zeros(6), [0.3, -0.5, 0.2]))
    rate = 0.8
    w = np.zeros(9)
    w[8] = rate
    lk = paper_model.config.links[2]
    c = 0.5 * 1025.0 * lk.normal_drag_coefficient * 2 * lk.radius
    torque = paper_model.drag(q, w)[8]
    assert torque == pytest.approx(c * lk.length**4 / 4 * rate * abs(rate), rel=1e-12)


def test_forward_and_inverse_dynamics_agree(paper_model: UvmsModel) -> None:
    rng = np.random.default_rng(5)
    for _ in range(10):
        q, w = random_state(paper_model, rng)
        forces = rng.uniform(-100, 100, paper_model.n_actuators)
        wdot = paper_model.forward_dynamics(q, w, forces)
        tau = paper_model.inverse_dynamics(q, w, wdot)
        np.testing.assert_allclose(tau, paper_model.actuator_matrix() @ forces, atol=1e-9)


def test_bias_is_the_sum_of_its_terms(paper_model: UvmsModel) -> None:
    rng = np.random.default_rng(9)
    q, w = random_state(paper_model, rng)
    total = paper_model.bias(q, w)
    parts = (paper_model.bias(q, w, TERM_CORIOLIS) + paper_model.bias(q, w, TERM_DRAG)
             + paper_model.restoring(q))
    np.testing.assert_allclose(total, parts, atol=1e-10)


def test_control_terms_satisfy_eq13(paper_model: UvmsModel) -> None:
    # qddot = eta F + lambda_dot must equal d/dt(B w) = B wdot + Bdot w (Eq. 12).
    rng = np.random.default_rng(21)
    q, w = random_state(paper_model, rng)
    forces = rng.uniform(-50, 50, paper_model.n_actuators)
    terms = paper_model.control_terms(q, w)
    wdot = paper_model.forward_dynamics(q, w, forces)
    qddot = paper_model.velocity_transform(q) @ wdot + \
        paper_model.velocity_transform_dot(q, w) @ w
    np.testing.assert_allclose(terms.eta @ forces + terms.lambda_dot, qddot, atol=1e-10)
    np.testing.assert_allclose(terms.mass_matrix, paper_model.mass_matrix(q), atol=1e-12)
    np.testing.assert_allclose(terms.bias, paper_model.bias(q, w), atol=1e-12)
    np.testing.assert_allclose(paper_model.eta(q), terms.eta, atol=1e-12)
    np.testing.assert_allclose(paper_model.lambda_dot(q, w), terms.lambda_dot, atol=1e-12)


def test_neutral_dict_is_neutral(paper_dict: dict[str, Any]) -> None:
    model = UvmsModel(config_from_dict(neutral_dict(paper_dict)))
    assert max(abs(v) for v in model.buoyancy_margins().values()) < 1e-12


def test_strip_drag_quadrature_error_is_small(paper_dict: dict[str, Any]) -> None:
    # |v_n| v_n has a kink where the cross-flow changes sign, so Gauss-Legendre is not
    # exact; the paper config's 6 nodes stay within 0.5 % of a 64-node integral on the
    # joint torques (measured: median 3e-9, p95 8e-5, max 1.2e-3 over random states).
    fine = copy.deepcopy(paper_dict)
    for link in fine["uvms_model"]["arm"]["links"]:
        link["quadrature_nodes"] = 64
    reference = UvmsModel(config_from_dict(fine))
    model = UvmsModel(config_from_dict(paper_dict))
    assert {lk.quadrature_nodes for lk in model.config.links} == {6}
    rng = np.random.default_rng(0)
    worst = 0.0
    for _ in range(200):
        q, w = random_state(model, rng, speed=1.0)
        exact = reference.drag(q, w)
        worst = max(worst, float(np.abs(model.drag(q, w) - exact)[6:].max()
                                 / np.abs(exact[6:]).max()))
    assert worst < 5e-3


def test_rk4_steps_equals_repeated_steps(paper_model: UvmsModel) -> None:
    rng = np.random.default_rng(8)
    q, w = random_state(paper_model, rng)
    forces = rng.uniform(-100, 100, paper_model.n_actuators)
    q1, w1 = q, w
    for _ in range(7):
        q1, w1 = paper_model.rk4_step(q1, w1, forces, 2e-3)
    q2, w2 = paper_model.rk4_steps(q, w, forces, 2e-3, 7)
    np.testing.assert_allclose(q2, q1, rtol=0, atol=1e-14)
    np.testing.assert_allclose(w2, w1, rtol=0, atol=1e-14)
    q0, w0 = paper_model.rk4_steps(q, w, forces, 2e-3, 0)
    np.testing.assert_array_equal(q0, q)
    with pytest.raises(ValueError, match="steps"):
        paper_model.rk4_steps(q, w, forces, 2e-3, -1)


def test_inverse_dynamics_matches_euler_lagrange(paper_dict: dict[str, Any]) -> None:
    # Independent of the RNEA: Lagrange's equations in the generalized coordinates q,
    # T(q, qdot) = 1/2 qdot^T B^-T M B^-1 qdot (added mass included), U(q), by central
    # differences: tau_q = M_q qddot + Mdot_q qdot - dT/dq + dU/dq, mapped to the
    # quasi-velocities as tau_w = B^T tau_q (power: tau_w . w = tau_q . qdot).
    for data in (paper_dict, tilted_dict(paper_dict)):
        model = UvmsModel(config_from_dict(data)).with_terms(drag=False)
        rng = np.random.default_rng(1)
        for _ in range(3):
            q, _ = random_state(model, rng)
            qd = rng.uniform(-1, 1, model.dof)
            qdd = rng.uniform(-1, 1, model.dof)

            def mass_q(qq: np.ndarray, model: UvmsModel = model) -> np.ndarray:
                binv = model.velocity_transform_inverse(qq)
                return binv.T @ model.mass_matrix(qq) @ binv

            h = 1e-5
            eye = np.eye(model.dof)
            mdot = (mass_q(q + h * qd) - mass_q(q - h * qd)) / (2 * h)
            dtdq = np.array([0.5 * qd @ (mass_q(q + h * e) - mass_q(q - h * e)) @ qd
                             / (2 * h) for e in eye])
            dudq = np.array([(model.potential_energy(q + h * e)
                              - model.potential_energy(q - h * e)) / (2 * h) for e in eye])
            tau_q = mass_q(q) @ qdd + mdot @ qd - dtdq + dudq
            b = model.velocity_transform(q)
            binv = np.linalg.inv(b)
            w = binv @ qd
            wdot = binv @ (qdd - model.velocity_transform_dot(q, w) @ w)
            tau_w = model.inverse_dynamics(q, w, wdot)
            np.testing.assert_allclose(b.T @ tau_q, tau_w, rtol=0,
                                       atol=1e-7 * np.abs(tau_w).max())
            np.testing.assert_allclose(b.T @ dudq, model.restoring(q), rtol=0,
                                       atol=1e-7 * max(1.0, np.abs(dudq).max()))


def test_arm_mass_matrix_closed_form_with_added_mass(paper_model: UvmsModel) -> None:
    # Parallel joint axes (body y), straight arm (q_m = 0): each entry is the rigid
    # inertia about the joint axes plus the strip-theory fluid inertia
    # m' int d1 d2 ds (m' = rho pi r^2, d = distance of the section from each axis).
    cfg = paper_model.config
    rho = cfg.environment.water_density
    (_, l2, l3) = [lk.length for lk in cfg.links]
    (_, m2, m3) = [lk.mass for lk in cfg.links]
    (_, r2, r3) = [lk.radius for lk in cfg.links]
    ic2 = m2 * (3 * r2**2 + l2**2) / 12
    ic3 = m3 * (3 * r3**2 + l3**2) / 12
    a2, a3 = rho * np.pi * r2**2, rho * np.pi * r3**2
    q = np.zeros(9)
    m = paper_model.mass_matrix(q)
    m33 = ic3 + m3 * (l3 / 2) ** 2 + a3 * l3**3 / 3
    m22 = (ic2 + m2 * (l2 / 2) ** 2 + a2 * l2**3 / 3
           + ic3 + m3 * (l2 + l3 / 2) ** 2 + a3 * ((l2 + l3) ** 3 - l2**3) / 3)
    m23 = ic3 + m3 * (l3 / 2) * (l2 + l3 / 2) + a3 * (l2 * l3**2 / 2 + l3**3 / 3)
    assert m[8, 8] == pytest.approx(m33, rel=1e-12)
    assert m[7, 7] == pytest.approx(m22, rel=1e-12)
    assert m[7, 8] == pytest.approx(m23, rel=1e-12)
    # the last joint's entry does not depend on the configuration
    q[6:] = [0.4, -0.9, 1.3]
    assert paper_model.mass_matrix(q)[8, 8] == pytest.approx(m33, rel=1e-12)


def test_link_buoyancy_acts_at_its_centre(paper_dict: dict[str, Any]) -> None:
    # Neutral bodies; link 3's CB 0.1 m beyond its CG: with the vehicle level and the arm
    # straight, the pure couple 0.1 W3 about body y (tip up) loads every joint and the
    # vehicle's pitch equally: G = -0.1 W3 in rows pitch, joint_1..3.
    data = neutral_dict(paper_dict)
    data["uvms_model"]["vehicle"]["center_of_gravity"] = [0.0, 0.0, 0.0]
    link3 = data["uvms_model"]["arm"]["links"][2]
    link3["center_of_gravity"] = [0.5, 0.0, 0.0]
    link3["center_of_buoyancy"] = [0.6, 0.0, 0.0]
    model = UvmsModel(config_from_dict(data))
    w3 = link3["mass"] * model.config.environment.gravity
    expected = np.zeros(9)
    expected[[4, 6, 7, 8]] = -0.1 * w3
    np.testing.assert_allclose(model.restoring(np.zeros(9)), expected, atol=1e-10)


def test_bad_numbers_are_refused(paper_model: UvmsModel) -> None:
    q = np.zeros(9)
    w = np.zeros(9)
    f = np.zeros(11)
    bad = q.copy()
    bad[6] = np.nan
    with pytest.raises(ValueError, match="finite"):
        paper_model.forward_dynamics(bad, w, f)
    with pytest.raises(ValueError, match="finite"):
        paper_model.rk4_step(q, w, np.full(11, np.inf), 1e-3)
    for call in (paper_model.mass_matrix, paper_model.jacobian, paper_model.restoring):
        with pytest.raises(ValueError, match="finite"):
            call(bad)
    with pytest.raises(ValueError, match="finite"):
        paper_model.control_terms(q, bad)
    for dt in (0.0, -1e-3, np.nan):
        with pytest.raises(ValueError, match="dt"):
            paper_model.rk4_step(q, w, f, dt)
    with pytest.raises(ValueError, match="steps"):
        paper_model.rk4_steps(q, w, f, 1e-3, 2.7)  # type: ignore[arg-type]
    for terms in (0, 8, True):
        with pytest.raises(ValueError, match="terms"):
            paper_model.bias(q, w, terms)
    # the Euler-angle singularity of B(q) is refused, not stepped through
    singular = q.copy()
    singular[4] = np.pi / 2
    with pytest.raises(ValueError, match="singularity"):
        paper_model.rk4_step(singular, np.full(9, 0.1), f, 1e-3)
    near = q.copy()
    near[4] = np.pi / 2 - 1.5e-3  # |cos| 1.5e-3: accepted as input
    pitching = np.zeros(9)
    pitching[4] = 1.5  # rad/s nose up: reaches 90 deg within the 1 ms step
    with pytest.raises(ValueError, match="singularity"):
        paper_model.rk4_step(near, pitching, f, 1e-3)


def test_link_linear_drag_closed_form(paper_dict: dict[str, Any]) -> None:
    # Only link 3 has drag, linear b' per unit length (N s/m^2). Rotating joint 3 at rate
    # r: torque b' int_0^L s^2 ds r = b' L^3/3 r. Surging the level vehicle with a
    # straight arm (link 3 along body x): axial force -b' L u on the vehicle's surge row.
    data = copy.deepcopy(paper_dict)
    root = data["uvms_model"]
    root["vehicle"]["quadratic_drag"] = [0.0] * 6
    for link in root["arm"]["links"]:
        link["normal_drag_coefficient"] = 0.0
        link["axial_drag_coefficient"] = 0.0
    root["arm"]["links"][2]["linear_drag_coefficient"] = 6.0
    model = UvmsModel(config_from_dict(data))
    length = model.config.links[2].length
    w = np.zeros(9)
    w[8] = 0.7
    q = np.concatenate((np.zeros(6), [0.2, -0.4, 0.3]))
    drag = model.drag(q, w)
    assert drag[8] == pytest.approx(6.0 * length**3 / 3 * 0.7, rel=1e-12)
    w = np.zeros(9)
    w[0] = 0.5
    drag = model.drag(np.zeros(9), w)
    assert drag[0] == pytest.approx(6.0 * length * 0.5, rel=1e-12)
    # and it is linear: doubling the speed doubles the force
    np.testing.assert_allclose(model.drag(np.zeros(9), 2 * w), 2 * drag, rtol=1e-12)
