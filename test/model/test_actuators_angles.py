"""uvms_model.actuators (the actuator models, their parameter mapping) and uvms_model.angles.

Oracles: scipy's ODE solver for the period prediction, the definition of the wrap
(an integer number of turns off, in ``[-pi, pi)``), and numpy's ``remainder`` for the
compiled wrap (bit for bit).
"""

import numba
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from uvms_model import actuators as act
from uvms_model.angles import wrap_angle, wrap_angle_jit


def test_wrap_angle_lands_in_range_an_integer_number_of_turns_away():
    a = np.concatenate([np.linspace(-50.0, 50.0, 20001), [np.pi, -np.pi, 3 * np.pi, 0.0]])
    w = wrap_angle(a)
    assert np.all(w >= -np.pi) and np.all(w < np.pi)
    turns = (a - w) / (2.0 * np.pi)
    np.testing.assert_allclose(turns, np.round(turns), atol=1e-12)
    assert wrap_angle(np.pi) == -np.pi and wrap_angle(-np.pi) == -np.pi


def test_compiled_wrap_is_bit_for_bit_numpys():
    @numba.njit
    def wrap_all(a):
        out = np.empty_like(a)
        for i in range(a.size):
            out[i] = wrap_angle_jit(a[i])
        return out

    rng = np.random.default_rng(3)
    a = np.concatenate([rng.standard_normal(20000) * 20.0, [np.pi, -np.pi, 1e300, -0.0]])
    np.testing.assert_array_equal(wrap_all(a).view(np.int64), wrap_angle(a).view(np.int64))


def test_actuator_parameters_map_the_models():
    par = act.actuator_parameters(3, 2, 'yoerger', 'first_order', alpha=[0.1, 0.2, 0.3],
                                  thrust_coefficient=0.5, joint_time_constant_s=0.02)
    np.testing.assert_array_equal(par.kind, [act.ACTUATOR_YOERGER] * 3
                                  + [act.ACTUATOR_FIRST_ORDER] * 2)
    np.testing.assert_array_equal(par.p1, [0.1, 0.2, 0.3, 0.02, 0.02])
    np.testing.assert_array_equal(par.p2, [0.5, 0.5, 0.5, 1.0, 1.0])
    fo = act.actuator_parameters(2, 1, 'first_order', 'ideal', thruster_time_constant_s=[0.1])
    np.testing.assert_array_equal(fo.kind, [act.ACTUATOR_FIRST_ORDER] * 2
                                  + [act.ACTUATOR_IDEAL])
    np.testing.assert_array_equal(fo.p1, [0.1, 0.1, 1.0])
    ideal = act.actuator_parameters(2, 1, 'ideal', 'ideal', alpha=[1.0, 2.0, 3.0])
    np.testing.assert_array_equal(ideal.kind, [act.ACTUATOR_IDEAL] * 3)  # unused: unchecked


def test_actuator_parameters_name_the_field_of_a_wrong_size():
    with pytest.raises(ValueError, match=r'^x\.thrusters\.yoerger\.alpha: one value or 3'):
        act.actuator_parameters(3, 0, 'yoerger', 'ideal', alpha=[1.0, 2.0], prefix='x.')
    with pytest.raises(ValueError, match=r'^actuator_dynamics\.joints\.time_constant_s'):
        act.actuator_parameters(1, 2, 'ideal', 'first_order', joint_time_constant_s=[1, 2, 3])


def test_period_prediction_against_scipy():
    kind = np.array([act.ACTUATOR_YOERGER, act.ACTUATOR_FIRST_ORDER, act.ACTUATOR_IDEAL])
    p1 = np.array([0.064, 0.05, 1.0])
    p2 = np.array([0.0162, 1.0, 1.0])
    x0, u, dt = np.array([20.0, 3.0, 0.0]), np.array([-150.0, 10.0, 7.0]), 0.05

    def rates(_t, x):
        return [p1[0] * (u[0] / p2[0] - x[0] * abs(x[0])), (u[1] - x[1]) / p1[1]]

    ref = solve_ivp(rates, (0.0, dt), x0[:2], rtol=1e-12, atol=1e-12).y[:, -1]
    x = act.actuator_advance(x0, u, kind, p1, p2, dt, 50)
    np.testing.assert_allclose(x[:2], ref, rtol=1e-6)  # RK4 at 1 ms: ~3e-8
    assert x[2] == u[2]
    y = act.actuator_output(x, kind, p2)
    np.testing.assert_allclose(y, [p2[0] * x[0] * abs(x[0]), x[1], x[2]], rtol=0, atol=0)
