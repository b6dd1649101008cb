"""Each report metric recomputed from a synthetic bag whose answer is known in closed form.

Bags from :mod:`closedform`; expected values from the construction (and, for the
actuator disk, from solving its momentum balance with scipy), never from the code under
test. Definitions: docs/report.md.
"""

from __future__ import annotations

from pathlib import Path

import closedform as cf
import numpy as np
import pytest
from scipy.optimize import brentq

from uvms_bringup import analysis, report
from uvms_bringup.rundata import load_run
from uvms_msgs_py import names

RHO = 1025.0  # config/uvms.yaml water_density
DIAMETER = 0.2  # config/uvms.yaml propeller_diameter (every thruster)
AREA = np.pi * DIAMETER ** 2 / 4
DT = 1.0 / cf.RATE_HZ


@pytest.fixture(scope='module')
def model():
    m = report.load_model()
    assert m.config.environment.water_density == RHO
    assert all(th.propeller_diameter == DIAMETER for th in m.config.thrusters)
    return m


def metrics_of(path: Path, run: cf.RunArrays, model, **kw):
    cf.write_run(path, run)
    return report.compute_metrics(load_run(path), model, **kw)


def disk_power_by_momentum_balance(thrust: float, advance: float) -> float:
    """Oracle: solve T = 2 rho A (V + v_i) v_i for the induced velocity, P = T (V + v_i)."""
    T = abs(thrust)
    v_i = brentq(lambda v: 2 * RHO * AREA * (advance + v) * v - T,
                 max(0.0, -advance) + 1e-12, 100.0)
    return T * (advance + v_i)


# --- power and energy ------------------------------------------------------------------------
def test_thruster_at_constant_thrust_and_zero_speed(tmp_path, model):
    run = cf.at_rest()
    run.applied[:, 0] = 200.0  # thruster_1 holds 200 N, the vehicle does not move
    m = metrics_of(tmp_path / 'bollard', run, model)
    # Bollard actuator disk: P = T^{3/2} / sqrt(2 rho A), constant over 10 s.
    p = 200.0 ** 1.5 / np.sqrt(2 * RHO * AREA)
    assert m['thruster_propulsive_peak_power_W'] == pytest.approx(p, rel=1e-12)
    assert m['thruster_propulsive_energy_J'] == pytest.approx(p * cf.DURATION_S, rel=1e-12)
    assert m['actuator_energy_J'] == pytest.approx(p * cf.DURATION_S, rel=1e-12)
    # No motion: the paper's mechanical work is zero whichever way it is counted.
    for key in ('mech_work_signed_J', 'mech_work_positive_J', 'mech_work_absolute_J',
                'joint_positive_energy_J'):
        assert m[key] == 0.0
    assert m['effort_index_s'] == pytest.approx((200.0 / 400.0) ** 2 * cf.DURATION_S)


@pytest.mark.parametrize('thrust', [200.0, -200.0])
def test_thrusters_and_joints_in_motion(tmp_path, model, thrust):
    u = 0.5  # m/s surge, no rotation
    run = cf.at_rest()
    run.nu[:, 0] = u
    run.eta[:, 0] = u * run.t
    run.applied[:, 0] = thrust  # thruster_1, axis (1, -1, 0)/sqrt 2: axial speed u/sqrt 2
    run.applied[:, 8] = 20.0  # joint_1 driving: +2 W
    run.applied[:, 9] = 10.0  # joint_2 braking: -2 W
    run.jrates[:, 0] = 0.1
    run.jrates[:, 1] = -0.2
    m = metrics_of(tmp_path / f'moving{thrust:+.0f}', run, model)
    axial = u / np.sqrt(2.0)
    advance = np.sign(thrust) * axial  # along the thrust's own direction
    p_disk = disk_power_by_momentum_balance(thrust, advance)
    D = cf.DURATION_S
    assert m['thruster_propulsive_energy_J'] == pytest.approx(p_disk * D, rel=1e-9)
    assert m['joint_positive_energy_J'] == pytest.approx(2.0 * D, rel=1e-12)
    assert m['actuator_energy_J'] == pytest.approx((p_disk + 2.0) * D, rel=1e-9)
    f_v = thrust * axial  # thruster: +70.7 W driving, -70.7 W when reversed
    assert m['mech_work_signed_J'] == pytest.approx((f_v + 2.0 - 2.0) * D, rel=1e-9)
    assert m['mech_work_positive_J'] == pytest.approx((max(f_v, 0.0) + 2.0) * D, rel=1e-9)
    assert m['mech_work_absolute_J'] == pytest.approx((abs(f_v) + 4.0) * D, rel=1e-9)
    assert m['effort_index_s'] == pytest.approx(
        ((thrust / 400.0) ** 2 + (20.0 / 200.0) ** 2 + (10.0 / 100.0) ** 2) * D, rel=1e-12)
    # The ideal propulsive power is never below the useful work T V.
    assert p_disk >= abs(thrust) * advance


