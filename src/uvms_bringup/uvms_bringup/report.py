"""``uvms report BAG... [--json FILE] [--plots DIR]``: metrics of recorded runs, from bags only.

:func:`compute_metrics` turns a :class:`uvms_bringup.rundata.Run` into a dict of numbers
with SI units in the key names (definitions in :mod:`uvms_bringup.metrics` and
``docs/report.md``); :func:`report_main` is the command line (the ``uvms`` CLI calls it).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import json
import math
from pathlib import Path
import sys
from typing import Any

import numpy as np

from uvms_bringup import metrics as mt
from uvms_bringup.rundata import load_run, Run
from uvms_msgs_py import names

#: Topics whose stamps lie on the control grid (a missing grid point is a lost message).
GRID_TOPICS = tuple(
    t.name for t in names.TOPICS
    if t.qos == 'QOS_STREAM' and t.name != names.VISUALIZATION_MARKERS_TOPIC
)
_FAULT_KEYS = ('inject_fault', 'fail', 'fault')
_PARTIAL_KEYS = ('efficiency', 'partial_fault', 'set_efficiency')
_PLANNER_KEY_PARTS = ('realizab', 'feasib')


def load_model(path: str | Path | None = None) -> Any:
    """Return the :class:`uvms_model.UvmsModel` of ``path`` (default: the installed config)."""
    from uvms_model import UvmsModel
    from uvms_msgs_py.paths import model_config_path

    return UvmsModel.from_yaml(path if path is not None else model_config_path())


def _float(value: object) -> float | None:
    try:
        out = float(str(value))
    except (TypeError, ValueError):
        return None
    return out if math.isfinite(out) else None


def _num(text: str) -> Any:
    out = _float(text)
    return text if out is None else out


# --- faults ----------------------------------------------------------------------------------
def fault_events(run: Run, min_zero_samples: int = 10) -> list[dict[str, Any]]:
    """Return the faults of a run: the timeline's and those seen in the applied efforts.

    Each entry: ``actuator``, ``time_s`` (timeline time if the timeline has it, else the
    first exactly-zero applied sample), ``source`` (``timeline``, ``applied`` or both
    joined by ``+``), ``applied_zero_at_s`` (or ``None``) and ``efficiency`` (0 = failed).
    """
    events: dict[str, dict[str, Any]] = {}
    for ev in run.events:
        at = _float(ev.get('at', ev.get('t')))
        if at is None:
            continue
        for key in _FAULT_KEYS:
            if isinstance(ev.get(key), str):
                events.setdefault(ev[key], {'actuator': ev[key], 'time_s': at,
                                            'source': 'timeline', 'applied_zero_at_s': None,
                                            'efficiency': 0.0})
        for key in _PARTIAL_KEYS:
            value = ev.get(key)
            pairs = value.items() if isinstance(value, dict) else (
                [(ev.get('actuator'), value)] if ev.get('actuator') else [])
            for act, eff in pairs:
                e = _float(eff)
                if isinstance(act, str) and e is not None and e < 1.0:
                    events.setdefault(act, {'actuator': act, 'time_s': at, 'source': 'timeline',
                                            'applied_zero_at_s': None, 'efficiency': e})
    if run.applied is not None and len(run.applied):
        for j, t0 in mt.zero_runs(run.applied.t, run.applied.effort, min_zero_samples):
            act = run.applied.names[j]
            if act in events:
                if events[act]['applied_zero_at_s'] is None:
                    events[act]['applied_zero_at_s'] = t0
                    events[act]['source'] = 'timeline+applied'
            else:
                events[act] = {'actuator': act, 'time_s': t0, 'source': 'applied',
                               'applied_zero_at_s': t0, 'efficiency': 0.0}
    return sorted(events.values(), key=lambda e: (e['time_s'], e['actuator']))


# --- metrics ---------------------------------------------------------------------------------
def ee_errors(run: Run) -> dict[str, Any] | None:
    """Return ``t``, time-indexed error ``e``, geometric distance ``d`` and desired ``p_d``."""
    gt, path = run.ground_truth, run.task_path
    if gt is None or path is None or len(gt) == 0 or path.positions.shape[0] == 0:
        return None
    pd, inside = mt.interpolate_path(path.sim_times, path.positions, gt.t)
    e = np.linalg.norm(gt.ee_position - pd, axis=1)  # NaN outside the path's span
    d = np.full(gt.t.size, np.nan)
    finite = np.all(np.isfinite(gt.ee_position), axis=1)
    d[finite] = mt.distance_to_polyline(gt.ee_position[finite], path.positions)
    return {'t': gt.t, 'e': e, 'd': d, 'p_d': pd, 'scored': inside & finite}


def power_series(run: Run, model: Any) -> tuple[np.ndarray, np.ndarray] | None:
    """Return ``(t, P)``: mechanical power (W) at the stamps shared by applied and ground truth."""
    gt, ap = run.ground_truth, run.applied
    if gt is None or ap is None or len(gt) == 0 or len(ap) == 0:
        return None
    t, ia, ig = np.intersect1d(ap.t, gt.t, return_indices=True)
    if t.size == 0:
        return None
    order = [ap.names.index(n) for n in model.actuator_names]
    E = model.actuator_matrix()
    return t, mt.mechanical_power(E, ap.effort[ia][:, order], gt.w[ig])


def planner_numbers(run: Run) -> dict[str, Any]:
    """Return the realizability/feasibility key-values of the last statuses (planner first)."""
    out: dict[str, Any] = {}
    latest = run.diagnostics.latest_values()
    nodes = sorted(latest, key=lambda n: (n.lstrip('/') != names.PLANNER_NODE, n))
    for node in nodes:
        for key, value in latest[node].items():
            if any(part in key.lower() for part in _PLANNER_KEY_PARTS) and key not in out:
                out[key] = _num(value)
    return out


def message_check(run: Run) -> dict[str, dict[str, int]]:
    """Return the loss check per topic.

    ``recorded`` count, ``published`` (last count a publisher reported),
    ``grid_gaps`` (missing control periods in the stamps) and ``repeats``.
    """
    published: dict[str, int] = {}
    for values in run.diagnostics.latest_values().values():
        for key, value in values.items():
            if key.startswith('published.'):
                v = _float(value)
                if v is not None:
                    published[key[len('published.'):]] = int(v)
    out: dict[str, dict[str, int]] = {}
    for topic in sorted(set(run.info.counts) | set(published)):
        entry = {'recorded': int(run.info.counts.get(topic, 0))}
        if topic in published:
            entry['published'] = published[topic]
        stamps = run.stamps.get(topic)
        if topic in GRID_TOPICS and stamps is not None and stamps.size > 1:
            gaps = mt.grid_gaps(np.rint(stamps * 1e9).astype(np.int64))
            entry['grid_gaps'] = gaps.missing
            entry['repeats'] = gaps.repeats
        out[topic] = entry
    return out


def compute_metrics(
    run: Run,
    model: Any = None,
    *,
    recovery_window_s: float = 1.0,
    recovery_hold_s: float = 1.0,
    recovery_rel_tol: float = 0.1,
    recovery_abs_tol_m: float = 0.005,
) -> dict[str, Any]:
    """Return the metrics of one run (SI units in the key names; ``None`` = not available).

    ``model`` (a :class:`uvms_model.UvmsModel`) gives the actuator limits and ``E``; the
    installed model config by default.
    """
    model = load_model() if model is None else model
    md = run.metadata
    out: dict[str, Any] = {
        'label': run.label,
        'bag': str(run.path),
        'scenario': md.get('scenario'),
        'method': md.get('method'),
        'seed': md.get('seed'),
        'git_revision': md.get('git_revision'),
        'bag_complete': run.info.complete,
    }
    gt = run.ground_truth
    sim_time = _float(md.get('sim_time_s'))
    if sim_time is None and gt is not None and len(gt) > 1:
        sim_time = float(gt.t[-1] - gt.t[0])
    if sim_time is None and run.clock.size > 1:
        sim_time = float(run.clock[-1] - run.clock[0])
    wall = _float(md.get('wall_time_s'))
    out['sim_time_s'] = sim_time
    out['wall_time_s'] = wall
    out['real_time_factor'] = sim_time / wall if sim_time is not None and wall else None

    faults = fault_events(run)
    fault_times = sorted({f['time_s'] for f in faults})
    t_first = fault_times[0] if fault_times else None
    err = ee_errors(run)
    if err is not None:
        e, d, t = err['e'], err['d'], err['t']
        after = t >= t_first if t_first is not None else np.zeros(t.size, bool)
        out.update({
            'ee_scored_samples': int(np.count_nonzero(np.isfinite(e))),
            'ee_rms_error_m': mt.rms(e),
            'ee_max_error_m': mt.maximum(e),
            'ee_after_fault_rms_error_m': mt.rms(e[after]) if after.any() else None,
            'ee_after_fault_max_error_m': mt.maximum(e[after]) if after.any() else None,
            'ee_rms_path_distance_m': mt.rms(d),
            'ee_max_path_distance_m': mt.maximum(d),
            'ee_after_fault_rms_path_distance_m': mt.rms(d[after]) if after.any() else None,
        })
        for f in faults:
            later = [x for x in fault_times if x > f['time_s']]
            rec = mt.recovery_time(t, e, f['time_s'], later[0] if later else None,
                                   window_s=recovery_window_s, hold_s=recovery_hold_s,
                                   rel_tol=recovery_rel_tol, abs_tol_m=recovery_abs_tol_m)
            f.update({'recovery_time_s': rec.recovery_time_s,
                      'pre_fault_error_m': rec.pre_fault_error_m,
                      'recovery_threshold_m': rec.threshold_m,
                      'peak_error_after_fault_m': rec.peak_error_m})
    else:
        for key in ('ee_rms_error_m', 'ee_max_error_m', 'ee_after_fault_rms_error_m',
                    'ee_rms_path_distance_m', 'ee_max_path_distance_m'):
            out[key] = None
    out['faults'] = faults

    if gt is not None and len(gt) > 0:
        speed = np.linalg.norm(gt.nu[:, :3], axis=1)
        out['vehicle_travel_m'] = mt.path_length(gt.eta[:, :3])
        out['vehicle_peak_speed_m_s'] = mt.maximum(speed)
        out['vehicle_peak_acceleration_m_s2'] = mt.peak_acceleration(gt.t, gt.eta, gt.nu)
        out['vehicle_peak_yaw_rate_rad_s'] = mt.maximum(np.abs(gt.nu[:, 5]))
    else:
        out['vehicle_travel_m'] = out['vehicle_peak_speed_m_s'] = None
        out['vehicle_peak_acceleration_m_s2'] = None

    lo = dict(zip(model.actuator_names, model.actuator_min.tolist(), strict=True))
    hi = dict(zip(model.actuator_names, model.actuator_max.tolist(), strict=True))
    actuators: dict[str, dict[str, Any]] = {}
    violations = 0
    for series, tag in ((run.command, 'command'), (run.applied, 'applied')):
        if series is None or len(series) == 0:
            continue
        known = [n for n in series.names if n in lo]
        idx = [series.names.index(n) for n in known]
        stats = mt.limit_stats(series.effort[:, idx], [lo[n] for n in known],
                               [hi[n] for n in known])
        for k, name in enumerate(known):
            unit = 'N' if name.startswith('thruster') else 'Nm'
            entry = actuators.setdefault(name, {'limit_min': lo[name], 'limit_max': hi[name]})
            entry[f'peak_{tag}_{unit}'] = float(stats.peak_abs[k])
            entry[f'{tag}_limit_violations'] = int(stats.violations[k])
            if tag == 'command':
                entry['fraction_at_limit'] = float(stats.fraction_at_limit[k])
            violations += int(stats.violations[k])
    out['actuators'] = actuators
    out['limit_violations'] = violations
    out['actuators_at_limit'] = [n for n, a in actuators.items()
                                 if a.get('fraction_at_limit', 0.0) > 0.0]

    power = power_series(run, model)
    if power is not None and power[0].size > 1:
        t_p, P = power
        energy = mt.cumulative_energy(t_p, P)
        out['peak_power_W'] = mt.maximum(P)
        out['mean_power_W'] = float(energy[-1] / (t_p[-1] - t_p[0]))
        out['energy_J'] = float(energy[-1])
    else:
        out['peak_power_W'] = out['mean_power_W'] = out['energy_J'] = None

    out['planner'] = planner_numbers(run)
    check = message_check(run)
    out['messages'] = check
    lost = 0
    for topic, entry in check.items():
        # One lost message shows in both checks: take the larger of the two per topic.
        by_count = max(0, entry.get('published', 0) - entry['recorded'])
        by_grid = entry.get('grid_gaps', 0) if topic != names.CLOCK_TOPIC else 0
        lost += max(by_count, by_grid)
    out['lost_messages'] = lost
    return out


# --- output ----------------------------------------------------------------------------------
def _clean(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def to_json(results: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Return ``{label: metrics}`` (labels made unique), NaN/inf as ``null``."""
    out: dict[str, Any] = {}
    for res in results:
        label = res['label']
        if label in out:
            label = f'{label} ({res["bag"]})'
        out[label] = _clean(res)
    return out


