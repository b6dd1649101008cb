"""Sampled-data stability of the error dynamics at the control rate (issue 24 item 4).

The law runs once per period ``T``: at ``t_k`` it computes the jerk target ``r_k`` and
the effort the actuators should produce at ``t_k + T`` (Eq. 23, one Euler step); the
actuator inversion makes the actuators reach it at the end of the period, along the
shape of their own response. Per coordinate, with the modelled dynamics cancelled, the
error ``e = q_d - q`` then obeys (``x = (e, e', e'', z)``, ``z`` the integral of ``e``)::

    D      = -T (K3 e_k + K2 e'_k + K1 e''_k + K0 z_k)       (the change of e'' in the period)
    e''_k+1 = e''_k + D
    e'_k+1  = e'_k + T e''_k + T Phi1 D
    e_k+1   = e_k + T e'_k + T^2/2 e''_k + T^2 Phi2 D
    z_k+1   = z_k + T e_k

with ``phi(s)`` the normalized shape of the acceleration change over the period
(``phi(0) = 0``, ``phi(1) = 1``), ``Phi1 = int_0^1 phi``, ``Phi2 = int_0^1 (1 - s) phi``:
an ideal actuator steps at once (``phi = 1``: ``Phi1 = 1``, ``Phi2 = 1/2``); a
first-order lag ``tau`` inverted one period ahead ``phi(s) = (1 - exp(-a s)) / (1 -
exp(-a))``, ``a = T / tau``; the Yoerger thruster's time constant ``1 / (2 alpha
|Omega|)`` runs from about 0.05 s at full thrust to infinity at zero thrust, so every
``a`` in ``[0, inf]`` (the ramp ``phi = s`` to the step) is checked. Without the
compensation (``actuator_dynamics.compensate: false``) the law believes the command is
the effort while a first-order actuator lags it: one more state, the actual
acceleration error (:func:`error_matrix`).

The loop is stable when every eigenvalue of the matrix lies inside the unit circle.
This neglects the nested saturation (inactive for small errors) and model error; it is
the linear check the continuous-time Routh-Hurwitz test cannot make (with the default
joint gains, triple pole at -8 rad/s and a 0.02 s motor lag: unstable below 13.7 Hz; an
ideal joint motor: below 15.2 Hz).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
import math

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

# Response speeds a = T / tau checked for a Yoerger thruster (with the ramp a = 0 and the
# step a = inf): the eigenvalues move smoothly with a, this grid resolves them.
YOERGER_A = (0.0, 0.01, 0.03, 0.1, 0.2, 0.3, 0.5, 0.7, 1.0, 1.5, 2.0, 3.0, 5.0, 10.0, 30.0,
             math.inf)
# Margin: the spectral radius must be below this (1 - 1e-9: a marginal loop is refused).
STABLE_RADIUS = 1.0 - 1e-9


def shape_integrals(a: float) -> tuple[float, float]:
    """Return ``(Phi1, Phi2)`` of the deadbeat first-order response ``a = T / tau``.

    ``phi(s) = (1 - exp(-a s)) / (1 - exp(-a))``; ``a = 0``: the ramp ``(1/2, 1/6)``,
    ``a = inf``: the step ``(1, 1/2)`` (closed forms; series for small ``a``).
    """
    if math.isinf(a):
        return 1.0, 0.5
    if a < 1e-4:  # series in a: Phi1 = 1/2 + a/12, Phi2 = 1/6 + a/24
        return 0.5 + a / 12.0, 1.0 / 6.0 + a / 24.0
    den = -math.expm1(-a)  # 1 - exp(-a)
    i1 = 1.0 - den / a  # int_0^1 (1 - exp(-a s)) ds
    i2 = 0.5 - (1.0 / a - den / (a * a))  # int_0^1 (1 - s)(1 - exp(-a s)) ds
    return i1 / den, i2 / den


def error_matrix(k1: float, k2: float, k3: float, k0: float, period: float,
                 a: float, compensated: bool = True) -> FloatArray:
    """Return the one-period transition matrix of the error (module docstring).

    Parameters
    ----------
    k1, k2, k3, k0 : gains of one coordinate (1/s .. 1/s^4).
    period : control period ``T`` (s).
    a : ``T / tau`` of the actuator's response (``inf``: ideal, ``0``: the ramp).
    compensated : the actuator inverted one period ahead (``False``: the command is the
        effort, the actuator lags it; ``a = inf`` is then the ideal actuator too).

    Returns
    -------
    (4, 4) matrix on ``(e, e', e'', z)`` if compensated (or ideal), else (5, 5) on
    ``(e, e', e''_true, e''_law, z)``.
    """
    T = period
    g = -T * np.array([k3, k2, k1, k0])  # D over (e, e', e''_law, z)
    if compensated or math.isinf(a):
        p1, p2 = shape_integrals(a)
        A = np.zeros((4, 4))
        A[2] = np.array([0.0, 0.0, 1.0, 0.0]) + g
        A[1] = np.array([0.0, 1.0, T, 0.0]) + T * p1 * g
        A[0] = np.array([1.0, T, 0.5 * T * T, 0.0]) + T * T * p2 * g
        A[3] = np.array([T, 0.0, 0.0, 1.0])
        return A
    # The law's e'' (command = effort) steps by D; the true e'' relaxes toward it:
    # e''(s) = L + (e''_k - L) exp(-s / tau), L = e''_law,k+1.
    tau = T / a
    ex = math.exp(-a)
    c1 = tau * (1.0 - ex)  # int_0^T exp(-s/tau) ds
    c2 = tau * T - tau * tau * (1.0 - ex)  # int_0^T (T - s) exp(-s/tau) ds
    A = np.zeros((5, 5))
    law_next = np.array([0.0, 0.0, 0.0, 1.0, 0.0])
    law_next[[0, 1, 3, 4]] += g
    A[3] = law_next
    true_k = np.array([0.0, 0.0, 1.0, 0.0, 0.0])
    A[2] = ex * true_k + (1.0 - ex) * law_next
    A[1] = np.array([0.0, 1.0, 0.0, 0.0, 0.0]) + T * law_next + c1 * (true_k - law_next)
    A[0] = (np.array([1.0, T, 0.0, 0.0, 0.0]) + 0.5 * T * T * law_next
            + c2 * (true_k - law_next))
    A[4] = np.array([T, 0.0, 0.0, 0.0, 1.0])
    return A


def spectral_radius(k1: float, k2: float, k3: float, k0: float, period: float,
                    speeds: Sequence[float], compensated: bool = True) -> float:
    """Return the largest spectral radius over the response speeds ``speeds`` (``a``).

    With ``k0 = 0`` (no integral action) the integral state is left out (it would be an
    eigenvalue 1 that feeds nothing back).
    """
    def radius(a: float) -> float:
        A = error_matrix(k1, k2, k3, k0, period, a, compensated)
        if k0 == 0.0:
            A = A[:-1, :-1]  # z is the last state
        return float(np.max(np.abs(np.linalg.eigvals(A))))

    return max(radius(a) for a in speeds)


def response_speeds(model: str, period: float, time_constants: Sequence[float],
                    compensated: bool = True) -> tuple[float, ...]:
    """Return the ``a = T / tau`` to check for an actuator model.

    ``ideal``: the step; ``first_order``: ``T / tau`` of each time constant;
    ``yoerger``: every speed (:data:`YOERGER_A`) when compensated, else (its lag not
    inverted) ``T / tau`` of ``time_constants`` (the configured first-order equivalent,
    ``actuator_dynamics.thrusters.first_order.time_constant_s``).
    """
    if model == 'ideal':
        return (math.inf,)
    if model == 'first_order' or not compensated:
        return tuple(sorted({period / t for t in time_constants}))
    return YOERGER_A


def smallest_stable_rate(k1: float, k2: float, k3: float, k0: float,
                         speeds_at: Callable[[float], tuple[float, ...]], compensated: bool = True,
                         lo: float = 0.5, hi: float = 2000.0) -> float:
    """Return the smallest rate (Hz, to 0.1 %) above which the loop is stable up to ``hi``.

    ``speeds_at(T)`` gives the response speeds at period ``T``. Scans down from ``hi``
    on a geometric grid (the stable set need not be an interval), then bisects the
    first unstable gap; ``inf`` if ``hi`` itself is unstable.
    """
    def stable(rate: float) -> bool:
        T = 1.0 / rate
        return spectral_radius(k1, k2, k3, k0, T, speeds_at(T), compensated) < STABLE_RADIUS

    if not stable(hi):
        return math.inf
    grid = np.geomspace(hi, lo, 200)
    prev = hi
    for rate in grid[1:]:
        if not stable(float(rate)):
            a, b = float(rate), float(prev)  # a unstable, b stable
            while b - a > 1e-3 * b:
                mid = 0.5 * (a + b)
                a, b = (a, mid) if stable(mid) else (mid, b)
            return b
        prev = float(rate)
    return lo
