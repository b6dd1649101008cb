"""Strict priority, partial faults against the plant kernel, re-allocation at a fault,
actuator-dynamics compensation, integral action, blends, and the robustness holes of
issue 14 (each reproduced first: these tests fail on the allocator before the change)."""

import allocator_support as s
import numpy as np
import pytest
import yaml

from uvms_allocator import Allocator, AllocatorConfig, core
from uvms_msgs_py import paths

MODEL = s.load_model()
N, P = MODEL.dof, MODEL.n_actuators
Q0 = s.rest_pose(MODEL)
# ideal actuators, so no command-rate limit (the defaults are the Yoerger and first-order
# models' fastest output change); the plan unfiltered (reference_box_s: 0): these tests
# ask for an acceleration at the plan's first instant, which the box filter would halve
IDEAL = {'thruster_model': 'ideal', 'joint_model': 'ideal', 'reference_box_s': 0.0,
         'thruster_command_rate': (1e6,), 'joint_command_rate': (1e6,)}


def accel_plan(alloc, q, qdd0, duration=2.0):
    """A plan from ``q`` at rest whose acceleration at t = 0 is ``qdd0``."""
    times = np.array([0.0, duration])
    qs = np.stack([q, q + 0.5 * qdd0 * duration ** 2])
    qds = np.stack([np.zeros(N), qdd0 * duration])
    alloc.set_trajectory(0.0, times, qs, qds, np.stack([qdd0, qdd0]))


def plant_qdd(q, w, command, eff, actuators='ideal', xa=None):
    """Generalized acceleration the plant kernel produces (one tiny step: d w / dt)."""
    stepper = s.plant_stepper(MODEL, actuators)
    xa = np.zeros(P) if xa is None else xa
    h = 1e-7
    _, w1, _, _ = stepper(q, w, xa, command, h, 1, eff)
    return MODEL.velocity_transform(q) @ ((w1 - w) / h)


def test_partial_fault_scales_the_column_checked_on_the_plant_kernel():
    """Thruster 2 at 50 %, joint 2 at 30 %: the plant (uvms_model's kernel, output =
    efficiency * command) accelerates as the allocator intended."""
    eff = np.ones(P)
    eff[1], eff[9] = 0.5, 0.3
    alloc = Allocator(MODEL, AllocatorConfig(**IDEAL, blend_tolerance=10.0))
    alloc.set_efficiencies(eff)
    qdd0 = np.array([0.05, -0.03, 0.02, 0.0, 0.0, 0.01, 0.1, -0.1, 0.1])
    accel_plan(alloc, Q0, qdd0)
    out = alloc.step(0.0, Q0, np.zeros(N))
    assert out.status.mode == 'weighted' and abs(out.command[1]) > 1.0
    got = plant_qdd(Q0, np.zeros(N), out.command, eff)
    np.testing.assert_allclose(got, qdd0, atol=2e-4)  # regularization bias ~1e-5
    # the other semantics (limit scaled, column kept) misses it by the lost half
    alloc2 = Allocator(MODEL, AllocatorConfig(**IDEAL, blend_tolerance=10.0))
    accel_plan(alloc2, Q0, qdd0)
    naive = alloc2.step(0.0, Q0, np.zeros(N)).command
    assert np.abs(plant_qdd(Q0, np.zeros(N), naive, eff) - qdd0).max() > 1e-3


def test_fault_is_reallocated_in_the_same_step():
    """At the report the healthy actuators take the failed one's share at once."""
    alloc = Allocator(MODEL, AllocatorConfig(**IDEAL))
    s_hold = Q0.copy()
    alloc.set_trajectory(0.0, [0.0], s_hold[None], np.zeros((1, N)), np.zeros((1, N)))
    q, w = Q0.copy(), np.zeros(N)
    eff = np.ones(P)
    for k in range(5):
        out = alloc.step(k * 0.01, q, w)
    before = plant_qdd(q, w, out.command, eff)
    assert abs(out.command[4]) > 1.0  # thruster 5 carries a share
    alloc.report_fault('thruster_5', 0.0)
    eff[4] = 0.0
    after_out = alloc.step(0.05, q, w)
    assert after_out.command[4] == 0.0
    after = plant_qdd(q, w, after_out.command, eff)
    # measured: the same acceleration to 1e-5; zeroing only would lose 1 m/s^2-scale
    np.testing.assert_allclose(after, before, atol=1e-3)
    zeroed = out.command.copy()
    zeroed[4] = 0.0
    assert np.abs(plant_qdd(q, w, zeroed, eff) - before).max() > 1e-3