# --- one reference ---------------------------------------------------------------------------
def straight_run(with_exact: bool = True) -> cf.RunArrays:
    """Exact path x = 0.1 t; planner's target 2 cm above it; EE 5 cm East and 0.5 s late."""
    run = cf.at_rest()
    pt = np.linspace(0.0, cf.DURATION_S, 101)
    exact = np.stack([0.1 * pt, 0 * pt, 0 * pt], axis=1)
    run.exact = (pt, exact) if with_exact else None
    run.task = (pt, exact + [0.0, 0.0, 0.02])
    run.ee = np.stack([0.1 * (run.t - 0.5), 0.05 + 0 * run.t, 0 * run.t], axis=1)
    return run


def test_straight_path_error_against_the_exact_path(tmp_path, model):
    m = metrics_of(tmp_path / 'straight', straight_run(), model)
    t = cf.times()
    assert m['reference'] == 'exact'
    # Time-indexed: 5 cm East and 0.1 * 0.5 = 5 cm behind, at every sample.
    assert m['ee_scored_samples'] == t.size
    assert m['ee_rms_error_m'] == pytest.approx(np.hypot(0.05, 0.05), rel=1e-9)
    assert m['ee_max_error_m'] == pytest.approx(np.hypot(0.05, 0.05), rel=1e-9)
    # Geometric: 5 cm from the line, except before its start (t < 0.5 s: to its end point).
    d = np.where(t >= 0.5, 0.05, np.hypot(0.1 * (t - 0.5), 0.05))
    assert m['ee_rms_path_distance_m'] == pytest.approx(np.sqrt(np.mean(d ** 2)), rel=1e-9)
    assert m['ee_max_path_distance_m'] == pytest.approx(d.max(), rel=1e-9)
    # The planner's own target, separately: 2 cm off the exact path.
    assert m['planner_path_deviation_rms_m'] == pytest.approx(0.02, rel=1e-9)
    assert m['planner_path_deviation_max_m'] == pytest.approx(0.02, rel=1e-9)
    assert m['planner_path_distance_max_m'] == pytest.approx(0.02, rel=1e-9)


def test_old_bag_falls_back_to_the_planner_path_and_says_so(tmp_path, model):
    m = metrics_of(tmp_path / 'old', straight_run(with_exact=False), model)
    assert m['reference'] == 'planner'
    assert 'no /uvms/reference/exact_task_path' in m['reference_note']
    assert m['ee_rms_error_m'] == pytest.approx(np.sqrt(0.05 ** 2 * 2 + 0.02 ** 2), rel=1e-9)
    assert m['planner_path_deviation_rms_m'] is None
    rows = dict(report.table_rows([m]))
    assert rows['reference'] == ["planner's own path (no exact path)"]


# --- recovery --------------------------------------------------------------------------------
T_FAULT = 4.0


