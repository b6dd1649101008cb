"""The step's fast paths (issue 17) against independent oracles (issue 24 item 6).

The fast paths: the state check's fast path (a contiguous float64 state taken without
the general conversion), the plan sampled inside the compiled call (bisection and
Horner), the actuator model advanced there, the cached status pieces. Their oracles,
none of which uses the package's code:

- the plan sample against a direct evaluation of the quintic Hermite segment written
  here from its basis polynomials (segment found by a linear scan);
- the state check against a hand-written table of decisions and the arrays expected;
- the closed loop against the real plant kernel (``UvmsModel.actuated_stepper``, as
  uvms_sim): the setpoint of every step is the Hermite oracle at the step's time, the
  same physical state handed in every other representation (lists, reordered joint
  names, strided, big-endian, float32-exact values) gives bit for bit the output of the
  fast path, commands inside the limits, failed actuators exactly 0, refused states the
  safe output, a resend the same answer, and the loop tracks the plan;
- outputs that do not alias the allocator's state (scribbling on them changes nothing).
"""

from dataclasses import fields
import math

import allocator_support as s
import numpy as np
from numpy.polynomial import Polynomial
import pytest

from uvms_allocator import Allocator, AllocatorConfig
from uvms_allocator.trajectory import PlanSampler

MODEL = s.load_model()
N, P = MODEL.dof, MODEL.n_actuators
Q0 = s.rest_pose(MODEL)
AMP = np.array([0.5, 0.3, 0.2, 0, 0, 0.2, 0.1, -0.1, 0.1])
NT = P - (N - 6)

# Quintic Hermite basis on s in [0, 1] (p0, h v0, h^2 a0, p1, h v1, h^2 a1): each is the
# polynomial with value, slope and curvature 1 in its own slot and 0 in the five others.
_S = Polynomial([0, 1])
_HERMITE = (1 - 10 * _S**3 + 15 * _S**4 - 6 * _S**5,
            _S - 6 * _S**3 + 8 * _S**4 - 3 * _S**5,
            0.5 * (_S**2 - 3 * _S**3 + 3 * _S**4 - _S**5),
            10 * _S**3 - 15 * _S**4 + 6 * _S**5,
            -4 * _S**3 + 7 * _S**4 - 3 * _S**5,
            0.5 * (_S**3 - 2 * _S**4 + _S**5))


def test_hermite_basis_is_the_hermite_basis():
    """The oracle's own check: each basis polynomial interpolates its slot only."""
    for k, H in enumerate(_HERMITE):
        want = np.zeros(6)
        want[k] = 1.0
        got = [H(0.0), H.deriv(1)(0.0), H.deriv(2)(0.0), H(1.0), H.deriv(1)(1.0),
               H.deriv(2)(1.0)]
        np.testing.assert_allclose(got, want, atol=1e-12)


def hermite_oracle(times, q, qd, qdd, tau):
    """``(q, qd, qdd, qddd)`` at ``tau`` (s from the plan's start), written from the basis."""
    m = times.size
    zero = np.zeros(q.shape[1])
    if m == 1 or tau < times[0]:
        return q[0], zero, zero, zero
    if tau >= times[-1]:
        return q[-1], zero, zero, zero
    i = max(j for j in range(m) if times[j] <= tau)
    h = times[i + 1] - times[i]
    sn = (tau - times[i]) / h
    ends = (q[i], h * qd[i], h * h * qdd[i], q[i + 1], h * qd[i + 1], h * h * qdd[i + 1])
    return tuple(sum(H.deriv(d)(sn) * e for H, e in zip(_HERMITE, ends, strict=True)) / h**d
                 for d in range(4))