def _fmt(value: Any, digits: int = 4) -> str:
    if value is None:
        return '-'
    if isinstance(value, bool):
        return 'yes' if value else 'no'
    if isinstance(value, float):
        return f'{value:.{digits}g}'
    return str(value)


TABLE_ROWS: tuple[tuple[str, str], ...] = (
    ('ee_rms_error_m', 'EE path error RMS (m)'),
    ('ee_max_error_m', 'EE path error max (m)'),
    ('ee_after_fault_rms_error_m', 'EE error RMS after fault (m)'),
    ('ee_rms_path_distance_m', 'EE distance to path RMS (m)'),
    ('ee_max_path_distance_m', 'EE distance to path max (m)'),
    ('vehicle_travel_m', 'vehicle travel (m)'),
    ('vehicle_peak_speed_m_s', 'vehicle peak speed (m/s)'),
    ('vehicle_peak_acceleration_m_s2', 'vehicle peak accel. (m/s^2)'),
    ('peak_power_W', 'peak mech. power (W)'),
    ('energy_J', 'mech. energy (J)'),
    ('limit_violations', 'limit violations'),
    ('lost_messages', 'lost messages'),
    ('sim_time_s', 'sim time (s)'),
    ('wall_time_s', 'wall time (s)'),
    ('real_time_factor', 'real-time factor (sim/wall)'),
)