def fault_run(fault: bool, method: str = 'udmp_partial') -> cf.RunArrays:
    """EE on the exact path x = 0.1 t, 2 mm East, plus 10 cm e^{-(t - 4)/0.5} after a fault."""
    run = cf.at_rest()
    run.method = method
    pt = np.linspace(0.0, cf.DURATION_S, 101)
    run.exact = (pt, np.stack([0.1 * pt, 0 * pt, 0 * pt], axis=1))
    run.task = run.exact
    y = 0.002 + 0 * run.t
    if fault:
        y = y + np.where(run.t >= T_FAULT, 0.1 * np.exp(-(run.t - T_FAULT) / 0.5), 0.0)
        run.events = [{'at': T_FAULT, 'inject_fault': 'thruster_1'}]
        run.scenario = 'closed_form_fault'
    run.ee = np.stack([0.1 * run.t, y, 0 * run.t], axis=1)
    return run


def first_sample_after(x: float) -> float:
    """Recovery on the sample grid: the first sample at or after T_FAULT + x."""
    return np.ceil(x / DT - 1e-9) * DT


def test_recovery_against_a_fixed_band_and_the_fault_free_run(tmp_path, model):
    paths = {'fault': fault_run(True), 'free': fault_run(False),
             'other': fault_run(True, method='cmp')}
    runs, results = [], []
    for name, arrays in paths.items():
        cf.write_run(tmp_path / name, arrays)
        runs.append(load_run(tmp_path / name))
        results.append(report.compute_metrics(runs[-1], model, recovery_band_m=0.03))
    report.compare_fault_free(runs, results, band_m=0.01)
    (f,) = results[0]['faults']
    # e = 2 mm + 10 cm e^{-x/0.5} <= 3 cm from x = 0.5 ln(0.1 / 0.028).
    assert f['recovery_time_s'] == pytest.approx(
        first_sample_after(0.5 * np.log(0.1 / 0.028)), abs=1e-9)
    assert f['peak_error_after_fault_m'] == pytest.approx(0.102, rel=1e-9)
    # Against the fault-free twin: excess 10 cm e^{-x/0.5} <= 1 cm from x = 0.5 ln 10.
    assert f['fault_free_run'] == results[1]['label']
    assert f['recovery_vs_fault_free_s'] == pytest.approx(
        first_sample_after(0.5 * np.log(10.0)), abs=1e-9)
    # The cmp run has no fault-free twin of its own method: said so.
    assert results[2]['faults'][0]['fault_free_run'] is None
    assert 'no fault-free run' in results[2]['fault_free_note']
    rows = dict(report.table_rows(results))
    assert rows['fault 1: recovery vs fault-free run (s)'][2] == 'no fault-free run'


def test_fixed_band_never_left_and_never_settled(tmp_path, model):
    arrays = fault_run(True)
    m = metrics_of(tmp_path / 'wide', arrays, model, recovery_band_m=0.2)
    assert m['faults'][0]['recovery_time_s'] == 0.0  # 10.2 cm peak inside a 20 cm band
    arrays.ee[:, 1] += np.where(arrays.t >= T_FAULT, 0.05, 0.0)  # a lasting 5 cm offset
    m = metrics_of(tmp_path / 'offset', arrays, model, recovery_band_m=0.03)
    assert m['faults'][0]['recovery_time_s'] is None  # never back within 3 cm


