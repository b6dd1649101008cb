"""``uvms report BAG... [--json FILE] [--plots DIR]``: metrics of recorded runs, from bags only.

:func:`compute_metrics` turns a :class:`uvms_bringup.rundata.Run` into a dict of numbers
with SI units in the key names (definitions in :mod:`uvms_bringup.metrics` and
``docs/report.md``); :func:`report_main` is the command line (the ``uvms`` CLI calls it).
"""

from __future__ import annotations

import argparse
from collections.abc import Iterator, Sequence
import json
import math
from pathlib import Path
import sys
from typing import Any

import numpy as np

from uvms_bringup import analysis
from uvms_bringup import metrics as mt
from uvms_bringup.analysis import ee_errors, json_safe, load_model, power_series
from uvms_bringup.rundata import ACTUATORS_DEMAND_TOPIC, load_run, Run
from uvms_msgs_py import names

__all__ = ['compute_metrics', 'compare_fault_free', 'ee_errors', 'fault_recoveries', 'load_model',
           'power_series', 'print_table', 'report_main', 'table_rows', 'to_json']

#: Topics whose stamps lie on the control grid (a missing grid point is a lost message).
GRID_TOPICS = tuple(
    t.name for t in names.TOPICS
    if t.qos == 'QOS_STREAM' and t.name != names.VISUALIZATION_MARKERS_TOPIC
) + ((ACTUATORS_DEMAND_TOPIC,) if ACTUATORS_DEMAND_TOPIC not in {t.name for t in names.TOPICS}
     else ())
_FAULT_KEYS = ('inject_fault', 'fail', 'fault')
_PARTIAL_KEYS = ('efficiency', 'partial_fault', 'set_efficiency')
_PLANNER_KEY_PARTS = ('realizab', 'feasib', 'worst_', 'plan_roll', 'plan_pitch', 'period_s')
#: Defaults of the definitions in docs/report.md (``uvms report`` options change them).
RECOVERY_BAND_M = 0.03
RECOVERY_HOLD_S = 1.0
FAULT_FREE_BAND_M = 0.01
AT_LIMIT_BAND = 0.02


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


def fault_response(run: Run) -> dict[str, Any]:
    """Return the planner's last fault response (``fault_response.*`` of its status).

    Empty when the planner answered no availability change (docs/fault_response.md).
    """
    latest = run.diagnostics.latest(f'/{names.PLANNER_NODE}')
    return {k[len('fault_response.'):]: _num(v) for k, v in latest.items()
            if k.startswith('fault_response.')}


def _response_cell(r: dict[str, Any]) -> str:
    fr = r.get('fault_response') or {}
    if not fr:
        return 'none'
    action = fr.get('action', '?')
    head = {'retime': f'retime to rate {_fmt(fr.get("rate"), 3)}', 'stop': 'stop',
            'keep': 'keep'}.get(str(action), str(action))
    lost = fr.get('lost_directions')
    lost_text = f', lost {lost}' if lost and lost != 'none' else ''
    return (f'{head} at {_fmt(fr.get("splice_time_s"), 4)} s{lost_text} '
            f'({_fmt(fr.get("wall_s"), 2)} s wall)')


def message_check(run: Run) -> dict[str, dict[str, int]]:
    """Return the loss check per topic.

    ``recorded`` count, ``published`` (last count a publisher reported),
    ``grid_gaps`` (missing control periods in the stamps, those before the stream's first
    and after its last stamp included), ``repeats`` and ``outliers`` (stamps after the
    bag's last ``/clock`` or far out of sequence: not grid points).

    The grid is the control period (:attr:`Run.control_period_s`; the median step only
    where the bag does not say it: :func:`loss_metrics` ``grid_period_s`` is None) from
    the run's first to its last grid instant: the first and last ``/clock`` stamps (the
    simulator publishes ``/clock`` first in every period), else the extremes of the grid
    streams' stamps.
    """
    published: dict[str, int] = {}
    for values in run.diagnostics.latest_values().values():
        for key, value in values.items():
            if key.startswith('published.'):
                v = _float(value)
                if v is not None:
                    published[key[len('published.'):]] = int(v)
    # A bag is read in stamp order: a stamp after the last /clock is from the future.
    clock_end_ns = int(np.rint(run.clock.max() * 1e9)) if run.clock.size else None
    period = run.control_period_s
    period_ns = int(np.rint(period * 1e9)) if period is not None else None
    span = _grid_span_ns(run, clock_end_ns)
    out: dict[str, dict[str, int]] = {}
    for topic in sorted(set(run.info.counts) | set(published)):
        entry = {'recorded': int(run.info.counts.get(topic, 0))}
        if topic in published:
            entry['published'] = published[topic]
        stamps = run.stamps.get(topic)
        if topic in GRID_TOPICS and stamps is not None and stamps.size > 1:
            ns = np.rint(stamps * 1e9).astype(np.int64)
            future = ns > clock_end_ns if clock_end_ns is not None else np.zeros(ns.size, bool)
            start, end = span if period_ns is not None else (None, None)
            gaps = mt.grid_gaps(ns[~future], period_ns, start, end)
            entry['grid_gaps'] = gaps.missing
            entry['repeats'] = gaps.repeats
            outliers = gaps.outliers + int(np.count_nonzero(future))
            if outliers:  # stamps far out of sequence (a bad stamp as it came)
                entry['outliers'] = outliers
        out[topic] = entry
    return out


