"""Compiled resampling of a dense plan at warped times (the fault response's continuation).

:func:`uvms_planner.replan.warped_plan` builds a continuation from the published plan's
arrays at the old plan times ``sigma`` of the new samples: ``q, qd, qdd`` by the quintic
Hermite spline through the dense samples (:func:`uvms_model.hermite.quintic_hermite`),
scaled by the chain rule, and every other array (task paths, band velocities, ...)
linearly between samples. In numpy each of those is a gather of two rows, a few
temporaries of the whole remainder and a concatenation with the head (about 0.2 s for a
40 s remainder at 1 kHz, two thirds of a re-timing's wall time; issue 23, item 4). Here
each output row is written once, straight into the concatenated array, by the same
floating-point operations in the same order as the numpy expressions they replace (no
fused multiply-add: numba compiles without fastmath), so the continuation is the numpy
one bit for bit (test/planner/test_replan.py compares them).
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

_jit = numba.njit(cache=True, nogil=True)


@_jit
def hermite_warped_into(times: FloatArray, p: FloatArray, v: FloatArray, a: FloatArray,
                        jerk: FloatArray, tt: FloatArray, seg: NDArray[np.int64],
                        f: FloatArray, head: int, out: tuple) -> None:
    """Chain-ruled quintic Hermite samples of ``(times, p, v, a)`` into ``out`` rows ``head..``.

    ``tt`` (K,) old plan times, clamped to ``[times[0], times[-1]]``; ``seg`` (K,) their
    segments (``quintic_hermite``'s index); ``jerk`` (K, d) the old jerk at ``tt``;
    ``f = (sigma', sigma'^2, sigma'^3, sigma'', sigma''')`` (5, K). With the spline's
    ``(q, q', q'')`` at ``tt``: ``out = (q, q' s', q'' s'^2 + q' s'',
    jerk s'^3 + 3 q'' s' s'' + q' s''')``, each (head + K, d); rows below ``head`` are
    left to the caller. The operations are those of ``quintic_coefficients`` and
    ``quintic_eval`` (:mod:`uvms_model.hermite`), then of the chain rule in
    :func:`uvms_planner.replan.warped_plan`, in their order.
    """
    oq, oqd, oqdd, oqddd = out
    for k in range(tt.shape[0]):
        i = seg[k]
        h = times[i + 1] - times[i]
        s = tt[k] - times[i]
        h3, h4, h5 = 2.0 * h ** 3.0, 2.0 * h ** 4.0, 2.0 * h ** 5.0
        sd, sd2, sd3, sdd, sddd = f[0, k], f[1, k], f[2, k], f[3, k], f[4, k]
        r = head + k
        for c in range(p.shape[1]):
            p0, v0, a0, p1, v1, a1 = p[i, c], v[i, c], a[i, c], p[i + 1, c], v[i + 1, c], \
                a[i + 1, c]
            d = p1 - p0
            c2 = 0.5 * a0
            c3 = (20.0 * d - (8.0 * v1 + 12.0 * v0) * h - (3.0 * a0 - a1) * h * h) / h3
            c4 = (-30.0 * d + (14.0 * v1 + 16.0 * v0) * h + (3.0 * a0 - 2.0 * a1) * h * h) / h4
            c5 = (12.0 * d - 6.0 * (v1 + v0) * h - (a0 - a1) * h * h) / h5
            q = p0 + s * (v0 + s * (c2 + s * (c3 + s * (c4 + s * c5))))
            qd = v0 + s * (2.0 * c2 + s * (3.0 * c3 + s * (4.0 * c4 + s * 5.0 * c5)))
            qdd = 2.0 * c2 + s * (6.0 * c3 + s * (12.0 * c4 + s * 20.0 * c5))
            oq[r, c] = q
            oqd[r, c] = qd * sd
            oqdd[r, c] = qdd * sd2 + qd * sdd
            oqddd[r, c] = jerk[k, c] * sd3 + 3.0 * qdd * sd * sdd + qd * sddd


@_jit
def lerp_into(a: FloatArray, seg: NDArray[np.int64], w: FloatArray, fa: FloatArray,
              b: FloatArray, fb: FloatArray, head: int, out: FloatArray) -> None:
    """``out[head + k] = lerp(a)_k fa_k (+ lerp(b)_k fb_k)``; rows below ``head``: ``a``'s.

    ``lerp(a)_k = a[seg_k] (1 - w_k) + a[seg_k + 1] w_k`` (the numpy expression of
    :func:`uvms_planner.replan.warped_plan`); ``a, b`` (N, c), ``b`` empty (0, c) for
    none; ``fa, fb`` (K,) per-row factors (ones for none: ``x * 1.0`` is ``x``).
    """
    for r in range(head):
        for c in range(a.shape[1]):
            out[r, c] = a[r, c]
    two = b.shape[0] > 0
    for k in range(seg.shape[0]):
        i = seg[k]
        wk = w[k]
        u = 1.0 - wk
        r = head + k
        for c in range(a.shape[1]):
            x = (a[i, c] * u + a[i + 1, c] * wk) * fa[k]
            if two:
                x = x + (b[i, c] * u + b[i + 1, c] * wk) * fb[k]
            out[r, c] = x