# --- saturation ------------------------------------------------------------------------------
def test_saturation_depth_and_share_at_limit(tmp_path, model):
    run = cf.at_rest()
    n = run.t.size
    k = np.arange(n)
    run.applied[:, 1] = 380.0  # thruster_2: 5 % below its 400 N limit (outside a 2 % band)
    run.demand = run.applied.copy()
    sat = (k >= 100) & (k < 350)  # 250 samples demanded 600 N, clipped to 400 N
    run.demand[sat, 1] = 600.0
    run.applied[sat, 1] = 400.0
    near = (k >= 400) & (k < 500)  # 100 samples at 395 N: within 2 % of the limit
    run.demand[near, 1] = run.applied[near, 1] = 395.0
    run.demand[7, 2] = -800.0  # thruster_3 once asked for twice its -400 N
    run.applied[7, 2] = -400.0
    m = metrics_of(tmp_path / 'sat', run, model, at_limit_band=0.02)
    a = m['actuators']
    assert a['thruster_2']['peak_demand_ratio'] == pytest.approx(1.5)
    assert a['thruster_2']['share_demand_beyond_limit'] == pytest.approx(250 / n)
    assert a['thruster_2']['share_applied_at_limit'] == pytest.approx(350 / n)
    assert a['thruster_3']['peak_demand_ratio'] == pytest.approx(2.0)
    assert a['thruster_3']['share_applied_at_limit'] == pytest.approx(1 / n)
    assert a['thruster_1']['share_applied_at_limit'] == 0.0
    assert a['thruster_1']['peak_demand_ratio'] == 0.0
    assert m['actuators_at_limit'] == ['thruster_2', 'thruster_3']
    assert 'demand before clipping' in m['saturation_source']
    rows = dict(report.table_rows([m]))
    assert rows['thruster_2: peak demand/limit / time at limit'] == [
        f'1.5 / {100 * 350 / n:.1f} %']
    # Without the demand stream: shares from the applied efforts, peak unknown, said so.
    run.demand = None
    m = metrics_of(tmp_path / 'nodemand', run, model)
    assert m['actuators']['thruster_2']['peak_demand_ratio'] is None
    assert m['actuators']['thruster_2']['share_applied_at_limit'] == pytest.approx(350 / n)
    assert 'no /uvms/actuators/demand' in m['saturation_source']


# --- loss accounting -------------------------------------------------------------------------
def test_loss_accounting_covers_the_allocators_streams(tmp_path, model):
    run = cf.at_rest()
    run.demand = run.applied.copy()
    n = run.t.size
    run.diagnostics = {
        '/sim_node': {f'published.{names.GROUND_TRUTH_ODOMETRY_TOPIC}': n,
                      f'published.{names.ACTUATORS_APPLIED_TOPIC}': n},
        '/allocator_node': {f'published.{names.ACTUATORS_COMMAND_TOPIC}': n + 3,
                            f'published.{cf.DEMAND_TOPIC}': n + 1},
    }
    m = metrics_of(tmp_path / 'loss', run, model)
    msgs = m['messages']
    assert msgs[names.ACTUATORS_COMMAND_TOPIC] == {
        'recorded': n, 'published': n + 3, 'grid_gaps': 0, 'repeats': 0}
    assert msgs[cf.DEMAND_TOPIC]['published'] == n + 1
    assert m['lost_messages'] == 3 + 1
    # Streams nobody reported a count for are named (their loss check is the grid only).
    assert names.GROUND_TRUTH_JOINTS_TOPIC in m['streams_without_published_count']
    assert names.ACTUATORS_COMMAND_TOPIC not in m['streams_without_published_count']
    assert cf.DEMAND_TOPIC not in m['streams_without_published_count']


# --- attitude and planner feasibility --------------------------------------------------------
def test_roll_pitch_of_the_plan_and_their_tracking_error(tmp_path, model):
    run = cf.at_rest()
    t = run.t
    sp = np.zeros((t.size, 9))
    sp[:, 3] = 0.1 * np.sin(t)
    sp[:, 4] = 0.05 * np.cos(t)
    run.setpoint_q = sp
    run.eta[:, 3] = sp[:, 3] + 0.01
    run.eta[:, 4] = sp[:, 4] - 0.02
    pt = np.linspace(0.0, cf.DURATION_S, 201)
    pq = np.zeros((pt.size, 9))
    pq[:, 3] = 0.1 * np.sin(pt)
    pq[:, 4] = 0.05 * np.cos(pt)
    run.plan = (pt, pq)
    m = metrics_of(tmp_path / 'att', run, model)
    assert m['attitude_reference'] == 'setpoint'
    assert m['roll_error_rms_rad'] == pytest.approx(0.01, rel=1e-6)
    assert m['roll_error_max_rad'] == pytest.approx(0.01, rel=1e-6)
    assert m['pitch_error_rms_rad'] == pytest.approx(0.02, rel=1e-6)
    assert m['plan_roll_peak_rad'] == pytest.approx(np.abs(0.1 * np.sin(pt)).max())
    assert m['plan_pitch_peak_rad'] == pytest.approx(0.05)


