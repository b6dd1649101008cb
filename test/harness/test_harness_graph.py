"""`uvms run` end to end: real node processes and services, the bag checked.

One short scenario (config/scenarios/smoke.yaml: a fault, a partial fault and a restore
in 0.5 s of sim time) runs once as a graph (lockstep) and once in process; the module
fixture shares both runs between the tests.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import signal
import subprocess

import numpy as np
import pytest
import uvms_testing as ut
import yaml

from uvms_bringup.rundata import load_run
from uvms_msgs_py import names

pytestmark = [pytest.mark.slow]

SMOKE = ut.REPO / 'config' / 'scenarios' / 'smoke.yaml'


def _uvms(args: list[str], out: Path, timeout: float = 400.0) -> subprocess.CompletedProcess:
    env = ut.setup_bash_env(ut.install_base())
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    return subprocess.run(['uvms', 'run', *args, '--out', str(out), '--no-progress'], env=env,
                          capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope='module')
def runs(tmp_path_factory) -> dict[str, Path]:
    out = tmp_path_factory.mktemp('runs')
    graph = _uvms([str(SMOKE)], out / 'graph')
    assert graph.returncode == 0, graph.stdout + graph.stderr
    inproc = _uvms([str(SMOKE), '--in-process'], out / 'inproc')
    assert inproc.returncode == 0, inproc.stdout + inproc.stderr
    return {'graph': out / 'graph' / 'smoke' / 'udmp_partial',
            'inproc': out / 'inproc' / 'smoke' / 'udmp_partial'}


@pytest.mark.timeout(600)
def test_bag_has_every_contract_topic(runs):
    from rosbags.highlevel import AnyReader

    with AnyReader([runs['graph'] / 'bag']) as reader:
        found = {c.topic: c.msgtype for c in reader.connections}
    for topic in names.TOPICS:
        assert topic.name in found, f'{topic.name} missing from the bag'
        assert found[topic.name] == topic.type, topic.name


@pytest.mark.timeout(600)
def test_fault_visible_and_limits_kept(runs):
    from uvms_model import UvmsModel
    from uvms_msgs_py.paths import model_config_path

    run = load_run(runs['graph'] / 'bag')
    t = run.applied.t
    i1 = list(run.applied.names).index('thruster_1')
    failed = (t >= 0.5 - 1e-9) & (t < 1.5 - 1e-9)
    assert failed.any()
    assert np.all(run.applied.effort[failed, i1] == 0.0), 'thruster_1 produced thrust while failed'
    assert np.any(run.applied.effort[t < 0.5 - 1e-9, i1] != 0.0)
    assert np.any(run.applied.effort[t > 1.6, i1] != 0.0), 'thruster_1 never recovered'
    assert np.all(run.command.effort[(run.command.t >= 0.5 - 1e-9)
                                     & (run.command.t < 1.5 - 1e-9), i1] == 0.0), \
        'the allocator commanded a failed thruster'
    model = UvmsModel.from_yaml(model_config_path())
    lo, hi = model.actuator_min, model.actuator_max
    for series in (run.command.effort, run.applied.effort):
        assert np.all(np.isfinite(series))
        assert np.all(series >= lo - 1e-9) and np.all(series <= hi + 1e-9), 'beyond a limit'
    i2 = list(run.applied.names).index('thruster_2')
    late = run.applied.t > 1.2
    assert np.all(np.abs(run.applied.effort[late, i2]) <= 0.5 * hi[i2] + 1e-9)


@pytest.mark.timeout(600)
def test_no_message_lost(runs):
    run = load_run(runs['graph'] / 'bag')
    rate = 100.0
    expected = 200  # 2.0 s at 100 Hz: states t_0 .. t_199 (the run pauses at t = 2.0)
    for topic in (names.GROUND_TRUTH_ODOMETRY_TOPIC, names.STATE_JOINTS_TOPIC,
                  names.ACTUATORS_COMMAND_TOPIC, names.ACTUATORS_APPLIED_TOPIC,
                  names.REFERENCE_SETPOINT_TOPIC, names.WRENCH_TOPIC):
        steps = np.unique(np.round(np.asarray(run.stamps[topic]) * rate).astype(int))
        assert np.array_equal(steps, np.arange(expected)), f'{topic}: a control period missing'
    check = json.loads(run.metadata['recorder.loss_check'])
    for topic, entry in check.items():
        assert entry.get('grid_gaps', 0) == 0, f'{topic}: {entry}'
        if 'published' in entry:  # the publisher's count (its last diagnostics)
            assert entry['recorded'] >= entry['published'], f'{topic}: {entry}'


@pytest.mark.timeout(600)
def test_graph_equals_in_process(runs):
    from uvms_bringup import bag_compare

    topics = bag_compare.compare_bags(runs['graph'] / 'bag', runs['inproc'] / 'bag')
    by_name = {t.topic: t for t in topics}
    # every contract topic but the two left out (wall-clock diagnostics, the graph's RViz
    # markers) is in the comparison, with the run's 200 control periods where periodic
    for topic in names.TOPICS:
        if topic.name not in bag_compare.IGNORED_BY_DEFAULT:
            assert topic.name in by_name, f'{topic.name} not compared'
    assert by_name[names.ACTUATORS_COMMAND_TOPIC].count_a == 200
    different = [t.line() for t in topics if not t.equal]
    assert not different, f'graph and in-process differ: {different}'
    # and the decoded numbers agree (an independent read: rclpy's deserializer)
    g = load_run(runs['graph'] / 'bag').ground_truth
    p = load_run(runs['inproc'] / 'bag').ground_truth
    assert np.array_equal(g.t, p.t) and np.array_equal(g.ee_position, p.ee_position)


@pytest.mark.timeout(600)
def test_bag_compare_finds_a_difference(runs, tmp_path: Path):
    """``uvms bag compare``: equal bags exit 0; one changed command is found and exits 1.

    A message repeated right after itself (a lockstep re-send) counts once.
    """
    from uvms_bringup import bag, cli

    assert cli.main(['bag', 'compare', str(runs['graph'] / 'bag'),
                     str(runs['inproc'] / 'bag')]) == 0
    changed = tmp_path / 'changed'
    with bag.BagWriter(changed) as writer:  # the in-process bag with message 50 changed
        _copy_with_one_command_changed(runs['inproc'] / 'bag', writer, index=50)
    assert cli.main(['bag', 'compare', str(runs['inproc'] / 'bag'), str(changed)]) == 1
    from uvms_bringup import bag_compare

    topics = {t.topic: t for t in bag_compare.compare_bags(runs['inproc'] / 'bag', changed)}
    assert topics[names.ACTUATORS_COMMAND_TOPIC].first_difference == 50
    assert [t.topic for t in topics.values() if not t.equal] == [names.ACTUATORS_COMMAND_TOPIC]
    assert topics[names.CLOCK_TOPIC].repeats_b == 1 and topics[names.CLOCK_TOPIC].equal


@pytest.mark.timeout(600)
def test_run_json_has_the_loop_cpu_and_final_statuses(runs):
    info = json.loads((runs['graph'] / 'run.json').read_text())
    cpu = info['loop_cpu_s']
    assert set(cpu) == {n for _p, n in names.NODE_EXECUTABLES} | {'harness'}, cpu
    # what the processes can have used over the loop: the host's cores for its wall time
    # (plus a clock tick of /proc's resolution per process): a larger sum is no CPU time
    tick = 1.0 / os.sysconf('SC_CLK_TCK')
    assert all(v is not None and v >= 0.0 for v in cpu.values()), cpu
    assert sum(cpu.values()) <= (os.cpu_count() or 1) * info['wall_time_s'] + len(cpu) * tick
    assert cpu[names.SIM_NODE] > 0.0 and cpu[names.ALLOCATOR_NODE] > 0.0, cpu
    # the loop's timing verdict (lockstep: nothing waited in vain) and the supervision
    assert info['missed_deadlines'] == 0 and info['verdict'] == 'ok: no missed deadline'
    sup = info['supervision']
    assert sup['hung'] is None and sup['bound_s'] == pytest.approx(1.0 + 1.0 + 0.01 + 2.0)
    sim = info['final_status'][names.SIM_NODE]
    assert sim['message'].startswith('lockstep: paused at t = 2.0'), sim['message']
    recorded = info['final_status'][names.RECORDER_NODE]
    assert int(recorded[f'recorded.{names.ACTUATORS_APPLIED_TOPIC}']) >= \
        int(sim[f'published.{names.ACTUATORS_APPLIED_TOPIC}']) > 0


@pytest.mark.timeout(300)
def test_crashed_node_fails_the_run_with_its_name(tmp_path: Path):
    env = ut.setup_bash_env(ut.install_base())
    out = tmp_path / 'crash'
    proc = subprocess.Popen(['uvms', 'run', str(SMOKE), '--out', str(out), '--no-progress'],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        params = out / 'smoke' / 'udmp_partial' / 'params' / 'allocator_node.yaml'

        def allocator_pid() -> int | None:
            if not params.exists():
                return None
            ps = subprocess.run(['pgrep', '-f', str(params)], capture_output=True, text=True)
            pids = [int(p) for p in ps.stdout.split()]
            return pids[0] if pids else None

        def mid_run() -> bool:
            log = out / 'smoke' / 'udmp_partial' / 'logs' / 'sim_node.log'
            return (allocator_pid() is not None and log.exists()
                    and 'paused at t = 1.000000 s' in log.read_text(errors='replace'))

        ut.wait_for(mid_run, 240.0, 'the run to reach t = 1 s')
        os.kill(allocator_pid(), signal.SIGKILL)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 1, stdout + stderr
    assert 'allocator_node' in stderr
    from rosbags.highlevel import AnyReader

    with AnyReader([out / 'smoke' / 'udmp_partial' / 'bag']) as reader:
        assert reader.message_count > 0


def _canonical_messages(bag: Path, topics: set[str]) -> dict[str, list[tuple[int, bytes]]]:
    """``{topic: [(stamp, canonical CDR)]}``: rosbags decode + encode (zero padding).

    rclpy leaves CDR padding uninitialized, so raw bytes of identical messages may differ
    in those bytes only; the canonical form is compared.
    """
    from rosbags.highlevel import AnyReader

    out: dict[str, list[tuple[int, bytes]]] = {t: [] for t in topics}
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic in topics]
        for conn, stamp, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            out[conn.topic].append(
                (stamp, bytes(reader.typestore.serialize_cdr(msg, conn.msgtype))))
    return out


@pytest.mark.timeout(600)
def test_graph_and_in_process_record_the_same_bytes(runs):
    """The command and ground-truth streams carry the same messages in both runs."""
    topics = {names.ACTUATORS_COMMAND_TOPIC, names.GROUND_TRUTH_ODOMETRY_TOPIC,
              names.GROUND_TRUTH_JOINTS_TOPIC, names.GROUND_TRUTH_END_EFFECTOR_TOPIC}
    graph = _canonical_messages(runs['graph'] / 'bag', topics)
    inproc = _canonical_messages(runs['inproc'] / 'bag', topics)
    for topic in sorted(topics):
        # A lockstep graph may re-send a period's state (and answer it again) when a
        # message is slow: repeats are allowed if identical, never two contents per stamp.
        g: dict[int, set[bytes]] = {}
        for stamp, data in graph[topic]:
            g.setdefault(stamp, set()).add(data)
        assert all(len(v) == 1 for v in g.values()), f'{topic}: two contents for one stamp'
        p = dict(inproc[topic])
        assert len(p) == len(inproc[topic]) == 200, f'{topic}: {len(inproc[topic])} in process'
        assert sorted(g) == sorted(p), f'{topic}: stamps differ'
        differ = [s for s in sorted(p) if g[s] != {p[s]}]
        assert not differ, f'{topic}: {len(differ)} messages differ, first at {differ[0]} ns'


@pytest.mark.timeout(600)
def test_the_graph_plans_once(runs):
    """Issue 23: planner_node publishes the harness's plan (plan_cache_dir), not its own."""
    params = yaml.safe_load((runs['graph'] / 'params' / 'planner_node.yaml').read_text())
    folder = Path(params['planner_node']['ros__parameters']['plan_cache_dir'])
    assert folder == runs['graph'] / 'plan'
    log = (runs['graph'] / 'logs' / 'planner_node.log').read_text()
    assert f'from {folder} (not planned again)' in log, log[-2000:]
    assert not folder.exists()  # removed after the run (tens of MB)


