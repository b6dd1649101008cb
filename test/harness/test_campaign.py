"""Fault campaigns (``uvms campaign``): the file is validated, cells expand as specified,
the metrics have closed-form answers, and a small campaign runs on a Dask LocalCluster,
resumes without rerunning finished cells, and reports crashed cells without failing."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import uvms_testing as ut
import yaml

from uvms_bringup import campaign
from uvms_bringup.scenario import Event

FAULTS = ut.REPO / 'config' / 'campaigns' / 'faults.yaml'
SMOKE = ut.REPO / 'config' / 'scenarios' / 'smoke.yaml'


def _write(tmp: Path, body: dict, name: str = 'c.yaml') -> Path:
    path = tmp / name
    path.write_text(yaml.safe_dump({'campaign': body}))
    return path


def _smoke_base(tmp: Path) -> Path:
    """The smoke scenario (2 s of the slow square) without its own events."""
    doc = yaml.safe_load(SMOKE.read_text())
    doc['scenario']['events'] = []
    path = tmp / 'base.yaml'
    path.write_text(yaml.safe_dump(doc))
    return path


def test_shipped_campaign_expands_to_the_issue_matrix():
    spec = campaign.load_campaign(FAULTS)
    assert spec.methods == ('udmp_partial', 'cmp')
    assert spec.seeds == (1, 2, 3)
    by_class: dict[str, list[campaign.FaultCase]] = {}
    for case in spec.cases:
        by_class.setdefault(case.fault_class, []).append(case)
    # 8 thrusters x 3 times; 4 bracket pairs; 2 thrusters x 3 efficiencies; 3 delays
    assert len(by_class['single']) == 24
    assert {c.events[0]['inject_fault'] for c in by_class['single']} == {
        f'thruster_{i}' for i in range(1, 9)}
    pairs = {tuple(e['inject_fault'] for e in c.events) for c in by_class['bracket']}
    assert pairs == {(f'thruster_{k}', f'thruster_{k + 4}') for k in range(1, 5)}
    assert sorted(c.events[0]['efficiency']['value'] for c in by_class['partial']) == [
        0.25, 0.25, 0.5, 0.5, 0.75, 0.75]
    assert sorted(c.detection_delay_s for c in by_class['detection_delay']) == [0.0, 0.2, 1.0]
    # beyond redundancy: every 3-set whose loss drops the rank of the working thrusters'
    # vehicle columns below 6, by brute force over all 56 sets (numpy's matrix_rank)
    import itertools

    import numpy as np

    from uvms_bringup import params as params_mod
    from uvms_model import UvmsModel

    model = UvmsModel.from_yaml(params_mod.model_path('uvms.yaml'))
    E = np.asarray(model.actuator_matrix())[:6, :8]
    losing = set()
    for combo in itertools.combinations(range(8), 3):
        e = np.ones(8)
        e[list(combo)] = 0.0
        if np.linalg.matrix_rank(E * e) < 6:
            losing.add(tuple(f'thruster_{i + 1}' for i in combo))
    got = {tuple(e['inject_fault'] for e in c.events) for c in by_class['beyond_redundancy']}
    assert got == losing and len(losing) > 0
    assert all(c.seeds == (1,) for c in by_class['beyond_redundancy'])
    # unforeseen, answered on board (issue 23)
    assert (spec.fault_foresight, spec.fault_response) == ('none', 'replan')
    cells = campaign.expand(spec, run_end_s=30.0, period_s=25.0)
    assert len(cells) == 37 * 2 * 3 + len(losing) * 2 * 1
    assert len({c.cell_id for c in cells}) == len(cells)
    for c in cells:
        s = c.scenario['scenario']
        assert s['fault_foresight'] == 'none' and s['fault_response'] == 'replan'
        assert s['extra_time_s'] == spec.extra_time_s
        assert s['methods'] == [c.method] and s['noise']['seed'] == c.seed
        assert s['time_scaling'] == 'none' and s['path']['period_s'] == 25.0
        # the plan's LP bound is off (no cell number reads it), the base's overrides kept
        assert s['planner']['feasibility']['bound_lp'] is False
        assert s['planner']['lead.in_periods'] == 0.15
        for e in s['events']:  # on the 10 ms control grid, inside the run
            assert 0.0 < e['at'] < 30.0
            assert abs(e['at'] * 100.0 - round(e['at'] * 100.0)) < 1e-9
    delayed = [c for c in cells if c.fault_class == 'detection_delay']
    assert {c.scenario['scenario']['fault_detection_delay_s'] for c in delayed} == {
        0.0, 0.2, 1.0}


@pytest.mark.parametrize('body, field', [
    ({'faults': [{'class': 'single'}]}, 'campaign.scenario'),
    ({'scenario': 'nope_not_here', 'faults': [{'class': 'single'}]}, 'campaign.scenario'),
    ({'scenario': 'SMOKE', 'faults': [{'class': 'melt'}]}, 'campaign.faults[0].class'),
    ({'scenario': 'SMOKE', 'faults': [{'class': 'single', 'actuators': ['thruster_9']}]},
     'campaign.faults[0].actuators[0]'),
    ({'scenario': 'SMOKE', 'faults': [{'class': 'single', 'at': [1.5]}]},
     'campaign.faults[0].at[0]'),
    ({'scenario': 'SMOKE', 'faults': [{'class': 'partial', 'actuators': ['thruster_2'],
                                       'efficiencies': [1.2]}]},
     'campaign.faults[0].efficiencies[0]'),
    ({'scenario': 'SMOKE', 'faults': [{'class': 'single', 'colour': 'red'}]},
     'campaign.faults[0].colour'),
    ({'scenario': 'SMOKE', 'seeds': ['one'], 'faults': [{'class': 'single'}]},
     'campaign.seeds[0]'),
    ({'scenario': 'SMOKE', 'methods': ['rrt'], 'faults': [{'class': 'single'}]},
     'campaign.methods[0]'),
    ({'scenario': 'SMOKE', 'common_period': 'sometimes', 'faults': [{'class': 'single'}]},
     'campaign.common_period'),
    ({'scenario': 'SMOKE', 'plan_lp_bound': 1, 'faults': [{'class': 'single'}]},
     'campaign.plan_lp_bound'),
    ({'scenario': 'SMOKE', 'faults': []}, 'campaign.faults'),
    ({'scenario': 'SMOKE', 'fault_foresight': 'psychic', 'faults': [{'class': 'single'}]},
     'campaign.fault_foresight'),
    ({'scenario': 'SMOKE', 'fault_response': 'panic', 'faults': [{'class': 'single'}]},
     'campaign.fault_response'),
    ({'scenario': 'SMOKE', 'faults': [{'class': 'beyond_redundancy', 'size': 0}]},
     'campaign.faults[0].size'),
    ({'scenario': 'SMOKE', 'recovery_band_m': -1, 'faults': [{'class': 'single'}]},
     'campaign.recovery_band_m'),
])
def test_invalid_campaign_names_the_field(tmp_path: Path, body: dict, field: str):
    if body.get('scenario') == 'SMOKE':
        body = {**body, 'scenario': str(SMOKE)}
    with pytest.raises(campaign.CampaignError) as info:
        campaign.load_campaign(_write(tmp_path, body))
    assert str(info.value).startswith(field), str(info.value)
    assert len(str(info.value)) < 400


def test_unreadable_campaign_files(tmp_path: Path):
    (tmp_path / 'bin.yaml').write_bytes(b'\x00\xff\xfe' * 50)
    (tmp_path / 'bad.yaml').write_text('campaign: [1, 2\n')
    for name, words in (('missing.yaml', 'cannot read'), ('bin.yaml', 'not a text'),
                        ('bad.yaml', 'not valid YAML')):
        with pytest.raises(campaign.CampaignError, match=words) as info:
            campaign.load_campaign(tmp_path / name)
        assert '\n' not in str(info.value)


def _recovery(t, e, t_fault, band, hold=1.0, later=()):
    """The campaign's recovery: the report's code (report.fault_recoveries)."""
    from uvms_bringup import report

    faults = [{'time_s': t_fault}] + [{'time_s': x} for x in later]
    report.fault_recoveries({'t': t, 'e': e}, faults, band, hold)
    return faults[0]['recovery_time_s']


def test_recovery_closed_forms_with_non_monotone_errors():
    t = np.round(np.arange(0.0, 30.0, 0.01), 10)
    base = np.full_like(t, 0.01)
    # the issue's case: a 2 s fault bump (5 s to 7 s), later a 0.3 s corner at 20 s. The
    # error is back in the band from 7.00 s for 13 s: recovered after 2.0 s. (The last
    # exit from the band, the campaign's old definition, said 15.3 s.)
    bump = np.where((t >= 5.0) & (t < 7.0), 0.2, 0.0)
    corner = np.where((t >= 20.0) & (t < 20.3), 0.1, 0.0)
    e = base + bump + corner
    assert _recovery(t, e, 5.0, 0.05) == pytest.approx(2.0, abs=1e-9)
    # a non-monotone bump: into the band for 0.5 s at 6 s (not held 1 s), out again until
    # 7.5 s: recovery is 2.5 s, the first entry that holds, not the first entry
    dip = e.copy()
    dip[(t >= 6.0) & (t < 6.5)] = 0.02
    dip[(t >= 7.0) & (t < 7.5)] = 0.12
    assert _recovery(t, dip, 5.0, 0.05) == pytest.approx(2.5, abs=1e-9)
    # the same dip held for exactly 1.2 s: recovered at its start (1.0 s)
    held = e.copy()
    held[(t >= 6.0) & (t < 7.2)] = 0.02
    held[(t >= 7.2) & (t < 7.5)] = 0.12
    assert _recovery(t, held, 5.0, 0.05) == pytest.approx(1.0, abs=1e-9)
    # an oscillation around the band edge that never holds 1 s inside: not recovered
    osc = np.where(t >= 5.0, 0.05 + 0.02 * np.sign(np.sin(2 * np.pi * 1.5 * (t - 5.0))
                                                   + 1e-12), 0.01)
    assert _recovery(t, osc, 5.0, 0.05) is None
    # never out of the band after the fault: 0; out until the end: None
    assert _recovery(t, base, 5.0, 0.05) == 0.0
    assert _recovery(t, np.where(t < 5.0, 0.0, 0.3), 5.0, 0.05) is None
    # back in the band only 0.5 s before the end: not held for 1 s, not recovered
    assert _recovery(t, np.where(t < 29.5, 0.3, 0.0), 5.0, 0.05) is None
    # a second fault at 6.5 s ends the first one's span: it is judged up to there only
    assert _recovery(t, e, 5.0, 0.05, later=(6.5,)) is None


def test_cell_metrics_take_the_reports_recovery(tmp_path: Path, monkeypatch):
    """A campaign cell's numbers of a synthetic bag are the report's, recovery included.

    The bag (test/bringup/closedform.py) holds an end-effector error of 2 mm, a 10 cm
    bump for 1 s after a fault at 2 s, then a 6 cm "corner" for 0.3 s at 5 s: the
    report's recovery into 3 cm is 1.0 s (the first entry held 1 s); the last exit from
    the band, the campaign's old definition, was 3.3 s."""
    monkeypatch.syspath_prepend(str(ut.REPO / 'test' / 'bringup'))
    import closedform as cf

    from uvms_bringup import report
    from uvms_bringup.rundata import load_run

    run = cf.at_rest()
    t = run.t
    pt = np.linspace(0.0, cf.DURATION_S, 101)
    run.exact = run.task = (pt, np.stack([0.1 * pt, 0 * pt, 0 * pt], axis=1))
    y = (0.002 + np.where((t >= 2.0) & (t < 3.0), 0.1, 0.0)
         + np.where((t >= 5.0) & (t < 5.3), 0.06, 0.0))
    run.ee = np.stack([0.1 * t, y, 0 * t], axis=1)
    run.events = [{'at': 2.0, 'inject_fault': 'thruster_1'}]
    cf.write_run(tmp_path / 'bag', run)
    for band, expected in ((0.03, 1.0), (0.07, 1.0), (0.2, 0.0)):
        cell = campaign.cell_metrics(tmp_path / 'bag', band, [], None, 0.02)
        whole = report.compute_metrics(load_run(tmp_path / 'bag'), recovery_band_m=band)
        first = min(whole['faults'], key=lambda f: f['time_s'])
        assert cell['first_fault_s'] == first['time_s'] == 2.0
        assert cell['recovery_time_s'] == first['recovery_time_s'], band
        assert cell['recovery_time_s'] == pytest.approx(expected, abs=1e-9), band
        for key in ('ee_rms_error_m', 'ee_after_fault_rms_error_m', 'lost_messages'):
            assert cell[key] == whole[key], key


