"""The step's fast paths (issue 17) against the previous formulation (``step_reference``).

The state check's fast path, the plan sampled inside the compiled call, the actuator
model advanced there, the cached status pieces: every output of the package's
``Allocator`` bit for bit equal to :class:`step_reference.PreviousAllocator` on closed
loops with the hold before the plan, a fault, a partial fault, a resend, refused states,
saturation (the strict priority), a replan with its blend; outputs that do not alias
the allocator's state.
"""

from dataclasses import fields
import math

import allocator_support as s
import numpy as np
import pytest
from step_reference import previous_plan_sample, PreviousAllocator

from uvms_allocator import Allocator, AllocatorConfig
from uvms_allocator.trajectory import PlanSampler

MODEL = s.load_model()
N, P = MODEL.dof, MODEL.n_actuators
Q0 = s.rest_pose(MODEL)
AMP = np.array([0.5, 0.3, 0.2, 0, 0, 0.2, 0.1, -0.1, 0.1])


def assert_same_output(a, b, where=''):
    """Every field of two ``StepOutput`` bit for bit equal (NaN equal to NaN)."""
    assert a.t == b.t, where
    for obj in (a, a.status):  # every field set, nothing else (core._frozen)
        assert set(vars(obj)) == {f.name for f in fields(obj)}, where
    for x, y in ((a.command, b.command), (a.demand, b.demand), (a.wrench, b.wrench),
                 *zip(a.setpoint, b.setpoint, strict=True)):
        assert np.array_equal(x, y), where
    for f in fields(a.status):
        va, vb = getattr(a.status, f.name), getattr(b.status, f.name)
        if isinstance(va, np.ndarray) or isinstance(vb, np.ndarray):
            assert np.array_equal(va, vb), (where, f.name)
        elif isinstance(va, float) and math.isnan(va):
            assert isinstance(vb, float) and math.isnan(vb), (where, f.name)
        else:
            assert va == vb, (where, f.name, va, vb)


# ---------------------------------------------------------------- plan sampling
def test_plan_sample_equals_the_previous_formulation():
    """``kernels.plan_sample`` (bisection, in the step) = ``searchsorted`` + Horner."""
    rng = np.random.default_rng(3)
    for m in (1, 2, 3, 7, 50):
        times = np.cumsum(rng.uniform(0.01, 0.5, m)) - 0.2 * (m > 1)
        times -= times[0] - abs(times[0])  # >= 0, strictly increasing
        q, qd, qdd = (rng.normal(size=(m, N)) for _ in range(3))
        plan = PlanSampler(1.5, times, q, qd, qdd, N)
        taus = np.concatenate([times, times - 1e-12, times + 1e-12,
                               rng.uniform(times[0] - 1.0, times[-1] + 1.0, 200)])
        for tau in taus:
            t = 1.5 + tau
            got, ref = plan.sample(t), previous_plan_sample(plan, t)
            for x, y in zip(got, ref, strict=True):
                assert np.array_equal(x, y), (m, tau)
            got[0][:] = 7.0  # a sample is the caller's: the plan is unchanged
            assert np.array_equal(plan.sample(t)[1], ref[1])
    assert np.array_equal(plan.sample(1e9)[0], q[-1])
    assert np.array_equal(plan.sample(-1e9)[0], q[0])


# ---------------------------------------------------------------- state check
def _state_inputs():
    """``(t, q, w, kwargs)``: the fast path's input and every kind the general one takes."""
    q, w = Q0.copy(), np.linspace(-0.2, 0.2, N)
    bad_pitch = q.copy()
    bad_pitch[4] = math.radians(86.0)
    neg_pitch = q.copy()
    neg_pitch[4] = -math.radians(85.5)
    nan_q, inf_w = q.copy(), w.copy()
    nan_q[7] = np.nan
    inf_w[0] = -np.inf
    huge = np.full(N, 1e308)  # finite, but its sum overflows: the exact test decides
    huge[4] = 0.0
    big_w = np.array([1e308, 1e308, -1e308, -1e308, 0, 0, 0, 0, 0])  # sum inf - inf
    names = list(MODEL.coordinate_names[6:])[::-1]
    yield 1.0, q, w, {}
    yield 1.0, q[None, :], w, {}
    yield 1.0, q.tolist(), tuple(w), {}
    yield 1.0, q.astype(np.float32), w, {}
    yield 1.0, np.asfortranarray(np.stack([q, q]))[0], w, {}  # strided view
    yield 1.0, np.concatenate([q, q])[::2][:N], w, {}
    yield 1.0, q.astype('>f8'), w, {}
    yield 1.0, q, w, {'joint_names': names}
    yield 1.0, q, w, {'joint_names': names[:2]}
    yield 1.0, q[:8], w, {}
    yield 1.0, q, np.zeros(N + 1), {}
    yield 1.0, ['a'] * N, w, {}
    yield 1.0, nan_q, w, {}
    yield 1.0, q, inf_w, {}
    yield 1.0, huge, w, {}
    yield 1.0, q, big_w, {}
    yield 1.0, bad_pitch, w, {}
    yield 1.0, neg_pitch, w, {}
    yield 1.0, np.full(N, 1e308), w, {}
    yield float('nan'), q, w, {}
    yield True, q, w, {}
    yield 1, q, w, {}
    yield np.float64(2.0), q, w, {}
    yield 1.0, q, w, {'now': 0.5}
    yield 1.0, q, w, {'now': 0.9}
    yield 1.0, q, w, {'state_time': 0.8}
    yield 1.0, q, w, {'state_time': 0.95, 'now': 1.02}
    yield 1.0, q, w, {'state_time': float('nan')}
    yield 1.0, q.astype(np.int64), w.astype(np.int64), {}