def _grid_span_ns(run: Run, clock_end_ns: int | None) -> tuple[int | None, int | None]:
    """Return the run's first and last grid instants (ns): ``/clock``, else the streams'."""
    if run.clock.size:
        return int(np.rint(run.clock.min() * 1e9)), clock_end_ns
    firsts, lasts = [], []
    for topic in GRID_TOPICS:
        stamps = run.stamps.get(topic)
        if stamps is not None and stamps.size:
            firsts.append(float(stamps.min()))
            lasts.append(float(stamps.max()))
    if not firsts:
        return None, None
    return int(np.rint(min(firsts) * 1e9)), int(np.rint(max(lasts) * 1e9))


def _stats(prefix: str, x: np.ndarray, unit: str) -> dict[str, float | None]:
    return {f'{prefix}_rms_{unit}': mt.rms(x), f'{prefix}_max_{unit}': mt.maximum(np.abs(x))}


def _energy_metrics(run: Run, model: Any) -> dict[str, Any]:
    """Power and energy as paid (``docs/report.md``, "Power and energy")."""
    keys = ('actuator_energy_J', 'actuator_peak_power_W', 'actuator_mean_power_W',
            'thruster_propulsive_energy_J', 'thruster_propulsive_peak_power_W',
            'thruster_ducted_energy_J', 'actuator_energy_ducted_J',
            'joint_positive_energy_J', 'mech_work_signed_J', 'mech_work_positive_J',
            'mech_work_absolute_J', 'mech_peak_power_W', 'effort_index_s')
    ps = power_series(run, model)
    if ps is None or ps.t.size < 2:
        return dict.fromkeys(keys)
    t = ps.t
    span = float(t[-1] - t[0])
    paid = ps.paid
    return {
        'actuator_energy_J': mt.integral(t, paid),
        'actuator_peak_power_W': mt.maximum(paid),
        'actuator_mean_power_W': mt.integral(t, paid) / span if span > 0 else None,
        'thruster_propulsive_energy_J': mt.integral(t, ps.thruster_propulsive),
        'thruster_propulsive_peak_power_W': mt.maximum(ps.thruster_propulsive),
        # the same paid with ideal ducts (the bound for ducted thrusters, 0.71x static)
        'thruster_ducted_energy_J': (None if ps.ducted is None
                                     else mt.integral(t, np.sum(ps.ducted, axis=1))),
        'actuator_energy_ducted_J': (None if ps.ducted is None else mt.integral(
            t, np.sum(ps.ducted, axis=1) + ps.joint_positive)),
        'joint_positive_energy_J': mt.integral(t, ps.joint_positive),
        'mech_work_signed_J': mt.integral(t, ps.mechanical_signed),
        'mech_work_positive_J': mt.integral(t, ps.mechanical_positive),
        'mech_work_absolute_J': mt.integral(t, ps.mechanical_absolute),
        'mech_peak_power_W': mt.maximum(ps.mechanical_positive),
        'effort_index_s': mt.integral(t, ps.effort_rate),
    }


def _attitude_metrics(run: Run) -> dict[str, Any]:
    roll_peak, pitch_peak = analysis.plan_attitude_peaks(run)
    out: dict[str, Any] = {'plan_roll_peak_rad': roll_peak, 'plan_pitch_peak_rad': pitch_peak}
    att = analysis.attitude_errors(run)
    if att is None:
        out.update({'attitude_reference': None, 'roll_error_rms_rad': None,
                    'roll_error_max_rad': None, 'pitch_error_rms_rad': None,
                    'pitch_error_max_rad': None})
        return out
    out['attitude_reference'] = att['source']
    out.update(_stats('roll_error', att['error'][:, 0], 'rad'))
    out.update(_stats('pitch_error', att['error'][:, 1], 'rad'))
    return out


def _effort_limit_stats(run: Run, model: Any, violation_frac: float = 1e-9
                        ) -> Iterator[tuple[str, list[str], mt.LimitStats]]:
    """Yield ``(tag, names, stats)`` of the recorded command and applied efforts.

    ``stats``: :func:`uvms_bringup.metrics.limit_stats` of the series' actuators the
    model knows (``names``) against the model's limits.
    """
    lo = dict(zip(model.actuator_names, model.actuator_min.tolist(), strict=True))
    hi = dict(zip(model.actuator_names, model.actuator_max.tolist(), strict=True))
    for series, tag in ((run.command, 'command'), (run.applied, 'applied')):
        if series is None or len(series) == 0:
            continue
        known = [n for n in series.names if n in lo]
        idx = [series.names.index(n) for n in known]
        yield tag, known, mt.limit_stats(series.effort[:, idx], [lo[n] for n in known],
                                         [hi[n] for n in known],
                                         violation_frac=violation_frac)


