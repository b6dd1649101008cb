"""The plant core: integrator order, energy, thruster dynamics, faults, noise, health
monitor, commands, determinism. Oracles are closed forms and conservation laws."""

import math

import numpy as np
import pytest
from sim_support import make_config

from uvms_sim import CommandValidator, Plant, plant_model, SimConfigError

QUIET = {'noise.enabled': False}


def quiet_plant(model, sim_params, **over):
    return Plant(model, make_config(sim_params, **{**QUIET, **over}))


# ---------------------------------------------------------------- integrator
def _final_state(model, sim_params, integrator, rate):
    plant = quiet_plant(model.with_terms(drag=False), sim_params, integrator=integrator,
                        plant_rate_hz=rate, control_rate_hz=10.0,
                        **{'thrusters.model': 'first_order', 'joints.time_constant_s': 0.1,
                           'initial_w':
                           [0.3, 0.1, -0.1, 0.05, -0.05, 0.2, 0.5, -0.4, 0.3]})
    cmd = np.array([150.0, -100.0, 80.0, 60.0, 50.0, -40.0, 30.0, 20.0, 20.0, -10.0, 5.0])
    for _ in range(10):
        plant.advance(cmd, 0.1)
    q, w = plant.true_state()
    return np.concatenate([q, w, plant.actuator_state()])


@pytest.mark.parametrize(('integrator', 'order', 'rates'), [
    ('rk4', 4, (40.0, 80.0, 160.0)),
    ('heun', 2, (400.0, 800.0, 1600.0)),
    ('euler', 1, (400.0, 800.0, 1600.0)),
])
def test_integrator_convergence_order(model, sim_params, integrator, order, rates):
    ref = _final_state(model, sim_params, 'rk4', 8000.0)
    errors = [np.max(np.abs(_final_state(model, sim_params, integrator, r) - ref))
              for r in rates]
    observed = [math.log2(a / b) for a, b in zip(errors, errors[1:], strict=False)]
    assert all(order - 0.3 < p < order + 0.4 for p in observed), (errors, observed)


def test_default_step_is_converged(model, sim_params):
    """1 kHz RK4 against 8 kHz: the default step's error is far below sensor noise."""
    fine = _final_state(model, sim_params, 'rk4', 8000.0)
    default = _final_state(model, sim_params, 'rk4', 1000.0)
    assert np.max(np.abs(default - fine)) < 1e-8


def test_energy_conserved_without_dissipation(model, sim_params):
    m = model.with_terms(drag=False)
    plant = quiet_plant(m, sim_params, **{'thrusters.model': 'ideal', 'joints.model': 'ideal',
                                          'initial_w': [0.3, 0.1, -0.1, 0.05, -0.05, 0.2,
                                                        0.5, -0.4, 0.3]})

    def energy():
        q, w = plant.true_state()
        return m.kinetic_energy(q, w) + m.potential_energy(q)

    e0 = energy()
    zero = np.zeros(m.n_actuators)
    drift = []
    for _ in range(300):  # 3 s
        plant.advance(zero)
        drift.append(energy() - e0)
    kinetic0 = m.kinetic_energy(*plant.true_state())
    assert kinetic0 > 1.0  # something moves
    assert np.max(np.abs(drift)) < 1e-7 * max(abs(e0), kinetic0)


def test_energy_balance_with_work_of_the_actuators(model, sim_params):
    """dE/dt = w . E F (no drag): the energy gained equals the work of the joint torques."""
    m = model.with_terms(drag=False)
    plant = quiet_plant(m, sim_params, plant_rate_hz=4000.0,
                        **{'thrusters.model': 'ideal', 'joints.model': 'ideal'})
    F = np.zeros(m.n_actuators)
    F[8:] = [40.0, -20.0, 10.0]
    F[0] = 200.0
    E = m.actuator_matrix()
    q, w = plant.true_state()
    e0 = m.kinetic_energy(q, w) + m.potential_energy(q)
    power = [float(w @ E @ F)]
    for _ in range(100):  # 1 s, trapezoid rule on the power at 100 Hz samples is coarse:
        plant.advance(F)  # use Simpson over the sampled power instead
        q, w = plant.true_state()
        power.append(float(w @ E @ F))
    e1 = m.kinetic_energy(q, w) + m.potential_energy(q)
    p = np.array(power)
    h = 0.01
    work = h / 3.0 * (p[0] + p[-1] + 4.0 * p[1:-1:2].sum() + 2.0 * p[2:-1:2].sum())
    assert work > 10.0
    assert e1 - e0 == pytest.approx(work, rel=1e-5)


