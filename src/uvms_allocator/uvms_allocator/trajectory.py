"""Sampling of a planned joint-space trajectory at the control time.

As ros2_control's ``joint_trajectory_controller`` does for points that carry positions,
velocities and accelerations: between two points, the quintic Hermite polynomial that
matches position, velocity and acceleration at both ends; its third derivative is the
jerk ``qddd_d`` the third-order law needs (consistent with ``qdd_d``, not a difference).
Before the plan's first point the first pose is held, after the last point the last pose
(zero derivatives). A new plan is entered by a C3 blend (``docs/allocator.md``).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from uvms_allocator.kernels import plan_box_sample
from uvms_model.angles import wrap_angle  # re-exported: the core wraps its errors with it
from uvms_model.hermite import quintic_coefficients  # the one quintic Hermite

FloatArray = NDArray[np.float64]
Setpoint = tuple[FloatArray, FloatArray, FloatArray, FloatArray]


class TrajectoryError(ValueError):
    """A trajectory that cannot be tracked; the message says why."""


class Sampler(Protocol):
    """Anything that gives ``(q, qd, qdd, qddd)`` at a time ``t`` (s)."""

    def sample(self, t: float) -> Setpoint:
        """Return the setpoint at sim time ``t`` (s)."""
        ...


class PlanSampler:
    """A validated plan: ``times`` (s after ``start_time``) and ``q, qd, qdd`` per point.

    Parameters
    ----------
    start_time : float
        Sim time (s) of ``times = 0`` (the message's ``header.stamp``).
    times : array_like, shape (N,)
        ``time_from_start`` of each point (s), strictly increasing, ``>= 0``.
    q, qd, qdd : array_like, shape (N, n)
        Generalized coordinates (m, rad), ``dq/dt``, ``d2q/dt2`` at the points.
    box_s : float
        Width (s) of the centred box filter :meth:`sample` applies
        (:func:`kernels.plan_box_sample`; ``Allocator`` gives its ``reference_box_s``);
        0: the quintic Hermite segments themselves.
    """

    def __init__(self, start_time: float, times: ArrayLike, q: ArrayLike, qd: ArrayLike,
                 qdd: ArrayLike, n: int, box_s: float = 0.0) -> None:
        t0 = float(start_time)
        if not np.isfinite(t0):
            raise TrajectoryError(f'start_time must be finite (got {start_time})')
        tt = np.array(times, dtype=np.float64)
        if tt.ndim != 1 or tt.size == 0:
            raise TrajectoryError(f'times must have shape (N,), N >= 1 (got {tt.shape})')
        arrays = []
        for name, value in (('q', q), ('qd', qd), ('qdd', qdd)):
            arr = np.array(value, dtype=np.float64)
            if arr.shape != (tt.size, n):
                raise TrajectoryError(f'{name} must have shape ({tt.size}, {n}) '
                                      f'(got {arr.shape})')
            if not np.all(np.isfinite(arr)):
                raise TrajectoryError(f'{name} has non-finite values (NaN or Inf)')
            arrays.append(arr)
        if not np.all(np.isfinite(tt)) or np.any(tt < 0.0):
            raise TrajectoryError('times must be finite and >= 0')
        if np.any(np.diff(tt) <= 0.0):
            raise TrajectoryError('times must be strictly increasing')
        self.n = n
        self.box_s = float(box_s)
        self.start_time = t0
        self.times = tt
        self.q, self.qd, self.qdd = arrays
        self.end_time = t0 + float(tt[-1])
        # All segments at once (one array expression, not a Python loop per segment: a
        # 4801-point plan arrives while the real-time loop runs).
        h = np.diff(tt)[:, None]
        q_, qd_, qdd_ = self.q, self.qd, self.qdd
        coef = quintic_coefficients(h, q_[:-1], qd_[:-1], qdd_[:-1], q_[1:], qd_[1:],
                                    qdd_[1:])
        coef = np.ascontiguousarray(coef.transpose(1, 0, 2))
        #: ``(times, coef, q_first, q_last)``: the segments as :func:`kernels.plan_sample`
        #: takes them (``coef`` (N-1, 6, n) per segment; float64, contiguous). Not to be
        #: modified.
        self.segments = (tt, coef, self.q[0].copy(), self.q[-1].copy())

    def sample(self, t: float) -> Setpoint:
        """Return ``(q, qd, qdd, qddd)`` at sim time ``t`` (s).

        Before the first point the first pose, from the last point on the last pose
        (zero derivatives); between, the quintic Hermite segment
        (:func:`kernels.plan_sample`, one compiled call), through the box filter of
        ``box_s`` when it is positive (:func:`kernels.plan_box_sample`; ``Allocator``
        samples inside its step's compiled call with the same function and width).
        """
        return plan_box_sample(self.segments, float(t) - self.start_time, self.box_s)


class HoldSampler:
    """Holds one pose ``q`` with zero derivatives (before the first plan's blend)."""

    def __init__(self, q: ArrayLike) -> None:
        self.q = np.array(q, dtype=np.float64)
        self.end_time = -np.inf

    def sample(self, t: float) -> Setpoint:
        """Return ``(q, 0, 0, 0)``."""
        z = np.zeros_like(self.q)
        return self.q.copy(), z, z.copy(), z.copy()


class MotionSampler:
    """The measured state ``q`` moving on at its measured rate ``qd`` from ``t0`` (s).

    ``(q + qd (t - t0), qd, 0, 0)``: the origin of the blend back into the plan after a
    pause of the tracking (``Allocator.resume``), so that the reference starts where the
    vehicle and arm are *and as they move* (from :class:`HoldSampler`, at rest, the
    reference would first brake a moving vehicle: 10 cm of transient after a 10 ms
    deactivation on the feasible square, issue 26).
    """

    def __init__(self, q: ArrayLike, qd: ArrayLike, t0: float) -> None:
        self.q = np.array(q, dtype=np.float64)
        self.qd = np.array(qd, dtype=np.float64)
        self.t0 = float(t0)
        self.end_time = -np.inf

    def sample(self, t: float) -> Setpoint:
        """Return ``(q + qd (t - t0), qd, 0, 0)``."""
        z = np.zeros_like(self.q)
        return self.q + self.qd * (float(t) - self.t0), self.qd.copy(), z, z.copy()


def smoothstep7(u: float) -> tuple[float, float, float, float]:
    """Septic smoothstep ``s(u) = 35u^4 - 84u^5 + 70u^6 - 20u^7`` and ``s', s'', s'''``.

    ``s(0) = 0``, ``s(1) = 1`` and its first three derivatives vanish at both ends, so a
    blend with it keeps ``q, qd, qdd`` and ``qddd`` of the setpoint continuous.
    """
    u = min(max(u, 0.0), 1.0)
    u2, u3 = u * u, u * u * u
    s = u3 * u * (35.0 - 84.0 * u + 70.0 * u2 - 20.0 * u3)
    s1 = u3 * (140.0 - 420.0 * u + 420.0 * u2 - 140.0 * u3)
    s2 = u2 * (420.0 - 1680.0 * u + 2100.0 * u2 - 840.0 * u3)
    s3 = u * (840.0 - 5040.0 * u + 8400.0 * u2 - 4200.0 * u3)
    return s, s1, s2, s3


class BlendSampler:
    """Switch from ``old`` to ``new`` over ``[t0, t0 + duration]`` with :func:`smoothstep7`.

    ``y = o + s (n - o)``; its derivatives follow by the product rule, so the setpoint
    and its first three derivatives are continuous at both ends of the blend. Angle
    coordinates (``angle_mask``) blend along the shorter way (difference wrapped to
    ``[-pi, pi)``).
    """

    def __init__(self, old: Sampler, new: Sampler, t0: float, duration: float,
                 angle_mask: NDArray[np.bool_]) -> None:
        self.old, self.new = old, new
        self.t0 = float(t0)
        self.duration = float(duration)
        self.end_time = self.t0 + self.duration
        self._angles = angle_mask

    def sample(self, t: float) -> Setpoint:
        """Return the blended ``(q, qd, qdd, qddd)`` at ``t`` (s)."""
        n = self.new.sample(t)
        if t >= self.end_time:
            return n
        o = self.old.sample(t)
        s, s1, s2, s3 = smoothstep7((t - self.t0) / self.duration)
        T = self.duration
        s1, s2, s3 = s1 / T, s2 / (T * T), s3 / (T * T * T)
        d0 = n[0] - o[0]
        d0[self._angles] = wrap_angle(d0[self._angles])
        d1, d2, d3 = n[1] - o[1], n[2] - o[2], n[3] - o[3]
        q = o[0] + s * d0
        qd = o[1] + s1 * d0 + s * d1
        qdd = o[2] + s2 * d0 + 2.0 * s1 * d1 + s * d2
        qddd = o[3] + s3 * d0 + 3.0 * s2 * d1 + 3.0 * s1 * d2 + s * d3
        return q, qd, qdd, qddd