def test_cell_tilt_after_the_fault_is_the_reports(tmp_path: Path, monkeypatch):
    """A cell's max |roll| and |pitch| after the first fault (deg), the report's number.

    The synthetic bag's vehicle rolls to -0.3 rad before the fault at 2 s (not counted),
    then to 0.2 rad (a sine bump) and pitches to -0.05 rad after it: the closed forms
    are 0.2 rad and 0.05 rad, in degrees. The summary's tilt is the larger of the two
    per cell, its median and max over cells, and the cells above 10 deg."""
    monkeypatch.syspath_prepend(str(ut.REPO / 'test' / 'bringup'))
    import closedform as cf

    from uvms_bringup import report
    from uvms_bringup.rundata import load_run

    run = cf.at_rest()
    t = run.t
    pt = np.linspace(0.0, cf.DURATION_S, 101)
    run.exact = run.task = (pt, np.zeros((pt.size, 3)))
    run.eta[:, 3] = np.where(t < 1.5, -0.3 * np.sin(np.pi * t / 1.5), 0.0)
    bump = (t >= 3.0) & (t <= 4.0)
    run.eta[bump, 3] = 0.2 * np.sin(np.pi * (t[bump] - 3.0))
    run.eta[t >= 2.0, 4] = -0.05
    run.events = [{'at': 2.0, 'inject_fault': 'thruster_1'}]
    cf.write_run(tmp_path / 'bag', run)
    cell = campaign.cell_metrics(tmp_path / 'bag', 0.05, [], None, 0.02)
    whole = report.compute_metrics(load_run(tmp_path / 'bag'))
    roll_peak = 0.2 * np.sin(np.pi * (t[bump] - 3.0)).max()
    assert cell['roll_after_fault_max_abs_deg'] == pytest.approx(np.degrees(roll_peak),
                                                                 rel=1e-6)
    assert cell['pitch_after_fault_max_abs_deg'] == pytest.approx(np.degrees(0.05), rel=1e-6)
    assert whole['roll_after_fault_max_abs_rad'] == pytest.approx(roll_peak, rel=1e-6)
    assert whole['pitch_after_fault_max_abs_rad'] == pytest.approx(0.05, rel=1e-6)
    # the summary: tilt = max(roll, pitch) per cell; median, max, cells above 10 deg
    cells = [{'fault_class': 'beyond_redundancy', 'method': 'cmp', 'status': 'ok',
              'roll_after_fault_max_abs_deg': r, 'pitch_after_fault_max_abs_deg': p}
             for r, p in ((1.0, 3.0), (12.0, 2.0), (0.5, 0.25), (None, None))]
    row = campaign.aggregate(cells)[0]
    assert row['tilt_after_fault_median_deg'] == pytest.approx(3.0)
    assert row['tilt_after_fault_max_deg'] == pytest.approx(12.0)
    assert row['tilt_above_limit'] == 1


