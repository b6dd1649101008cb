"""Sampled-data stability at the control rate (issue 24 item 4).

Oracle: the sampled loop simulated as it runs (SciPy ``solve_ivp`` of the double
integrator driven by the actuator's own ODE, the law evaluated once per period with the
command held), not the transition matrix's formula.
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from uvms_allocator import AllocatorConfig, AllocatorConfigError, sampled
from uvms_allocator.config import coordinate_speeds

JOINT = (24.0, 192.0, 512.0, 409.6)  # default joint gains: triple pole at -8 rad/s
VEHICLE = (6.0, 12.0, 8.0, 1.6)


def simulate_period(x, gains, T, tau, compensated):
    """One period of the sampled loop from the error state ``x``; returns the next one.

    Plant: ``q'' = y`` (the actuator's output is the acceleration), ``y' = (u - y) /
    tau`` (``tau = 0``: ideal, ``y = u``), reference 0 (``e = -q``). Law at ``t_k``:
    ``r = K1 (0 - F) + K2 (0 - q') + K3 e + K0 z``, ``F+ = F + T r`` (Eq. 23); the
    command reaches ``F+`` at the end of the period (compensated: the first-order
    inverse) or is ``F+`` itself. ``x = (e, e', e''_true, e''_law, z)``.
    """
    k1, k2, k3, k0 = gains
    e, ed, edd_true, edd_law, z = x
    q, qd, y, F = -e, -ed, -edd_true, -edd_law
    Fn = F + T * (k1 * (-F) + k2 * (-qd) + k3 * e + k0 * z)
    if tau == 0.0:
        u = Fn
    elif compensated:
        a = math.exp(-T / tau)
        u = (Fn - y * a) / (1.0 - a)
    else:
        u = Fn

    def rhs(_t, s):
        if tau == 0.0:
            return [s[1], u, 0.0]
        return [s[1], s[2], (u - s[2]) / tau]

    sol = solve_ivp(rhs, (0.0, T), [q, qd, y if tau else u], rtol=1e-12, atol=1e-14,
                    method='DOP853')
    q1, qd1, y1 = sol.y[:, -1]
    return np.array([-q1, -qd1, -(u if tau == 0.0 else y1), -Fn, z + T * e])


def simulated_matrix(gains, T, tau, compensated):
    cols = [simulate_period(np.eye(5)[i], gains, T, tau, compensated) for i in range(5)]
    return np.array(cols).T


def reduce(M5):
    """The 4-state map (e, e', e'', z) of a loop where the true e'' is the law's."""
    idx = [0, 1, 3, 4]
    M = M5[np.ix_(idx, idx)].copy()
    M[:, 2] += M5[np.ix_(idx, [2])][:, 0]  # e''_true = e''_law at t_k
    return M


@pytest.mark.parametrize(('tau', 'T'), [(0.02, 0.1), (0.02, 0.01), (0.0, 1 / 15),
                                        (0.2, 0.05)])
def test_transition_matrix_equals_the_simulated_loop(tau, T):
    a = math.inf if tau == 0.0 else T / tau
    M = reduce(simulated_matrix(JOINT, T, tau, True))
    np.testing.assert_allclose(sampled.error_matrix(*JOINT, T, a), M, rtol=1e-7, atol=1e-9)


@pytest.mark.parametrize(('tau', 'T'), [(0.02, 0.1), (0.1, 0.01), (0.1, 0.2)])
def test_uncompensated_matrix_equals_the_simulated_loop(tau, T):
    M = simulated_matrix(JOINT, T, tau, False)
    # state order of error_matrix: (e, e', e''_true, e''_law, z), as simulate_period
    np.testing.assert_allclose(sampled.error_matrix(*JOINT, T, T / tau, False), M,
                               rtol=1e-7, atol=1e-9)


def test_ramp_and_step_limits_of_the_shape():
    assert sampled.shape_integrals(0.0) == pytest.approx((0.5, 1 / 6))
    assert sampled.shape_integrals(math.inf) == (1.0, 0.5)
    for a in (1e-5, 1e-3, 0.5, 20.0):  # against a quadrature of phi
        s = np.linspace(0.0, 1.0, 200001)
        phi = -np.expm1(-a * s) / -np.expm1(-a)
        assert sampled.shape_integrals(a) == pytest.approx(
            (np.trapezoid(phi, s), np.trapezoid((1 - s) * phi, s)), rel=1e-8)


def test_simulated_growth_agrees_with_the_verdict():
    """At 10 Hz the default joint loop grows when simulated; at 100 Hz it decays."""
    for T, grows in ((0.1, True), (0.01, False)):
        x = np.array([1e-3, 0.0, 0.0, 0.0, 0.0])
        for _ in range(int(round(3.0 / T))):
            x = simulate_period(x, JOINT, T, 0.02, True)
        assert (abs(x[0]) > 1.0) == grows
        rho = sampled.spectral_radius(*JOINT, T, (T / 0.02,))
        assert (rho > 1.0) == grows


def test_ten_hertz_with_default_gains_is_refused_naming_the_fields():
    with pytest.raises(AllocatorConfigError, match=r'control_rate_hz.*gains\.k1.*joints'):
        AllocatorConfig(control_rate_hz=10.0)
    with pytest.raises(AllocatorConfigError, match='control_rate_hz'):
        AllocatorConfig.from_parameters({'control_rate_hz': 13.0})
    AllocatorConfig(control_rate_hz=14.0)  # stable from 13.7 Hz (docs/allocator.md)
    AllocatorConfig()


def test_smallest_stable_rates_of_the_defaults():
    """The numbers in docs/allocator.md; each rate's neighbours on both sides checked."""
    c = AllocatorConfig()
    for i, gains in ((0, VEHICLE), (6, JOINT)):
        _, speeds_at = coordinate_speeds(c, i)
        rate = sampled.smallest_stable_rate(*gains, speeds_at)
        for r, stable in ((rate * 1.002, True), (rate * 0.99, False)):
            T = 1.0 / r
            assert (sampled.spectral_radius(*gains, T, speeds_at(T)) < 1.0) == stable
    _, speeds_at = coordinate_speeds(c, 6)
    assert sampled.smallest_stable_rate(*JOINT, speeds_at) == pytest.approx(13.7, abs=0.05)
    ideal = AllocatorConfig(joint_model='ideal')
    _, speeds_at = coordinate_speeds(ideal, 6)
    assert sampled.smallest_stable_rate(*JOINT, speeds_at) == pytest.approx(15.2, abs=0.05)


def test_no_integral_action_is_checked_without_the_integral_state():
    """``k0 = 0``: the cubic alone (the integral's eigenvalue 1 feeds nothing back)."""
    AllocatorConfig(k0=(0.0,) * 9, control_rate_hz=200.0)
    rho = sampled.spectral_radius(24.0, 192.0, 512.0, 0.0, 0.01, (0.5,))
    cubic = sampled.error_matrix(24.0, 192.0, 512.0, 0.0, 0.01, 0.5)[:3, :3]
    assert rho == pytest.approx(np.max(np.abs(np.linalg.eigvals(cubic))))
    assert rho < 1.0