# ---------------------------------------------------------------- actuators
def test_yoerger_step_response_matches_closed_form(model, sim_params):
    """Omega' = alpha (T_c/C_t - Omega^2) from rest: T = T_c tanh^2(alpha Omega_ss t)."""
    plant = quiet_plant(model, sim_params)
    cfg = plant.config.thrusters
    cmd = np.zeros(model.n_actuators)
    cmd[:8] = [300.0, 100.0, 20.0, 400.0, 150.0, 50.0, 200.0, 10.0]
    times, thrust = [], []
    for _ in range(100):
        plant.advance(cmd)
        times.append(plant.time)
        thrust.append(plant.applied_efforts()[:8])
    t = np.array(times)[:, None]
    omega_ss = np.sqrt(cmd[:8] / np.array(cfg.thrust_coefficient))
    expected = cmd[:8] * np.tanh(np.array(cfg.alpha) * omega_ss * t) ** 2
    np.testing.assert_allclose(np.array(thrust), expected, rtol=1e-7, atol=1e-9)
    # the documented rise constant 1/(alpha Omega_ss): 0.1 s at 400 N
    assert 1.0 / (cfg.alpha[3] * omega_ss[3]) == pytest.approx(0.1, rel=0.02)


def test_first_order_step_response_and_time_constant(model, sim_params):
    plant = quiet_plant(model, sim_params, **{'thrusters.model': 'first_order',
                                              'thrusters.first_order.time_constant_s': 0.25})
    cmd = np.zeros(model.n_actuators)
    cmd[:8] = 100.0
    cmd[8:] = [50.0, -30.0, 10.0]
    out = []
    for _ in range(200):
        plant.advance(cmd)
        out.append(plant.applied_efforts())
    t = 0.01 * np.arange(1, 201)[:, None]
    tau = np.array([0.25] * 8 + [0.02] * 3)
    np.testing.assert_allclose(np.array(out), cmd * (1.0 - np.exp(-t / tau)), rtol=1e-7,
                               atol=1e-9)
    i_tau = 24  # t = 0.25 s: 63.2 % of the step
    assert out[i_tau][0] == pytest.approx(100.0 * (1 - math.exp(-1.0)), rel=1e-8)


def test_applied_efforts_never_exceed_limits(model, sim_params):
    for kind in ('yoerger', 'first_order', 'ideal'):
        plant = quiet_plant(model, sim_params, **{'thrusters.model': kind})
        rng = np.random.default_rng(3)
        for _ in range(30):
            cmd = rng.uniform(-3, 3, model.n_actuators) * model.actuator_max
            plant.advance(cmd)
            applied = plant.applied_efforts()
            assert np.all(applied <= model.actuator_max + 1e-12)
            assert np.all(applied >= model.actuator_min - 1e-12)


def test_failed_thruster_produces_zero_from_the_call(model, sim_params):
    plant = quiet_plant(model, sim_params)
    cmd = np.full(model.n_actuators, 100.0)
    for _ in range(50):
        plant.advance(cmd)
    assert plant.applied_efforts()[0] > 90.0
    plant.set_actuator_efficiency('thruster_1', 0.0)
    assert plant.applied_efforts()[0] == 0.0  # at once, before any step
    assert plant.applied_efforts()[1] > 90.0
    for _ in range(5):
        plant.advance(cmd)
        assert plant.applied_efforts()[0] == 0.0
    plant.set_actuator_efficiency('thruster_1', 0.5)
    assert plant.applied_efforts()[0] == pytest.approx(0.5 * plant.applied_efforts()[1])
    with pytest.raises(ValueError, match='in \\[0, 1\\]'):
        plant.set_actuator_efficiency('thruster_1', 1.5)
    with pytest.raises(ValueError, match='unknown actuator'):
        plant.set_actuator_efficiency('thruster_9', 0.0)


def test_failed_thruster_changes_the_motion(model, sim_params):
    """A failed thruster's force really is missing from the dynamics (not only reported)."""
    a = quiet_plant(model, sim_params, **{'thrusters.model': 'ideal'})
    b = quiet_plant(model, sim_params, **{'thrusters.model': 'ideal'})
    b.set_actuator_efficiency('thruster_1', 0.0)
    c = quiet_plant(model, sim_params, **{'thrusters.model': 'ideal'})
    cmd = np.zeros(model.n_actuators)
    cmd[0] = 100.0
    for _ in range(20):
        a.advance(cmd)
        b.advance(cmd)
        c.advance(np.zeros(model.n_actuators))
    np.testing.assert_array_equal(b.true_state()[0], c.true_state()[0])
    assert not np.allclose(a.true_state()[0], c.true_state()[0], atol=1e-4)


