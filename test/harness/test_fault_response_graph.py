"""The onboard fault response end to end: a fault nobody announced, re-planned on board.

A short scenario (a 16 s square, thrusters 1 and 5 lost unannounced at 1.5 s, during the
square: too fast for the three horizontal thrusters left) runs as a lockstep graph and in
process. The planner must answer the allocator's new availability with a re-timed
continuation in both, the graph and the twin must agree bit for bit (the lockstep rule:
the allocator holds the first state of the new availability for the plan), and the
continuation must carry the first plan's points up to the splice unchanged.
"""

from __future__ import annotations

import json
from pathlib import Path
import subprocess

import numpy as np
import pytest
import uvms_testing as ut

from uvms_bringup.rundata import load_run
from uvms_msgs_py import names

pytestmark = [pytest.mark.slow]

SCENARIO = """\
scenario:
  description: fault response smoke (test)
  model: uvms.yaml
  methods: [udmp_partial]
  path: {preset: square, size_m: 2.0, period_s: 16.0, harmonics: 30}
  time_scaling: none
  fault_foresight: none
  fault_response: replan
  duration_periods: 0.15
  planner:
    lead: {in_periods: 0.05}
  timing: lockstep
  noise: {enabled: true, seed: 3}
  model_error: {scale: 0.0, seed: 7}
  rates: {control_hz: 100.0, plant_hz: 1000.0}
  fault_detection_delay_s: 0.0
  events:
    - {at: 1.5, inject_fault: thruster_1}
    - {at: 1.5, inject_fault: thruster_5}
"""


def _uvms(args: list[str], out: Path, timeout: float = 500.0) -> subprocess.CompletedProcess:
    env = ut.setup_bash_env(ut.install_base())
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    return subprocess.run(['uvms', 'run', *args, '--out', str(out), '--no-progress'], env=env,
                          capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope='module')
def runs(tmp_path_factory) -> dict[str, Path]:
    out = tmp_path_factory.mktemp('fault_response')
    scenario = out / 'fr_smoke.yaml'
    scenario.write_text(SCENARIO)
    graph = _uvms([str(scenario)], out / 'graph')
    assert graph.returncode == 0, graph.stdout + graph.stderr
    inproc = _uvms([str(scenario), '--in-process'], out / 'inproc')
    assert inproc.returncode == 0, inproc.stdout + inproc.stderr
    return {'graph': out / 'graph' / 'fr_smoke' / 'udmp_partial',
            'inproc': out / 'inproc' / 'fr_smoke' / 'udmp_partial'}


@pytest.mark.timeout(900)
def test_graph_equals_twin_with_a_replan(runs):
    g = load_run(runs['graph'] / 'bag')
    p = load_run(runs['inproc'] / 'bag')
    assert np.array_equal(np.round(g.ground_truth.t * 1e9), np.round(p.ground_truth.t * 1e9))
    err = np.max(np.linalg.norm(g.ground_truth.ee_position - p.ground_truth.ee_position,
                                axis=1))
    assert err == 0.0, f'graph and in-process differ by {err:.3g} m'
    # the commands too, every period
    assert np.array_equal(g.command.effort, p.command.effort)
    # and every recorded message, the continuation's plan and its stamp in the bag included
    from uvms_bringup import bag_compare

    topics = bag_compare.compare_bags(runs['graph'] / 'bag', runs['inproc'] / 'bag')
    assert names.REFERENCE_TRAJECTORY_TOPIC in {t.topic for t in topics}
    assert [t.line() for t in topics if not t.equal] == []


@pytest.mark.timeout(900)
def test_the_planner_retimed_and_said_why(runs):
    decisions = json.loads((runs['inproc'] / 'run.json').read_text())['fault_responses']
    assert len(decisions) == 1
    d = decisions[0]
    assert d['fault_response.action'] == 'retime', d
    assert 0.0 < d['fault_response.rate'] < 1.0
    assert d['fault_response.report_time_s'] == pytest.approx(1.5)
    for run in ('graph', 'inproc'):
        planner = load_run(runs[run] / 'bag').diagnostics.latest('/planner_node')
        assert planner.get('fault_response.action') == 'retime', (run, planner)


@pytest.mark.timeout(900)
def test_continuation_keeps_the_first_plan_up_to_the_splice(runs):
    run = load_run(runs['graph'] / 'bag')
    assert len(run.plans) == 2, 'the first plan and its continuation'
    first, cont = run.plans
    assert first.start_time == cont.start_time
    n = int(np.searchsorted(first.times, 1.6 - first.start_time, side='right'))
    assert n > 10
    np.testing.assert_array_equal(cont.q[:n], first.q[:n])
    np.testing.assert_array_equal(cont.qd[:n], first.qd[:n])
    assert cont.times[-1] > first.times[-1]  # slower: the rest takes longer


@pytest.mark.timeout(900)
def test_availability_is_published_once_with_the_change(runs):
    for run in ('graph', 'inproc'):
        stamps = load_run(runs[run] / 'bag').stamps.get(names.ACTUATORS_AVAILABILITY_TOPIC)
        assert stamps is not None, run
        # the graph's latched initial message (t = 0) and the change at 1.5 s
        assert 1.5 in np.round(stamps, 6).tolist(), (run, stamps)
