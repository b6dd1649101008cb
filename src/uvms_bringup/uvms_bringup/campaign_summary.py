"""The campaign's summary: ``summary.csv`` (a row per cell), ``summary.json``, ``summary.md``.

:func:`aggregate` reduces the cells' results to one row per fault class and method
(medians and maxima over cases and seeds); :func:`write_summary` writes the three files
and the figure.
"""

from __future__ import annotations

from collections.abc import Sequence
import csv
import json
from pathlib import Path
from typing import Any

import numpy as np

from uvms_bringup.analysis import json_safe
from uvms_bringup.campaign_spec import CampaignSpec, FAULT_CLASSES

SUMMARY_COLUMNS = ('cell_id', 'fault_class', 'case', 'method', 'seed', 'status',
                   'ee_rms_error_m', 'ee_after_fault_rms_error_m', 'ee_max_error_m',
                   'recovery_time_s', 'roll_after_fault_max_abs_deg',
                   'pitch_after_fault_max_abs_deg', 'limit_violations',
                   'failed_actuator_max_abs_command', 'lost_messages', 'bag_readable',
                   'bag_complete', 'wall_time_s', 'sim_time_s', 'reason')

#: Tilt criterion of the summary (deg): issue 23's "0 cells above 10 deg tilt".
TILT_LIMIT_DEG = 10.0


def cell_tilt_deg(r: dict[str, Any]) -> float | None:
    """Return a cell's tilt after the first fault, ``max(max |roll|, max |pitch|)`` (deg)."""
    keys = ('roll_after_fault_max_abs_deg', 'pitch_after_fault_max_abs_deg')
    v = [float(r[k]) for k in keys if r.get(k) is not None]
    return max(v) if v else None