# ---------------------------------------------------------------- health monitor
def test_health_monitor_delay_and_off(model, sim_params):
    plant = quiet_plant(model, sim_params, fault_detection_delay_s=0.05)
    zero = np.zeros(model.n_actuators)
    plant.advance(zero)
    plant.set_actuator_efficiency('thruster_5', 0.0)
    plant.set_actuator_efficiency('thruster_2', 0.8)  # partial, above the flag: no report
    seen = []
    for _ in range(10):
        seen.append((round(plant.time, 6), plant.due_fault_reports()))
        plant.advance(zero)
    due = [(t, r) for t, r in seen if r]
    assert due == [(0.06, [('thruster_5', 0.0)])]
    plant.set_actuator_efficiency('thruster_5', 1.0)
    for _ in range(5):
        plant.advance(zero)
    assert plant.due_fault_reports() == [('thruster_5', 1.0)]

    instant = quiet_plant(model, sim_params)
    instant.set_actuator_efficiency('joint_2', 0.0)
    assert instant.due_fault_reports() == [('joint_2', 0.0)]
    assert instant.due_fault_reports() == []

    never = quiet_plant(model, sim_params, fault_detection_delay_s='off')
    never.set_actuator_efficiency('thruster_1', 0.0)
    for _ in range(10):
        never.advance(zero)
        assert never.due_fault_reports() == []


# ---------------------------------------------------------------- sensors
def test_noise_mean_and_sd_match_config(model, sim_params):
    plant = Plant(model, make_config(sim_params))
    q, w = plant.true_state()
    n = 20000
    draws = np.array([np.concatenate(plant.measure()) - np.concatenate([q, w])
                      for _ in range(n)])
    nz = plant.config.noise
    dof = model.dof
    mean = np.array([nz.position_mean_m] * 3 + [nz.angle_mean_rad] * (dof - 3)
                    + [nz.linear_velocity_mean_mps] * 3
                    + [nz.angular_velocity_mean_radps] * (dof - 3))
    sd = np.array([nz.position_sd_m] * 3 + [nz.angle_sd_rad] * (dof - 3)
                  + [nz.linear_velocity_sd_mps] * 3 + [nz.angular_velocity_sd_radps] * (dof - 3))
    np.testing.assert_allclose(draws.mean(axis=0), mean, atol=5 * float(sd.max()) / math.sqrt(n))
    np.testing.assert_allclose(draws.std(axis=0), sd, rtol=5 / math.sqrt(2 * n))
    # independent components (no shared draw between coordinates)
    corr = np.corrcoef(draws.T)
    assert np.max(np.abs(corr - np.eye(2 * dof))) < 0.05


def test_noise_is_seeded_and_off_switch(model, sim_params):
    a = Plant(model, make_config(sim_params, **{'noise.seed': 7}))
    b = Plant(model, make_config(sim_params, **{'noise.seed': 7}))
    c = Plant(model, make_config(sim_params, **{'noise.seed': 8}))
    ma, mb, mc = (np.concatenate(p.measure()) for p in (a, b, c))
    np.testing.assert_array_equal(ma, mb)
    assert not np.array_equal(ma, mc)
    off = quiet_plant(model, sim_params)
    np.testing.assert_array_equal(np.concatenate(off.measure()),
                                  np.concatenate(off.true_state()))


# ---------------------------------------------------------------- commands, determinism
def test_command_validator():
    names = ['thruster_1', 'thruster_2', 'joint_1']
    v = CommandValidator(names)
    ok = v.check(['joint_1', 'thruster_1', 'thruster_2'], [3.0, 1.0, 2.0])
    assert ok.accepted
    np.testing.assert_array_equal(ok.command, [1.0, 2.0, 3.0])
    for nm, eff, why in [
        (names, [1.0, float('nan'), 0.0], 'non-finite effort for thruster_2'),
        (names, [1.0, 2.0], '2 efforts for 3 names'),
        (['thruster_1', 'thruster_2', 'joint_9'], [0.0] * 3, 'unknown actuator'),
        (['thruster_1', 'thruster_1', 'joint_1'], [0.0] * 3, 'duplicate'),
        (['thruster_1', 'thruster_2'], [0.0] * 2, 'missing actuator'),
        (names, ['a', 'b', 'c'], 'not numbers'),
    ]:
        result = v.check(nm, eff)
        assert not result.accepted and why in result.reason and result.command is None