def table_rows(results: Sequence[dict[str, Any]]) -> list[tuple[str, list[str]]]:
    """Return ``(row title, [cell per run])`` of the side-by-side table."""
    rows = [(title, [_fmt(r.get(key)) for r in results]) for key, title in TABLE_ROWS]
    rows.append(('actuators at a limit', [', '.join(r['actuators_at_limit']) or '-'
                                          for r in results]))
    n_f = max((len(r['faults']) for r in results), default=0)
    for i in range(n_f):
        cells = []
        for r in results:
            if i < len(r['faults']):
                f = r['faults'][i]
                rec = f.get('recovery_time_s')
                text = 'not recovered' if rec is None and 'recovery_time_s' in f else _fmt(rec)
                cells.append(f'{f["actuator"]} @ {f["time_s"]:.3g} s: {text}')
            else:
                cells.append('-')
        rows.append((f'fault {i + 1}: recovery (s)', cells))
    keys = sorted({k for r in results for k in r['planner']})
    for key in keys:
        rows.append((key, [_fmt(r['planner'].get(key)) for r in results]))
    return rows


def print_table(results: Sequence[dict[str, Any]], file: Any = None) -> None:
    """Print the side-by-side table (rich)."""
    from rich.console import Console
    from rich.table import Table

    table = Table(title='UVMS run report', show_lines=False)
    table.add_column('metric', style='bold')
    for r in results:
        table.add_column(r['label'], justify='right')
    for title, cells in table_rows(results):
        table.add_row(title, *cells)
    Console(file=file, width=max(100, 32 + 26 * len(results))).print(table)