def test_cells_are_keyed_by_spec_base_scenario_and_code(tmp_path: Path, monkeypatch):
    """A resumed campaign reuses a finished cell only under the same key: a changed base
    scenario, campaign setting or installed code reruns it (the cell id stays)."""
    base = _smoke_base(tmp_path)
    body = {'scenario': str(base), 'methods': ['udmp_partial'], 'seeds': [3],
            'common_period': False, 'recovery_band_m': 0.05,
            'faults': [{'class': 'single', 'actuators': ['thruster_1'], 'at': [0.25]}]}
    path = _write(tmp_path, body)
    cells = campaign.expand(campaign.load_campaign(path), 2.0, None)
    again = campaign.expand(campaign.load_campaign(path), 2.0, None)
    assert [c.key for c in cells] == [c.key for c in again]
    assert all(len(c.key) == 16 for c in cells)
    out = tmp_path / 'out'
    folder = campaign.cell_dir(out, cells[0])
    folder.mkdir(parents=True)
    result = folder / campaign.RESULT_FILE
    result.write_text(json.dumps({'status': 'ok', 'cell_key': cells[0].key}))
    assert campaign.finished(out, cells[0]) is not None
    # the base scenario changed (the plant's rate): same cell id, another key, rerun
    doc = yaml.safe_load(base.read_text())
    doc['scenario']['rates']['plant_hz'] = 500.0
    base.write_text(yaml.safe_dump(doc))
    changed = campaign.expand(campaign.load_campaign(path), 2.0, None)[0]
    assert changed.cell_id == cells[0].cell_id and changed.key != cells[0].key
    assert campaign.finished(out, changed) is None
    # a campaign setting that enters the numbers
    band = campaign.expand(campaign.load_campaign(
        _write(tmp_path, {**body, 'recovery_band_m': 0.03}, 'band.yaml')), 2.0, None)[0]
    assert band.key not in (cells[0].key, changed.key)
    # the installed code
    monkeypatch.setattr(campaign, '_code_digest', lambda *a, **k: 'other code')
    code = campaign.expand(campaign.load_campaign(path), 2.0, None)[0]
    assert code.key not in (cells[0].key, changed.key)
    # an old result without a key is not reused either
    result.write_text(json.dumps({'status': 'ok'}))
    assert campaign.finished(out, cells[0]) is None


