"""The actuator models (thrusters, joint drives): the one implementation, compiled (numba).

Three models, one integer per actuator (``kind``) with two parameters ``p1, p2``:

=====================  ====================================================  ===============
kind                   state ``x`` and effort ``y``                           ``p1``, ``p2``
=====================  ====================================================  ===============
``ACTUATOR_IDEAL``     none: ``y = u``                                        unused
``ACTUATOR_FIRST_ORDER``  ``x' = (u - x) / tau``, ``y = x``                   ``tau`` (s), unused
``ACTUATOR_YOERGER``   ``Omega' = alpha (u / C_t - Omega |Omega|)``,          ``alpha`` (1/rad),
                       ``y = C_t Omega |Omega|`` (Yoerger, Cooke & Slotine    ``C_t``
                       1990, Eqs. 1-2, driver input scaled so that the        (N s^2/rad^2)
                       steady thrust is the command ``u``)
=====================  ====================================================  ===============

Who calls what: the plant (``uvms_model.kernels.plant_steps_into``, the simulator)
integrates :func:`first_order_rate` and :func:`yoerger_rate` together with the vehicle in
its Runge-Kutta scheme (its effort is :func:`actuator_effort`'s three lines, written out
there: through the function, under the plant's fastmath flags, its numbers moved in the
last bits); the allocator predicts one
control period ahead with :func:`actuator_advance` (the first-order lag's exact solution
:func:`first_order_advance`, the Yoerger state by RK4 substeps :func:`yoerger_rk4`) and
inverts it (``uvms_allocator.kernels.actuator_inverse``). The rates and the effort are
inlined into their callers (numba IR inlining): each caller keeps its own floating-point
flags. :func:`actuator_parameters` maps
the configured models to ``(kind, p1, p2)`` for both the simulator and the allocator.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

ACTUATOR_IDEAL = 0  # output = command
ACTUATOR_FIRST_ORDER = 1  # x' = (u - x) / tau, output x
ACTUATOR_YOERGER = 2  # Omega' = alpha (u / C_t - Omega |Omega|), output C_t Omega |Omega|

# The allocator's flags (strict IEEE order); the rates and the effort are inlined into
# their callers and so compiled with the caller's flags (the plant's allow contraction).
_jit = numba.njit(cache=True, nogil=True)
_jit_inline = numba.njit(cache=True, nogil=True, inline="always")


@_jit_inline
def first_order_rate(x: float, u: float, tau: float) -> float:
    """``dx/dt = (u - x) / tau`` of a first-order lag (``tau`` in s)."""
    return (u - x) / tau


@_jit_inline
def yoerger_rate(x: float, uc: float, alpha: float) -> float:
    """``dOmega/dt = alpha (u / C_t - Omega |Omega|)`` with ``uc = u / C_t`` (rad/s^2)."""
    return alpha * (uc - x * abs(x))


@_jit_inline
def actuator_effort(kind: int, x: float, u: float, ct: float) -> float:
    """Effort (N, N m) of an actuator in state ``x`` under command ``u`` (no efficiency)."""
    if kind == ACTUATOR_IDEAL:
        return u
    if kind == ACTUATOR_FIRST_ORDER:
        return x
    return ct * x * abs(x)


@_jit
def first_order_advance(x: float, u: float, tau: float, dt: float) -> float:
    """State of a first-order lag after ``dt`` (s) with ``u`` held: the exact solution."""
    return u + (x - u) * np.exp(-dt / tau)


@_jit
def yoerger_rk4(x: float, uc: float, alpha: float, hs: float) -> float:
    """Return the Yoerger state after one RK4 step of ``hs`` (s), ``uc = u / C_t`` held."""
    k1 = yoerger_rate(x, uc, alpha)
    k2 = yoerger_rate(x + 0.5 * hs * k1, uc, alpha)
    k3 = yoerger_rate(x + 0.5 * hs * k2, uc, alpha)
    k4 = yoerger_rate(x + hs * k3, uc, alpha)
    return x + hs / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


@_jit
def yoerger_rk4_slope(x: float, s: float, uc: float, alpha: float, du: float,
                      hs: float) -> Any:
    """One RK4 step of the state and its forward sensitivity ``s = dOmega/du``.

    ``ds/dt = -2 alpha |Omega| s + du``, ``du = alpha / C_t``, ``uc = u / C_t``; returns
    ``(x, s)`` after ``hs`` (s).
    """
    k1 = yoerger_rate(x, uc, alpha)
    d1 = du - 2.0 * alpha * abs(x) * s
    x2, s2 = x + 0.5 * hs * k1, s + 0.5 * hs * d1
    k2 = yoerger_rate(x2, uc, alpha)
    d2 = du - 2.0 * alpha * abs(x2) * s2
    x3, s3 = x + 0.5 * hs * k2, s + 0.5 * hs * d2
    k3 = yoerger_rate(x3, uc, alpha)
    d3 = du - 2.0 * alpha * abs(x3) * s3
    x4, s4 = x + hs * k3, s + hs * d3
    k4 = yoerger_rate(x4, uc, alpha)
    d4 = du - 2.0 * alpha * abs(x4) * s4
    return (x + hs / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4),
            s + hs / 6.0 * (d1 + 2.0 * d2 + 2.0 * d3 + d4))


@_jit
def yoerger_advance(x: float, u: float, alpha: float, ct: float, hs: float,
                    substeps: int) -> float:
    """Return the Yoerger state after ``substeps`` RK4 steps of ``hs`` (s), ``u`` held."""
    xi = x
    uc = u / ct
    for _ in range(substeps):
        xi = yoerger_rk4(xi, uc, alpha, hs)
    return xi


@_jit
def actuator_advance(x: FloatArray, u: FloatArray, kind: NDArray[np.int64],
                     p1: FloatArray, p2: FloatArray, dt: float, substeps: int) -> FloatArray:
    """Return the actuator states after ``dt`` (s) with the commands ``u`` held.

    Ideal: the state is the command; first order: :func:`first_order_advance` (exact);
    Yoerger: :func:`yoerger_advance` (``substeps`` RK4 steps).
    """
    out = np.empty(x.size)
    hs = dt / substeps
    for i in range(x.size):
        if kind[i] == ACTUATOR_FIRST_ORDER:
            out[i] = first_order_advance(x[i], u[i], p1[i], dt)
        elif kind[i] == ACTUATOR_YOERGER:
            out[i] = yoerger_advance(x[i], u[i], p1[i], p2[i], hs, substeps)
        else:
            out[i] = u[i]
    return out


@_jit
def actuator_output(x: FloatArray, kind: NDArray[np.int64], p2: FloatArray) -> FloatArray:
    """Return the effort each actuator state produces (N, N m; before the efficiency).

    :func:`actuator_effort` of a state that already is the effort for the ideal model.
    """
    out = x.copy()
    for i in range(x.size):
        out[i] = actuator_effort(kind[i], x[i], x[i], p2[i])
    return out


@dataclass(frozen=True)
class ActuatorParameters:
    """Per-actuator model kind and parameters (thrusters first, then joints)."""

    kind: NDArray[np.int64]  # ACTUATOR_* per actuator
    p1: FloatArray  # tau (s) or alpha (1/rad); 1 where unused
    p2: FloatArray  # C_t (N s^2/rad^2); 1 where unused


def _per(name: str, values: Sequence[float] | float, size: int) -> FloatArray:
    """``values`` for ``size`` actuators: one value (broadcast) or one each."""
    vals = np.atleast_1d(np.asarray(values, dtype=np.float64))
    if vals.size == 1:
        return np.full(size, vals[0])
    if vals.size != size:
        raise ValueError(f'{name}: one value or {size} (got {vals.size})')
    return vals


def actuator_parameters(
    n_thrusters: int,
    n_joints: int,
    thruster_model: str,
    joint_model: str,
    *,
    alpha: Sequence[float] | float = 1.0,
    thrust_coefficient: Sequence[float] | float = 1.0,
    thruster_time_constant_s: Sequence[float] | float = 1.0,
    joint_time_constant_s: Sequence[float] | float = 1.0,
    prefix: str = 'actuator_dynamics.',
) -> ActuatorParameters:
    """Map the configured actuator models to ``(kind, p1, p2)`` (thrusters, then joints).

    Parameters
    ----------
    n_thrusters, n_joints : int
        Actuator counts.
    thruster_model : str
        ``yoerger``, ``first_order`` or anything else (``ideal``).
    joint_model : str
        ``first_order`` or anything else (``ideal``).
    alpha, thrust_coefficient : float or sequence
        Yoerger ``alpha`` (1/rad) and ``C_t`` (N s^2/rad^2): one value or one per thruster.
    thruster_time_constant_s, joint_time_constant_s : float or sequence
        First-order time constants (s): one value or one per thruster / joint.
    prefix : str
        Start of the field names in the error messages
        (``<prefix>thrusters.yoerger.alpha``, ...).

    Raises
    ------
    ValueError
        A parameter of a used model has neither one value nor one per actuator (the
        message names the field).
    """
    nt, nj = int(n_thrusters), int(n_joints)
    kind = np.zeros(nt + nj, dtype=np.int64)
    p1, p2 = np.ones(nt + nj), np.ones(nt + nj)
    if thruster_model == 'yoerger':
        kind[:nt] = ACTUATOR_YOERGER
        p1[:nt] = _per(f'{prefix}thrusters.yoerger.alpha', alpha, nt)
        p2[:nt] = _per(f'{prefix}thrusters.yoerger.thrust_coefficient', thrust_coefficient,
                       nt)
    elif thruster_model == 'first_order':
        kind[:nt] = ACTUATOR_FIRST_ORDER
        p1[:nt] = _per(f'{prefix}thrusters.first_order.time_constant_s',
                       thruster_time_constant_s, nt)
    if joint_model == 'first_order':
        kind[nt:] = ACTUATOR_FIRST_ORDER
        p1[nt:] = _per(f'{prefix}joints.time_constant_s', joint_time_constant_s, nj)
    return ActuatorParameters(kind, p1, p2)