# ---------------------------------------------------------------- plan sampling
def test_plan_sample_equals_the_hermite_formula():
    """``PlanSampler.sample`` (the compiled bisection and Horner form) = the basis form."""
    rng = np.random.default_rng(3)
    for m in (1, 2, 3, 7, 50):
        times = np.cumsum(rng.uniform(0.01, 0.5, m))
        times -= times[0] - (0.3 if m > 2 else 0.0)  # >= 0, strictly increasing
        q, qd, qdd = (rng.normal(size=(m, N)) for _ in range(3))
        plan = PlanSampler(1.5, times, q, qd, qdd, N)
        taus = np.concatenate([times, times - 1e-9, times + 1e-9,
                               rng.uniform(times[0] - 1.0, times[-1] + 1.0, 100)])
        for tau in taus:
            t = 1.5 + tau  # the sampler's time from the start: (1.5 + tau) - 1.5, rounded
            got, ref = plan.sample(t), hermite_oracle(times, q, qd, qdd, t - 1.5)
            for d, (x, y) in enumerate(zip(got, ref, strict=True)):
                # relative to the derivative's own scale over the shortest segment
                scale = (1.0 + np.abs(q).max() + np.abs(qd).max() + np.abs(qdd).max()) \
                    / np.diff(times).min() ** d if m > 1 else 1.0
                np.testing.assert_allclose(x, y, rtol=0, atol=1e-10 * scale,
                                           err_msg=f'm={m} tau={tau} d={d}')
            got[0][:] = 7.0  # a sample is the caller's: the plan is unchanged
            assert np.array_equal(plan.sample(1.5 + tau)[0], plan.sample(1.5 + tau)[0])
            assert not np.any(plan.sample(1.5 + tau)[0] == 7.0)
        for j in range(m - 1):  # at a knot: the knot's own values
            got = plan.sample(1.5 + times[j])
            np.testing.assert_allclose(got[0], q[j], atol=1e-12)
            np.testing.assert_allclose(got[1], qd[j], atol=1e-9)
            np.testing.assert_allclose(got[2], qdd[j], atol=1e-6)
    assert np.array_equal(plan.sample(1e9)[0], q[-1])
    assert np.array_equal(plan.sample(-1e9)[0], q[0])


# ---------------------------------------------------------------- state check
def _state_cases():
    """``(t, q, w, kwargs, expected)``: ``expected`` a reason fragment, or ``(q, w)``."""
    cfg = AllocatorConfig()
    fut, age = cfg.future_tolerance, cfg.max_state_age
    q, w = Q0.copy(), np.linspace(-0.2, 0.2, N)
    ok = (q, w)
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
    rev = q.copy()
    rev[6:] = q[6:][::-1]
    rev_w = w.copy()
    rev_w[6:] = w[6:][::-1]
    q32 = q.astype(np.float32)
    yield 1.0, q, w, {}, ok
    yield 1.0, q[None, :], w, {}, ok
    yield 1.0, q.tolist(), tuple(w), {}, ok
    yield 1.0, q32, w, {}, (q32.astype(np.float64), w)
    yield 1.0, np.asfortranarray(np.stack([q, q]))[0], w, {}, ok  # strided view
    yield 1.0, np.concatenate([q, q])[::2][:N], w, {}, (np.concatenate([q, q])[::2][:N], w)
    yield 1.0, q.astype('>f8'), w, {}, ok
    yield 1.0, q, w, {'joint_names': names}, (rev, rev_w)  # message order reversed
    yield 1.0, q, w, {'joint_names': names[:2]}, 'joint names'
    yield 1.0, q[:8], w, {}, 'coordinates'
    yield 1.0, q, np.zeros(N + 1), {}, 'coordinates'
    yield 1.0, ['a'] * N, w, {}, 'not numeric'
    yield 1.0, nan_q, w, {}, 'NaN'
    yield 1.0, q, inf_w, {}, 'Inf'
    yield 1.0, huge, w, {}, (huge, w)
    yield 1.0, q, big_w, {}, (q, big_w)
    yield 1.0, bad_pitch, w, {}, 'pitch'
    yield 1.0, neg_pitch, w, {}, 'pitch'
    yield 1.0, np.full(N, 1e308), w, {}, 'pitch'
    yield float('nan'), q, w, {}, 'time'
    yield True, q, w, {}, 'time'
    yield 1, q, w, {}, ok
    yield np.float64(2.0), q, w, {}, ok
    yield 1.0, q, w, {'now': 1.0 - 2 * fut}, 'future'
    yield 1.0, q, w, {'now': 1.0 - 0.5 * fut}, ok
    yield 1.0, q, w, {'state_time': 1.0 - 2 * age}, 'old'
    yield 1.0, q, w, {'state_time': 1.0 - 0.5 * age}, ok
    yield 1.0, q, w, {'state_time': 1.0 - 0.5 * age, 'now': 1.0 + 0.6 * age}, 'old'
    yield 1.0, q, w, {'state_time': float('nan')}, 'old'
    yield 1.0, q.astype(np.int64), w.astype(np.int64), {}, \
        (q.astype(np.int64).astype(float), w.astype(np.int64).astype(float))