def test_infeasible_phases_and_actuators_from_the_planner_summary(tmp_path, model):
    run = cf.at_rest()
    run.diagnostics = {'/planner_node': {
        'feasible': 'false', 'worst_actuator': 'thruster_1', 'worst_demand': '3.2',
        'feasibility.thruster_2.peak_demand': '0.8',  # within: not listed
        'feasibility.lead_in.thruster_1.peak_demand': '3.2',
        'feasibility.lead_in.joint_1.time_beyond_limit_s': '0.4',
        'feasibility.cruise.feasible': 'false',
        'plan_roll_peak_rad': '0.12'}}
    m = metrics_of(tmp_path / 'infeasible', run, model)
    phases = {e['phase']: e for e in m['planner_infeasible']}
    assert set(phases) == {'lead_in', 'cruise'}
    assert phases['lead_in']['actuators'] == {'thruster_1': 3.2, 'joint_1': None}
    assert phases['cruise']['flagged_infeasible'] and not phases['cruise']['actuators']
    assert m['planner']['plan_roll_peak_rad'] == 0.12
    rows = dict(report.table_rows([m]))
    assert rows['plan infeasible (phase: actuator demand/limit)'] == [
        'lead_in: joint_1, thruster_1 3.2x; cruise: infeasible']
    # Only the summary's top-level verdict: the whole plan, its worst actuator.
    assert analysis.infeasibility({'feasible': 'true'}, model.actuator_names) == []


# --- figures ---------------------------------------------------------------------------------
@pytest.mark.slow  # matplotlib: about 15 s on a loaded 2-core machine
def test_figures_with_the_new_streams(tmp_path, model):
    from uvms_bringup.plots import make_figures

    arrays = fault_run(True)
    arrays.demand = arrays.applied.copy()
    arrays.demand[:, 0] = 500.0
    cf.write_run(tmp_path / 'bag', arrays)
    run = load_run(tmp_path / 'bag')
    figs = make_figures([run], [report.compute_metrics(run, model)], tmp_path / 'figs', model)
    assert {p.name for p in figs} >= {'saturation_depth.png', 'attitude.png', 'ee_error.png',
                                      'fig7_vehicle_path_power_energy.png'}
    assert all(p.read_bytes()[:4] == b'\x89PNG' for p in figs)


def _imports_report(source: str) -> bool:
    """Whether ``source`` (a module of uvms_bringup) imports ``uvms_bringup.report``.

    Every spelling: ``import uvms_bringup.report``, ``from uvms_bringup import report``,
    ``from uvms_bringup.report import x``, relative ``from . import report`` /
    ``from .report import x``, and ``importlib.import_module('uvms_bringup.report')``.
    """
    import ast

    for n in ast.walk(ast.parse(source)):
        if isinstance(n, ast.Import) and any(
                a.name == 'uvms_bringup.report' or a.name.startswith('uvms_bringup.report.')
                for a in n.names):
            return True
        if isinstance(n, ast.ImportFrom):
            module = ('.' * n.level) + (n.module or '')
            if module in ('uvms_bringup.report', '.report') or module.startswith(
                    ('uvms_bringup.report.', '.report.')):
                return True
            if module in ('uvms_bringup', '.') and any(a.name == 'report' for a in n.names):
                return True
        if isinstance(n, ast.Constant) and n.value in ('uvms_bringup.report', '.report'):
            return True  # importlib.import_module / __import__ by name
    return False


@pytest.mark.parametrize('source', [
    'import uvms_bringup.report',
    'from uvms_bringup import report',
    'from uvms_bringup import plots, report as r',
    'from uvms_bringup.report import compute_metrics',
    'from . import report',
    'from .report import ee_errors',
    'def f():\n    from uvms_bringup import report\n',
    "import importlib\nimportlib.import_module('uvms_bringup.report')",
])
def test_the_import_check_sees_every_spelling(source):
    assert _imports_report(source)


