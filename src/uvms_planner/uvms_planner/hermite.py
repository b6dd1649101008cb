"""Quintic Hermite interpolation of (position, velocity, acceleration) samples.

This is how ros2_control's ``joint_trajectory_controller`` (and this project's allocator)
sample a ``JointTrajectory`` whose points carry positions, velocities and accelerations:
on each segment the unique quintic matching all three at both ends. Its third derivative
is the jerk ``d3q/dt3`` of the sampled reference.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def quintic_hermite(times: FloatArray, p: FloatArray, v: FloatArray, a: FloatArray,
                    t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Sample the quintic Hermite spline through ``(times, p, v, a)`` at ``t``.

    Parameters
    ----------
    times : (N,) array
        Strictly increasing knot times (s).
    p, v, a : (N, d) arrays
        Values, first and second derivatives at the knots.
    t : array_like
        Times (s); clamped to ``[times[0], times[-1]]``.

    Returns
    -------
    (p, v, a, j) at ``t``, each of shape ``t.shape + (d,)``.
    """
    tt = np.atleast_1d(np.asarray(t, dtype=np.float64))
    tt = np.clip(tt, times[0], times[-1])
    i = np.clip(np.searchsorted(times, tt, side="right") - 1, 0, times.size - 2)
    h = (times[i + 1] - times[i])[:, None]
    s = ((tt - times[i])[:, None]) / h
    p0, p1, v0, v1, a0, a1 = p[i], p[i + 1], v[i] * h, v[i + 1] * h, a[i] * h * h, \
        a[i + 1] * h * h
    dp = p1 - p0
    c3 = 10 * dp - 6 * v0 - 4 * v1 - 1.5 * a0 + 0.5 * a1
    c4 = -15 * dp + 8 * v0 + 7 * v1 + 1.5 * a0 - a1
    c5 = 6 * dp - 3 * v0 - 3 * v1 - 0.5 * a0 + 0.5 * a1
    c2 = 0.5 * a0
    pos = p0 + s * (v0 + s * (c2 + s * (c3 + s * (c4 + s * c5))))
    vel = (v0 + s * (2 * c2 + s * (3 * c3 + s * (4 * c4 + s * 5 * c5)))) / h
    acc = (2 * c2 + s * (6 * c3 + s * (12 * c4 + s * 20 * c5))) / h ** 2
    jerk = (6 * c3 + s * (24 * c4 + s * 60 * c5)) / h ** 3
    shape = np.shape(t) + (p.shape[1],)
    return pos.reshape(shape), vel.reshape(shape), acc.reshape(shape), jerk.reshape(shape)
