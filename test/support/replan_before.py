"""``warped_plan`` as it was before its resampling was compiled (issue 23, item 4).

A verbatim copy of ``uvms_planner.replan.warped_plan`` at main 0af6457 (numpy: a gather,
temporaries and a concatenation per array; only this docstring is new). It is the oracle
of ``test_replan.py::test_warped_plan_is_the_numpy_one_bit_for_bit``, which requires the
compiled resampling (:mod:`uvms_planner.resample`) to give the same continuation, bit for
bit. Not used by the project's code.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from uvms_planner.planner import Plan
from uvms_planner.replan import on_grid, phase_warp

FloatArray = NDArray[np.float64]


def warped_plan(p: Plan, splice_index: int, rate: float, ramp_s: float) -> Plan:
    """Return the continuation of ``p``: its samples up to ``splice_index``, then time-warped.

    Same time step as ``p``; the new plan ends when the warped time reaches ``p``'s end
    (``rate > 0``), or ``ramp_s`` after the splice at rest (``rate = 0``: a stop). Chain
    rule: ``q' = q_p'(sigma) sigma'``, ``q'' = q_p'' sigma'^2 + q_p' sigma''``,
    ``q''' = q_p''' sigma'^3 + 3 q_p'' sigma' sigma'' + q_p' sigma'''``; task arrays
    (positions) are resampled at ``sigma``, task velocities scaled by ``sigma'``.
    """
    t_old = p.times
    dt = float(t_old[1] - t_old[0])
    k_s = int(splice_index)
    t_s = float(t_old[k_s])
    rate, ramp_s, n_tail = on_grid(p, t_s, rate, ramp_s)
    t_new = np.arange(k_s + 1 + n_tail, dtype=np.float64) * dt
    tail = t_new[k_s + 1:]
    sigma, sd, sdd, sddd = phase_warp(tail, t_s, rate, ramp_s)
    sigma = np.minimum(sigma, p.duration)
    sigma[-1] = p.duration if rate > 0.0 else sigma[-1]  # exactly p's last sample (at rest)
    q_o, qd_o, qdd_o, qddd_o = p.sample(sigma)
    sd_, sdd_, sddd_ = sd[:, None], sdd[:, None], sddd[:, None]
    q_t = q_o
    qd_t = qd_o * sd_
    qdd_t = qdd_o * sd_ ** 2 + qd_o * sdd_
    qddd_t = qddd_o * sd_ ** 3 + 3.0 * qdd_o * sd_ * sdd_ + qd_o * sddd_
    # linear interpolation weights of sigma on the old grid, shared by every task array
    i = np.clip(np.searchsorted(t_old, sigma, side="right") - 1, 0, t_old.size - 2)
    w = (sigma - t_old[i]) / (t_old[i + 1] - t_old[i])

    def cat(head: FloatArray, new: FloatArray) -> FloatArray:
        return np.ascontiguousarray(np.concatenate([head[:k_s + 1], new]))

    def at(a: FloatArray) -> FloatArray:  # rows of ``a`` (over p.times) at sigma
        ww = w.reshape((-1,) + (1,) * (a.ndim - 1))
        return a[i] * (1.0 - ww) + a[i + 1] * ww

    def at_bands(a: FloatArray) -> FloatArray:  # (nb, N, ...) arrays at sigma, all bands
        ww = w.reshape((1, -1) + (1,) * (a.ndim - 2))
        return a[:, i] * (1.0 - ww) + a[:, i + 1] * ww

    def banded(a: FloatArray, new: FloatArray) -> FloatArray:
        return np.ascontiguousarray(np.concatenate([a[:, :k_s + 1], new], axis=1))

    sd_b, sdd_b = sd[None, :, None], sdd[None, :, None]
    bqd = at_bands(p.band_qd)
    band_qd = banded(p.band_qd, bqd * sd_b)
    band_qdd = banded(p.band_qdd, at_bands(p.band_qdd) * sd_b ** 2 + bqd * sdd_b)
    phase = None if p.path_phase is None else cat(p.path_phase, at(p.path_phase))
    return replace(
        p, times=t_new, q=cat(p.q, q_t), qd=cat(p.qd, qd_t), qdd=cat(p.qdd, qdd_t),
        qddd=cat(p.qddd, qddd_t), task_path=cat(p.task_path, at(p.task_path)),
        requested_task_path=cat(p.requested_task_path, at(p.requested_task_path)),
        raw_task_path=cat(p.raw_task_path, at(p.raw_task_path)),
        task_fk=cat(p.task_fk, at(p.task_fk)),
        task_velocity_fk=cat(p.task_velocity_fk, at(p.task_velocity_fk) * sd_),
        task_velocity=cat(p.task_velocity, at(p.task_velocity) * sd_),
        band_qd=band_qd, band_qdd=band_qdd,
        unrealized=banded(p.unrealized, at_bands(p.unrealized) * sd_b ** 2),
        band_sigma=banded(p.band_sigma, at_bands(p.band_sigma)),
        path_phase=phase, lead_out=p.lead_out / rate if rate > 0.0 else ramp_s)
