"""The numbers of one campaign cell, read from its bag with the report's functions.

:func:`cell_metrics` reads only :data:`CELL_TOPICS` and computes every number through
``uvms_bringup.report`` (tracking error, faults, recovery, tilt after the fault, losses,
limit violations):
the campaign has no metric of its own but :func:`failed_commands`, the largest command
to an actuator after its failure was reported (:func:`reported_failures`, from the
scenario's event timeline, which the bag does not hold).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from uvms_bringup.rundata import EXACT_TASK_PATH_TOPIC
from uvms_msgs_py import names

# The streams a cell's numbers need: ground-truth end effector against the exact path,
# the vehicle's ground-truth attitude (tilt after the fault),
# commands and applied efforts (limits, failed actuators), diagnostics (published counts
# for the loss check; every topic's stamps are read without decoding).
CELL_TOPICS = (names.GROUND_TRUTH_END_EFFECTOR_TOPIC, names.GROUND_TRUTH_ODOMETRY_TOPIC,
               EXACT_TASK_PATH_TOPIC,
               names.ACTUATORS_COMMAND_TOPIC, names.ACTUATORS_APPLIED_TOPIC,
               names.DIAGNOSTICS_TOPIC)


def cell_metrics(bag: Path, band_m: float, events: Sequence[Any],
                 detection_delay_s: float | None, control_period_s: float) -> dict[str, Any]:
    """Read a cell's bag: tracking error, recovery, tilt, limits, failed actuators' commands.

    ``events`` are the run's :class:`uvms_bringup.scenario.Event` timeline and
    ``detection_delay_s`` the simulator's fault-report delay (``None``: never reported),
    ``control_period_s`` the allocator's period (s).
    """
    from uvms_bringup import report
    from uvms_bringup.rundata import load_run

    try:
        # Only what the cell's numbers read: decoding every stream costs 4x as much.
        run = load_run(bag, topics=CELL_TOPICS)
    except Exception as exc:  # noqa: BLE001 - an unreadable bag is a finding, not a crash
        return {'bag_readable': False, 'bag_error': f'{type(exc).__name__}: {exc}'}
    model = report.load_model()
    # The report's faults and recovery (report.fault_recoveries): one definition.
    err = report.ee_errors(run)
    faults = sorted(report.fault_events(run), key=lambda f: f['time_s'])
    t_fault = faults[0]['time_s'] if faults else None
    m = report.ee_error_metrics(err, t_fault)
    out: dict[str, Any] = {'bag_readable': True, 'bag_complete': bool(run.info.complete)}
    for key in ('ee_rms_error_m', 'ee_max_error_m', 'ee_after_fault_rms_error_m',
                'ee_after_fault_max_error_m', 'ee_rms_path_distance_m'):
        out[key] = m[key]
    out['lost_messages'] = report.loss_metrics(run)['lost_messages']
    # The report's tilt after the first fault (report.attitude_after_fault), in degrees.
    for key, rad in report.attitude_after_fault(run, t_fault).items():
        out[key.replace('_rad', '_deg')] = None if rad is None else float(np.degrees(rad))
    out['first_fault_s'] = t_fault
    report.fault_recoveries(err, faults, band_m, report.RECOVERY_HOLD_S)
    # the first fault's recovery (None: not recovered, or no fault, or no error)
    out['recovery_time_s'] = faults[0].get('recovery_time_s') if faults else None
    # Hard limits: every command and every applied effort inside the model's limits.
    out['limit_violations'] = report.hard_limit_violations(run, model)
    out['failed_actuator_max_abs_command'] = failed_commands(
        run.command, reported_failures(events, detection_delay_s),
        control_period_s)
    return out


def reported_failures(events: Sequence[Any], detection_delay_s: float | None
                      ) -> dict[str, float]:
    """Sim time (s) at which the allocator learns of each failed actuator.

    The simulator's health monitor reports an ``inject_fault`` ``detection_delay_s`` later
    (never when ``None``); a ``report_fault`` event reports at once. A ``restore`` or
    ``clear_report`` ends nothing here: the campaign's cases do not restore.
    """
    reported: dict[str, float] = {}
    for e in sorted(events, key=lambda e: e.at):
        if e.kind == 'inject_fault' and detection_delay_s is not None:
            reported.setdefault(e.actuator, e.at + detection_delay_s)
        elif e.kind == 'report_fault':
            reported.setdefault(e.actuator, e.at)
    return reported


def failed_commands(cmd: Any, reported: Mapping[str, float], control_period_s: float
                    ) -> float | None:
    """Largest |command| to an actuator from the first control step after its report.

    The report lands between two control steps, so the first command computed with it is
    stamped at most one control period after it; every command from then on must be
    exactly 0. ``None`` when nothing was reported (or no command was recorded).
    """
    if cmd is None or not reported:
        return None
    worst = 0.0
    for name, t_rep in reported.items():
        if name not in cmd.names:
            continue
        sel = cmd.t >= t_rep + control_period_s * 1.0001
        if sel.any():
            worst = max(worst, float(np.max(np.abs(cmd.effort[sel, cmd.names.index(name)]))))
    return worst