def test_failed_actuator_commands_are_checked_from_the_report_on():
    t = np.arange(0.0, 3.0, 0.01)
    effort = np.ones((t.size, 2))
    effort[t >= 1.01 - 1e-9, 0] = 0.0  # zero from the first step after the report at 1.0
    cmd = SimpleNamespace(t=t, names=['thruster_1', 'thruster_2'], effort=effort)
    events = [Event(1.0, 'inject_fault', 'thruster_1')]
    rep = campaign.reported_failures(events, 0.0)
    assert rep == {'thruster_1': 1.0}
    assert campaign.failed_commands(cmd, rep, 0.01) == 0.0
    effort[200, 0] = -17.7  # one stale command after the report is found
    assert campaign.failed_commands(cmd, rep, 0.01) == pytest.approx(17.7)
    assert campaign.reported_failures(events, None) == {}  # never reported
    assert campaign.reported_failures(events, 0.2) == {'thruster_1': pytest.approx(1.2)}


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_campaign_on_a_local_dask_cluster_resumes_and_reports_crashes(tmp_path: Path):
    base = _smoke_base(tmp_path)
    body = {'scenario': str(base), 'methods': ['udmp_partial'], 'seeds': [3],
            'common_period': True, 'recovery_band_m': 0.05,
            'faults': [{'class': 'single', 'actuators': ['thruster_1'], 'at': [0.5]},
                       {'class': 'partial', 'actuators': ['thruster_2'],
                        'efficiencies': [0.5], 'at': [0.5]}]}
    spec = campaign.load_campaign(_write(tmp_path, body))
    out = tmp_path / 'out'
    seen: list[tuple[int, int]] = []
    res = campaign.run_campaign(spec, out, jobs=2,
                                progress=lambda d, n, r: seen.append((d, n)))
    assert res.ran == 2 and res.skipped == 0, res.results
    assert seen[-1] == (2, 2)
    for r in res.results:
        assert r['status'] == 'ok', r
        assert r['bag_readable'] and r['limit_violations'] == 0
        assert r['ee_rms_error_m'] is not None and np.isfinite(r['ee_rms_error_m'])
    single = next(r for r in res.results if r['fault_class'] == 'single')
    assert single['failed_actuator_max_abs_command'] == 0.0
    # A cell decodes only the streams its numbers need (campaign.CELL_TOPICS): they are
    # the numbers `uvms report` computes from the whole bag.
    from uvms_bringup import report
    from uvms_bringup.rundata import load_run

    whole = report.compute_metrics(load_run(single['bag']))
    for key in ('ee_rms_error_m', 'ee_max_error_m', 'ee_after_fault_rms_error_m',
                'ee_after_fault_max_error_m', 'ee_rms_path_distance_m', 'lost_messages',
                'limit_violations', 'bag_complete'):
        assert single[key] == whole[key], key
    # and the recovery is the report's, on every cell (the campaign's band)
    for r in res.results:
        rep = report.compute_metrics(load_run(r['bag']), recovery_band_m=0.05)
        first = min(rep['faults'], key=lambda f: f['time_s'])
        assert r['recovery_time_s'] == first['recovery_time_s'], r['case']
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['cells_done'] == 2 and len(summary['by_class']) == 2
    assert (out / 'summary.csv').read_text().count('\n') == 3
    assert (out / 'summary.png').is_file() and 'summary.png' in (out / 'summary.md').read_text()

    # each worker ran its cells in one cell process, which ends with the cluster
    pids = {r['cell_pid'] for r in res.results}
    assert None not in pids and len(pids) <= 2
    _assert_gone(pids)
    # the plans, on disk: the period search of the base and the cells' plan; the faults
    # are unforeseen (fault_foresight: none), so both cases plan the same (one plan)
    assert len(list((out / campaign.PLANS_DIR).glob('*/*.pickle'))) >= 2

    again = campaign.run_campaign(spec, out, jobs=1)
    assert again.ran == 0 and again.skipped == 2  # finished cells are not rerun

    # A cell that dies (here: its time limit) is reported, and the campaign completes;
    # run through a running scheduler's address (`--scheduler`), a LocalCluster on the
    # loopback interface started here.
    from distributed import LocalCluster

    crash_body = {**body, 'cell_timeout_s': 0.2}
    crash_spec = campaign.load_campaign(_write(tmp_path, crash_body, 'crash.yaml'))
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host='127.0.0.1',
                      dashboard_address=None, silence_logs=40) as cluster:
        assert cluster.scheduler_address.startswith('tcp://127.0.0.1:')
        crashed = campaign.run_campaign(crash_spec, tmp_path / 'crash',
                                        scheduler=cluster.scheduler_address)
    assert crashed.ran == 2 and len(crashed.crashed) == 2
    assert all('timed out' in r['reason'] for r in crashed.crashed)
    rows = json.loads((tmp_path / 'crash' / 'summary.json').read_text())['by_class']
    assert sum(r['crashed'] for r in rows) == 2


