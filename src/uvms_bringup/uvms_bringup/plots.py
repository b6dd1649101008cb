"""Figures of ``uvms report --plots DIR`` (matplotlib, Agg), after the paper's Figures 3-7.

Every figure overlays the given runs (one colour per run, its label in the legend); the
scenario's exact task path is black, each planner's own target dashed in the run's colour;
fault times are vertical dotted lines lettered A, B, ... (as the paper marks the thruster
faults); actuator limits are dashed red lines. Series come from
:mod:`uvms_bringup.analysis` (this module never imports :mod:`uvms_bringup.report`).
"""

from __future__ import annotations

from collections.abc import Collection, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from uvms_bringup import analysis
from uvms_bringup.analysis import ee_errors, load_model, power_series
from uvms_bringup.metrics import cumulative_energy
from uvms_bringup.rundata import Run
from uvms_msgs_py import names

_COORD_UNITS = ('m', 'm', 'm', 'rad', 'rad', 'rad')
_FAULTS: list[dict[str, Any]] = []  # faults of the figures being drawn (for the letters)


def _letters(faults: Sequence[dict[str, Any]]) -> dict[str, str]:
    """Letter each faulty actuator A, B, ... in order of fault time (as the paper marks them)."""
    order: list[str] = []
    for f in sorted(faults, key=lambda f: (float(f['time_s']), str(f['actuator']))):
        if f['actuator'] not in order:
            order.append(str(f['actuator']))
    return {a: chr(65 + k % 26) for k, a in enumerate(order)}


def _fault_lines(ax: Any, faults: Sequence[dict[str, Any]], label: bool = True) -> None:
    letters = _letters(_FAULTS)
    seen: dict[float, list[str]] = {}
    for f in faults:
        seen.setdefault(float(f['time_s']), []).append(letters.get(str(f['actuator']), '?'))
    for t, marks in sorted(seen.items()):
        ax.axvline(t, color='0.4', linestyle=':', linewidth=1.0)
        if label:
            ax.annotate(','.join(sorted(set(marks))), (t, 1.0),
                        xycoords=('data', 'axes fraction'), xytext=(2, -10),
                        textcoords='offset points', fontsize=8, color='0.3')


def _fault_note(results: Sequence[dict[str, Any]]) -> str:
    faults = _all_faults(results)
    letters = _letters(faults)
    times: dict[str, set[float]] = {}
    for f in faults:
        times.setdefault(str(f['actuator']), set()).add(float(f['time_s']))
    return '; '.join(f'{letters[a]}: {a} fails at '
                     f'{", ".join(f"{t:g}" for t in sorted(times[a]))} s' for a in letters)


