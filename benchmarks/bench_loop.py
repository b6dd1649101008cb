"""The control loop's budget, in process: ``paper_square_feasible`` (udmp_partial).

Real-time factor = simulated s / wall s of the loop (first period to the last message
written, every contract topic the loop produces in the bag; the bag's close after it is
reported on its own row), repeated ``REPEATS`` times, min / median / max. Per control
period, the loop's cost split by stage (:class:`uvms_bringup.inprocess.StageTimer`):
plant (measure + integrate), allocator (``Allocator.step``), conversions (message values
and CDR bytes, end-effector poses), bag (MCAP writes), other (events, fault reports,
progress). Planning (the planner core, ``auto_common`` over every method of the
scenario) happens before the loop and is reported on its own row. Also the loop without
the bag, for the bag's share.

The helpers :func:`spread` and :func:`stage_rows` are meant for the graph benchmark too.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
import statistics
import tempfile
import time
from typing import Any

SCENARIO = (Path(__file__).resolve().parents[1] / 'config' / 'scenarios'
            / 'paper_square_feasible.yaml')
METHOD = 'udmp_partial'
REPEATS = 3


def spread(values: Sequence[float], fmt: str = '.3g') -> str:
    """Return ``'min a / median b / max c (n runs)'`` of repeated measurements."""
    return (f'min {min(values):{fmt}} / median {statistics.median(values):{fmt}} / '
            f'max {max(values):{fmt}} ({len(values)} runs)')


def stage_rows(label: str, stage_runs: Sequence[Mapping[str, float]],
               period_s: float) -> list[dict[str, Any]]:
    """Rows of the per-period cost by stage (us, median over runs), with its share."""
    stages = list(stage_runs[0])
    medians = {s: statistics.median(r[s] for r in stage_runs) for s in stages}
    total = sum(medians.values())
    rows = []
    for s in stages:
        values = [r[s] for r in stage_runs]
        rows.append({'name': f'{label}: {s} per control period', 'value': medians[s],
                     'unit': 'us', 'note': f'{100 * medians[s] / total:.0f} % of the period '
                                           f'cost; {spread(values)}'})
    rows.append({'name': f'{label}: whole period (sum of stages)', 'value': total,
                 'unit': 'us', 'note': f'budget for 50x real time: {period_s * 1e6 / 50:.0f} us'})
    return rows


def run() -> list[dict[str, Any]]:
    from uvms_bringup import params as params_mod
    from uvms_bringup.inprocess import run_in_process
    from uvms_bringup.scenario import load_scenario

    scenario = load_scenario(SCENARIO, params_mod.model_actuators_for(SCENARIO))
    out = Path(tempfile.mkdtemp(prefix='uvms-bench-loop-'))
    t0 = time.monotonic()
    node_params = params_mod.node_parameters(scenario, METHOD, out / 'plan', 'bench')
    planning = time.monotonic() - t0
    metadata = params_mod.run_metadata(scenario, METHOD, 'bench')
    end = params_mod.end_time(scenario, node_params)
    period = 1.0 / float(node_params['sim_node']['control_rate_hz'])
    rows: list[dict[str, Any]] = [{
        'name': f'{scenario.name} {METHOD}: planning (before the loop)', 'value': planning,
        'unit': 's', 'note': 'node_parameters: the planner core, auto_common over every '
                             'method of the scenario; not part of the real-time factor'}]
    for write_bag, label in ((True, 'with the bag'), (False, 'no bag')):
        factors, stages, setups, closes = [], [], [], []
        for k in range(REPEATS):
            res = run_in_process(out / f'{label.replace(" ", "_")}_{k}', node_params,
                                 list(scenario.events), end, metadata, write_bag=write_bag)
            factors.append(res.real_time_factor)
            stages.append(res.stage_us)
            setups.append(res.setup_time_s)
            closes.append(res.bag_close_s)
        name = f'{scenario.name} {METHOD} in process, {label}'
        rows.append({'name': f'{name}: real-time factor', 'value': statistics.median(factors),
                     'unit': 'x', 'note': f'{end:.1f} s simulated, {res.steps} periods; '
                                          f'{spread(factors)}; cores built in '
                                          f'{statistics.median(setups):.2f} s before the loop'})
        if write_bag:
            rows += stage_rows(name, stages, period)
            rows.append({'name': f'{name}: bag close after the loop', 'value':
                         statistics.median(closes), 'unit': 's',
                         'note': f'summary + metadata.yaml (rosbags, ruamel.yaml); '
                                 f'{spread(closes)}'})
        else:
            total = [sum(s.values()) for s in stages]
            rows.append({'name': f'{name}: whole period', 'value': statistics.median(total),
                         'unit': 'us', 'note': spread(total)})
    return rows


if __name__ == '__main__':
    for row in run():
        print(f"{row['name']}: {row['value']:.4g} {row['unit']}  ({row.get('note', '')})")