@pytest.mark.timeout(600)
def test_realtime_run_starts_at_the_plans_first_instant(tmp_path: Path):
    """``timing: realtime`` through ``uvms run``: the simulator is held at t = 0 while the
    graph starts and plans (``realtime.start_paused``) and resumed once the allocator holds
    the plan, so the run starts at the plan's t = 0. Before, the clock ran through the
    planning and the first state came seconds into a plan already under way."""
    text = SMOKE.read_text()
    assert 'timing: lockstep' in text
    scenario = tmp_path / 'scenario' / 'smoke.yaml'
    scenario.parent.mkdir()
    scenario.write_text(text.replace('timing: lockstep', 'timing: realtime'))
    res = _uvms([str(scenario), '--method', 'udmp_partial'], tmp_path / 'out')
    assert res.returncode == 0, res.stdout + res.stderr
    run_dir = tmp_path / 'out' / 'smoke' / 'udmp_partial'
    params = (run_dir / 'params' / 'sim_node.yaml').read_text()
    assert 'timing_mode: realtime' in params and 'realtime.start_paused: true' in params
    run = load_run(run_dir / 'bag')
    assert run.plan is not None and run.plan.start_time == 0.0
    assert run.state is not None and run.command is not None
    assert run.state.t[0] == 0.0  # the first state is the plan's first instant
    # the allocator held the plan while sim time was still 0 (the clock held): its
    # first status with the plan ('<n> points, <T> s') is stamped 0, not seconds in
    held = [r for r in run.diagnostics.records if r.name == f'/{names.ALLOCATOR_NODE}'
            and 'points' in r.values.get('plan', '')]
    assert held and held[0].t == 0.0, [(r.t, r.message) for r in held[:3]]
    assert run.command.t[0] == 0.0  # and the allocator, holding the plan, answered it
    # one state a tick from there, whatever the wall-clock jitter (sim time per tick)
    np.testing.assert_allclose(np.diff(run.state.t), 0.01, atol=1e-9)
    assert run.state.t[-1] >= 2.0 - 0.01 - 1e-9


def _copy_with_one_command_changed(source: Path, writer, index: int) -> None:
    """Copy ``source`` into ``writer``: the ``index``-th command's first effort + 1 N, the
    ``index``-th clock written twice."""
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import JointState

    from uvms_bringup import bag

    seen = clocks = 0
    for raw in bag.iter_raw(source):
        if raw.topic == names.CLOCK_TOPIC:
            if clocks == index:
                writer.write_raw(raw.topic, raw.msgtype, raw.stamp_ns, raw.data)
            clocks += 1
        data = raw.data
        if raw.topic == names.ACTUATORS_COMMAND_TOPIC:
            if seen == index:
                msg = deserialize_message(data, JointState)
                msg.effort[0] += 1.0
                data = serialize_message(msg)
            seen += 1
        writer.write_raw(raw.topic, raw.msgtype, raw.stamp_ns, data)