def _all_faults(results: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    return [f for r in results for f in r.get('faults', [])]


def _figure_legend(fig: Any, axes: Any, height_in: float, top_in: float = 0.45) -> int:
    """One legend for the whole figure under the title (never over a panel's markers).

    Anchored ``top_in`` inches below the figure's top; returns its number of rows.
    """
    handles, labels = [], []
    for ax in np.atleast_1d(axes).ravel():
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    if not handles:
        return 0
    # As many columns as the figure's width holds (about 0.065 in per character at 8 pt).
    per_col_in = 0.065 * max(len(lab) for lab in labels) + 0.7
    ncol = max(1, min(len(labels), 4, int(fig.get_size_inches()[0] / per_col_in)))
    fig.legend(handles, labels, loc='upper center', ncol=ncol, fontsize=8,
               bbox_to_anchor=(0.5, 1.0 - top_in / height_in), frameon=False)
    return (len(labels) + ncol - 1) // ncol


@dataclass
class _Canvas:
    """What every figure of one :func:`make_figures` call shares.

    ``plt`` is ``matplotlib.pyplot`` (Agg), ``colors`` the property cycle (run ``i`` is
    drawn in ``color(i)``), ``faults`` every run's faults, ``note`` the fault footer
    (empty without faults); :meth:`save` writes a figure into ``out`` and appends its
    path to ``written``.
    """

    plt: Any
    out: Path
    colors: list[str]
    faults: list[dict[str, Any]]
    note: str
    written: list[Path] = field(default_factory=list)

    def color(self, i: int) -> str:
        """Colour of run ``i``."""
        return self.colors[i % len(self.colors)]

    def save(self, fig: Any, name: str, *, top_in: float = 0.55, legend_rows: int = 0) -> None:
        """Lay out ``fig``, write it to ``out / name`` (110 dpi) and close it."""
        # top_in: room above the panels (suptitle / legend anchor); each legend row 0.2 in
        # plus 0.3 in for the panels' own titles.
        # Margins in inches (fixed: tight_layout costs more than drawing these figures):
        # x tick labels and label need ~0.55 in, the fault footer 0.25 in below them.
        w, h = fig.get_size_inches()
        bottom_in = 0.55 + (0.3 if self.note else 0.0)
        if self.note:
            fig.text(0.01, 0.08 / h, 'fault markers ' + self.note, fontsize=8, color='0.3')
        above_in = top_in + (0.22 * legend_rows + 0.35 if legend_rows else 0.0)
        fig.subplots_adjust(left=0.75 / w, right=1.0 - 0.2 / w, bottom=bottom_in / h,
                            top=1.0 - above_in / h, hspace=0.45, wspace=0.3)
        path = self.out / name
        fig.savefig(path, dpi=110)
        self.plt.close(fig)
        self.written.append(path)


#: The figures of :func:`make_figures`, in their order (the names ``only`` selects by).
FIGURES = ('ee_path', 'task_trajectories', 'ee_error', 'joint_trajectories', 'attitude',
           'actuator_forces', 'saturation', 'vehicle_power')


def make_figures(
    runs: Sequence[Run],
    results: Sequence[dict[str, Any]],
    out_dir: str | Path,
    model: Any = None,
    only: Collection[str] | None = None,
) -> list[Path]:
    """Write the report figures (PNG) for the runs into ``out_dir``; return their paths.

    In this order (:data:`FIGURES`): Figure 3 (end-effector path), Figure 4 (task-space
    trajectories), the end-effector error, Figure 5 (joint space), roll and pitch,
    Figure 6 (actuator efforts), the saturation depth, Figure 7 (vehicle path, power,
    energy). ``only``: draw just these of :data:`FIGURES` (``uvms report --jobs`` draws
    each in its own process; a figure is the same whichever draws it).
    """
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    model = load_model() if model is None else model
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    faults = _all_faults(results)
    _FAULTS[:] = faults
    canvas = _Canvas(plt, out, plt.rcParams['axes.prop_cycle'].by_key()['color'], faults,
                     _fault_note(results))
    steps = (lambda: _ee_path_figure(canvas, runs),
             lambda: _task_trajectories_figure(canvas, runs),
             lambda: _ee_error_figure(canvas, runs, results),
             lambda: _joint_trajectories_figure(canvas, runs),
             lambda: _attitude_figure(canvas, runs),
             lambda: _actuator_forces_figure(canvas, runs, model),
             lambda: _saturation_figure(canvas, results, model),
             lambda: _vehicle_power_figure(canvas, runs, model))
    unknown = set(only or ()) - set(FIGURES)
    if unknown:
        raise ValueError(f'unknown figure(s) {sorted(unknown)}; known: {FIGURES}')
    for name, step in zip(FIGURES, steps, strict=True):
        if only is None or name in only:
            step()
    return canvas.written


def _ee_path_figure(cv: _Canvas, runs: Sequence[Run]) -> None:
    """Figure 3: end-effector path in the horizontal plane (East right, North up)."""
    fig, ax = cv.plt.subplots(figsize=(7, 6.5))
    exact_drawn: list[np.ndarray] = []
    for i, run in enumerate(runs):
        c = cv.color(i)
        ref = run.exact_path
        if ref is not None and not any(d.shape == ref.positions.shape
                                       and np.allclose(d, ref.positions) for d in exact_drawn):
            ax.plot(ref.positions[:, 1], ref.positions[:, 0], '-', color='k', linewidth=1.6,
                    alpha=0.6, label='exact task path' if not exact_drawn else None)
            exact_drawn.append(ref.positions)
        if run.task_path is not None:
            p = run.task_path.positions
            ax.plot(p[:, 1], p[:, 0], '--', color=c, linewidth=1.0,
                    label=f'planner target: {run.label}')
        if run.ground_truth is not None:
            g = run.ground_truth.ee_position
            ax.plot(g[:, 1], g[:, 0], '-', color=c, linewidth=1.0, label=f'actual: {run.label}')
    ax.set_xlabel('East y (m, world_ned)')
    ax.set_ylabel('North x (m, world_ned)')
    ax.set_title('End-effector path (ground truth) against the exact path and each target')
    ax.axis('equal')
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    cv.save(fig, 'fig3_ee_path.png')


def _task_trajectories_figure(cv: _Canvas, runs: Sequence[Run]) -> None:
    """Figure 4: task-space trajectories x, y, z (NED) against time."""
    fig, axes = cv.plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    for i, run in enumerate(runs):
        c = cv.color(i)
        for k, ax in enumerate(axes):
            if run.exact_path is not None:  # each plan's own timing of the exact path
                ax.plot(run.exact_path.sim_times, run.exact_path.positions[:, k], '-',
                        color=c, alpha=0.3, linewidth=3.0,
                        label='exact task path (wide, light)' if k == 0 and i == 0 else None)
            if run.task_path is not None:
                ax.plot(run.task_path.sim_times, run.task_path.positions[:, k], '--', color=c,
                        linewidth=1.0, label=f'target: {run.label}' if k == 0 else None)
            if run.ground_truth is not None:
                ax.plot(run.ground_truth.t, run.ground_truth.ee_position[:, k], '-', color=c,
                        linewidth=1.0, label=f'actual: {run.label}' if k == 0 else None)
    for k, ax in enumerate(axes):
        ax.set_ylabel(f'{"xyz"[k]} (m, NED)')
        ax.grid(True, alpha=0.3)
        _fault_lines(ax, cv.faults)
    fig.suptitle('End-effector task-space trajectories (dashed: planner target; wide: exact '
                 'path at that plan\'s timing)', y=0.99)
    rows_ = _figure_legend(fig, axes, 8)
    axes[-1].set_xlabel('sim time (s)')
    cv.save(fig, 'fig4_task_trajectories.png', top_in=0.45, legend_rows=rows_)


def _ee_error_figure(cv: _Canvas, runs: Sequence[Run],
                     results: Sequence[dict[str, Any]]) -> None:
    """Path error against time, all methods on one axis per panel, against one reference."""
    fig, axes = cv.plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    ref_kind = 'exact task path'
    for i, run in enumerate(runs):
        err = ee_errors(run)
        c = cv.color(i)
        if err is not None:
            if err['reference'].kind != 'exact':
                ref_kind = "planner's own path (no exact path in a bag)"
            axes[0].plot(err['t'], err['e'], color=c, linewidth=1.0, label=run.label)
            axes[1].plot(err['t'], err['d'], color=c, linewidth=1.0, label=run.label)
        dev = analysis.planner_deviation(run)
        if dev is not None:
            axes[2].plot(dev['t'], dev['e'], color=c, linewidth=1.0, label=run.label)
    band = next((r.get('recovery_band_m') for r in results if r.get('recovery_band_m')), None)
    if band and cv.faults:
        axes[0].axhline(band, color='0.5', linestyle='--', linewidth=0.8,
                        label=f'recovery band {100 * band:.3g} cm')
    axes[0].set_ylabel('|p - p_ref(t)| (m)')
    axes[0].set_title(f'End-effector error against the {ref_kind} at the same time')
    axes[1].set_ylabel('distance (m)')
    axes[1].set_title(f'End-effector distance to the {ref_kind} (geometry)')
    axes[2].set_ylabel('|p_target - p_exact| (m)')
    axes[2].set_title("Each planner's own target against the exact path (same time)")
    if not any(line for line in axes[2].get_lines()):
        axes[2].text(0.5, 0.5, 'no exact task path in the bags', transform=axes[2].transAxes,
                     ha='center', va='center', color='0.4')
    for ax in axes:
        ax.grid(True, alpha=0.3)
        _fault_lines(ax, cv.faults)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8, loc='upper right')
    axes[-1].set_xlabel('sim time (s)')
    cv.save(fig, 'ee_error.png')