def aggregate(results: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per fault class and method: medians/maxima over cases and seeds."""
    rows = []
    keys = sorted({(r['fault_class'], r['method']) for r in results},
                  key=lambda k: (FAULT_CLASSES.index(k[0]) if k[0] in FAULT_CLASSES else 99,
                                 k[1]))
    for fc, method in keys:
        rs = [r for r in results if r['fault_class'] == fc and r['method'] == method]
        ok = [r for r in rs if r.get('status') == 'ok']

        def vals(key: str, rows_: list[dict[str, Any]] = ok) -> np.ndarray:
            return np.array([float(r[key]) for r in rows_ if r.get(key) is not None])

        err = vals('ee_after_fault_rms_error_m')
        rec = [r.get('recovery_time_s') for r in ok]
        rec_v = np.array([float(v) for v in rec if v is not None])
        failed_cmd = vals('failed_actuator_max_abs_command')
        tilt = np.array([v for v in map(cell_tilt_deg, ok) if v is not None])
        rows.append({
            'fault_class': fc, 'method': method, 'cells': len(rs), 'crashed': len(rs) - len(ok),
            'after_fault_rms_error_median_m': float(np.median(err)) if err.size else None,
            'after_fault_rms_error_max_m': float(np.max(err)) if err.size else None,
            'recovery_median_s': float(np.median(rec_v)) if rec_v.size else None,
            'recovery_max_s': float(np.max(rec_v)) if rec_v.size else None,
            'not_recovered': sum(1 for v in rec if v is None),
            'tilt_after_fault_median_deg': float(np.median(tilt)) if tilt.size else None,
            'tilt_after_fault_max_deg': float(np.max(tilt)) if tilt.size else None,
            'tilt_above_limit': int(np.count_nonzero(tilt > TILT_LIMIT_DEG)),
            'limit_violations': int(vals('limit_violations').sum()),
            'failed_actuator_max_abs_command': (float(np.max(failed_cmd)) if failed_cmd.size
                                                else None),
            'unreadable_bags': sum(1 for r in ok if not r.get('bag_readable', False)),
            'lost_messages': int(vals('lost_messages').sum()),
        })
    return rows


def write_summary(out: Path, spec: CampaignSpec, results: Sequence[dict[str, Any]],
                  total: int) -> None:
    """Write ``summary.csv`` (one row per cell), ``summary.json`` and ``summary.md``."""
    with (out / 'summary.csv').open('w', newline='') as fh:
        w = csv.DictWriter(fh, fieldnames=SUMMARY_COLUMNS, extrasaction='ignore')
        w.writeheader()
        for r in results:
            w.writerow({k: json_safe(r.get(k)) for k in SUMMARY_COLUMNS})
    rows = aggregate(results)
    (out / 'summary.json').write_text(json.dumps(json_safe({
        'campaign': spec.name, 'scenario': spec.base_name, 'cells_total': total,
        'cells_done': len(results), 'recovery_band_m': spec.recovery_band_m,
        'by_class': rows, 'cells': list(results)}), indent=1))
    figure = _figure(out, rows, spec.recovery_band_m)
    (out / 'summary.md').write_text(summary_markdown(spec, rows, len(results), total, figure))


def _fmt(v: Any, unit: float = 1.0, digits: int = 3) -> str:
    if v is None:
        return '-'
    if isinstance(v, float):
        return f'{v * unit:.{digits}g}'
    return str(v)


def summary_markdown(spec: CampaignSpec, rows: Sequence[dict[str, Any]], done: int,
                     total: int, figure: str | None) -> str:
    """Return the markdown summary (a table per fault class and method, the figure)."""
    lines = [f'# Fault campaign `{spec.name}` on `{spec.base_name}`', '',
             f'{done} of {total} cells finished; methods {", ".join(spec.methods)}; seeds '
             f'{", ".join(map(str, spec.seeds))}. Error: end-effector RMS after the first '
             f'fault (time-indexed, ground truth); recovery: time until the error first '
             f'enters {spec.recovery_band_m * 100:g} cm and stays there 1 s (the report\'s '
             'definition, docs/report.md); tilt: the vehicle\'s largest |roll| or |pitch| '
             'after the first fault (ground truth).', '',
             '| fault class | method | cells | crashed | RMS error after fault, median / max '
             '(cm) | recovery median / max (s) | not recovered | tilt after fault, median / '
             f'max (deg) | cells above {TILT_LIMIT_DEG:g} deg | limit violations | '
             'max command to a failed actuator | unreadable bags | lost messages |',
             '|---|---|---|---|---|---|---|---|---|---|---|---|---|']
    for r in rows:
        lines.append(
            f"| {r['fault_class']} | {r['method']} | {r['cells']} | {r['crashed']} | "
            f"{_fmt(r['after_fault_rms_error_median_m'], 100)} / "
            f"{_fmt(r['after_fault_rms_error_max_m'], 100)} | "
            f"{_fmt(r['recovery_median_s'])} / {_fmt(r['recovery_max_s'])} | "
            f"{r['not_recovered']} | {_fmt(r['tilt_after_fault_median_deg'])} / "
            f"{_fmt(r['tilt_after_fault_max_deg'])} | {r['tilt_above_limit']} | "
            f"{r['limit_violations']} | "
            f"{_fmt(r['failed_actuator_max_abs_command'])} | {r['unreadable_bags']} | "
            f"{r['lost_messages']} |")
    if figure:
        lines += ['', f'![error and recovery per fault class]({figure})']
    return '\n'.join(lines) + '\n'


def _figure(out: Path, rows: Sequence[dict[str, Any]], band_m: float) -> str | None:
    if not rows:
        return None
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    classes = list(dict.fromkeys(r['fault_class'] for r in rows))
    methods = list(dict.fromkeys(r['method'] for r in rows))
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), constrained_layout=True)
    width = 0.8 / max(1, len(methods))
    x = np.arange(len(classes))
    for k, method in enumerate(methods):
        for ax, med, top, scale in ((axes[0], 'after_fault_rms_error_median_m',
                                     'after_fault_rms_error_max_m', 100.0),
                                    (axes[1], 'recovery_median_s', 'recovery_max_s', 1.0)):
            m = [next((r[med] for r in rows if r['fault_class'] == c and r['method'] == method),
                      None) for c in classes]
            t = [next((r[top] for r in rows if r['fault_class'] == c and r['method'] == method),
                      None) for c in classes]
            mv = np.array([np.nan if v is None else v * scale for v in m])
            tv = np.array([np.nan if v is None else v * scale for v in t])
            ax.bar(x + (k - (len(methods) - 1) / 2) * width, mv, width, label=method,
                   yerr=np.vstack([np.zeros_like(mv), np.nan_to_num(tv - mv)]), capsize=3)
    axes[0].set_ylabel('end-effector RMS error after fault (cm)')
    axes[0].set_yscale('log')  # millimetres within redundancy, metres beyond it
    axes[0].axhline(band_m * 100.0, color='k', lw=0.8, ls='--')
    axes[1].set_ylabel(f'recovery to {band_m * 100:g} cm (s)')
    for ax in axes:
        ax.set_xticks(x, [c.replace('_', '\n') for c in classes], fontsize=8)
        ax.set_xlabel('fault class (bar: median, whisker: max over cases and seeds)')
        ax.grid(axis='y', alpha=0.3)
    axes[0].legend(fontsize=8)
    name = 'summary.png'
    fig.savefig(out / name, dpi=120)
    plt.close(fig)
    return name