def test_plant_refuses_bad_commands_and_durations(model, sim_params):
    plant = quiet_plant(model, sim_params)
    with pytest.raises(ValueError, match='finite'):
        plant.advance(np.full(model.n_actuators, np.nan))
    with pytest.raises(ValueError, match='finite efforts'):
        plant.advance(np.zeros(3))
    with pytest.raises(ValueError, match='duration'):
        plant.advance(np.zeros(model.n_actuators), 0.02)
    assert plant.time == 0.0


def test_a_refused_command_changes_nothing_and_read_only_commands_work(model, sim_params):
    # the kernel advances the plant in place, all or nothing: a command it refuses leaves
    # state, actuator states, held command and applied efforts exactly as they were
    plant = quiet_plant(model, sim_params)
    cmd = np.linspace(-20.0, 20.0, model.n_actuators)
    plant.advance(cmd)
    before = (*plant.true_state(), plant.actuator_state(), plant.commanded(),
              plant.applied_efforts(), plant.time)
    bad = cmd.copy()
    bad[3] = np.inf
    with pytest.raises(ValueError, match='finite'):
        plant.advance(bad)
    after = (*plant.true_state(), plant.actuator_state(), plant.commanded(),
             plant.applied_efforts(), plant.time)
    for a, b in zip(before, after, strict=True):
        np.testing.assert_array_equal(a, b)
    # a read-only view (as from a message buffer) and a list give the same step
    frozen = cmd.copy()
    frozen.setflags(write=False)
    twin = quiet_plant(model, sim_params)
    twin.advance(cmd)
    plant.advance(frozen)
    twin.advance(cmd.tolist())
    np.testing.assert_array_equal(plant.true_state()[0], twin.true_state()[0])
    np.testing.assert_array_equal(plant.commanded(), np.clip(cmd, model.actuator_min,
                                                              model.actuator_max))


def test_same_seed_same_ground_truth_bit_for_bit(model, sim_params):
    cfg = make_config(sim_params, **{'current.velocity_ned': [0.2, -0.1, 0.0],
                                     'model_error.mode': 'perturbed'})
    runs = []
    for _ in range(2):
        plant = Plant(plant_model(model, cfg), cfg)
        trace = []
        for k in range(50):
            q_m, w_m = plant.measure()
            cmd = np.zeros(model.n_actuators)
            cmd[:8] = 50.0 * np.sin(0.1 * k + np.arange(8)) - 100.0 * q_m[0]
            plant.advance(cmd)
            trace.append(np.concatenate(plant.true_state()))
        runs.append(np.array(trace))
    np.testing.assert_array_equal(runs[0], runs[1])


def test_model_error_perturbs_the_plant(model, sim_params):
    cfg = make_config(sim_params, **{'model_error.mode': 'perturbed',
                                     'model_error.scale': 0.1})
    pm = plant_model(model, cfg)
    assert pm.config.vehicle.mass != model.config.vehicle.mass
    assert abs(pm.config.vehicle.mass / model.config.vehicle.mass - 1.0) <= 0.1
    assert plant_model(model, make_config(sim_params)) is model


def test_reset_restores_initial_state_keeps_time_and_faults(model, sim_params):
    plant = quiet_plant(model, sim_params)
    plant.set_actuator_efficiency('thruster_3', 0.0)
    q0, w0 = plant.true_state()
    for _ in range(20):
        plant.advance(np.full(model.n_actuators, 100.0))
    assert not np.allclose(plant.true_state()[0], q0)
    t = plant.time
    plant.reset()
    np.testing.assert_array_equal(plant.true_state()[0], q0)
    np.testing.assert_array_equal(plant.true_state()[1], w0)
    np.testing.assert_array_equal(plant.applied_efforts(), np.zeros(model.n_actuators))
    assert plant.time == t and plant.efficiency()[2] == 0.0


def test_actuator_names_must_match_the_model(model, sim_params):
    names = [f'thruster_{i}' for i in range(1, 9)] + ['joint_1', 'joint_2']
    with pytest.raises(SimConfigError, match='actuator_names'):
        Plant(model, make_config(sim_params, actuator_names=names,
                                 initial_q=[0.0] * 8, initial_w=[0.0] * 8,
                                 actuator_efficiency=[1.0] * 10))
