"""The twin's compiled odometry round trip equals convert's Python functions bit for bit."""

from __future__ import annotations

import math
import struct

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from uvms_bringup import wire_kernels
from uvms_msgs_py import convert

ANGLES = st.one_of(
    st.floats(-4.0, 4.0, allow_nan=False),
    st.sampled_from([0.0, -0.0, math.pi, -math.pi, math.pi / 2, -math.pi / 2,
                     math.nextafter(math.pi / 2, 0.0), 1e-300, -1e-300]))
LINEAR = st.floats(-1e6, 1e6, allow_nan=False) | st.sampled_from([0.0, -0.0])


def python_round_trip(q, w):
    wire = convert.odometry_wire(q[:6], w[:6])
    eta, nu = convert.odometry_from_wire(wire)
    return np.array(wire), np.concatenate([eta, q[6:]]), np.concatenate([nu, w[6:]])


def compiled_round_trip(q, w):
    wire, q_in, w_in = np.empty(13), np.empty_like(q), np.empty_like(w)
    wire_kernels.odometry_round_trip(q, w, wire, q_in, w_in)
    return wire, q_in, w_in


@settings(max_examples=3000, deadline=None)
@given(st.lists(LINEAR, min_size=3, max_size=3), st.lists(ANGLES, min_size=6, max_size=6),
       st.lists(LINEAR, min_size=9, max_size=9))
def test_compiled_round_trip_is_the_python_one_bit_for_bit(position, angles, rates):
    q = np.array(position + angles[:3] + angles[3:])
    w = np.array(rates)
    for got, want in zip(compiled_round_trip(q, w), python_round_trip(q, w), strict=True):
        assert got.tobytes() == want.tobytes(), (got, want)


def test_random_states_bit_for_bit():
    rng = np.random.default_rng(11)
    for _ in range(20000):
        q = rng.uniform(-3.5, 3.5, 9)
        w = rng.normal(0.0, 2.0, 9)
        for got, want in zip(compiled_round_trip(q, w), python_round_trip(q, w),
                             strict=True):
            assert got.tobytes() == want.tobytes()


def test_joints_pass_unchanged_and_the_inputs_are_not_written():
    q = np.array([1.0, 2.0, 3.0, 0.1, -0.2, 0.3, 0.5, -0.6, 0.7])
    w = np.arange(9.0)
    q0, w0 = q.copy(), w.copy()
    _, q_in, w_in = compiled_round_trip(q, w)
    assert np.array_equal(q, q0) and np.array_equal(w, w0)
    assert np.array_equal(q_in[6:], q[6:]) and np.array_equal(w_in[6:], w[6:])
    np.testing.assert_allclose(q_in, q, atol=1e-12)  # the round trip is an identity
    np.testing.assert_allclose(w_in, w, atol=0.0)


@pytest.mark.parametrize('bad', [np.inf, np.nan])
def test_a_non_finite_attitude_raises_as_the_python_path_does(bad):
    """ValueError both ways (Python: libm's domain error or the quaternion's norm; compiled:
    the quaternion's norm, as numba's cos(inf) is NaN)."""
    q = np.zeros(9)
    q[5] = bad
    with pytest.raises(ValueError):
        convert.odometry_wire(q[:6], np.zeros(6))
    with pytest.raises(ValueError, match='quaternion'):
        compiled_round_trip(q, np.zeros(9))


# The block of periods' true odometry (cores.StepRecorder.take): the same kernel code.
ODD_NANS = [struct.unpack('<d', struct.pack('<Q', bits))[0] for bits in (
    0xFFF8000000000000, 0x7FF8000000000001, 0xFFF0000000000001, 0x7FF4000000000000)]
any_float = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.sampled_from(
    [0.0, -0.0, *ODD_NANS]))


def euler_edges() -> list[list[float]]:
    """Attitudes where the quaternion's sign flips or terms vanish: 0, +-pi, +-pi/2."""
    edges = [0.0, -0.0, math.pi, -math.pi, math.pi / 2, -math.pi / 2, 3.0, -3.0,
             math.nextafter(math.pi, 0.0), 1e-300]
    rng = np.random.default_rng(12)
    return [[*rng.normal(size=3), *rng.choice(edges, 3)] for _ in range(60)]


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(st.lists(any_float, min_size=6, max_size=6),
                          st.lists(any_float, min_size=6, max_size=6)), min_size=1,
                max_size=8))
def test_odometry_wire_rows_any_state(states):
    """Any floats: the same wire values as ``convert.odometry_wire``, or the same error."""
    eta = np.array([s[0] for s in states]).reshape(-1, 6)
    nu = np.array([s[1] for s in states]).reshape(-1, 6)
    want, error = [], None
    for e, v in zip(eta, nu, strict=True):
        try:
            want.append(convert.odometry_wire(e, v))
        except ValueError as exc:
            error = type(exc)
            break
    if error is not None:
        with pytest.raises(error):
            wire_kernels.odometry_wire_rows(eta, nu)
    else:
        got = wire_kernels.odometry_wire_rows(eta, nu)
        assert got.view(np.uint64).tolist() == np.array(want).view(np.uint64).tolist()


def test_odometry_wire_rows_edge_attitudes():
    eta = np.array(euler_edges())
    nu = np.random.default_rng(13).normal(size=eta.shape)
    got = wire_kernels.odometry_wire_rows(eta, nu)
    want = np.array([convert.odometry_wire(e, v) for e, v in zip(eta, nu, strict=True)])
    assert got.view(np.uint64).tolist() == want.view(np.uint64).tolist()
    assert (want[:, 6] < 0.0).sum() == 0 and (want[:, 3:7] == 0.0).any()


QUATERNION = st.lists(st.floats(-1.5, 1.5, allow_nan=False) | st.sampled_from([0.0, -0.0, 1.0]),
                      min_size=4, max_size=4).filter(lambda q: math.fsum(x * x for x in q) > 1e-6)


@settings(max_examples=3000, deadline=None)
@given(st.lists(LINEAR, min_size=3, max_size=3), QUATERNION,
       st.lists(LINEAR, min_size=6, max_size=6))
def test_rows_from_wire_are_odometry_from_wire_bit_for_bit(position, quaternion, twist):
    """``uvms report``'s block read of the odometry (non-unit quaternions included)."""
    wire = np.array([position + quaternion + twist] * 2)
    eta, nu = wire_kernels.odometry_from_wire_rows(wire)
    want_eta, want_nu = convert.odometry_from_wire(wire[0].tolist())
    for row in range(2):
        assert eta[row].tobytes() == want_eta.tobytes(), (eta[row], want_eta)
        assert nu[row].tobytes() == want_nu.tobytes(), (nu[row], want_nu)