def test_check_state_equals_the_previous_formulation():
    """Same decision, reason and arrays for every input (fast and general path)."""
    new, old = Allocator(MODEL, AllocatorConfig()), PreviousAllocator(MODEL, AllocatorConfig())
    checked = 0
    for t, q, w, kw in _state_inputs():
        a, b = new.check_state(t, q, w, **kw), old.check_state(t, q, w, **kw)
        assert (a.ok, a.reason) == (b.ok, b.reason), (t, kw, a.reason, b.reason)
        if a.ok:
            assert a.q is not None and b.q is not None and a.w is not None
            assert np.array_equal(a.q, b.q) and np.array_equal(a.w, b.w)
            assert a.q.dtype == np.float64 and a.q.shape == (N,)
            assert not np.shares_memory(a.q, np.asarray(q))  # the caller's buffer is theirs
            assert not np.shares_memory(a.w, np.asarray(w))
        else:
            assert a.q is None and a.w is None
        checked += 1
    assert checked >= 29


# ---------------------------------------------------------------- closed loops
SMOOTH = s.smooth_joint_plan(Q0, 20.0, AMP, 20.0)
SQUARE = s.clik_square(MODEL, Q0, 5.0, 10.0, dt=0.005, every=4)[:4]
OFFSET = np.zeros(N)
OFFSET[[0, 5, 7]] = (0.15, 0.1, -0.2)  # a replan away from the reference: a C3 blend
REPLAN = s.smooth_joint_plan(Q0 + OFFSET, 20.0, -AMP, 20.0)


def _closed_loop(alloc, first, second, steps=220):
    """Hold, plan at step 5, faults, a resend, refused states, replan at 150: outputs."""
    T = alloc.config.period
    q, w = Q0.copy(), np.zeros(N)
    names = list(MODEL.coordinate_names[6:])
    outs = []
    for k in range(steps):
        t = k * T
        if k == 5:
            alloc.set_trajectory(t, *first)
        if k == 60:
            alloc.report_fault('thruster_1', 0.0)
        if k == 90:
            alloc.report_fault('thruster_3', 0.5)
        if k == 150:
            alloc.set_trajectory(t, *second)
        qm, wm, kw = q.copy(), w.copy(), {}
        if k == 40:  # joint names in another order: the general path
            order = [6 + names.index(j) for j in names[::-1]]
            qm[6:], wm[6:] = q[order], w[order]
            kw = {'joint_names': names[::-1]}
        if k == 41:
            qm, wm = q.tolist(), tuple(w)
        if k == 110:
            qm[2] = np.nan  # refused: the safe output, then resumed
        if k == 111:
            kw = {'state_time': t - 1.0}  # stale
        out = alloc.step(t, qm, wm, **kw)
        outs.append(out)
        if k == 100:  # the lockstep simulator resends; a fault reported in between
            outs.append(alloc.step(t, qm, wm))
            alloc.report_fault('thruster_6', 0.0)
            outs.append(alloc.step(t, qm, wm))
        q, w = MODEL.rk4_steps(q, w, out.command, T / 2, 2)
    return outs


@pytest.mark.parametrize('case', ['inside', 'saturated', 'baseline'])
def test_step_equals_the_previous_formulation_in_closed_loop(monkeypatch, case):
    """Every output of the fast paths bit for bit that of the previous formulation."""
    cfg = AllocatorConfig(model_error_scale=0.1,
                          allocation='baseline' if case == 'baseline' else 'weighted')
    first = SQUARE if case == 'saturated' else SMOOTH
    new = _closed_loop(Allocator(MODEL, cfg), first, REPLAN)
    monkeypatch.setattr(PlanSampler, 'sample', previous_plan_sample)
    old = _closed_loop(PreviousAllocator(MODEL, cfg), first, REPLAN)
    assert len(new) == len(old)
    for k, (a, b) in enumerate(zip(new, old, strict=True)):
        assert_same_output(a, b, f'output {k}')
    modes = {o.status.mode for o in new}
    assert {'safe'} <= modes and any(o.status.waiting_for_plan for o in new)
    if case == 'saturated':
        assert sum(o.status.mode == 'priority' for o in new) >= 20
    assert any(o.status.faults == {'thruster_1': 0.0, 'thruster_3': 0.5} for o in new)


def test_outputs_do_not_alias_the_allocator_state():
    """Scribbling on every output array (and the inputs) changes no later output.

    (A resent stamp returns the cached output object itself, as before.)
    """
    cfg = AllocatorConfig()
    a, b = Allocator(MODEL, cfg), Allocator(MODEL, cfg)
    for alloc in (a, b):
        alloc.set_trajectory(0.0, *SQUARE)
    T = cfg.period
    q, w = Q0.copy(), np.zeros(N)
    modes = set()
    for k in range(120):
        if k == 50:
            for alloc in (a, b):
                alloc.report_fault('thruster_2', 0.0)
        qa, wa = q.copy(), w.copy()
        oa = a.step(k * T, qa, wa)
        ob = b.step(k * T, q.copy(), w.copy())
        assert_same_output(oa, ob, f'step {k}')
        modes.add(ob.status.mode)
        q, w = MODEL.rk4_steps(q, w, ob.command, T / 2, 2)
        for arr in (oa.command, oa.demand, oa.wrench, *oa.setpoint, oa.status.hbar,
                    oa.status.effort, qa, wa):
            arr[:] = 1e6
        chk = a.check_state(k * T, q, w)
        assert chk.q is not None and chk.w is not None
        chk.q[:] = np.nan
        chk.w[:] = np.nan
    assert {'weighted', 'priority'} <= modes