def test_plots_do_not_import_report():
    import inspect

    from uvms_bringup import plots

    assert not _imports_report('from uvms_bringup import rundata, analysis\nimport numpy')
    assert not _imports_report(inspect.getsource(plots))


def test_grouped_markdown_report_finds_the_fault_free_twin_across_scenarios(tmp_path):
    import json

    from uvms_bringup import cli

    cf.write_run(tmp_path / 'runs' / 'closed_form_fault' / 'udmp_partial' / 'bag',
                 fault_run(True))
    cf.write_run(tmp_path / 'runs' / 'closed_form' / 'udmp_partial' / 'bag', fault_run(False))
    md, js = tmp_path / 'report.md', tmp_path / 'metrics.json'
    assert cli.main(['report', str(tmp_path / 'runs'), '--markdown', str(md), '--json',
                     str(js), '--recovery-band', '0.03']) == 0
    text = md.read_text()
    assert '## closed_form_fault' in text and '## closed_form' in text
    assert '| reference | exact task path |' in text
    assert 'fault-free twin: closed_form/udmp_partial' in text
    doc = json.loads(js.read_text())
    (fault,) = doc['closed_form_fault']['udmp_partial']['faults']
    assert fault['recovery_vs_fault_free_s'] == pytest.approx(
        first_sample_after(0.5 * np.log(10.0)), abs=1e-9)
    assert cli.main(['report', str(tmp_path / 'runs'), '--markdown', str(md),
                     '--recovery-band', '-1']) == 1  # a bad option is named, not used


def test_propeller_diameter_in_the_model_config():
    from uvms_model.config import (
        config_from_dict,
        DEFAULT_PROPELLER_DIAMETER,
        ModelConfigError,
        parse_yaml,
    )
    from uvms_msgs_py.paths import model_config_path

    data = parse_yaml(Path(model_config_path()).read_text())
    for th in data['uvms_model']['thrusters']:
        th.pop('propeller_diameter')  # an older config: the default, with its source
    cfg = config_from_dict(data)
    assert all(t.propeller_diameter == DEFAULT_PROPELLER_DIAMETER == 0.2
               for t in cfg.thrusters)
    # The default's derivation: 400 N at 25 rev/s with K_T = 0.4 (docs/report.md).
    assert (400.0 / (RHO * 25.0 ** 2 * 0.4)) ** 0.25 == pytest.approx(0.2, abs=0.002)
    data['uvms_model']['thrusters'][2]['propeller_diameter'] = 0.0
    with pytest.raises(ModelConfigError, match=r'thrusters.*propeller_diameter'):
        config_from_dict(data)


def test_ducted_disk_power_solves_the_ideal_duct_momentum_balance():
    """The ideal duct (exit area = disk area): |T| = rho A V_j (V_j - V), power the jet's
    kinetic energy flux rho A V_j (V_j^2 - V^2) / 2, solved here with scipy; 1/sqrt(2) of
    the open disk at V = 0."""
    from scipy.optimize import brentq

    from uvms_bringup import metrics as mt_

    rho, d = 1025.0, 0.2
    area = np.pi * d ** 2 / 4
    for T, V in ((200.0, 0.0), (400.0, 0.3), (50.0, -0.2), (300.0, 1.5)):
        vj = brentq(lambda x, V, T: rho * area * x * (x - V) - T, max(V, 0.0), 1e3,
                    args=(V, T), xtol=1e-14)
        expected = 0.5 * rho * area * vj * (vj * vj - V * V)
        assert mt_.ducted_disk_power(T, V, rho, d) == pytest.approx(expected, rel=1e-10)
        assert mt_.ducted_disk_power(-T, V, rho, d) == pytest.approx(expected, rel=1e-10)
    ratio = mt_.ducted_disk_power(200.0, 0.0, rho, d) / mt_.actuator_disk_power(200.0, 0.0, rho, d)
    assert ratio == pytest.approx(1.0 / np.sqrt(2.0), rel=1e-12)
    assert mt_.ducted_disk_power(200.0, 0.0, rho, d) == pytest.approx(
        200.0 ** 1.5 / np.sqrt(4 * rho * area), rel=1e-12)
