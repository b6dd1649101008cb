"""The command figures of ``uvms report --plots DIR``: what each actuator was asked to do.

The paper's Figure 6 (``fig6_actuator_forces.png``) shows the efforts the actuators
produced; a command that chatters around a smooth effort does not show there. One figure
per run (``commands_<method>.png``): per actuator the command (light, thin) over the
applied effort (dark), the limits dashed red, and in each panel's title the report's
command-quality numbers (issue 24: median and p99 ``|u[k] - u[k-1]|`` in % of the limit,
sign flips beyond 25 % of the limit a minute and those the applied effort does not make,
``uvms_allocator.command_metrics``). Below, the 4 s window where the command of the
actuator with the most such flips moves most, where a chatter or a limit cycle shows
sample by sample.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from uvms_bringup.rundata import Run

WINDOW_S = 4.0  # s, the zoomed window around the largest command change


def _panel_title(name: str, quality: dict[str, Any]) -> str:
    """``name: median / p99 % per period, flips/min (not the applied's)``."""
    q = quality.get(name)
    if not q:
        return name
    return (f"{name}: {q['step_median_pct']:.1f} / {q['step_p99_pct']:.1f} %, "
            f"{q['flips_per_min']:.0f} ({q['own_flips_per_min']:.0f}) flips/min")


def _busiest_window(t: np.ndarray, u: np.ndarray, limit: np.ndarray,
                    quality: dict[str, Any], names_: Sequence[str]) -> float:
    """Return the centre (s) of the :data:`WINDOW_S` window to zoom on.

    The window where the command of the actuator with the most unmatched sign flips
    (else the largest p99 change) moves most (total variation in % of its limit).
    """
    if t.size < 2:
        return float(t[0]) if t.size else 0.0

    def score(n: str) -> tuple[float, float]:
        q = quality.get(n, {})
        return (q.get('own_flips_per_min', 0.0), q.get('step_p99_pct', 0.0))
    k = names_.index(max(names_, key=score))
    tv = np.concatenate(([0.0], np.cumsum(np.abs(np.diff(u[:, k])) / limit[k])))
    dt = float(np.median(np.diff(t)))
    w = max(1, int(round(WINDOW_S / dt)))
    if t.size <= w:
        return float(0.5 * (t[0] + t[-1]))
    start = int(np.argmax(tv[w:] - tv[:-w]))
    return float(t[start] + WINDOW_S / 2)


def _run_name(run: Run) -> str:
    """Return the method part of ``scenario/method`` (the figure's file name)."""
    return run.label.rsplit('/', 1)[-1].replace(' ', '_') or 'run'


def command_figure(run: Run, result: dict[str, Any], out_dir: Path, model: Any,
                   plt: Any) -> Path | None:
    """Write ``commands_<method>.png`` of one run; None without command and applied."""
    cmd, app = run.command, run.applied
    if cmd is None or app is None or len(cmd) < 2:
        return None
    names_ = [n for n in model.actuator_names if n in cmd.names and n in app.names]
    limit = np.maximum(np.abs(model.actuator_min), np.abs(model.actuator_max))
    limit = np.array([limit[model.actuator_names.index(n)] for n in names_])
    quality = result.get('command_quality', {})
    u = np.column_stack([cmd.column(n) for n in names_])
    centre = _busiest_window(cmd.t, u, limit, quality, names_)
    lo_t, hi_t = centre - WINDOW_S / 2, centre + WINDOW_S / 2
    cols = 4
    rows = (len(names_) + cols - 1) // cols
    fig, axes = _canvas(plt, rows, cols)
    for k, name in enumerate(names_):
        i = model.actuator_names.index(name)
        whole, zoom = axes[k // cols, k % cols], axes[rows + k // cols, k % cols]
        inside = (cmd.t >= lo_t) & (cmd.t <= hi_t)
        inside_a = (app.t >= lo_t) & (app.t <= hi_t)
        for ax, mc, ma in ((whole, slice(None), slice(None)), (zoom, inside, inside_a)):
            first = k == 0 and ax is whole
            ax.plot(cmd.t[mc], cmd.column(name)[mc], color='tab:orange', linewidth=0.5,
                    alpha=0.8, label='command' if first else None)
            ax.plot(app.t[ma], app.column(name)[ma], color='tab:blue', linewidth=1.0,
                    label='applied' if first else None)
            ax.axhline(model.actuator_max[i], color='r', linestyle='--', linewidth=0.7)
            ax.axhline(model.actuator_min[i], color='r', linestyle='--', linewidth=0.7)
            ax.grid(True, alpha=0.3)
            ax.tick_params(labelsize=7)
        whole.set_title(_panel_title(name, quality), fontsize=8)
        whole.axvspan(lo_t, hi_t, color='0.85', zorder=0)
        zoom.set_title(f'{name}, {lo_t:.1f}-{hi_t:.1f} s', fontsize=8)
    for k in range(len(names_), rows * cols):
        axes[k // cols, k % cols].set_visible(False)
        axes[rows + k // cols, k % cols].set_visible(False)
    fig.suptitle(f'{run.label}: commands (orange) over applied efforts (blue)\ntitles: '
                 f'median / p99 |change| per period (% of the limit), sign flips beyond '
                 f'25 % a minute (in brackets: not made by the applied effort); grey: the '
                 f'window zoomed below', fontsize=9)
    fig.legend(loc='upper right', fontsize=8, ncols=2)
    fig.subplots_adjust(left=0.05, right=0.99, bottom=0.04, top=0.93, hspace=0.6,
                        wspace=0.25)
    out = out_dir / f'commands_{_run_name(run)}.png'
    fig.savefig(out, dpi=100)
    _CANVASES[(rows, cols)] = (fig, axes)  # emptied and drawn into by the next run
    return out


# The figure of the last command figure drawn (per panel grid), kept for the next: its
# axes and their ticks are made once per process, not once per run (about a third of
# the figure's time). Emptied, it is what plt.subplots gives (the same PNG bytes).
_CANVASES: dict[tuple[int, int], tuple[Any, Any]] = {}


def _canvas(plt: Any, rows: int, cols: int) -> tuple[Any, Any]:
    """Return a figure of ``2 rows x cols`` panels: the kept one emptied, else a new one."""
    kept = _CANVASES.pop((rows, cols), None)
    if kept is None:
        fig, axes = plt.subplots(2 * rows, cols, figsize=(15, 2.1 * 2 * rows + 1.0))
        return fig, np.atleast_2d(axes)
    from matplotlib.transforms import Bbox

    fig, axes = kept
    for ax in axes.ravel():
        for artist in [*ax.lines, *ax.patches, *ax.texts, *ax.collections]:
            artist.remove()
        ax.set_visible(True)
        ax.dataLim = Bbox.null()  # as a new Axes: no data, limits from the next plot
        ax.ignore_existing_data_limits = True
        ax.set_autoscale_on(True)
        ax._request_autoscale_view()
    for legend in list(fig.legends):
        legend.remove()
    return fig, axes


def command_figures(runs: Sequence[Run], results: Sequence[dict[str, Any]],
                    out_dir: str | Path, model: Any = None) -> list[Path]:
    """Write one command figure per run into ``out_dir``; return their paths."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    from uvms_bringup.analysis import load_model

    model = load_model() if model is None else model
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = [command_figure(run, result, out, model, plt)
               for run, result in zip(runs, results, strict=True)]
    return [p for p in written if p is not None]