def _joint_trajectories_figure(cv: _Canvas, runs: Sequence[Run]) -> None:
    """Figure 5: joint-space (generalized coordinate) trajectories (none without a run)."""
    n_q = max((run.ground_truth.q.shape[1] for run in runs if run.ground_truth is not None),
              default=0)
    if not n_q:
        return
    cols = 3
    rows = (n_q + cols - 1) // cols
    height = 2.6 * rows + 0.8
    fig, axes = cv.plt.subplots(rows, cols, figsize=(12, height), sharex=True)
    axes = np.atleast_1d(axes).ravel()
    coord_names = names.coordinate_names(n_q - 6)
    for i, run in enumerate(runs):
        if run.ground_truth is None:
            continue
        c = cv.color(i)
        q = run.ground_truth.q
        for k in range(q.shape[1]):
            axes[k].plot(run.ground_truth.t, q[:, k], color=c, linewidth=1.0,
                         label=run.label if k == 0 else None)
            if run.plan is not None and k < run.plan.q.shape[1]:
                axes[k].plot(run.plan.start_time + run.plan.times, run.plan.q[:, k], '--',
                             color=c, linewidth=0.8, alpha=0.7)
    for k in range(n_q):
        unit = _COORD_UNITS[k] if k < 6 else 'rad'
        axes[k].set_title(f'{coord_names[k]} ({unit})', fontsize=9)
        axes[k].grid(True, alpha=0.3)
        _fault_lines(axes[k], cv.faults, label=False)
    for ax in axes[n_q:]:
        ax.set_visible(False)
    fig.suptitle('Joint-space trajectories q (ground truth solid, plan dashed; '
                 'vehicle in world_ned / ZYX)', y=0.995)
    rows_ = _figure_legend(fig, axes, height)
    for ax in axes[max(0, n_q - cols):n_q]:
        ax.set_xlabel('sim time (s)')
    cv.save(fig, 'fig5_joint_trajectories.png', top_in=0.45, legend_rows=rows_)


