"""Water current in uvms_model: relative velocity in drag and added mass (hull and links).

Oracles: the zero-current model (Galilean invariance: a steady uniform current only
shifts the motion by ``v_c t``), a closed-form drift of a neutral hull under quadratic
drag, and the equilibrium of a neutral vehicle-manipulator moving with the water."""

import dataclasses

import numpy as np
import pytest
from sim_support import make_config, neutral

from uvms_model import kernels as k
from uvms_sim import Plant

C = np.array([0.4, -0.25, 0.1])  # world_ned, m/s


def test_zero_current_is_bit_identical_to_still_water(model):
    rng = np.random.default_rng(0)
    q = np.concatenate([rng.normal(0, 0.3, 6), [1.0, -1.6, -0.4]])
    w = rng.normal(0, 0.3, model.dof)
    f = rng.normal(0, 50, model.n_actuators)
    np.testing.assert_array_equal(model.forward_dynamics(q, w, f),
                                  model.forward_dynamics(q, w, f, current=np.zeros(3)))
    np.testing.assert_array_equal(model.bias(q, w), model.bias(q, w, current=[0, 0, 0]))


def test_current_enters_drag_and_added_mass_not_restoring_or_mass(model):
    rng = np.random.default_rng(1)
    q = np.concatenate([rng.normal(0, 0.3, 6), [1.0, -1.6, -0.4]])
    w = rng.normal(0, 0.3, model.dof)
    # restoring does not depend on the flow
    np.testing.assert_array_equal(model.bias(q, w, k.TERM_RESTORING, current=C),
                                  model.bias(q, w, k.TERM_RESTORING))
    # drag with current = drag of the relative velocity; for the hull alone (no arm) that
    # is the still-water drag of w - [R^T v_c; 0]
    hull = dataclasses.replace(model.config, links=())
    from uvms_model import UvmsModel

    hm = UvmsModel(hull)
    R = k.rotation_rpy(q[3], q[4], q[5])
    wr = w[:6].copy()
    wr[:3] -= R.T @ C
    np.testing.assert_allclose(hm.drag(q[:6], w[:6], current=C), hm.drag(q[:6], wr),
                               rtol=1e-12, atol=1e-12)
    # the links see the current too: arm drag changes
    assert not np.allclose(model.drag(q, w, current=C)[6:], model.drag(q, w)[6:])
    # the added-mass (Coriolis) term changes, the rigid-body one alone would not
    no_am = model.with_terms(added_mass=False)
    np.testing.assert_allclose(no_am.coriolis(q, w, current=C), no_am.coriolis(q, w),
                               rtol=1e-12, atol=1e-9)
    assert not np.allclose(model.coriolis(q, w, current=C), model.coriolis(q, w))


@pytest.mark.parametrize('with_arm', [True, False])
def test_galilean_invariance_against_the_zero_current_model(model, with_arm):
    """With current v_c from (q0, w0) == still water from the relative velocity, + v_c t."""
    m = model if with_arm else neutral(model, links=False)
    dof = m.dof
    q0 = np.zeros(dof)
    q0[3:6] = [0.1, -0.05, 0.3]
    if with_arm:
        q0[6:] = [1.0, -1.6, -0.4]
    w0 = np.zeros(dof)
    w0[:6] = [0.3, 0.0, 0.1, 0.0, 0.05, 0.1]
    if with_arm:
        w0[6:] = [0.2, -0.1, 0.3]
    F = np.zeros(m.n_actuators)
    F[:4] = [100.0, -50.0, 80.0, 0.0]
    R0 = k.rotation_rpy(*q0[3:6])
    wr0 = w0.copy()
    wr0[:3] -= R0.T @ C
    dt, steps = 1e-3, 2000
    qa, wa = m.rk4_steps(q0, w0, F, dt, steps, current=C)
    qb, wb = m.rk4_steps(q0, wr0, F, dt, steps)
    t = dt * steps
    np.testing.assert_allclose(qa[:3], qb[:3] + C * t, atol=1e-8)
    np.testing.assert_allclose(qa[3:], qb[3:], atol=1e-8)
    Rt = k.rotation_rpy(*qa[3:6])
    np.testing.assert_allclose(wa[:3], wb[:3] + Rt.T @ C, atol=1e-8)
    np.testing.assert_allclose(wa[3:], wb[3:], atol=1e-8)
    assert np.linalg.norm(qb[:3] + C * t - qa[:3]) < 1e-8
    assert np.linalg.norm(qa[:3] - q0[:3]) > 0.5  # it did drift


def test_neutral_hull_drifts_to_the_current_closed_form(model):
    """Surge only: (m + X_udot) udot = -d |u - c| (u - c)  =>  u(t) = c - c / (1 + k c t)."""
    hull = neutral(model, links=False, cg_at_cb=True)
    veh = hull.config.vehicle
    c = 0.5
    mass = veh.mass + veh.added_mass[0]  # config numbers, not the packed arrays
    kk = veh.quadratic_drag[0] / mass
    q, w = np.zeros(6), np.zeros(6)
    F = np.zeros(hull.n_actuators)
    us = []
    for _ in range(30):
        q, w = hull.rk4_steps(q, w, F, 1e-3, 1000, current=[c, 0.0, 0.0])
        us.append(w.copy())
    us = np.array(us)
    t = np.arange(1, 31)
    np.testing.assert_allclose(us[:, 0], c - c / (1.0 + kk * c * t), rtol=1e-9)
    np.testing.assert_allclose(us[:, 1:], 0.0, atol=1e-12)


def test_neutral_uvms_moves_with_the_water(model, sim_params):
    """A neutral, unactuated UVMS moving with the current stays so; from rest it drifts
    toward the current's velocity (plant, default integrator, arm included)."""
    m = neutral(model)
    c = [0.3, 0.2, 0.0]
    cfg = make_config(sim_params, **{'noise.enabled': False, 'thrusters.model': 'ideal',
                                     'joints.model': 'ideal', 'current.velocity_ned': c})
    start = Plant(m, cfg)
    q0, _ = start.true_state()
    # let the arm's restoring couple settle first (links: CG = CB, neutral: no couple)
    w0 = np.zeros(m.dof)
    w0[:3] = k.rotation_rpy(*q0[3:6]).T @ np.array(c)
    moving = Plant(m, make_config(sim_params, **{
        'noise.enabled': False, 'thrusters.model': 'ideal', 'joints.model': 'ideal',
        'current.velocity_ned': c, 'initial_w': w0.tolist()}))
    zero = np.zeros(m.n_actuators)
    for _ in range(200):
        moving.advance(zero)
    q, w = moving.true_state()
    R = k.rotation_rpy(*q[3:6])
    np.testing.assert_allclose(R @ w[:3], c, atol=1e-6)
    np.testing.assert_allclose(q[:3], np.array(c) * 2.0, atol=1e-5)

    errors = []
    for _ in range(20):
        for _ in range(100):
            start.advance(zero)
        q, w = start.true_state()
        errors.append(np.linalg.norm(k.rotation_rpy(*q[3:6]) @ w[:3] - c))
    assert errors[-1] < 0.6 * np.linalg.norm(c) and errors[-1] < 0.6 * errors[0]
