"""Whole-system timing: the paper scenario as a lockstep graph and in process, the report.

Real-time factor = simulated seconds / wall seconds of the loop (graph: from the first
resume at t = 0 to the pause at the end; in process: the loop alone). Also the report
time for one bag.
"""

from __future__ import annotations

from pathlib import Path
import tempfile
import time

SCENARIO = Path(__file__).resolve().parents[1] / 'config' / 'scenarios' / 'paper_square.yaml'


def run() -> list[dict]:
    from uvms_bringup import params as params_mod
    from uvms_bringup.report import compute_metrics, load_model
    from uvms_bringup.run import run_scenario
    from uvms_bringup.rundata import load_run
    from uvms_bringup.scenario import load_scenario

    scenario = load_scenario(SCENARIO, params_mod.model_actuators_for(SCENARIO))
    out = Path(tempfile.mkdtemp(prefix='uvms-bench-'))
    rows = []
    for in_process in (True, False):
        t0 = time.monotonic()
        (summary,) = run_scenario(scenario, ['udmp_partial'], out / str(in_process),
                                  in_process, show_progress=False, log=lambda _m: None)
        total = time.monotonic() - t0
        mode = 'in-process' if in_process else 'graph (lockstep, 4 processes)'
        rows.append({'name': f'paper_square udmp_partial, {mode}: real-time factor',
                     'value': summary.real_time_factor, 'unit': 'x',
                     'note': f'{summary.sim_time_s:.1f} s simulated in '
                             f'{summary.wall_time_s:.2f} s; whole command {total:.1f} s '
                             '(planning, start-up, shutdown included)'})
    bag = out / 'False' / 'paper_square' / 'udmp_partial' / 'bag'
    t0 = time.monotonic()
    model = load_model()
    compute_metrics(load_run(bag), model)
    rows.append({'name': 'uvms report, one bag (load + metrics, no figures)',
                 'value': time.monotonic() - t0, 'unit': 's'})
    return rows