def hard_limit_violations(run: Run, model: Any) -> int:
    """Count the command and applied effort samples outside the model's limits or not finite.

    The strict count (no rounding margin: ``violation_frac=0``) a fault campaign reports
    per cell (``uvms_bringup.campaign_metrics``); ``compute_metrics``'s
    ``limit_violations`` allows 1e-9 of the range.
    """
    return sum(int(stats.violations.sum())
               for _, _, stats in _effort_limit_stats(run, model, violation_frac=0.0))


def _actuator_metrics(run: Run, model: Any, band: float) -> dict[str, Any]:
    lo = dict(zip(model.actuator_names, model.actuator_min.tolist(), strict=True))
    hi = dict(zip(model.actuator_names, model.actuator_max.tolist(), strict=True))
    actuators: dict[str, dict[str, Any]] = {}
    violations = 0
    for tag, known, stats in _effort_limit_stats(run, model):
        for k, name in enumerate(known):
            unit = 'N' if name.startswith('thruster') else 'Nm'
            entry = actuators.setdefault(name, {'limit_min': lo[name], 'limit_max': hi[name]})
            entry[f'peak_{tag}_{unit}'] = float(stats.peak_abs[k])
            entry[f'{tag}_limit_violations'] = int(stats.violations[k])
            violations += int(stats.violations[k])
    sat = analysis.saturation(run, model, band)
    for k, name in enumerate(sat['names']):
        entry = actuators.setdefault(name, {'limit_min': lo[name], 'limit_max': hi[name]})
        for key in ('peak_demand_ratio', 'share_demand_beyond_limit', 'share_applied_at_limit'):
            v = float(sat[key][k])
            entry[key] = v if math.isfinite(v) else None
    note = ('demand before clipping from ' + ACTUATORS_DEMAND_TOPIC if sat['demand_recorded']
            else f'no {ACTUATORS_DEMAND_TOPIC} in this bag: peak demand / limit unknown '
                 '(the command is clipped; applied shares only)')
    return {'actuators': actuators, 'limit_violations': violations,
            'saturation_source': note, 'at_limit_band': band,
            'actuators_at_limit': [n for n in sat['names']
                                   if (actuators[n].get('share_applied_at_limit') or 0.0) > 0.0]}


def command_quality(run: Run, model: Any) -> dict[str, Any]:
    """Return how well an actuator could follow the run's commands (issue 24 item 1).

    Per actuator (``actuators.<name>.command_*``): median and p99 ``|u[k] - u[k-1]|`` in %
    of the limit ``max(|lo|, |hi|)``, sign flips beyond 25 % of the limit per minute (all,
    and those not matched by the applied effort's own zero crossing) and the command's
    total variation over the applied effort's (definitions:
    ``uvms_allocator.command_metrics``, docs/allocator.md "Command quality"). The worst
    actuator of each is summarised (``command_step_median_pct_max`` ...); ``{}`` without
    both the command and the applied stream.
    """
    from uvms_allocator.command_metrics import command_metrics

    cmd, app = run.command, run.applied
    if cmd is None or app is None or len(cmd) < 2 or len(app) < 2:
        return {}
    limit = dict(zip(model.actuator_names, np.maximum(
        np.abs(model.actuator_min), np.abs(model.actuator_max)).tolist(), strict=True))
    known = [n for n in cmd.names if n in limit and n in app.names]
    u = cmd.effort[:, [cmd.names.index(n) for n in known]]
    y = app.effort[:, [app.names.index(n) for n in known]]
    per = command_metrics(cmd.t, u, app.t, y, [limit[n] for n in known], tuple(known))
    out: dict[str, Any] = {'command_quality': per}
    for key in ('step_median_pct', 'step_p99_pct', 'flips_per_min', 'own_flips_per_min'):
        worst = max(known, key=lambda n, k=key: per[n][k])
        out[f'command_{key}_max'] = per[worst][key]
        out[f'command_{key}_worst'] = worst
    return out


def loss_metrics(run: Run) -> dict[str, Any]:
    """Messages lost per topic (``message_check``) and in all (``lost_messages``)."""
    check = message_check(run)
    lost = 0
    unchecked = []
    for topic, entry in check.items():
        # One lost message shows in both checks: take the larger of the two per topic.
        by_count = max(0, entry.get('published', 0) - entry['recorded'])
        by_grid = entry.get('grid_gaps', 0) if topic != names.CLOCK_TOPIC else 0
        lost += max(by_count, by_grid)
        if topic in GRID_TOPICS and 'published' not in entry:
            unchecked.append(topic)
    # the grid of the loss check: the control period, None where the median step was used
    return {'messages': check, 'lost_messages': lost,
            'streams_without_published_count': unchecked,
            'grid_period_s': run.control_period_s}


