"""Dynamic feasibility of a plan: the actuator efforts it needs, against their limits.

Along the plan, the generalized forces come from the model's inverse dynamics
(Eq. 8: ``tau = M wdot + C w + D w + G`` with ``w = B^-1 qdot``,
``wdot = B^-1 (qddot - Bdot w)``, Eqs. 11-12), and the actuator efforts from the
limit-normalised least-norm allocation over all actuators
``F = L (E L)^+ tau``, ``L = diag(max(|F_min|, |F_max|))``: it minimises
``sum (F_i / L_i)^2``, so no actuator is loaded far beyond the others when another
combination exists (the paper's Eq. 14 with ``W^-1 = L^2``). The joints have one
actuator each, so their torques are exactly the joint rows of ``tau``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from uvms_model import UvmsModel
from uvms_planner import kernel

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class FeasibilityReport:
    """Actuator demand of a plan.

    Attributes
    ----------
    actuator_names : tuple of str
    times : (K,) array
        Plan times of the evaluated samples (s).
    tau : (K, 6+n) array
        Generalized forces (N, N m; body frame for the vehicle).
    efforts : (K, p) array
        Allocated actuator efforts (N, N m).
    demand : (K, p) array
        Effort as a fraction of the limit on its side (1 = at the limit).
    peak_fraction : (p,) array
        Peak of ``demand`` per actuator.
    time_beyond_limit : (p,) array
        Time (s) with ``demand > 1``.
    time_beyond_fraction : (p,) array
        Time (s) with ``demand > limit_fraction``.
    limit_fraction : float
        The configured fraction (``time_scaling.limit_fraction``).
    """

    actuator_names: tuple[str, ...]
    times: FloatArray
    tau: FloatArray
    efforts: FloatArray
    demand: FloatArray
    peak_fraction: FloatArray
    time_beyond_limit: FloatArray
    time_beyond_fraction: FloatArray
    limit_fraction: float

    @property
    def worst(self) -> tuple[str, float]:
        """The actuator with the highest peak demand and that peak."""
        i = int(np.argmax(self.peak_fraction))
        return self.actuator_names[i], float(self.peak_fraction[i])

    @property
    def feasible(self) -> bool:
        """Whether every actuator stays within ``limit_fraction`` of its limit."""
        return bool(np.all(self.peak_fraction <= self.limit_fraction))


def allocate_least_norm(model: UvmsModel, tau: FloatArray) -> FloatArray:
    """``F = L (E L)^+ tau`` for rows of ``tau`` (K, 6+n): efforts (K, p) in N, N m."""
    E = model.actuator_matrix()
    lim = np.maximum(np.abs(model.actuator_min), np.abs(model.actuator_max))
    pinv = np.linalg.pinv(E * lim)
    return np.asarray((tau @ pinv.T) * lim)


def model_arrays(model: UvmsModel) -> tuple[np.ndarray, ...]:
    """Return the model's packed kernel arrays (read-only views; see uvms_model.kernels).

    The last two are the added-mass part of the inertias and the water velocity (still
    water: the plan's drag and inverse dynamics are those of still water).
    """
    return (model._tree, model._axes, model._inertia, model._restoring, model._drag6,
            model._strip, model._ee, model._gravity_dir, model._added, model._no_current)


def generalized_forces(model: UvmsModel, q: FloatArray, qd: FloatArray,
                       qdd: FloatArray) -> FloatArray:
    """Inverse dynamics along samples ``(K, 6+n)`` of ``q, dq/dt, d2q/dt2``: ``tau`` (K, 6+n).

    ``w = B^-1 qdot``, ``wdot = B^-1 (qddot - Bdot w)``, ``tau = M wdot + xi`` (Eq. 8),
    in one compiled loop (:func:`uvms_planner.kernel.generalized_forces`).
    """
    return np.asarray(kernel.generalized_forces(
        np.ascontiguousarray(q, dtype=np.float64), np.ascontiguousarray(qd, dtype=np.float64),
        np.ascontiguousarray(qdd, dtype=np.float64), *model_arrays(model)))


def feasibility(model: UvmsModel, times: FloatArray, q: FloatArray, qd: FloatArray,
                qdd: FloatArray, limit_fraction: float) -> FeasibilityReport:
    """Evaluate the demand of the samples given (every one weighs ``dt`` = their spacing)."""
    tau = generalized_forces(model, q, qd, qdd)
    F = allocate_least_norm(model, tau)
    lo, hi = np.asarray(model.actuator_min), np.asarray(model.actuator_max)
    demand = np.where(F >= 0.0, F / hi, F / lo)
    dt = float(times[1] - times[0]) if times.size > 1 else 0.0
    return FeasibilityReport(
        tuple(model.actuator_names), times, tau, F, demand, demand.max(axis=0),
        dt * np.sum(demand > 1.0, axis=0), dt * np.sum(demand > limit_fraction, axis=0),
        float(limit_fraction))
