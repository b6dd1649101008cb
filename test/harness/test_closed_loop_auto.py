"""Closed loop on an ``auto`` plan (issue 15): what the planner calls feasible, the loop
tracks within the limits, through the scenario's faults.

The in-process twin (the real cores: planner, allocator, plant with Yoerger thrusters,
noise, 10 % model error) runs the first part of ``paper_square_feasible``: the planned
lead-in from rest and a quarter period of the square, with thrusters 1 and 5 failing at
6 s. Bounds, and why they can be defended:

- the start is planned: no command at a limit in the first 3 s (the plan asks at most
  about 0.6 of the reserve there, docs/planner.md "Planned start and end");
- the plan is feasible with a reserve (0.8 of every limit in every phase, the faults
  counted): the allocation's demand may touch a limit only in the step of the fault
  itself (the actuators' lag), so at most 1 % of the samples, the issue's own bound;
- failed thrusters get exactly 0 from the report on;
- the end-effector error against the exact square stays below 3 cm RMS (the issue's
  bound for the baselines; the measured value is about 0.6 cm, README).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import uvms_testing as ut
import yaml

from uvms_bringup import inprocess, params
from uvms_bringup.analysis import ee_errors, load_model
from uvms_bringup.rundata import load_run
from uvms_bringup.scenario import scenario_from_dict

pytestmark = [pytest.mark.slow]

FEASIBLE = ut.REPO / 'config' / 'scenarios' / 'paper_square_feasible.yaml'


@pytest.mark.timeout(900)
def test_auto_plan_is_tracked_within_the_limits_through_the_faults(tmp_path: Path):
    doc = yaml.safe_load(FEASIBLE.read_text())
    s = doc['scenario']
    s['methods'] = ['udmp_partial']
    s['time_scaling'] = 'auto'
    s['duration_periods'] = 0.25
    scenario = scenario_from_dict(doc, 'auto_loop', str(FEASIBLE),
                                  params.model_actuators_for(FEASIBLE))
    node_params = params.node_parameters(scenario, 'udmp_partial', tmp_path, 'test')
    plan = node_params['_run']['planned'][0]
    assert plan.feasibility.feasible and plan.period > 20.0
    end = params.end_time(scenario, node_params)
    assert end > 8.0  # the faults at 6 s are inside the run
    inprocess.run_in_process(tmp_path, node_params, list(scenario.events), end,
                             params.run_metadata(scenario, 'udmp_partial', 'test'))
    run = load_run(tmp_path / 'bag')
    model = load_model()
    hi, lo = np.asarray(model.actuator_max), np.asarray(model.actuator_min)

    cmd, dem = run.command, run.demand
    assert cmd is not None and dem is not None and len(cmd) > 700
    frac = np.where(cmd.effort >= 0.0, cmd.effort / hi, cmd.effort / lo)
    assert np.all(frac <= 1.0 + 1e-12)  # never beyond a limit
    assert np.all(frac[cmd.t < 3.0] < 0.999), 'an actuator at a limit during the start'
    dfrac = np.where(dem.effort >= 0.0, dem.effort / hi, dem.effort / lo)
    assert np.mean(np.any(dfrac >= 0.999, axis=1)) <= 0.01
    failed = [cmd.names.index('thruster_1'), cmd.names.index('thruster_5')]
    assert np.all(cmd.effort[cmd.t >= 6.0 + 0.0105][:, failed] == 0.0)

    err = ee_errors(run)
    assert err is not None and err['reference'].kind == 'exact'
    e = err['e'][err['scored']]
    assert e.size > 700
    assert float(np.sqrt(np.mean(e ** 2))) < 0.03