def test_arm_is_not_used_as_a_reaction_mass():
    """A vehicle demand far beyond the thrusters (Case II start): roll and pitch first,
    the joint motors keep their own torques (arm_assist 0), no joint at its limit."""
    alloc = Allocator(MODEL, AllocatorConfig(**IDEAL, blend_tolerance=10.0))
    qdd0 = np.zeros(N)
    qdd0[0], qdd0[1] = 6.0, -4.0  # m/s^2: several times what 8 x 400 N give
    accel_plan(alloc, Q0, qdd0)
    out = alloc.step(0.0, Q0, np.zeros(N))
    assert out.status.mode == 'priority'
    got = plant_qdd(Q0, np.zeros(N), out.command, np.ones(P))
    assert np.abs(got[3:5]).max() < 1e-3  # roll/pitch acceleration as asked (0)
    joint_limits = np.array(MODEL.actuator_max)[8:]
    assert np.all(np.abs(out.command[8:]) < 0.9 * joint_limits), out.command[8:]
    print('joint accelerations', got[6:], 'vehicle', got[:6])
    assert np.abs(got[6:]).max() < 2.0  # old design: -15 / +31 rad/s^2


def test_resend_after_a_fault_report_gives_the_failed_actuator_zero():
    """Issue 14: a re-sent stamp after the report got the cached -17.7 N."""
    alloc = Allocator(MODEL, AllocatorConfig())
    accel_plan(alloc, Q0, np.array([0.05, 0.03, 0, 0, 0, 0, 0, 0, 0]))
    first = alloc.step(0.0, Q0, np.zeros(N))
    answered = first.command.copy()
    out = alloc.step(0.01, Q0, np.zeros(N))
    assert out.command[0] != 0.0
    alloc.report_fault('thruster_1', 0.0)
    again = alloc.step(0.01, Q0, np.zeros(N))  # the lockstep resend of the same stamp
    assert again.command[0] == 0.0 and again.demand[0] == 0.0
    np.testing.assert_array_equal(again.command[1:], out.command[1:])
    assert answered[0] != 0.0  # thruster_1 was commanded before the report ...
    np.testing.assert_array_equal(first.command, answered)  # ... and that answer stands


@pytest.mark.parametrize('efficiency', [1e-150, 1e-320, 5e-4])
def test_tiny_efficiency_counts_as_failed_and_never_raises(efficiency):
    """Issue 14: 1e-150 raised ZeroDivisionError out of step."""
    alloc = Allocator(MODEL, AllocatorConfig())
    accel_plan(alloc, Q0, np.zeros(N))
    alloc.step(0.0, Q0, np.zeros(N))
    alloc.report_fault('thruster_2', efficiency)
    for k in range(1, 5):
        out = alloc.step(k * 0.01, Q0, np.zeros(N))
        assert not out.status.safe_output and out.command[1] == 0.0
        assert np.all(np.isfinite(out.command))


def test_every_exception_of_a_step_becomes_the_safe_output(monkeypatch):
    alloc = Allocator(MODEL, AllocatorConfig())
    accel_plan(alloc, Q0, np.zeros(N))
    alloc.report_fault('thruster_3', 0.0)
    alloc.step(0.0, Q0, np.zeros(N))

    def boom(*_a, **_k):
        raise ZeroDivisionError('float division by zero')

    monkeypatch.setattr(core.kernels, 'control_step', boom)  # the step's compiled call
    out = alloc.step(0.01, Q0, np.zeros(N))
    assert out.status.safe_output and 'ZeroDivisionError' in out.status.reason
    assert out.command[2] == 0.0 and np.all(np.isfinite(out.command))
    monkeypatch.setattr(core.kernels, 'actuator_advance', boom)  # the safe path fails too
    out = alloc.step(0.02, Q0, np.zeros(N))
    assert out.status.safe_output and np.all(out.command == 0.0)