def test_check_state_against_a_hand_written_table():
    """The decision, a reason naming what is wrong, and the arrays, for every input."""
    alloc = Allocator(MODEL, AllocatorConfig())
    checked = 0
    for t, q, w, kw, want in _state_cases():
        got = alloc.check_state(t, q, w, **kw)
        if isinstance(want, str):
            assert not got.ok and want in got.reason, (t, kw, want, got.reason)
            assert got.q is None and got.w is None
        else:
            assert got.ok, (t, kw, got.reason)
            assert got.q is not None and got.w is not None  # narrows the Optional
            assert np.array_equal(got.q, want[0]) and np.array_equal(got.w, want[1])
            assert got.q.dtype == np.float64 and got.q.shape == (N,)
            assert not np.shares_memory(got.q, np.asarray(q))  # the caller's buffer
            assert not np.shares_memory(got.w, np.asarray(w))
        checked += 1
    assert checked == 30


# ---------------------------------------------------------------- closed loops
SMOOTH = s.smooth_joint_plan(Q0, 20.0, AMP, 20.0)
SQUARE = s.clik_square(MODEL, Q0, 5.0, 10.0, dt=0.005, every=4)[:4]
OFFSET = np.zeros(N)
OFFSET[[0, 5, 7]] = (0.15, 0.1, -0.2)  # a replan away from the reference: a C3 blend
REPLAN = s.smooth_joint_plan(Q0 + OFFSET, 20.0, -AMP, 20.0)
NAMES = list(MODEL.coordinate_names[6:])


def _variant(k, q, w):
    """The same state in another representation (the general path of the state check)."""
    kind = k % 6
    if kind == 0:
        order = [6 + NAMES.index(j) for j in NAMES[::-1]]
        qm, wm = q.copy(), w.copy()
        qm[6:], wm[6:] = q[order], w[order]
        return qm, wm, {'joint_names': NAMES[::-1]}
    if kind == 1:
        return q.tolist(), tuple(w), {}
    if kind == 2:
        return np.stack([q, q], axis=1)[:, 0], np.stack([w, w], axis=1)[:, 1], {}
    if kind == 3:
        return q.astype('>f8'), w.astype('>f8'), {}
    if kind == 4:
        return q[None, :], w[None, :], {}
    return q.copy(), w.copy(), {}


def assert_same_output(a, b, where=''):
    """Every field of two ``StepOutput`` bit for bit equal (NaN equal to NaN)."""
    assert a.t == b.t, where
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


