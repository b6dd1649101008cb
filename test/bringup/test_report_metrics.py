"""`uvms report` numbers against an independent computation from the same synthetic bag.

The oracle decodes the bag with rosbags' own type store (not rclpy, not uvms_msgs_py.convert),
converts ENU/FLU by hand and computes every number with plain numpy.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rosbags.rosbag2 import Reader
from rosbags.typesys import get_typestore, Stores
import synthbag

from uvms_bringup import report
from uvms_bringup.rundata import load_run
from uvms_msgs_py import names


@pytest.fixture(scope='module')
def bag(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp('synth') / 'run'
    synthbag.write_synthetic_bag(path)
    return path


@pytest.fixture(scope='module')
def model():
    return report.load_model()


@pytest.fixture(scope='module')
def metrics(bag, model):
    return report.compute_metrics(load_run(bag), model)


def decode(bag: Path) -> dict[str, list]:
    """Oracle decode: {topic: [(header stamp s, msg)]}, first sample of each stamp kept."""
    ts = get_typestore(Stores.ROS2_JAZZY)
    out: dict[str, dict[float, object]] = {}
    with Reader(bag) as reader:
        for conn, stamp, data in reader.messages():
            msg = ts.deserialize_cdr(data, conn.msgtype)
            hdr = getattr(msg, 'header', None)
            t = hdr.stamp.sec + hdr.stamp.nanosec * 1e-9 if hdr is not None else stamp * 1e-9
            out.setdefault(conn.topic, {}).setdefault(t, msg)
    return {k: sorted(v.items()) for k, v in out.items()}


def enu_to_ned(p):
    p = np.asarray(p)
    return np.stack([p[..., 1], p[..., 0], -p[..., 2]], axis=-1)


def quat_to_rot(q):
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


@pytest.fixture(scope='module')
def oracle(bag):
    d = decode(bag)
    ee = d[names.GROUND_TRUTH_END_EFFECTOR_TOPIC]
    t = np.array([s for s, _ in ee])
    p = enu_to_ned(np.array([[m.pose.position.x, m.pose.position.y, m.pose.position.z]
                             for _, m in ee]))
    (_, path_msg), = d[names.REFERENCE_TASK_PATH_TOPIC]
    t0 = path_msg.header.stamp.sec + path_msg.header.stamp.nanosec * 1e-9
    pt = np.array([ps.header.stamp.sec + ps.header.stamp.nanosec * 1e-9 - t0
                   for ps in path_msg.poses]) + t0
    pp = enu_to_ned(np.array([[ps.pose.position.x, ps.pose.position.y, ps.pose.position.z]
                              for ps in path_msg.poses]))
    odo = d[names.GROUND_TRUTH_ODOMETRY_TOPIC]
    pos_enu = np.array([[m.pose.pose.position.x, m.pose.pose.position.y,
                         m.pose.pose.position.z] for _, m in odo])
    R_enu_flu = np.array([quat_to_rot([m.pose.pose.orientation.x, m.pose.pose.orientation.y,
                                     m.pose.pose.orientation.z, m.pose.pose.orientation.w])
                          for _, m in odo])
    v_flu = np.array([[m.twist.twist.linear.x, m.twist.twist.linear.y,
                       m.twist.twist.linear.z] for _, m in odo])
    w_flu = np.array([[m.twist.twist.angular.x, m.twist.twist.angular.y,
                       m.twist.twist.angular.z] for _, m in odo])
    joints = d[names.GROUND_TRUTH_JOINTS_TOPIC]
    jrate = np.array([list(m.velocity) for _, m in joints])
    applied = d[names.ACTUATORS_APPLIED_TOPIC]
    F = np.array([list(m.effort) for _, m in applied])
    command = np.array([list(m.effort) for _, m in d[names.ACTUATORS_COMMAND_TOPIC]])
    t_command = np.array([s for s, _ in d[names.ACTUATORS_COMMAND_TOPIC]])
    return {'t_command': t_command,
            't': t, 'p': p, 'pt': pt, 'pp': pp, 'pos_enu': pos_enu, 'R': R_enu_flu,
            'v_flu': v_flu, 'w_flu': w_flu, 'jrate': jrate, 'F': F, 'command': command,
            'names': list(applied[0][1].name)}


def test_time_indexed_error(metrics, oracle):
    pd = np.stack([np.interp(oracle['t'], oracle['pt'], oracle['pp'][:, k]) for k in range(3)], 1)
    e = np.linalg.norm(oracle['p'] - pd, axis=1)
    assert metrics['ee_scored_samples'] == e.size
    assert metrics['ee_rms_error_m'] == pytest.approx(np.sqrt(np.mean(e ** 2)), rel=1e-9)
    assert metrics['ee_max_error_m'] == pytest.approx(e.max(), rel=1e-9)
    after = oracle['t'] >= synthbag.FAULT_S
    assert metrics['ee_after_fault_rms_error_m'] == pytest.approx(
        np.sqrt(np.mean(e[after] ** 2)), rel=1e-9)
    # The synthetic error was built in: 2 mm plus a known bump (closed form).
    # Linear interpolation between the path's poses cuts the circle's chords: the
    # sagitta r (1 - cos(dtheta / 2)) bounds the difference.
    truth = np.linalg.norm(synthbag.error_profile(oracle['t']), axis=1)
    dtheta = 2 * np.pi / 10.0 * np.diff(oracle['pt'])[0]
    np.testing.assert_allclose(e, truth, rtol=0, atol=1.0 * (1 - np.cos(dtheta / 2)) + 1e-9)


def test_geometric_distance(bag, metrics, oracle):
    # Oracle: distance to the polyline densely resampled (400 points per segment, every
    # 10th sample); a sampled polyline is off by at most half its spacing h.
    n_sub = 400
    s_ = np.linspace(0.0, 1.0, n_sub + 1)
    a, b = oracle['pp'][:-1], oracle['pp'][1:]
    dense = (a[:, None, :] + s_[None, :, None] * (b - a)[:, None, :]).reshape(-1, 3)
    h = np.max(np.linalg.norm(b - a, axis=1)) / n_sub
    idx = np.arange(0, oracle['t'].size, 10)
    dist = np.array([np.min(np.linalg.norm(dense - oracle['p'][i], axis=1)) for i in idx])
    err = report.ee_errors(load_run(bag))
    d = err['d']
    np.testing.assert_allclose(d[idx], dist, rtol=0, atol=h / 2)
    assert metrics['ee_rms_path_distance_m'] == pytest.approx(np.sqrt(np.mean(d ** 2)))
    assert metrics['ee_max_path_distance_m'] == pytest.approx(d.max())
    assert np.all(d <= err['e'] + 1e-12)  # the nearest point is never farther than p_d(t)


def test_recovery_time(metrics, oracle):
    pd = np.stack([np.interp(oracle['t'], oracle['pt'], oracle['pp'][:, k]) for k in range(3)], 1)
    e = np.linalg.norm(oracle['p'] - pd, axis=1)
    t = oracle['t']
    band = report.RECOVERY_BAND_M  # the fixed band (3 cm), whatever the pre-fault error
    # Oracle: first sample after the fault from which e stays in the band for 1 s.
    rec = None
    for i in np.flatnonzero(t >= synthbag.FAULT_S):
        window = (t >= t[i]) & (t <= t[i] + 1.0)
        if t[i] + 1.0 <= t[-1] and np.all(e[window] <= band):
            rec = t[i] - synthbag.FAULT_S
            break
    # Closed form of the built-in bump: |e| = sqrt(2 mm^2 + (0.08 sqrt(1.25) e^{-x/0.5})^2).
    x = -0.5 * np.log(np.sqrt(band ** 2 - 0.002 ** 2) / (0.08 * np.sqrt(1.25)))
    assert rec == pytest.approx(x, abs=0.02)
    faults = {f['actuator']: f for f in metrics['faults']}
    assert set(faults) == {'thruster_1', 'thruster_5'}
    assert metrics['recovery_band_m'] == band
    for f in faults.values():
        assert f['time_s'] == synthbag.FAULT_S
        assert f['source'] == 'timeline+applied'
        assert f['applied_zero_at_s'] == pytest.approx(synthbag.FAULT_S)
        assert f['recovery_time_s'] == pytest.approx(rec, abs=1e-9)
        assert f['recovery_vs_fault_free_s'] is None  # compute_metrics alone: no other runs


def test_vehicle_motion(metrics, oracle):
    p_ned = enu_to_ned(oracle['pos_enu'])
    travel = np.sum(np.linalg.norm(np.diff(p_ned, axis=0), axis=1))
    assert metrics['vehicle_travel_m'] == pytest.approx(travel, rel=1e-9)
    speed = np.linalg.norm(oracle['v_flu'], axis=1)
    assert metrics['vehicle_peak_speed_m_s'] == pytest.approx(speed.max(), rel=1e-9)
    # World acceleration computed in ENU (frame-invariant norm) from the FLU twist.
    v_world = np.einsum('nij,nj->ni', oracle['R'], oracle['v_flu'])
    acc = np.gradient(v_world, oracle['t'], axis=0)
    assert metrics['vehicle_peak_acceleration_m_s2'] == pytest.approx(
        np.linalg.norm(acc, axis=1).max(), rel=1e-6)


def test_power_and_energy(metrics, oracle, model):
    # Body velocities back to FRD by hand; actuator velocities E^T w.
    flip = np.array([1.0, -1.0, -1.0])
    w = np.hstack([oracle['v_flu'] * flip, oracle['w_flu'] * flip, oracle['jrate']])
    order = [oracle['names'].index(n) for n in model.actuator_names]
    Pi = oracle['F'][:, order] * (w @ model.actuator_matrix())
    assert metrics['mech_work_absolute_J'] == pytest.approx(
        np.trapezoid(np.abs(Pi).sum(axis=1), oracle['t']), rel=1e-9)
    assert metrics['mech_work_signed_J'] == pytest.approx(
        np.trapezoid(Pi.sum(axis=1), oracle['t']), rel=1e-9, abs=1e-9)
    positive = np.maximum(Pi, 0.0).sum(axis=1)
    assert metrics['mech_work_positive_J'] == pytest.approx(
        np.trapezoid(positive, oracle['t']), rel=1e-9)
    assert metrics['mech_peak_power_W'] == pytest.approx(positive.max(), rel=1e-9)
    assert metrics['mech_work_positive_J'] > 0.0

    # The ranked number, "energy paid": each thruster's ideal propulsive power from the
    # momentum balance solved numerically (scipy: T = 2 rho A (V + u) u for the induced
    # speed u >= 0, P = T (V + u)), V the speed along the thrust's own direction, plus the
    # joints' positive mechanical power.
    from scipy.optimize import brentq

    nt = int(model.n_thrusters)
    rho = float(model.config.environment.water_density)
    area = np.pi * np.array([th.propeller_diameter for th in model.config.thrusters]) ** 2 / 4
    F = oracle['F'][:, order]
    v_axis = w @ model.actuator_matrix()
    disk = np.zeros(F.shape[0])
    for k in range(F.shape[0]):
        for i in range(nt):
            T = abs(F[k, i])
            if T == 0.0:
                continue
            V = np.sign(F[k, i]) * v_axis[k, i]
            lo = max(0.0, -V)  # the flow through the disk goes the thrust's way: V + u > 0
            u = brentq(lambda u, a, V, T: 2 * rho * a * (V + u) * u - T, lo, lo + 1e3,
                       args=(area[i], V, T), xtol=1e-14, rtol=1e-14)
            disk[k] += T * (V + u)
    joints = np.maximum(Pi[:, nt:], 0.0).sum(axis=1)
    paid = disk + joints
    assert metrics['thruster_propulsive_energy_J'] == pytest.approx(
        np.trapezoid(disk, oracle['t']), rel=1e-7)
    assert metrics['joint_positive_energy_J'] == pytest.approx(
        np.trapezoid(joints, oracle['t']), rel=1e-9)
    assert metrics['actuator_energy_J'] == pytest.approx(np.trapezoid(paid, oracle['t']),
                                                         rel=1e-7)
    assert metrics['actuator_peak_power_W'] == pytest.approx(paid.max(), rel=1e-7)
    assert metrics['actuator_energy_J'] > metrics['mech_work_positive_J'] > 0.0


def test_limits(metrics, oracle):
    t = oracle['t']
    act = metrics['actuators']
    assert act['thruster_2']['peak_command_N'] == pytest.approx(400.0)
    assert act['joint_3']['peak_applied_Nm'] == pytest.approx(
        np.abs(oracle['F'][:, oracle['names'].index('joint_3')]).max())
    # "At a limit" is read from the applied efforts (0.6 of every limit here), not from
    # the command's one second at thruster_2's limit; no demand stream in this bag.
    assert metrics['actuators_at_limit'] == []
    assert all(a['share_applied_at_limit'] == 0.0 for a in act.values())
    assert all(a['peak_demand_ratio'] is None for a in act.values())
    assert metrics['limit_violations'] == 0
    assert len(t) == len(oracle['F'])


def test_metadata_numbers(metrics):
    assert metrics['real_time_factor'] == pytest.approx(10.0 / 2.5)
    assert metrics['sim_time_s'] == pytest.approx(10.0)
    assert metrics['planner'] == {'realizability.dropped_rms_m': 0.012,
                                  'feasibility.peak_ratio': 3.5}
    assert (metrics['scenario'], metrics['method'], metrics['seed']) == (
        'synthetic', 'udmp_partial', '7')
    assert metrics['lost_messages'] == 0
    gt = metrics['messages'][names.GROUND_TRUTH_END_EFFECTOR_TOPIC]
    n_steps = int(synthbag.DURATION_S * synthbag.RATE_HZ) + 1
    repeated = sum(1 for i in range(n_steps) if i % 97 == 5)  # as synthbag writes them
    assert gt['grid_gaps'] == 0 and gt['repeats'] == repeated
    assert gt['published'] == gt['recorded'] == n_steps + repeated


def test_gap_and_violation_detected(tmp_path, model):
    path = tmp_path / 'gap'
    synthbag.write_synthetic_bag(path, repeats=False, drop=300)
    m = report.compute_metrics(load_run(path), model)
    # One control step dropped on every stream: one lost message per grid topic.
    grid = [t for t, e in m['messages'].items() if 'grid_gaps' in e]
    assert all(m['messages'][t]['grid_gaps'] == 1 for t in grid)
    assert m['lost_messages'] == len([t for t in grid if t != names.CLOCK_TOPIC])


def test_limit_violation_counted(tmp_path, model):
    from uvms_bringup.bag import BagWriter
    from uvms_msgs_py import convert

    path = tmp_path / 'viol'
    with BagWriter(path) as bag:
        for k in range(20):
            effort = np.zeros(11)
            effort[2] = 401.0 if k in (3, 4) else 10.0
            effort[9] = np.nan if k == 7 else 0.0
            bag.write(names.ACTUATORS_COMMAND_TOPIC, convert.actuators_to_msg(
                synthbag.ACTUATORS, effort, convert.time_to_msg(k * 0.01)))
    m = report.compute_metrics(load_run(path), model)
    assert m['actuators']['thruster_3']['command_limit_violations'] == 2
    assert m['actuators']['joint_2']['command_limit_violations'] == 1
    assert m['limit_violations'] == 3
    assert m['ee_rms_error_m'] is None and m['actuator_energy_J'] is None


def test_report_main_json(bag, tmp_path, capsys):
    out = tmp_path / 'm.json'
    assert report.report_main([str(bag), str(bag), '--json', str(out)]) == 0
    doc = json.loads(out.read_text())
    assert len(doc) == 2  # same label twice: made unique
    first = next(iter(doc.values()))
    for key in ('ee_rms_error_m', 'ee_max_error_m', 'actuator_energy_J', 'real_time_factor',
                'vehicle_travel_m', 'limit_violations'):
        assert key in first
    printed = capsys.readouterr().out
    assert 'EE error RMS (m)' in printed and 'synthetic/udmp_partial' in printed


@pytest.mark.slow  # matplotlib: about 10 s on a loaded 2-core machine
def test_plots_written(bag, tmp_path, model):
    from uvms_bringup.plots import make_figures

    run = load_run(bag)
    figs = make_figures([run], [report.compute_metrics(run, model)], tmp_path / 'figs', model)
    assert sorted(p.name for p in figs) == sorted([
        'fig3_ee_path.png', 'fig4_task_trajectories.png', 'ee_error.png',
        'fig5_joint_trajectories.png', 'attitude.png', 'fig6_actuator_forces.png',
        'saturation_depth.png', 'fig7_vehicle_path_power_energy.png'])
    assert all(p.stat().st_size > 10_000 and p.read_bytes()[:4] == b'\x89PNG' for p in figs)


@pytest.mark.slow  # matplotlib: about 10 s on a loaded 2-core machine
def test_figures_draw_the_runs_numbers(bag, tmp_path, model, metrics, oracle, monkeypatch):
    """What the figures draw, not only that they exist: every line of each figure is
    captured as it is saved and compared with the oracle's decode of the bag (Figure 3:
    the ground-truth end-effector path, East right, North up) and with the report's
    numbers (Figure 7: the cumulative energy paid ends at ``actuator_energy_J``)."""
    import matplotlib

    matplotlib.use('Agg')
    from matplotlib.figure import Figure

    from uvms_bringup.plots import make_figures

    drawn: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
    save = Figure.savefig

    def capture(fig, path, *args, **kwargs):
        drawn[Path(path).name] = [(np.asarray(ln.get_xdata(), float),
                                   np.asarray(ln.get_ydata(), float))
                                  for ax in fig.axes for ln in ax.get_lines()]
        return save(fig, path, *args, **kwargs)

    monkeypatch.setattr(Figure, 'savefig', capture)
    run = load_run(bag)
    make_figures([run], [report.compute_metrics(run, model)], tmp_path / 'figs', model)
    east, north = oracle['p'][:, 1], oracle['p'][:, 0]
    assert any(x.shape == east.shape and np.allclose(x, east, atol=1e-12)
               and np.allclose(y, north, atol=1e-12)
               for x, y in drawn['fig3_ee_path.png']), 'fig3 lacks the actual path'
    finals = [y[-1] for _x, y in drawn['fig7_vehicle_path_power_energy.png'] if y.size > 1]
    assert any(v == pytest.approx(metrics['actuator_energy_J'], rel=1e-9) for v in finals), \
        (finals, metrics['actuator_energy_J'])
    assert any(v == pytest.approx(metrics['mech_work_positive_J'], rel=1e-9) for v in finals)
    # the error figure draws the time-indexed error whose RMS is the report's
    t_err = [(x, y) for x, y in drawn['ee_error.png'] if x.size == oracle['t'].size]
    assert any(np.sqrt(np.mean(y ** 2)) == pytest.approx(metrics['ee_rms_error_m'], rel=1e-6)
               for _x, y in t_err), 'ee_error.png lacks the error series'


def test_report_main_bad_bag(tmp_path, capsys):
    assert report.report_main([str(tmp_path / 'nope')]) == 2
    assert 'cannot read the bag' in capsys.readouterr().err


def _hysteresis_flips(u: np.ndarray, level: float) -> int:
    """Oracle: swings from beyond +level to beyond -level or back (a plain walk)."""
    flips, side = 0, 0
    for x in u:
        s = 1 if x > level else (-1 if x < -level else 0)
        if s and side and s != side:
            flips += 1
        side = s or side
    return flips


def test_command_quality_against_the_decoded_commands(metrics, oracle, model):
    """Issue 24's command metrics in the report: step sizes in % of the limit and the sign
    flips beyond 25 % per minute, from the bag's commands by plain numpy."""
    u = oracle['command']
    names_ = oracle['names']
    lim = np.maximum(np.abs(model.actuator_min), np.abs(model.actuator_max))
    lim = np.array([lim[list(model.actuator_names).index(n)] for n in names_])
    steps = 100.0 * np.abs(np.diff(u, axis=0)) / lim
    per = metrics['command_quality']
    t_cmd = oracle['t_command']
    minutes = (t_cmd[-1] - t_cmd[0]) / 60.0
    for i, n in enumerate(names_):
        assert per[n]['step_median_pct'] == pytest.approx(np.median(steps[:, i]), abs=1e-9)
        assert per[n]['step_p99_pct'] == pytest.approx(np.percentile(steps[:, i], 99),
                                                       abs=1e-9)
        assert per[n]['flips_per_min'] == pytest.approx(
            _hysteresis_flips(u[:, i], 0.25 * lim[i]) / minutes, rel=1e-9)
    worst = int(np.argmax(np.percentile(steps, 99, axis=0)))
    assert metrics['command_step_p99_pct_worst'] == names_[worst]
    assert metrics['command_step_p99_pct_max'] == pytest.approx(
        np.percentile(steps[:, worst], 99), abs=1e-9)
    rows = dict(report.table_rows([metrics]))
    assert any(title.startswith('commands: p99') for title in rows)