EE_ERROR_KEYS = ('ee_scored_samples', 'ee_rms_error_m', 'ee_max_error_m',
                 'ee_after_fault_rms_error_m', 'ee_after_fault_max_error_m',
                 'ee_rms_path_distance_m', 'ee_max_path_distance_m',
                 'ee_after_fault_rms_path_distance_m')


def ee_error_metrics(err: dict[str, Any] | None, t_first: float | None) -> dict[str, Any]:
    """RMS and max of the end-effector errors of :func:`ee_errors` (m), whole run and after.

    ``t_first``: the first fault's time (s; ``None``: no fault, the after-fault keys are
    ``None``). Every key of :data:`EE_ERROR_KEYS`, ``None`` when ``err`` is ``None``.
    """
    if err is None:
        return dict.fromkeys(EE_ERROR_KEYS)
    e, d, t = err['e'], err['d'], err['t']
    after = t >= t_first if t_first is not None else np.zeros(t.size, bool)
    return {
        'ee_scored_samples': int(np.count_nonzero(np.isfinite(e))),
        'ee_rms_error_m': mt.rms(e),
        'ee_max_error_m': mt.maximum(e),
        'ee_after_fault_rms_error_m': mt.rms(e[after]) if after.any() else None,
        'ee_after_fault_max_error_m': mt.maximum(e[after]) if after.any() else None,
        'ee_rms_path_distance_m': mt.rms(d),
        'ee_max_path_distance_m': mt.maximum(d),
        'ee_after_fault_rms_path_distance_m': mt.rms(d[after]) if after.any() else None,
    }


ATTITUDE_AFTER_FAULT_KEYS = ('roll_after_fault_max_abs_rad', 'pitch_after_fault_max_abs_rad')


def attitude_after_fault(run: Run, t_first: float | None) -> dict[str, float | None]:
    """Largest ground-truth ``|roll|`` and ``|pitch|`` of the vehicle from ``t_first`` on (rad).

    ``t_first``: the first fault's time (s); every key of
    :data:`ATTITUDE_AFTER_FAULT_KEYS`, ``None`` without a fault or a ground truth. The
    angles are wrapped to [-pi, pi) (ZYX Euler angles of ``/uvms/ground_truth/odometry``).
    """
    gt = run.ground_truth
    if gt is None or t_first is None or len(gt) == 0:
        return dict.fromkeys(ATTITUDE_AFTER_FAULT_KEYS)
    after = gt.t >= t_first
    if not after.any():
        return dict.fromkeys(ATTITUDE_AFTER_FAULT_KEYS)
    tilt = np.abs(mt.wrap_angle(gt.eta[after, 3:5]))
    return {key: mt.maximum(tilt[:, k]) for k, key in enumerate(ATTITUDE_AFTER_FAULT_KEYS)}


# The controlled stop's criterion (issue 23): the vehicle slower than this long after.
SETTLE_AFTER_FAULT_S = 15.0


def speed_after_fault(run: Run, t_first: float | None,
                      after_s: float = SETTLE_AFTER_FAULT_S) -> dict[str, float | None]:
    """Largest vehicle speed ``|[u, v, w]|`` from ``after_s`` after the first fault on (m/s).

    ``vehicle_speed_after_fault_settled_max_m_s``: ``None`` without a fault, a ground
    truth, or samples that late (the run ended before ``t_first + after_s``). A
    controlled stop has to bring it under 5 cm/s (docs/fault_response.md).
    """
    key = 'vehicle_speed_after_fault_settled_max_m_s'
    gt = run.ground_truth
    if gt is None or t_first is None or len(gt) == 0:
        return {key: None}
    late = gt.t >= t_first + after_s
    if not late.any():
        return {key: None}
    return {key: mt.maximum(np.linalg.norm(gt.nu[late, :3], axis=1))}