def _closed_loop(cfg, first, second, steps=220):
    """Hold, plan at step 5, faults, a resend, refused states, replan at 150.

    Two allocators against the plant kernel: ``fast`` gets the plant's contiguous
    float64 state, ``general`` the same state in another representation each step.
    Returns ``(outputs, q history, resend pair)``.
    """
    fast, general = Allocator(MODEL, cfg), Allocator(MODEL, cfg)
    T = cfg.period
    stepper = s.plant_stepper(MODEL)
    eff = np.ones(P)
    q, w, xa = Q0.copy(), np.zeros(N), np.zeros(P)
    outs, qs, resend = [], [], None
    for k in range(steps):
        t = k * T
        for alloc in (fast, general):
            if k == 5:
                alloc.set_trajectory(t, *first)
            if k == 60:
                alloc.report_fault('thruster_1', 0.0)
            if k == 90:
                alloc.report_fault('thruster_3', 0.5)
            if k == 150:
                alloc.set_trajectory(t, *second)
        if k == 60:
            eff[0] = 0.0
        if k == 90:
            eff[2] = 0.5
        qm, wm, kw = q.copy(), w.copy(), {}
        if k == 110:
            qm[2] = np.nan  # refused: the safe output, then resumed
        if k == 111:
            kw = {'state_time': t - 1.0}  # stale
        out = fast.step(t, qm, wm, **kw)
        qv, wv, kv = _variant(k, qm, wm)
        assert_same_output(out, general.step(t, qv, wv, **kv, **kw), f'step {k}')
        if k == 100:  # the lockstep simulator resends; a fault reported in between
            resend = (out, fast.step(t, qm, wm))
            for alloc in (fast, general):
                alloc.report_fault('thruster_6', 0.0)
            eff[5] = 0.0
            out = fast.step(t, qm, wm)
            assert_same_output(out, general.step(t, qm, wm), 'resend after the fault')
            assert out.command[5] == 0.0 and resend[0].command[5] != 0.0
        outs.append(out)
        qs.append(q.copy())
        q, w, xa, _ = stepper(q, w, xa, out.command, T / 5, 5, eff)
    return outs, np.array(qs), resend


@pytest.mark.parametrize('case', ['inside', 'saturated', 'baseline'])
def test_step_in_closed_loop_against_the_plant_and_the_hermite_oracle(case):
    """Fast path = general path bit for bit; setpoints, limits, faults, refusals, tracking
    (the plan unfiltered, ``reference_box_s: 0``: the setpoint is the Hermite oracle's;
    the box filter's own oracle: ``test_allocator_reference_box.py``)."""
    cfg = AllocatorConfig(model_error_scale=0.1, reference_box_s=0.0,
                          allocation='baseline' if case == 'baseline' else 'weighted')
    first = SQUARE if case == 'saturated' else SMOOTH
    outs, qs, resend = _closed_loop(cfg, first, REPLAN)
    T = cfg.period
    lo, hi = np.array(MODEL.actuator_min), np.array(MODEL.actuator_max)
    times, pq, pqd, pqdd = (np.asarray(a, dtype=float) for a in first)
    for k, out in enumerate(outs):
        assert np.all(np.isfinite(out.command)), k
        assert np.all(out.command >= lo) and np.all(out.command <= hi), k
        if k >= 60:
            assert out.command[0] == 0.0, k  # failed thruster_1
        if k > 100:
            assert out.command[5] == 0.0, k  # failed thruster_6
        if k < 5:
            assert out.status.waiting_for_plan, k
        if k in (110, 111):
            assert out.status.safe_output and out.status.mode == 'safe', k
        elif 5 <= k < 150:
            assert not out.status.safe_output, k
            ref = hermite_oracle(times, pq, pqd, pqdd, k * T - 5 * T)
            for d in range(3):
                np.testing.assert_allclose(out.setpoint[d], ref[d], rtol=0,
                                           atol=1e-9 * (1 + np.abs(ref[d]).max()),
                                           err_msg=f'step {k} derivative {d}')
    assert_same_output(*resend, 'resend of the same stamp')
    if case != 'saturated':  # the loop tracks the plan (the plant, not the allocator)
        err = np.abs(qs[60:150] - np.array([hermite_oracle(times, pq, pqd, pqdd,
                                                           (k - 5) * T)[0]
                                            for k in range(60, 150)]))
        print(case, 'max tracking error 0.6-1.5 s', err.max(axis=0).round(4).tolist())
        assert err.max() < 0.01  # measured 2.3 mm / 2.3 mrad
    else:
        assert sum(o.status.mode == 'priority' for o in outs) >= 20


def test_outputs_do_not_alias_the_allocator_state():
    """Scribbling on every output array (and the inputs) changes no later output."""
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
        assert chk.q is not None and chk.w is not None  # narrows the Optional
        chk.q[:] = np.nan
        chk.w[:] = np.nan
    assert {'weighted', 'priority'} <= modes