@pytest.mark.slow  # matplotlib: a few s on a loaded 2-core machine
def test_command_figure_draws_the_decoded_commands(bag, tmp_path, model, metrics, oracle,
                                                   monkeypatch):
    """``commands_<method>.png`` (issue 24: judge the commands, not only what they
    produce): per actuator the bag's command and applied effort as decoded by the
    oracle, each panel titled with the report's command-quality numbers of it."""
    import matplotlib

    matplotlib.use('Agg')
    from matplotlib.figure import Figure

    from uvms_bringup.plots_commands import command_figures

    drawn: dict[str, Any] = {}
    save = Figure.savefig

    def capture(fig, path, *args, **kwargs):
        drawn[Path(path).name] = (
            [(np.asarray(ln.get_xdata(), float), np.asarray(ln.get_ydata(), float))
             for ax in fig.axes for ln in ax.get_lines()],
            [ax.get_title() for ax in fig.axes])
        return save(fig, path, *args, **kwargs)

    monkeypatch.setattr(Figure, 'savefig', capture)
    run = load_run(bag)
    figs = command_figures([run], [metrics], tmp_path / 'figs', model)
    assert len(figs) == 1 and figs[0].read_bytes()[:4] == b'\x89PNG'
    lines, titles = drawn[figs[0].name]
    for k, name in enumerate(oracle['names']):
        u = oracle['command'][:, k]
        assert any(y.shape == u.shape and np.array_equal(y, u) for _x, y in lines), name
        assert any(y.shape == oracle['F'][:, k].shape and np.array_equal(y, oracle['F'][:, k])
                   for _x, y in lines), name
        q = metrics['command_quality'][name]
        head = f"{name}: {q['step_median_pct']:.1f} / {q['step_p99_pct']:.1f} %"
        assert any(title.startswith(head) for title in titles), (head, titles)
