"""`uvms run` end to end: real node processes and services, the bag checked.

One short scenario (config/scenarios/smoke.yaml: a fault, a partial fault and a restore
in 0.5 s of sim time) runs once as a graph (lockstep) and once in process; the module
fixture shares both runs between the tests.
"""

from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import time

import numpy as np
import pytest
import uvms_testing as ut

from uvms_bringup.bag import load_run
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
    run = load_run(runs['graph'] / 'bag')
    t = run.applied.time
    i1 = list(run.applied.names).index('thruster_1')
    failed = (t >= 0.5 - 1e-9) & (t < 1.5 - 1e-9)
    assert failed.any()
    assert np.all(run.applied.effort[failed, i1] == 0.0), 'thruster_1 produced thrust while failed'
    assert np.any(run.applied.effort[t < 0.5 - 1e-9, i1] != 0.0)
    lo, hi = run.actuator_limits()
    cmd = run.command.effort
    assert np.all(cmd >= lo - 1e-9) and np.all(cmd <= hi + 1e-9), 'command beyond a limit'
    applied = run.applied.effort
    assert np.all(applied >= lo - 1e-9) and np.all(applied <= hi + 1e-9)


@pytest.mark.timeout(600)
def test_no_message_lost(runs):
    run = load_run(runs['graph'] / 'bag')
    rate = 100.0
    expected = round(run.metadata_float('sim_time_s') * rate) + 1
    for stream in (run.ground_truth_odometry_time(), run.command.time, run.applied.time):
        steps = np.round(np.asarray(stream) * rate).astype(int)
        assert len(steps) == expected, f'{len(steps)} messages, expected {expected}'
        assert np.array_equal(steps, np.arange(expected)), 'a control period is missing'


@pytest.mark.timeout(600)
def test_graph_equals_in_process(runs):
    g = load_run(runs['graph'] / 'bag')
    p = load_run(runs['inproc'] / 'bag')
    tg, pg = g.ground_truth.ee_time, g.ground_truth.ee_position
    tp, pp = p.ground_truth.ee_time, p.ground_truth.ee_position
    assert np.array_equal(np.round(tg * 1e9), np.round(tp * 1e9))
    err = np.max(np.linalg.norm(pg - pp, axis=1))
    assert err <= 1e-6, f'graph and in-process differ by {err:.3g} m'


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

        def running() -> bool:
            log = out / 'smoke' / 'udmp_partial' / 'logs' / 'sim_node.log'
            return allocator_pid() is not None and log.exists()

        ut.wait_for(running, 120.0, 'the allocator process')
        time.sleep(0.5)  # let the run get under way: the crash must come mid-run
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