def build_parser() -> argparse.ArgumentParser:
    """Return the parser of ``uvms report``."""
    parser = argparse.ArgumentParser(
        prog='uvms report',
        description='Metrics of recorded runs (reads bags only): path error, recovery after '
                    'faults, vehicle motion, actuator use and limits, power and energy, '
                    'real-time factor, planner realizability.')
    parser.add_argument('bags', nargs='+', metavar='BAG', help='bag directories')
    parser.add_argument('--json', metavar='FILE', help='write the metrics as JSON')
    parser.add_argument('--plots', metavar='DIR', help='write PNG figures into DIR')
    parser.add_argument('--model', metavar='YAML', help='model config (default: installed)')
    return parser


def report_main(argv: list[str]) -> int:
    """Run ``uvms report``; return the exit code (2: a bag cannot be read)."""
    args = build_parser().parse_args(argv)
    try:
        model = load_model(args.model)
    except (OSError, ValueError) as exc:
        print(f'uvms report: model config: {exc}', file=sys.stderr)
        return 2
    runs: list[Run] = []
    for path in args.bags:
        try:
            runs.append(load_run(path))
        except (OSError, ValueError, KeyError) as exc:
            print(f'uvms report: {path}: cannot read the bag: {exc}', file=sys.stderr)
            return 2
    results = [compute_metrics(run, model) for run in runs]
    print_table(results)
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(to_json(results), indent=2) + '\n',
                                   encoding='utf-8')
        print(f'metrics: {args.json}')
    if args.plots:
        from uvms_bringup.plots import make_figures

        for fig in make_figures(runs, results, args.plots, model):
            print(f'figure: {fig}')
    return 0


if __name__ == '__main__':
    sys.exit(report_main(sys.argv[1:]))
