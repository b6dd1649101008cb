"""Quintic Hermite interpolation: the one implementation (planner and allocator alike).

What it is: on each segment between two points that carry a value, its first and its
second derivative (position, velocity, acceleration), the unique quintic polynomial that
matches all three at both ends. ros2_control's ``joint_trajectory_controller`` samples a
``JointTrajectory`` whose points carry positions, velocities and accelerations this way,
and so does this project's allocator; the planner samples its dense plan and its
re-timed continuations with it. Not a paper equation (the paper's reference is the
planner's dense plan; this is how that plan travels between samples). Its third
derivative is the jerk ``d3q/dt3`` of the sampled reference.

A segment is written in the time ``tau`` (s) since its start, ``p(tau) = sum c_k tau^k``:

- :func:`quintic_coefficients`: ``c_0 .. c_5`` from the end values (numpy, broadcasting
  over segments and coordinates);
- :func:`quintic_eval`: ``(p, p', p'', p''')`` at ``tau`` by Horner's rule (plain numpy,
  broadcasting; :data:`quintic_eval_jit` is the same function compiled by numba for the
  allocator's compiled control step);
- :func:`quintic_hermite`: the numpy entry that samples a whole spline at many times (the
  planner's), the two above on the segment of each time.
"""

from __future__ import annotations

from typing import Any

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def quintic_coefficients(h: float | FloatArray, p0: FloatArray, v0: FloatArray, a0: FloatArray,
                         p1: FloatArray, v1: FloatArray, a1: FloatArray) -> FloatArray:
    """Coefficients ``c0..c5`` of the quintic Hermite segment on ``[0, h]``.

    ``p(tau) = sum c_k tau^k`` with ``p, p', p''`` equal to ``(p0, v0, a0)`` at 0 and
    ``(p1, v1, a1)`` at ``h`` (s). Returns shape ``(6, n)``; with ``h`` of shape
    ``(S, 1)`` and the end values ``(S, n)``, all ``S`` segments: ``(6, S, n)``. Units:
    those of ``p`` times ``s^-k`` for ``c_k``.
    """
    d = p1 - p0
    c3 = (20.0 * d - (8.0 * v1 + 12.0 * v0) * h - (3.0 * a0 - a1) * h * h) / (2.0 * h ** 3)
    c4 = (-30.0 * d + (14.0 * v1 + 16.0 * v0) * h + (3.0 * a0 - 2.0 * a1) * h * h) / (
        2.0 * h ** 4)
    c5 = (12.0 * d - 6.0 * (v1 + v0) * h - (a0 - a1) * h * h) / (2.0 * h ** 5)
    return np.stack((p0, v0, 0.5 * a0, c3, c4, c5))


def quintic_eval(c: Any, s: Any) -> Any:
    """Return ``(q, qd, qdd, qddd)`` of the quintic segment ``c`` (6, n) at ``s`` (s).

    ``s`` is the time since the segment's start (``tau``). In plain numpy ``c`` may be
    ``(6, M, n)`` with ``s`` of shape ``(M, 1)`` (M segments, each at its own time).
    """
    q = c[0] + s * (c[1] + s * (c[2] + s * (c[3] + s * (c[4] + s * c[5]))))
    qd = c[1] + s * (2.0 * c[2] + s * (3.0 * c[3] + s * (4.0 * c[4] + s * 5.0 * c[5])))
    qdd = 2.0 * c[2] + s * (6.0 * c[3] + s * (12.0 * c[4] + s * 20.0 * c[5]))
    qddd = 6.0 * c[3] + s * (24.0 * c[4] + s * 60.0 * c[5])
    return q, qd, qdd, qddd


#: :func:`quintic_eval` compiled for numba kernels (``uvms_allocator.kernels.plan_sample``
#: calls it inside the control step's compiled call); the same arithmetic, the same bits.
quintic_eval_jit = numba.njit(cache=True, nogil=True)(quintic_eval)


def quintic_hermite(times: FloatArray, p: FloatArray, v: FloatArray, a: FloatArray,
                    t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Sample the quintic Hermite spline through ``(times, p, v, a)`` at ``t``.

    Parameters
    ----------
    times : (N,) array
        Strictly increasing knot times (s), ``N >= 2``.
    p, v, a : (N, d) arrays
        Values, first and second derivatives at the knots.
    t : array_like
        Times (s); clamped to ``[times[0], times[-1]]``.

    Returns
    -------
    (p, v, a, j) at ``t``, each of shape ``t.shape + (d,)``: the segment
    ``times[i] <= t < times[i+1]`` (the last one at ``times[-1]``) by
    :func:`quintic_coefficients` and :func:`quintic_eval`.
    """
    tt = np.atleast_1d(np.asarray(t, dtype=np.float64))
    tt = np.clip(tt, times[0], times[-1])
    i = np.clip(np.searchsorted(times, tt, side="right") - 1, 0, times.size - 2)
    h = (times[i + 1] - times[i])[:, None]
    c = quintic_coefficients(h, p[i], v[i], a[i], p[i + 1], v[i + 1], a[i + 1])
    pos, vel, acc, jerk = quintic_eval(c, (tt - times[i])[:, None])
    shape = np.shape(t) + (p.shape[1],)
    return pos.reshape(shape), vel.reshape(shape), acc.reshape(shape), jerk.reshape(shape)
