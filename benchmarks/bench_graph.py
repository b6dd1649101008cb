"""The four-process graph: lockstep real-time factor, per-node CPU, real-time mode's rate.

``paper_square_feasible`` (udmp_partial) as a lockstep graph, every contract topic
recorded, repeated (``UVMS_BENCH_GRAPH_REPEATS``, default 3): the real-time factor
(simulated s / wall s of the loop, from the resume at t = 0 to the pause at the end,
min / median / max), the messages the recorder lost (from the bag's loss check: topics
whose recorded count is below the publisher's, plus control periods missing on the
grid), and the CPU each process used per control period in the loop (``run.json``
``loop_cpu_s``, from ``/proc/<pid>/stat``). ``UVMS_BENCH_GRAPH_EXECUTORS=events,single``
also times the ``SingleThreadedExecutor`` fallback (``UVMS_EXECUTOR``).

Then one run in ``timing: realtime`` (the vehicle's mode, 60 s: the same scenario with a
lead-out of 0.67 periods, a 60.2 s plan; about 80 s of wall time;
``UVMS_BENCH_GRAPH_REALTIME=0`` skips it): the share of states answered within their
period, the missed deadlines the simulator counted, the control latency (state out to
command in) p50 / p99, lost messages, and the end-effector RMS error against a lockstep
run of that same scenario.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path
import statistics
import tempfile

SCENARIO = (Path(__file__).resolve().parents[1] / 'config' / 'scenarios'
            / 'paper_square_feasible.yaml')
METHOD = 'udmp_partial'
CONTROL_HZ = 100.0


def _lost(bag: Path) -> int:
    from uvms_bringup.rundata import load_run

    check = json.loads(load_run(bag).metadata['recorder.loss_check'])
    lost = 0
    for entry in check.values():
        lost += int(entry.get('grid_gaps', 0))
        if 'published' in entry:
            lost += max(0, int(entry['published']) - int(entry['recorded']))
    return lost


def _ee_rms(bag: Path) -> float:
    from uvms_bringup.report import compute_metrics, load_model
    from uvms_bringup.rundata import load_run

    return float(compute_metrics(load_run(bag), load_model())['ee_rms_error_m'])


def _graph_run(scenario: object, out: Path) -> tuple[object, dict]:
    from uvms_bringup.run import run_scenario

    (summary,) = run_scenario(scenario, [METHOD], out, False,  # type: ignore[arg-type]
                              show_progress=False, log=lambda _m: None)
    return summary, json.loads((summary.run_dir / 'run.json').read_text())


def _spread(values: list[float]) -> str:
    return (f'min {min(values):.3g}, median {statistics.median(values):.3g}, '
            f'max {max(values):.3g} over {len(values)} runs')


def _lockstep(scenario: object, out: Path, executor: str, repeats: int
              ) -> tuple[list[dict], Path]:
    os.environ['UVMS_EXECUTOR'] = executor  # inherited by every node process
    factors, lost, cpu = [], [], {}
    bag = out
    for i in range(repeats):
        summary, info = _graph_run(scenario, out / f'{executor}-{i}')
        factors.append(summary.real_time_factor)  # type: ignore[attr-defined]
        bag = summary.run_dir / 'bag'  # type: ignore[attr-defined]
        lost.append(_lost(bag))
        periods = summary.sim_time_s * CONTROL_HZ  # type: ignore[attr-defined]
        for node, seconds in info['loop_cpu_s'].items():
            if seconds is not None:
                cpu.setdefault(node, []).append(seconds / periods * 1e6)
    label = f'paper_square_feasible {METHOD}, lockstep graph ({executor} executor)'
    rows = [{'name': f'{label}: real-time factor', 'value': statistics.median(factors),
             'unit': 'x', 'note': _spread(factors) + '; the loop only (graph start-up, '
             'planning and shutdown not in it)'},
            {'name': f'{label}: messages lost', 'value': max(lost), 'unit': 'messages',
             'note': f'worst of {len(lost)} runs (bag loss check)'}]
    for node, per_period in sorted(cpu.items()):
        rows.append({'name': f'{label}: CPU of {node} per control period',
                     'value': statistics.median(per_period), 'unit': 'us',
                     'note': _spread(per_period)})
    return rows, bag


REALTIME_LEAD_OUT_PERIODS = 0.67  # the plan lasts 60.2 s: the 60 s real-time run


def _realtime(scenario: object, out: Path) -> list[dict]:
    os.environ['UVMS_EXECUTOR'] = 'events'
    # 60 s of real time: the same scenario with a longer lead-out to rest (0.67 periods
    # instead of 0.5: a gentler end, the common period unchanged), and its lockstep run
    # as the reference of the tracking error
    overrides = dict(scenario.overrides)  # type: ignore[attr-defined]
    overrides['planner'] = {**overrides.get('planner', {}),
                            'lead.out_periods': REALTIME_LEAD_OUT_PERIODS}
    longer = dataclasses.replace(scenario, overrides=overrides)  # type: ignore[type-var]
    ref_summary, _ = _graph_run(longer, out / 'realtime_reference_lockstep')
    lockstep_bag = ref_summary.run_dir / 'bag'  # type: ignore[attr-defined]
    rt = dataclasses.replace(longer, timing='realtime')
    summary, info = _graph_run(rt, out / 'realtime')
    sim = info['final_status'].get('sim_node', {})
    answered = int(sim.get('states_answered_in_period', 0))
    periods = int(sim.get('periods_after_first_command', 0))
    bag = summary.run_dir / 'bag'  # type: ignore[attr-defined]
    rms, ref = _ee_rms(bag), _ee_rms(lockstep_bag)
    label = f'paper_square_feasible {METHOD}, real-time graph (100 Hz, recorder on)'
    sim_s = summary.sim_time_s  # type: ignore[attr-defined]
    return [
        {'name': f'{label}: states answered within their period',
         'value': 100.0 * answered / periods if periods else float('nan'), 'unit': '%',
         'note': f'{answered} of {periods} periods in {sim_s:.1f} s'},
        {'name': f'{label}: missed deadlines (simulator)',
         'value': int(sim.get('missed_deadlines', -1)), 'unit': 'periods'},
        {'name': f'{label}: control latency p50', 'unit': 'ms',
         'value': float(sim.get('control_latency_p50_ms', 'nan')),
         'note': 'state stamp out to command received, wall clock, last 10000 periods'},
        {'name': f'{label}: control latency p99', 'unit': 'ms',
         'value': float(sim.get('control_latency_p99_ms', 'nan'))},
        {'name': f'{label}: messages lost', 'value': _lost(bag), 'unit': 'messages'},
        {'name': f'{label}: EE RMS error / lockstep', 'value': rms / ref, 'unit': '-',
         'note': f'{rms * 100:.2f} cm real time, {ref * 100:.2f} cm lockstep'},
    ]


def run() -> list[dict]:
    from uvms_bringup import params as params_mod
    from uvms_bringup.scenario import load_scenario

    repeats = int(os.environ.get('UVMS_BENCH_GRAPH_REPEATS', '3'))
    executors = os.environ.get('UVMS_BENCH_GRAPH_EXECUTORS', 'events').split(',')
    scenario = load_scenario(SCENARIO, params_mod.model_actuators_for(SCENARIO))
    out = Path(tempfile.mkdtemp(prefix='uvms-bench-graph-'))
    before = os.environ.get('UVMS_EXECUTOR')
    rows: list[dict] = []
    try:
        bag = None
        for executor in executors:
            more, last = _lockstep(scenario, out, executor.strip(), repeats)
            rows += more
            bag = bag or last
        if os.environ.get('UVMS_BENCH_GRAPH_REALTIME', '1') != '0' and bag is not None:
            rows += _realtime(scenario, out)
    finally:
        if before is None:
            os.environ.pop('UVMS_EXECUTOR', None)
        else:
            os.environ['UVMS_EXECUTOR'] = before
    return rows