def fault_recoveries(err: dict[str, Any] | None, faults: list[dict[str, Any]],
                     band_m: float = RECOVERY_BAND_M,
                     hold_s: float = RECOVERY_HOLD_S) -> list[dict[str, Any]]:
    """Add each fault's recovery (``docs/report.md``, "Recovery") to ``faults``, in place.

    The one definition of recovery, used by ``uvms report`` and the campaign alike: the
    time from the fault until the end-effector error (``err`` of :func:`ee_errors`)
    first enters ``band_m`` and stays there ``hold_s`` (:func:`metrics.settling_time`),
    within the span up to the next fault; ``recovery_time_s`` None: not recovered. Also
    ``peak_error_after_fault_m`` and ``pre_fault_error_m`` (max over the second before).
    Without errors (``err`` None) the faults are returned unchanged.
    """
    if err is None:
        return faults
    e, t = err['e'], err['t']
    fault_times = sorted({f['time_s'] for f in faults})
    for f in faults:
        later = [x for x in fault_times if x > f['time_s']]
        rec, peak = mt.settling_time(t, e, f['time_s'], band_m,
                                     later[0] if later else None, hold_s=hold_s)
        before = e[(t < f['time_s']) & (t >= f['time_s'] - 1.0)]
        f.update({'recovery_time_s': rec, 'peak_error_after_fault_m': peak,
                  'pre_fault_error_m': mt.maximum(before),
                  'recovery_vs_fault_free_s': None, 'fault_free_run': None})
    return faults