def test_future_stamp_is_refused_and_never_blocks_later_states():
    """Issue 14: one future stamp became the last answered time; all later were dropped."""
    alloc = Allocator(MODEL, AllocatorConfig())
    accel_plan(alloc, Q0, np.zeros(N))
    assert not alloc.step(0.0, Q0, np.zeros(N), now=0.0).status.safe_output
    bad = alloc.step(1.7e9, Q0, np.zeros(N), now=0.01)  # a wall-clock stamp
    assert bad.status.safe_output and 'future' in bad.status.reason
    for k in range(1, 4):
        ok = alloc.step(0.01 * k, Q0, np.zeros(N), now=0.01 * k)
        assert not ok.status.safe_output, ok.status.reason
    assert alloc.last_time == pytest.approx(0.03)


@pytest.mark.parametrize('safe', ['zero_rate', 'zero_command'])
def test_stale_state_gives_the_safe_output_and_tracking_resumes(safe):
    alloc = Allocator(MODEL, AllocatorConfig(safe_output=safe))
    accel_plan(alloc, Q0, np.zeros(N))
    alloc.report_fault('thruster_4', 0.0)
    last = None
    for k in range(50):
        last = alloc.step(5.0 + 0.01 * k, Q0, np.zeros(N))
    stale = alloc.stale_output(5.9, 'no valid state for 0.5 s (watchdog)')
    assert stale.status.safe_output and 'watchdog' in stale.status.reason
    assert stale.command[3] == 0.0
    if safe == 'zero_rate':
        # the law's effort (issue 24 item 5), not the command with its lead
        np.testing.assert_array_equal(stale.command, np.clip(last.status.effort,
                                                             *alloc.limits()))
    else:
        assert np.all(stale.command == 0.0)
    back = alloc.step(0.0, Q0, np.zeros(N))  # a restarted simulator counts from 0
    assert not back.status.safe_output and back.command[3] == 0.0


def test_actuator_outputs_follow_the_law_on_the_plant_kernel():
    """With the plant's Yoerger thrusters and first-order joints, the inverted model makes
    the plant's applied efforts reach the law's effort one period later."""
    alloc = Allocator(MODEL, AllocatorConfig())
    amp = np.array([0.3, 0.2, 0.1, 0, 0, 0.1, 0.1, -0.1, 0.1])
    times, q, qd, qdd = s.smooth_joint_plan(Q0, 20.0, amp, 20.0)
    alloc.set_trajectory(0.0, times, q, qd, qdd)
    stepper = s.plant_stepper(MODEL, 'plant')
    qq, w, xa = Q0.copy(), np.zeros(N), np.zeros(P)
    worst = 0.0
    for k in range(600):
        out = alloc.step(0.01 * k, qq, w)
        qq, w, xa, applied = stepper(qq, w, xa, out.command, 1e-3, 10, np.ones(P))
        if k > 100 and out.status.mode == 'weighted' and not out.status.saturated:
            worst = max(worst, float(np.max(np.abs(applied - out.status.effort))))
    # measured: 1e-6 N; without the inversion the first-order lag alone leaves newtons
    assert worst < 1e-3, worst


