"""Figures of ``uvms report --plots DIR`` (matplotlib, Agg), after the paper's Figures 3-7.

Every figure overlays the given runs (one colour per run, its label in the legend), the
requested path dashed; fault times are vertical dotted lines lettered A, B, ... (as the
paper marks the thruster faults); actuator limits are dashed red lines.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from uvms_bringup.report import ee_errors, load_model, power_series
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


def make_figures(
    runs: Sequence[Run],
    results: Sequence[dict[str, Any]],
    out_dir: str | Path,
    model: Any = None,
) -> list[Path]:
    """Write the report figures (PNG) for the runs into ``out_dir``; return their paths."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    model = load_model() if model is None else model
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    colors = plt.rcParams['axes.prop_cycle'].by_key()['color']
    faults = _all_faults(results)
    _FAULTS[:] = faults
    note = _fault_note(results)
    written: list[Path] = []

    def save(fig: Any, name: str) -> None:
        if note:
            fig.text(0.01, 0.005, 'fault markers ' + note, fontsize=8, color='0.3')
        # Fixed margins: tight_layout costs more than drawing these figures.
        fig.subplots_adjust(left=0.08, right=0.98, bottom=0.1, top=0.9, hspace=0.4,
                            wspace=0.3)
        path = out / name
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)

    # Figure 3: end-effector path in the horizontal plane (East right, North up).
    fig, ax = plt.subplots(figsize=(7, 6))
    drawn: list[np.ndarray] = []
    for i, run in enumerate(runs):
        c = colors[i % len(colors)]
        if run.task_path is not None:
            p = run.task_path.positions
            if not any(d.shape == p.shape and np.allclose(d, p) for d in drawn):
                ax.plot(p[:, 1], p[:, 0], '--', color='k' if not drawn else c, linewidth=1.2,
                        label=f'requested ({run.label})')
                drawn.append(p)
        if run.ground_truth is not None:
            g = run.ground_truth.ee_position
            ax.plot(g[:, 1], g[:, 0], '-', color=c, linewidth=1.0, label=f'actual: {run.label}')
    ax.set_xlabel('East y (m, world_ned)')
    ax.set_ylabel('North x (m, world_ned)')
    ax.set_title('End-effector path: requested vs actual (ground truth)')
    ax.axis('equal')
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    save(fig, 'fig3_ee_path.png')

    # Figure 4: task-space trajectories x, y, z (NED) against time.
    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    for i, run in enumerate(runs):
        c = colors[i % len(colors)]
        for k, ax in enumerate(axes):
            if run.task_path is not None:
                ax.plot(run.task_path.sim_times, run.task_path.positions[:, k], '--', color=c,
                        linewidth=1.0, label=f'requested ({run.label})' if k == 0 else None)
            if run.ground_truth is not None:
                ax.plot(run.ground_truth.t, run.ground_truth.ee_position[:, k], '-', color=c,
                        linewidth=1.0, label=f'actual: {run.label}' if k == 0 else None)
    for k, ax in enumerate(axes):
        ax.set_ylabel(f'{"xyz"[k]} (m, NED)')
        ax.grid(True, alpha=0.3)
        _fault_lines(ax, faults)
    axes[0].set_title('End-effector task-space trajectories (dashed: requested)')
    axes[0].legend(fontsize=8, ncol=2)
    axes[-1].set_xlabel('sim time (s)')
    save(fig, 'fig4_task_trajectories.png')

    # Path error against time: time-indexed error and geometric distance.
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for i, run in enumerate(runs):
        err = ee_errors(run)
        if err is None:
            continue
        c = colors[i % len(colors)]
        axes[0].plot(err['t'], err['e'], color=c, linewidth=1.0, label=run.label)
        axes[1].plot(err['t'], err['d'], color=c, linewidth=1.0, label=run.label)
    axes[0].set_ylabel('|p - p_d(t)| (m)')
    axes[0].set_title('End-effector error: to the requested pose at the same time')
    axes[1].set_ylabel('distance to path (m)')
    axes[1].set_title('End-effector error: geometric distance to the requested path')
    for ax in axes:
        ax.grid(True, alpha=0.3)
        _fault_lines(ax, faults)
        ax.legend(fontsize=8)
    axes[-1].set_xlabel('sim time (s)')
    save(fig, 'ee_error.png')

    # Figure 5: joint-space (generalized coordinate) trajectories.
    n_q = max((run.ground_truth.q.shape[1] for run in runs if run.ground_truth is not None),
              default=0)
    if n_q:
        cols = 3
        rows = (n_q + cols - 1) // cols
        fig, axes = plt.subplots(rows, cols, figsize=(12, 2.6 * rows), sharex=True)
        axes = np.atleast_1d(axes).ravel()
        coord_names = names.coordinate_names(n_q - 6)
        for i, run in enumerate(runs):
            if run.ground_truth is None:
                continue
            c = colors[i % len(colors)]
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
            _fault_lines(axes[k], faults, label=False)
        for ax in axes[n_q:]:
            ax.set_visible(False)
        axes[0].legend(fontsize=7)
        fig.suptitle('Joint-space trajectories q (ground truth solid, plan dashed; '
                     'vehicle in world_ned / ZYX)')
        for ax in axes[max(0, n_q - cols):n_q]:
            ax.set_xlabel('sim time (s)')
        save(fig, 'fig5_joint_trajectories.png')

    # Figure 6: thruster and actuator forces / torques (applied) with limits and faults.
    n_act = len(model.actuator_names)
    cols = 4
    rows = (n_act + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(14, 2.6 * rows), sharex=True)
    axes = np.atleast_1d(axes).ravel()
    for k, name in enumerate(model.actuator_names):
        ax = axes[k]
        for i, run in enumerate(runs):
            series = run.applied if run.applied is not None else run.command
            if series is None or name not in series.names:
                continue
            ax.plot(series.t, series.column(name), color=colors[i % len(colors)],
                    linewidth=0.9, label=run.label if k == 0 else None)
        ax.axhline(model.actuator_max[k], color='r', linestyle='--', linewidth=0.8)
        ax.axhline(model.actuator_min[k], color='r', linestyle='--', linewidth=0.8)
        unit = 'N' if name.startswith('thruster') else 'N m'
        ax.set_title(f'{name} ({unit})', fontsize=9)
        ax.grid(True, alpha=0.3)
        own = [f for f in faults if f['actuator'] == name]
        _fault_lines(ax, own or faults, label=bool(own))
    for ax in axes[n_act:]:
        ax.set_visible(False)
    axes[0].legend(fontsize=7)
    fig.suptitle('Applied thruster forces and joint torques (red dashed: limits)')
    for ax in axes[max(0, n_act - cols):n_act]:
        ax.set_xlabel('sim time (s)')
    save(fig, 'fig6_actuator_forces.png')

    # Figure 7: surge-sway motion of the vehicle, mechanical power and energy.
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.5))
    for i, run in enumerate(runs):
        c = colors[i % len(colors)]
        if run.ground_truth is not None:
            eta = run.ground_truth.eta
            axes[0].plot(eta[:, 1], eta[:, 0], color=c, linewidth=1.0, label=run.label)
        ps = power_series(run, model)
        if ps is not None:
            from uvms_bringup.metrics import cumulative_energy

            axes[1].plot(ps[0], ps[1], color=c, linewidth=0.9, label=run.label)
            axes[2].plot(ps[0], cumulative_energy(ps[0], ps[1]), color=c, linewidth=1.0,
                         label=run.label)
    axes[0].set_xlabel('East y (m)')
    axes[0].set_ylabel('North x (m)')
    axes[0].set_title('Vehicle surge-sway motion (world_ned)')
    axes[0].axis('equal')
    axes[1].set_xlabel('sim time (s)')
    axes[1].set_ylabel('P (W)')
    axes[1].set_title('Mechanical power sum |F_i (E^T w)_i|')
    axes[2].set_xlabel('sim time (s)')
    axes[2].set_ylabel('E (J)')
    axes[2].set_title('Mechanical energy')
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    for ax in axes[1:]:
        _fault_lines(ax, faults)
    save(fig, 'fig7_surge_sway_power_energy.png')
    return written