def _assert_gone(pids: set, wait_s: float = 20.0) -> None:
    import time

    import psutil

    deadline = time.monotonic() + wait_s
    while any(psutil.pid_exists(p) and psutil.Process(p).status() != psutil.STATUS_ZOMBIE
              for p in pids):
        assert time.monotonic() < deadline, f'cell processes left behind: {pids}'
        time.sleep(0.2)


def _smoke_payload(tmp: Path, spec: campaign.CampaignSpec, out: Path, index: int = 0
                   ) -> dict:
    period, end = campaign.common_plan(spec)
    cells = campaign.expand(spec, end, period)
    return campaign._payload(spec, out, cells[index])


def _metrics(result: dict) -> dict:
    """What a cell measured: its result without timing, folder and process."""
    return {k: v for k, v in result.items()
            if k not in ('wall_time_s', 'cell_wall_s', 'cell_pid', 'bag', 'cell_id',
                         'fault_class', 'case', 'method', 'seed')}


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_cell_process_runs_cells_in_turn_as_fresh_processes_do(tmp_path: Path):
    """One long-lived cell process gives each cell the result a fresh process gives it,
    whatever ran before; a cell whose process is killed is reported, and the next cell
    gets a new process."""
    import os
    import signal
    import subprocess
    import sys
    import threading
    import time

    base = _smoke_base(tmp_path)
    body = {'scenario': str(base), 'methods': ['udmp_partial'], 'seeds': [3, 4],
            'faults': [{'class': 'single', 'actuators': ['thruster_1'], 'at': [0.5]}]}
    spec = campaign.load_campaign(_write(tmp_path, body))
    a = _smoke_payload(tmp_path, spec, tmp_path / 'fresh', 0)
    Path(a['run_dir']).mkdir(parents=True)
    desc = Path(a['run_dir']) / 'cell.json'
    desc.write_text(json.dumps(a))
    subprocess.run([sys.executable, '-m', 'uvms_bringup.campaign', 'cell', str(desc)],
                   check=True, capture_output=True, timeout=300)
    fresh = json.loads((Path(a['run_dir']) / campaign.RESULT_FILE).read_text())
    assert fresh['status'] == 'ok', fresh
    assert fresh['ee_rms_error_m'] > 0.0 and fresh['bag_readable']

    proc = campaign.CellProcess()
    try:
        first = campaign.execute_cell(_smoke_payload(tmp_path, spec, tmp_path / 'warm', 1),
                                      proc)
        again = campaign.execute_cell(_smoke_payload(tmp_path, spec, tmp_path / 'warm', 0),
                                      proc)
        assert first['status'] == 'ok' and again['status'] == 'ok', (first, again)
        assert first['cell_pid'] == again['cell_pid']  # the same process ran both
        assert first['seed'] == 4 and again['seed'] == 3
        assert _metrics(again) == _metrics(fresh)

        # Killed mid-cell (as a crash in compiled code would end it): reported, not fatal.
        victim = _smoke_payload(tmp_path, spec, tmp_path / 'killed', 1)
        holder: dict = {}
        runner = threading.Thread(
            target=lambda: holder.update(campaign.execute_cell(victim, proc)))
        runner.start()
        log = Path(victim['run_dir']) / 'cell.log'
        deadline = time.monotonic() + 60.0
        while not (log.is_file() and 'cell process' in log.read_text()):  # it runs
            assert time.monotonic() < deadline
            time.sleep(0.05)
        assert proc.pid == first['cell_pid']
        os.kill(proc.pid, signal.SIGKILL)
        runner.join(120.0)
        assert holder['status'] == 'crashed', holder
        assert 'killed by signal 9' in holder['reason'], holder['reason']
        after = campaign.execute_cell(_smoke_payload(tmp_path, spec, tmp_path / 'after', 0),
                                      proc)
        assert after['status'] == 'ok' and after['cell_pid'] != first['cell_pid']
        assert _metrics(after) == _metrics(fresh)
    finally:
        proc.close()