def _attitude_figure(cv: _Canvas, runs: Sequence[Run]) -> None:
    """Roll and pitch: the plan's and the tracking error, separately (issue 15)."""
    fig, axes = cv.plt.subplots(2, 2, figsize=(12, 6.5), sharex=True)
    for i, run in enumerate(runs):
        att = analysis.attitude_errors(run)
        if att is None:
            continue
        c = cv.color(i)
        for k in range(2):
            axes[0, k].plot(att['t'], np.degrees(att['ref'][:, k]), '--', color=c,
                            linewidth=1.0)
            axes[0, k].plot(att['t'], np.degrees(att['actual'][:, k]), '-', color=c,
                            linewidth=0.9, label=f'{run.label} (reference: {att["source"]})')
            axes[1, k].plot(att['t'], np.degrees(att['error'][:, k]), color=c, linewidth=0.9)
    for k, what in enumerate(('roll', 'pitch')):
        axes[0, k].set_title(f'{what}: reference (dashed) and ground truth (deg)', fontsize=9)
        axes[1, k].set_title(f'{what} tracking error, actual - reference (deg)', fontsize=9)
        axes[1, k].set_xlabel('sim time (s)')
    for ax in axes.ravel():
        ax.grid(True, alpha=0.3)
        _fault_lines(ax, cv.faults, label=False)
    fig.suptitle('Vehicle roll and pitch: planned and tracked', y=0.995)
    rows_ = _figure_legend(fig, axes, 6.5)
    cv.save(fig, 'attitude.png', top_in=0.45, legend_rows=rows_)


def _actuator_forces_figure(cv: _Canvas, runs: Sequence[Run], model: Any) -> None:
    """Figure 6: thruster and actuator forces / torques (applied) with limits and faults."""
    n_act = len(model.actuator_names)
    cols = 4
    rows = (n_act + cols - 1) // cols
    height = 2.6 * rows + 0.8
    fig, axes = cv.plt.subplots(rows, cols, figsize=(14, height), sharex=True)
    axes = np.atleast_1d(axes).ravel()
    for k, name in enumerate(model.actuator_names):
        ax = axes[k]
        for i, run in enumerate(runs):
            series = run.applied if run.applied is not None else run.command
            if series is None or name not in series.names:
                continue
            ax.plot(series.t, series.column(name), color=cv.color(i),
                    linewidth=0.9, label=run.label if k == 0 else None)
        ax.axhline(model.actuator_max[k], color='r', linestyle='--', linewidth=0.8)
        ax.axhline(model.actuator_min[k], color='r', linestyle='--', linewidth=0.8)
        unit = 'N' if name.startswith('thruster') else 'N m'
        ax.set_title(f'{name} ({unit})', fontsize=9)
        ax.grid(True, alpha=0.3)
        own = [f for f in cv.faults if f['actuator'] == name]
        _fault_lines(ax, own or cv.faults, label=bool(own))
    for ax in axes[n_act:]:
        ax.set_visible(False)
    fig.suptitle('Applied thruster forces and joint torques (red dashed: limits)', y=0.995)
    # Above the panels: no panel's fault letter hidden behind it.
    rows_ = _figure_legend(fig, axes, height)
    for ax in axes[max(0, n_act - cols):n_act]:
        ax.set_xlabel('sim time (s)')
    cv.save(fig, 'fig6_actuator_forces.png', top_in=0.45, legend_rows=rows_)


