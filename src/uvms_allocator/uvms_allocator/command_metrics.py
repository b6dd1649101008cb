"""How well an actuator could follow its commands (issue 24 item 1): per-actuator metrics.

Pure numpy, no ROS; the report (``uvms_bringup``) may call :func:`command_metrics` on a
run's command and applied series. Definitions (``docs/allocator.md`` "Command quality"):

- ``step_median_pct``, ``step_p99_pct``: median and 99th percentile of
  ``|u[k] - u[k-1]|`` over the control periods, in % of the actuator's limit
  ``max(|lo|, |hi|)``.
- ``flips_per_min``: swings of the command from beyond ``+25 %`` of the limit to beyond
  ``-25 %`` (or back), counted with that hysteresis (a command that stays on one side
  counts nothing), per minute of the series; ``own_flips_per_min`` counts only those
  that the applied effort does not follow: a swing to the side ``s`` is the applied
  effort's own zero crossing when, from the previous swing to ``lag_s`` (0.5 s, the
  lead's longest time constant ``kernels.LEAD_TIME_CONSTANT_MAX``) after this one, the
  applied effort is on the previous side ``-s`` and after that on ``s`` (it crossed
  from the old side to the new one: a swing that leads the applied effort's own
  crossing is not chatter). Before (issue 24 item 1) the applied effort's side was
  read at the instant of the previous swing, before the applied effort had followed
  that swing (it lags by 0.01-0.07 s, measured): every swing of a thrust that reverses
  and reverses back was counted as chatter.
- ``tv_ratio``: total variation of the command over that of the applied effort (the
  applied effort interpolated at the command times), both ``sum |x[k] - x[k-1]|``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]
FLIP_FRACTION = 0.25


def _flips(u: FloatArray, applied: FloatArray, level: float, window: int
           ) -> tuple[int, int]:
    """Return ``(flips, own)``: hysteresis sign swings beyond ``level`` (see module).

    A swing to the side ``s`` is the applied effort's own when, between the previous
    swing and ``window`` samples after this one, the applied effort is on the side
    ``-s`` and later on ``s`` (it crossed zero the same way, lagging the command);
    ``own`` counts the others.
    """
    side = 0
    side_at = -1
    flips = own = 0
    for k in range(u.size):
        s = 1 if u[k] > level else -1 if u[k] < -level else 0
        if s == 0 or s == side:
            continue
        if side != 0:
            flips += 1
            a = np.sign(applied[side_at:min(u.size, k + window + 1)])
            old = np.flatnonzero(a == -s)
            if not (old.size and np.any(a[old[0]:] == s)):
                own += 1
        side, side_at = s, k
    return flips, own


def command_metrics(t: ArrayLike, command: ArrayLike, applied_t: ArrayLike,
                    applied: ArrayLike, limit: ArrayLike,
                    names: tuple[str, ...] | None = None,
                    lag_s: float = 0.5) -> dict[str, dict[str, Any]]:
    """Return the command-quality metrics of each actuator (module docstring).

    Parameters
    ----------
    t : (N,) times of the commands (s), one per control period.
    command : (N, p) commands (N, N m).
    applied_t : (M,) times of the applied efforts (s).
    applied : (M, p) applied efforts (N, N m).
    limit : (p,) each actuator's limit ``max(|lo|, |hi|)`` (N, N m; > 0).
    names : optional actuator names (default ``actuator_<i>``).
    lag_s : how long after a command swing the applied effort may cross zero (s).

    Returns
    -------
    dict
        ``{name: {step_median_pct, step_p99_pct, flips_per_min, own_flips_per_min,
        tv_ratio}}``.
    """
    ta = np.asarray(t, dtype=np.float64)
    u = np.asarray(command, dtype=np.float64)
    tb = np.asarray(applied_t, dtype=np.float64)
    y = np.asarray(applied, dtype=np.float64)
    lim = np.asarray(limit, dtype=np.float64)
    p = u.shape[1]
    names = names or tuple(f'actuator_{i}' for i in range(p))
    minutes = max(float(ta[-1] - ta[0]), 1e-9) / 60.0 if ta.size > 1 else 1e-9
    out: dict[str, dict[str, Any]] = {}
    for i in range(p):
        ui = u[:, i]
        yi = np.interp(ta, tb, y[:, i]) if tb.size else np.zeros_like(ui)
        du = np.abs(np.diff(ui))
        dy = np.abs(np.diff(yi))
        li = float(lim[i])
        window = int(round(lag_s / max(float(np.median(np.diff(ta))), 1e-9))) \
            if ta.size > 1 else 0
        flips, own = _flips(ui, yi, FLIP_FRACTION * li, window)
        tv_y = float(dy.sum())
        out[names[i]] = {
            'step_median_pct': float(100.0 * np.median(du) / li) if du.size else 0.0,
            'step_p99_pct': float(100.0 * np.percentile(du, 99) / li) if du.size else 0.0,
            'flips_per_min': flips / minutes,
            'own_flips_per_min': own / minutes,
            'tv_ratio': float(du.sum()) / tv_y if tv_y > 0.0 else float('inf'),
        }
    return out