def _run_identity(run: Run) -> dict[str, Any]:
    """Return the run's labels, bag state and times (sim, wall, real-time factor)."""
    md = run.metadata
    out: dict[str, Any] = {
        'label': run.label,
        'bag': str(run.path),
        'scenario': md.get('scenario'),
        'method': md.get('method'),
        'seed': md.get('seed'),
        'git_revision': md.get('git_revision'),
        'bag_complete': run.info.complete,
        'bag_note': None if run.info.complete else (
            'TRUNCATED: no metadata.yaml (recorder killed?); read up to the last complete '
            f'chunk; `uvms bag repair {run.path}` writes it'),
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
    # how the run was stepped: in_process (the twin) or the graph's lockstep / realtime
    out['run_mode'] = md.get('mode')
    return out


def _vehicle_metrics(run: Run) -> dict[str, Any]:
    """Travel, peak speed, acceleration and yaw rate of the vehicle (ground truth)."""
    gt = run.ground_truth
    out: dict[str, Any] = {}
    if gt is not None and len(gt) > 0:
        speed = np.linalg.norm(gt.nu[:, :3], axis=1)
        out['vehicle_travel_m'] = mt.path_length(gt.eta[:, :3])
        out['vehicle_peak_speed_m_s'] = mt.maximum(speed)
        out['vehicle_peak_acceleration_m_s2'] = mt.peak_acceleration(gt.t, gt.eta, gt.nu)
        out['vehicle_peak_yaw_rate_rad_s'] = mt.maximum(np.abs(gt.nu[:, 5]))
    else:
        out['vehicle_travel_m'] = out['vehicle_peak_speed_m_s'] = None
        out['vehicle_peak_acceleration_m_s2'] = out['vehicle_peak_yaw_rate_rad_s'] = None
    return out


def _planner_infeasible(planner: dict[str, Any], model: Any) -> list[dict[str, Any]]:
    """Return the plan's infeasible phases (the plan itself when it says it is infeasible)."""
    infeasible = analysis.infeasibility(planner, model.actuator_names)
    if not infeasible and str(planner.get('feasible', '')).lower() == 'false':
        infeasible = [{'phase': 'plan', 'flagged_infeasible': True,
                       'actuators': {str(planner.get('worst_actuator')):
                                     planner.get('worst_demand')}}]
    return infeasible


def compute_metrics(
    run: Run,
    model: Any = None,
    *,
    recovery_band_m: float = RECOVERY_BAND_M,
    recovery_hold_s: float = RECOVERY_HOLD_S,
    at_limit_band: float = AT_LIMIT_BAND,
) -> dict[str, Any]:
    """Return the metrics of one run (SI units in the key names; ``None`` = not available).

    ``model`` (a :class:`uvms_model.UvmsModel`) gives the actuator limits, ``E`` and the
    propeller diameters; the installed model config by default. ``recovery_band_m``: the
    fixed band of the recovery time; ``at_limit_band``: an applied effort within this
    fraction of its limit is at the limit. Recovery against a fault-free run needs the
    other runs: :func:`compare_fault_free`.
    """
    model = load_model() if model is None else model
    out = _run_identity(run)
    faults = fault_events(run)
    fault_times = sorted({f['time_s'] for f in faults})
    t_first = fault_times[0] if fault_times else None
    err = ee_errors(run)
    out['reference'] = None if err is None else err['reference'].kind
    out['reference_note'] = None if err is None else err['reference'].note
    out['recovery_band_m'] = recovery_band_m
    out['recovery_hold_s'] = recovery_hold_s
    out.update(ee_error_metrics(err, t_first))
    fault_recoveries(err, faults, recovery_band_m, recovery_hold_s)
    out['faults'] = faults
    out['fault_free_note'] = None

    dev = analysis.planner_deviation(run)
    out['planner_path_deviation_rms_m'] = None if dev is None else mt.rms(dev['e'])
    out['planner_path_deviation_max_m'] = None if dev is None else mt.maximum(dev['e'])
    out['planner_path_distance_max_m'] = None if dev is None else mt.maximum(dev['d'])

    out.update(_vehicle_metrics(run))
    out.update(_attitude_metrics(run))
    out.update(attitude_after_fault(run, t_first))
    out.update(speed_after_fault(run, t_first))
    out.update(_actuator_metrics(run, model, at_limit_band))
    out.update(command_quality(run, model))
    out.update(_energy_metrics(run, model))
    out['planner'] = planner_numbers(run)
    out['fault_response'] = fault_response(run)
    out['planner_infeasible'] = _planner_infeasible(out['planner'], model)
    out.update(loss_metrics(run))
    # Recorded as they came but refused by the contract's decoder (skipped in every number).
    out['malformed_messages'] = sum(run.malformed.counts.values())
    out['malformed'] = {t: {'count': n, 'first': run.malformed.reasons[t]}
                        for t, n in sorted(run.malformed.counts.items())}
    return out


def _same_reference(a: Run, b: Run) -> bool:
    ra, rb = analysis.reference(a), analysis.reference(b)
    if ra is None or rb is None or ra.kind != rb.kind:
        return False
    pa, pb = ra.path, rb.path
    return (pa.positions.shape == pb.positions.shape
            and np.allclose(pa.positions, pb.positions, atol=1e-6)
            and np.allclose(pa.sim_times, pb.sim_times, atol=1e-6))


def compare_fault_free(runs: Sequence[Run], results: Sequence[dict[str, Any]],
                       band_m: float = FAULT_FREE_BAND_M,
                       hold_s: float = RECOVERY_HOLD_S) -> None:
    """Add recovery against the same method's fault-free run to each fault of ``results``.

    The fault-free twin is a run among ``runs`` with the same ``method``, no fault and the
    same reference (poses and times within 1e-6). Excess error ``e(t) - e_free(t)``
    (``e_free`` linear in time at the faulty run's stamps); ``recovery_vs_fault_free_s``
    = settling time of the excess within ``band_m`` for ``hold_s``. Without a twin the
    run's ``fault_free_note`` says so.
    """
    for run, res in zip(runs, results, strict=True):
        if not res['faults']:
            continue
        twin = next((k for k, (r2, m2) in enumerate(zip(runs, results, strict=True))
                     if r2 is not run and not m2['faults'] and m2['method'] == res['method']
                     and _same_reference(run, r2)), None)
        if twin is None:
            res['fault_free_note'] = ('no fault-free run of this method on the same reference '
                                      'among the bags of this report')
            continue
        e1, e0 = ee_errors(run), ee_errors(runs[twin])
        if e1 is None or e0 is None:
            continue
        ok = np.isfinite(e0['e'])
        free = np.interp(e1['t'], e0['t'][ok], e0['e'][ok], left=np.nan, right=np.nan)
        excess = e1['e'] - free
        res['fault_free_note'] = f'fault-free twin: {results[twin]["label"]}'
        times = sorted({f['time_s'] for f in res['faults']})
        for f in res['faults']:
            later = [x for x in times if x > f['time_s']]
            rec, _peak = mt.settling_time(e1['t'], excess, f['time_s'], band_m,
                                          later[0] if later else None, hold_s=hold_s)
            f['recovery_vs_fault_free_s'] = rec
            f['fault_free_run'] = results[twin]['label']
            f['fault_free_band_m'] = band_m


# --- output ----------------------------------------------------------------------------------
def to_json(results: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Return ``{label: metrics}`` (labels made unique), NaN/inf as ``null``."""
    out: dict[str, Any] = {}
    for res in results:
        label = res['label']
        if label in out:
            label = f'{label} ({res["bag"]})'
        out[label] = json_safe(res)
    return out


def _fmt(value: Any, digits: int = 4) -> str:
    if value is None:
        return '-'
    if isinstance(value, bool):
        return 'yes' if value else 'no'
    if isinstance(value, float):
        if 1e4 <= abs(value) < 1e9:
            return f'{value:.0f}'  # 13420, not 1.342e+04
        return f'{value:.{digits}g}'
    return str(value)


TABLE_ROWS: tuple[tuple[str, str], ...] = (
    ('ee_rms_error_m', 'EE error RMS (m)'),
    ('ee_max_error_m', 'EE error max (m)'),
    ('ee_after_fault_rms_error_m', 'EE error RMS after fault (m)'),
    ('ee_after_fault_max_error_m', 'EE error max after fault (m)'),
    ('ee_rms_path_distance_m', 'EE distance to path RMS (m)'),
    ('ee_max_path_distance_m', 'EE distance to path max (m)'),
    ('planner_path_deviation_rms_m', "planner's target vs exact path RMS (m)"),
    ('planner_path_deviation_max_m', "planner's target vs exact path max (m)"),
    ('plan_roll_peak_rad', 'plan roll peak (rad)'),
    ('plan_pitch_peak_rad', 'plan pitch peak (rad)'),
    ('roll_error_rms_rad', 'roll tracking error RMS (rad)'),
    ('pitch_error_rms_rad', 'pitch tracking error RMS (rad)'),
    ('roll_after_fault_max_abs_rad', 'max |roll| after fault (rad)'),
    ('pitch_after_fault_max_abs_rad', 'max |pitch| after fault (rad)'),
    ('vehicle_speed_after_fault_settled_max_m_s',
     'vehicle speed max from 15 s after the fault (m/s)'),
    ('vehicle_travel_m', 'vehicle travel (m)'),
    ('vehicle_peak_speed_m_s', 'vehicle peak speed (m/s)'),
    ('vehicle_peak_acceleration_m_s2', 'vehicle peak accel. (m/s^2)'),
    ('actuator_energy_J', 'energy paid: thrusters (open actuator disk) + joints (J)'),
    ('actuator_energy_ducted_J', 'energy paid with ideal ducts (0.71x static) + joints (J)'),
    ('thruster_propulsive_energy_J', 'thruster propulsive energy, open actuator disk (J)'),
    ('joint_positive_energy_J', 'joint positive work (J)'),
    ('actuator_peak_power_W', 'peak power paid (W)'),
    ('effort_index_s', 'effort index int sum (F/Fmax)^2 dt (s)'),
    ('mech_work_positive_J', 'mech. work F.v, positive part (J)'),
    ('mech_work_signed_J', 'mech. work F.v, signed (J)'),
    ('limit_violations', 'limit violations'),
    ('lost_messages', 'lost messages'),
    ('run_mode', 'run (in_process: the twin; lockstep, realtime: ROS graph)'),
    ('sim_time_s', 'sim time (s)'),
    ('wall_time_s', 'wall time (s)'),
    ('real_time_factor', 'real-time factor (sim/wall)'),
)
#: Command quality rows (issue 24): the worst actuator of each metric (all in the JSON).
COMMAND_ROWS: tuple[tuple[str, str], ...] = (
    ('step_median_pct', 'commands: median |change| per period, worst (% of limit)'),
    ('step_p99_pct', 'commands: p99 |change| per period, worst (% of limit)'),
    ('flips_per_min', 'commands: sign flips beyond 25 % per min, worst'),
    ('own_flips_per_min', "commands: flips not the applied effort's own per min, worst"),
)


def _worst_cell(r: dict[str, Any], key: str) -> str:
    value = r.get(f'command_{key}_max')
    if value is None:
        return '-'
    return f'{_fmt(value, 3)} ({r[f"command_{key}_worst"].replace("thruster_", "t")})'


#: Planner summary keys shown in the table (all of them are in the JSON).
PLANNER_SHOWN = ('period_s', 'requested_period_s', 'feasible', 'worst_actuator',
                 'worst_demand')


def _pct(x: Any) -> str:
    return '-' if x is None else f'{100.0 * x:.1f} %'


def _reference_cell(r: dict[str, Any]) -> str:
    kind = str(r.get('reference'))
    return {'exact': 'exact task path', 'planner': "planner's own path (no exact path)"}.get(
        kind, '-')


def _infeasible_cell(r: dict[str, Any]) -> str:
    parts = []
    for entry in r.get('planner_infeasible') or []:
        acts = ', '.join(f'{a}' + (f' {v:.3g}x' if isinstance(v, float) else '')
                         for a, v in sorted(entry['actuators'].items()))
        parts.append(f'{entry["phase"]}: {acts or "infeasible"}')
    return '; '.join(parts) or '-'


def table_rows(results: Sequence[dict[str, Any]]) -> list[tuple[str, list[str]]]:
    """Return ``(row title, [cell per run])`` of the side-by-side table."""
    rows = [('reference', [_reference_cell(r) for r in results])]
    if any(not r.get('bag_complete', True) for r in results):
        rows.append(('bag', ['complete' if r.get('bag_complete', True) else 'TRUNCATED'
                             for r in results]))
    if any(r.get('malformed_messages') for r in results):
        rows.append(('malformed messages (skipped)', [
            '; '.join(f'{t}: {e["count"]}' for t, e in (r.get('malformed') or {}).items())
            or '0' for r in results]))
    rows += [(title, [_fmt(r.get(key)) for r in results]) for key, title in TABLE_ROWS]
    n_f = max((len(r['faults']) for r in results), default=0)
    band = next((r.get('recovery_band_m') for r in results if r.get('recovery_band_m')), None)
    for i in range(n_f):
        cells, cells_free = [], []
        for r in results:
            if i < len(r['faults']):
                f = r['faults'][i]
                rec = f.get('recovery_time_s')
                text = 'not recovered' if rec is None and 'recovery_time_s' in f else _fmt(rec)
                cells.append(f'{f["actuator"]} @ {f["time_s"]:.3g} s: {text}')
                free = f.get('recovery_vs_fault_free_s')
                cells_free.append('no fault-free run' if f.get('fault_free_run') is None
                                  else 'not recovered' if free is None else _fmt(free))
            else:
                cells.append('-')
                cells_free.append('-')
        band_text = f'{100 * band:.3g} cm band' if band else 'fixed band'
        rows.append((f'fault {i + 1}: recovery into {band_text} (s)', cells))
        rows.append((f'fault {i + 1}: recovery vs fault-free run (s)', cells_free))
    names_ = sorted({n for r in results for n in r.get('actuators', {})},
                    key=lambda n: (not n.startswith('thruster'), n))
    for name in names_:
        cells = []
        for r in results:
            a = r.get('actuators', {}).get(name, {})
            peak = a.get('peak_demand_ratio')
            cells.append(f'{_fmt(peak, 3)} / {_pct(a.get("share_applied_at_limit"))}')
        rows.append((f'{name}: peak demand/limit / time at limit', cells))
    for key, title in COMMAND_ROWS:
        if any(f'command_{key}_max' in r for r in results):
            rows.append((title, [_worst_cell(r, key) for r in results]))
    if any(r.get('fault_response') for r in results):
        rows.append(("planner's fault response (splice)", [_response_cell(r) for r in results]))
    rows.append(('plan infeasible (phase: actuator demand/limit)',
                 [_infeasible_cell(r) for r in results]))
    rows.append(('streams checked by the grid only (no published count)',
                 [str(len(r.get('streams_without_published_count', []))) for r in results]))
    for key in PLANNER_SHOWN:
        if any(key in r['planner'] for r in results):
            rows.append((f'planner {key}', [_fmt(r['planner'].get(key)) for r in results]))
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


def add_definition_options(parser: argparse.ArgumentParser) -> None:
    """Add the options of the metric definitions (defaults: ``docs/report.md``)."""
    parser.add_argument('--recovery-band', type=float, default=RECOVERY_BAND_M, metavar='M',
                        help='fixed error band of the recovery time (m, default '
                             f'{RECOVERY_BAND_M})')
    parser.add_argument('--at-limit-band', type=float, default=AT_LIMIT_BAND, metavar='FRAC',
                        help='an applied effort within this fraction of its limit is at the '
                             f'limit (default {AT_LIMIT_BAND})')


def check_definition_options(args: argparse.Namespace) -> str | None:
    """Return an error naming the option when a definition option is out of range."""
    if not (args.recovery_band > 0.0 and math.isfinite(args.recovery_band)):
        return f'--recovery-band must be > 0 m, got {args.recovery_band}'
    if not 0.0 <= args.at_limit_band < 1.0:
        return f'--at-limit-band must be in [0, 1), got {args.at_limit_band}'
    return None


def warn_truncated(results: Sequence[dict[str, Any]], file: Any = None) -> None:
    """Say on stderr which bags were truncated (no ``metadata.yaml``)."""
    for r in results:
        if r.get('bag_note'):
            print(f'uvms report: {r["bag"]}: {r["bag_note"]}', file=file or sys.stderr)


def build_parser() -> argparse.ArgumentParser:
    """Return the parser of ``uvms report``."""
    parser = argparse.ArgumentParser(
        prog='uvms report',
        description='Metrics of recorded runs (reads bags only): path error against the '
                    'scenario\'s exact path, recovery after faults, vehicle motion, '
                    'saturation depth, energy paid, real-time factor, planner feasibility.')
    parser.add_argument('bags', nargs='+', metavar='BAG', help='bag directories')
    parser.add_argument('--json', metavar='FILE', help='write the metrics as JSON')
    parser.add_argument('--plots', metavar='DIR', help='write PNG figures into DIR')
    parser.add_argument('--model', metavar='YAML', help='model config (default: installed)')
    add_definition_options(parser)
    return parser


def report_main(argv: list[str]) -> int:
    """Run ``uvms report``; return the exit code (2: a bag or an option cannot be used)."""
    args = build_parser().parse_args(argv)
    problem = check_definition_options(args)
    if problem:
        print(f'uvms report: {problem}', file=sys.stderr)
        return 2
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
    results = [compute_metrics(run, model, recovery_band_m=args.recovery_band,
                               at_limit_band=args.at_limit_band) for run in runs]
    compare_fault_free(runs, results)
    warn_truncated(results)
    print_table(results)
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(to_json(results), indent=2) + '\n',
                                   encoding='utf-8')
        print(f'metrics: {args.json}')
    if args.plots:
        from uvms_bringup.plots import make_figures
        from uvms_bringup.plots_commands import command_figures

        for fig in [*make_figures(runs, results, args.plots, model),
                    *command_figures(runs, results, args.plots, model)]:
            print(f'figure: {fig}')
    return 0


if __name__ == '__main__':
    sys.exit(report_main(sys.argv[1:]))