def test_integral_action_removes_a_constant_bias():
    """Thrusters at 50 % in the plant, reported healthy: no constant error is left."""
    errs = {}
    for name, k0 in (('integral', AllocatorConfig().k0), ('none', (0.0,) * 9)):
        alloc = Allocator(MODEL, AllocatorConfig(k0=k0))
        alloc.set_trajectory(0.0, [0.0], Q0[None], np.zeros((1, N)), np.zeros((1, N)))

        def fault(_a, e):
            e[:8] = 0.5

        log = s.run_loop(MODEL, alloc, Q0, 80.0, substeps=2, events={0: fault})
        errs[name] = np.abs(log.q_d[-1] - log.q[-1])[:6].max()
    print('final vehicle error', errs)
    assert errs['none'] > 5e-3  # the bias leaves a constant error without the integral
    assert errs['integral'] < 0.1 * errs['none']


def test_plan_at_the_held_state_starts_without_a_blend_else_sized_to_the_limits():
    cfg = AllocatorConfig()
    alloc = Allocator(MODEL, cfg)
    alloc.set_trajectory(0.0, [0.0, 1.0], np.stack([Q0, Q0]), np.zeros((2, N)),
                         np.zeros((2, N)))
    alloc.step(0.0, Q0 + 1e-3, np.zeros(N))
    assert alloc.last_blend is None
    far = Q0.copy()
    far[0] += 2.0  # 2 m away
    alloc.set_trajectory(0.5, [0.0, 1.0], np.stack([far, far]), np.zeros((2, N)),
                         np.zeros((2, N)))
    alloc.step(0.5, Q0, np.zeros(N))
    assert alloc.last_blend is not None
    start, duration = alloc.last_blend
    need = np.sqrt(core.SMOOTHSTEP_S2 * 2.0 / cfg.blend_acceleration[0])
    assert duration == pytest.approx(need)
    acc = [abs(alloc._ref.sample(start + f * duration)[2][0]) for f in np.linspace(0, 1, 200)]
    assert max(acc) <= cfg.blend_acceleration[0]  # sized to the configured acceleration


def test_installed_allocator_actuator_dynamics_are_the_simulators():
    sim = yaml.safe_load(paths.package_config_path('uvms_sim', 'sim.yaml').read_text())
    sim = sim['sim_node']['ros__parameters']
    cfg = AllocatorConfig.from_yaml(paths.package_config_path('uvms_allocator',
                                                              'allocator.yaml'))
    thr = sim['thrusters']
    assert cfg.thruster_model == thr['model']
    as_list = (lambda v: list(v) if isinstance(v, list) else [v])  # noqa: E731
    assert list(cfg.thruster_alpha) == as_list(thr['yoerger']['alpha'])
    assert list(cfg.thruster_coefficient) == as_list(thr['yoerger']['thrust_coefficient'])
    assert list(cfg.thruster_time_constant) == as_list(thr['first_order']['time_constant_s'])
    assert cfg.joint_model == sim['joints']['model']
    assert list(cfg.joint_time_constant) == as_list(sim['joints']['time_constant_s'])


def test_scenario_sim_actuator_overrides_reach_the_allocator(tmp_path):
    """A scenario that changes the plant's actuators changes what the controller inverts."""
    from pathlib import Path

    from uvms_bringup.params import allocator_parameters
    from uvms_bringup.scenario import load_scenario

    repo = Path(__file__).resolve().parents[2]
    data = yaml.safe_load((repo / 'config' / 'scenarios' / 'paper_square_feasible.yaml')
                          .read_text())
    data['scenario']['sim'] = {'thrusters': {'model': 'first_order',
                                             'first_order': {'time_constant_s': 0.2}},
                               'joints': {'time_constant_s': 0.05}}
    tmp = tmp_path / 'override.yaml'
    tmp.write_text(yaml.safe_dump(data))
    params = allocator_parameters(load_scenario(tmp, tuple(MODEL.actuator_names)))
    assert params['actuator_dynamics.thrusters.model'] == 'first_order'
    assert params['actuator_dynamics.thrusters.first_order.time_constant_s'] == [0.2]
    assert params['actuator_dynamics.joints.time_constant_s'] == [0.05]
    cfg = AllocatorConfig.from_parameters(params)
    assert cfg.thruster_model == 'first_order' and cfg.thruster_time_constant == (0.2,)
    assert cfg.joint_time_constant == (0.05,)