def _die_on_seed_4(payload: dict) -> dict:
    """A cell function that kills the Dask worker running it (seed 4), else runs the cell."""
    import os
    import signal

    if payload['seed'] == 4:
        os.kill(os.getpid(), signal.SIGKILL)
    return campaign.execute_cell(payload)


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_a_worker_that_dies_fails_its_cell_and_the_campaign_goes_on(tmp_path: Path):
    import sys

    import cloudpickle

    base = _smoke_base(tmp_path)
    body = {'scenario': str(base), 'methods': ['udmp_partial'], 'seeds': [4, 3],
            'faults': [{'class': 'single', 'actuators': ['thruster_1'], 'at': [0.5]}]}
    spec = campaign.load_campaign(_write(tmp_path, body))
    module = sys.modules[__name__]
    cloudpickle.register_pickle_by_value(module)  # the workers cannot import the tests
    try:
        res = campaign.run_campaign(spec, tmp_path / 'out', jobs=1, execute=_die_on_seed_4)
    finally:
        cloudpickle.unregister_pickle_by_value(module)
    assert res.ran == 2
    by_seed = {r['seed']: r for r in res.results}
    assert by_seed[4]['status'] == 'crashed', by_seed[4]
    assert 'KilledWorker' in by_seed[4]['reason'], by_seed[4]['reason']
    assert by_seed[3]['status'] == 'ok', by_seed[3]  # on the worker started after it
    stored = json.loads((campaign.cell_dir(tmp_path / 'out', campaign.expand(
        spec, 1.0, None)[0]) / campaign.RESULT_FILE).read_text())
    assert stored['status'] == 'crashed' and stored['seed'] == 4


@pytest.mark.slow
@pytest.mark.timeout(180)
def test_ctrl_c_stops_a_campaign_with_one_line(tmp_path: Path):
    """SIGINT during the base scenario's period search: exit 130, one line, no traceback."""
    import os
    import signal
    import subprocess
    import time

    out = tmp_path / 'out'
    env = {**os.environ, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    # SIGINT as a terminal delivers it: a test run started in the background inherits
    # SIGINT ignored, and Python then (rightly) installs no KeyboardInterrupt handler.
    proc = subprocess.Popen(['uvms', 'campaign', str(FAULTS), '--out',
                             str(out), '--no-progress'], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        ut.wait_for(lambda: out.is_dir() or proc.poll() is not None, timeout_s=120,
                    what='the campaign folder (the period search begins)')
        time.sleep(1.0)
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, (stdout, stderr)
    assert 'Traceback' not in stderr, stderr
    assert stderr.strip().splitlines()[-1] == (
        'uvms campaign: interrupted; the finished cells are kept: run it again to resume')