def _saturation_figure(cv: _Canvas, results: Sequence[dict[str, Any]], model: Any) -> None:
    """Saturation depth: peak demand / limit and time at a limit per actuator and run."""
    fig, axes = cv.plt.subplots(2, 1, figsize=(11, 6.5), sharex=True)
    x = np.arange(len(model.actuator_names))
    width = 0.8 / max(len(results), 1)
    any_demand = False
    for i, r in enumerate(results):
        c = cv.color(i)
        acts = r.get('actuators', {})
        peak = [acts.get(n, {}).get('peak_demand_ratio') for n in model.actuator_names]
        share = [acts.get(n, {}).get('share_applied_at_limit') for n in model.actuator_names]
        xs = x - 0.4 + width * (i + 0.5)
        pk = np.array([np.nan if v is None else v for v in peak], dtype=float)
        sh = np.array([np.nan if v is None else 100.0 * v for v in share], dtype=float)
        any_demand |= bool(np.isfinite(pk).any())
        axes[0].bar(xs, np.nan_to_num(pk), width, color=c, label=r['label'])
        axes[1].bar(xs, np.nan_to_num(sh), width, color=c, label=r['label'])
    axes[0].axhline(1.0, color='r', linestyle='--', linewidth=0.8, label='limit')
    axes[0].set_ylabel('peak demand / limit (-)')
    axes[0].set_title('Saturation depth: peak of the demand before clipping over the limit')
    if not any_demand:
        axes[0].text(0.5, 0.5, 'no demand stream (/uvms/actuators/demand) in the bags',
                     transform=axes[0].transAxes, ha='center', va='center', color='0.4')
    band = next((r.get('at_limit_band') for r in results if r.get('at_limit_band')), None)
    axes[1].set_ylabel('time at a limit (%)')
    axes[1].set_title('Share of time the applied effort is at a limit'
                      + (f' (within {100 * band:.3g} % of it)' if band else ''))
    axes[1].set_xticks(x)
    axes[1].set_xticklabels(list(model.actuator_names), rotation=30, ha='right', fontsize=8)
    for ax in axes:
        ax.grid(True, axis='y', alpha=0.3)
    fig.suptitle('Actuator saturation per run', y=0.995)
    rows_ = _figure_legend(fig, axes, 6.5)
    cv.save(fig, 'saturation_depth.png', top_in=0.45, legend_rows=rows_)


def _vehicle_power_figure(cv: _Canvas, runs: Sequence[Run], model: Any) -> None:
    """Figure 7: vehicle path (North-East), power and energy as paid."""
    fig, axes = cv.plt.subplots(1, 3, figsize=(15, 5))
    for i, run in enumerate(runs):
        c = cv.color(i)
        if run.ground_truth is not None:
            eta = run.ground_truth.eta
            axes[0].plot(eta[:, 1], eta[:, 0], color=c, linewidth=1.0, label=run.label)
        ps = power_series(run, model)
        if ps is not None:
            axes[1].plot(ps.t, ps.paid, color=c, linewidth=0.9)
            axes[1].plot(ps.t, ps.mechanical_positive, ':', color=c, linewidth=0.9)
            axes[2].plot(ps.t, cumulative_energy(ps.t, ps.paid), color=c, linewidth=1.0)
            axes[2].plot(ps.t, cumulative_energy(ps.t, ps.mechanical_positive), ':', color=c,
                         linewidth=1.0)
    axes[0].set_xlabel('East y (m)')
    axes[0].set_ylabel('North x (m)')
    axes[0].set_title('Vehicle path, North-East (world_ned)')
    axes[0].axis('equal')
    axes[1].set_xlabel('sim time (s)')
    axes[1].set_ylabel('P (W): thruster actuator disk + joints')
    axes[1].set_title('Power paid (dotted: F.v positive part)', fontsize=10)
    axes[2].set_xlabel('sim time (s)')
    axes[2].set_ylabel('E (J)')
    axes[2].set_title('Energy paid (dotted: F.v positive part)', fontsize=10)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    for ax in axes[1:]:
        _fault_lines(ax, cv.faults)
    rows_ = _figure_legend(fig, axes[:1], 5, top_in=0.08)
    cv.save(fig, 'fig7_vehicle_path_power_energy.png', top_in=0.1, legend_rows=rows_)
