"""Supervision of the graph run: a node that stops answering fails the run, naming it.

The rules (:class:`uvms_bringup.harness.Supervisor`) are checked on scripted heartbeats
(no ROS graph, times given); the slow tests SIGSTOP one real node of a lockstep
``uvms run`` each and check that the run fails with that node's name, leaves no process
and keeps a readable bag (``docs/robustness.md``, "Supervision").
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import signal
import subprocess
import time

import pytest
import uvms_testing as ut

from uvms_bringup import harness
from uvms_msgs_py import names

NODES = (names.RECORDER_NODE, names.SIM_NODE, names.PLANNER_NODE, names.ALLOCATOR_NODE)
BOUND = 4.5
CONFIRM = 0.5


def sim(t: float, paused: float | None = None, missed: int = 0,
        silent: bool = False) -> tuple[str, dict[str, str]]:
    return ('lockstep: running', {'sim_time_s': f'{t:.3f}', 'missed_deadlines': str(missed),
                                  'paused_at_s': 'none' if paused is None else repr(paused),
                                  'controller_silent': 'yes' if silent else 'no'})


OTHER = ('ok', {})


def beat(sup: harness.Supervisor, now: float, skip: tuple[str, ...] = (),
         sim_status: tuple[str, dict[str, str]] | None = None) -> None:
    for node in NODES:
        if node in skip:
            continue
        sup.heard(node, sim_status or sim(now) if node == names.SIM_NODE else OTHER, now)


def failure(sup: harness.Supervisor) -> harness.NodeHungError | None:
    try:
        sup.check(0.0)
    except harness.NodeHungError as exc:
        return exc
    return None


def test_bound_is_the_sum_of_heartbeat_watchdog_period_and_margin():
    assert harness.supervision_bound_s(0.01, 1.0) == pytest.approx(1.0 + 1.0 + 0.01 + 2.0)
    assert harness.supervision_bound_s(0.02, 0.2, 0.5, 1.0) == pytest.approx(1.72)
    with pytest.raises(ValueError, match='watchdog_s'):
        harness.supervision_bound_s(0.01, float('nan'))


@pytest.mark.parametrize('stopped', NODES)
def test_a_silent_node_is_named_once_its_silence_passes_the_bound(stopped):
    sup = harness.Supervisor(NODES, BOUND, lockstep=True)
    sup.arm(0.0)
    for k in range(11):  # every node at 1 Hz, sim time advancing
        beat(sup, float(k))
    assert failure(sup) is None
    last = 10.0
    now = last
    while failure(sup) is None and now < last + 20:
        now += 0.5
        beat(sup, now, skip=(stopped,))
    exc = failure(sup)
    assert exc is not None and exc.node == stopped, exc
    assert f'node {stopped} stopped' in str(exc)
    # not before its silence passed the bound and stayed so for CONFIRM (the heartbeat
    # rule), and at the first heartbeat of another node after that
    assert BOUND + CONFIRM < now - last <= BOUND + CONFIRM + 0.5
    assert sup.summary()['hung'] == stopped


def test_a_starved_harness_reading_a_backlog_blames_nobody():
    """The harness itself got no CPU for 10 s, then reads every node's queued heartbeats
    within a millisecond (in the order they were sent): no node was silent."""
    sup = harness.Supervisor(NODES, BOUND, lockstep=True)
    sup.arm(0.0)
    beat(sup, 0.0)
    backlog_at = 10.0
    for k in range(1, 11):  # ten rounds of heartbeats, all received at t = 10.0x
        for node in NODES:
            sup.heard(node, sim(float(k)) if node == names.SIM_NODE else OTHER,
                      backlog_at + 1e-4 * k)
    assert failure(sup) is None
    sup.check(backlog_at + 0.01)  # the main thread's check: nothing raised


def test_sim_time_that_stops_advancing_names_the_simulator_unless_paused():
    sup = harness.Supervisor(NODES, BOUND, lockstep=True)
    sup.arm(0.0)
    for k in range(20):  # paused at t = 3.0 for 20 s (the harness plays events): fine
        beat(sup, float(k), sim_status=sim(3.0, paused=3.0))
    assert failure(sup) is None
    k = 20
    while failure(sup) is None and k < 40:  # running, but t stays 3.0
        beat(sup, float(k), sim_status=sim(3.0))
        k += 1
    exc = failure(sup)
    assert exc is not None and exc.node == names.SIM_NODE and 'sim time' in str(exc)
    assert BOUND + CONFIRM < (k - 1) - 19 <= BOUND + CONFIRM + 1


def test_lockstep_missed_deadlines_that_keep_rising_name_the_allocator():
    sup = harness.Supervisor(NODES, BOUND, lockstep=True)
    sup.arm(0.0)
    for k in range(10):  # two missed deadlines early on, then none: no failure
        beat(sup, float(k), sim_status=sim(0.1 * k, missed=min(k, 2)))
    assert failure(sup) is None
    k = 10
    while failure(sup) is None and k < 40:  # one more each second: no command comes
        beat(sup, float(k), sim_status=sim(0.1 * k, missed=2 + (k - 9)))
        k += 1
    exc = failure(sup)
    assert exc is not None and exc.node == names.ALLOCATOR_NODE, exc
    assert 'missed deadlines' in str(exc)
    assert sup.missed_deadlines == 2 + (k - 1 - 9)


def test_realtime_silent_controller_names_the_allocator():
    sup = harness.Supervisor(NODES, BOUND, lockstep=False)
    sup.arm(0.0)
    for k in range(10):  # real time: missed deadlines alone are no hang
        beat(sup, float(k), sim_status=sim(float(k), missed=3 * k))
    assert failure(sup) is None
    k = 10
    while failure(sup) is None and k < 40:
        beat(sup, float(k), sim_status=sim(float(k), missed=30, silent=True))
        k += 1
    exc = failure(sup)
    assert exc is not None and exc.node == names.ALLOCATOR_NODE and 'controller_silent' in str(exc)


def test_a_graph_that_falls_silent_fails_the_run_without_a_name():
    sup = harness.Supervisor(NODES, BOUND, lockstep=True, silent_graph_s=30.0)
    sup.arm(0.0)
    beat(sup, 1.0)
    sup.check(30.5)
    with pytest.raises(harness.RunError, match='no node answered'):
        sup.check(31.5)


def test_nothing_is_judged_before_the_loop_starts():
    sup = harness.Supervisor(NODES, BOUND, lockstep=True)
    beat(sup, 0.0)
    for k in range(1, 60):  # planning: only the simulator heard, for a minute
        sup.heard(names.SIM_NODE, sim(0.0), float(k))
    assert failure(sup) is None
    sup.arm(60.0)  # silences count from the start of the loop
    beat(sup, 61.0)
    assert failure(sup) is None


def test_pause_is_read_from_the_structured_key():
    assert harness.paused_at(('lockstep: paused at t = 1.0 s', {'paused_at_s': 'none'})) is None
    assert harness.paused_at(('anything', {'paused_at_s': '2.5'})) == 2.5
    assert harness.paused_at(('lockstep: paused at t = 1.0 s', {})) is None
    assert harness.paused_at(None) is None


def test_verdict_names_missed_deadlines():
    assert harness.verdict(0, 1000, lockstep=False).startswith('ok')
    text = harness.verdict(29, 1000, lockstep=False)
    assert text.startswith('MISSED DEADLINES: 29 of 1000 periods (2.90 %)'), text
    assert 'stale command' in text


# --- the real graph ----------------------------------------------------------------------
SMOKE = ut.REPO / 'config' / 'scenarios' / 'smoke.yaml'


def _scenario(tmp_path: Path, timing: str = 'lockstep', periods: str = '0.25') -> Path:
    """The smoke scenario, 10 s of the square instead of 1 s (the node stops mid-run)."""
    text = SMOKE.read_text()
    assert 'duration_periods: 0.025' in text and 'timing: lockstep' in text
    path = tmp_path / 'scenario' / 'smoke.yaml'
    path.parent.mkdir(exist_ok=True)
    path.write_text(text.replace('duration_periods: 0.025', f'duration_periods: {periods}')
                    .replace('timing: lockstep', f'timing: {timing}'))
    return path


def _pids(pattern: str) -> list[int]:
    ps = subprocess.run(['pgrep', '-f', pattern], capture_output=True, text=True)
    return [int(p) for p in ps.stdout.split()]


def _start(scenario: Path, out: Path, *extra: str) -> subprocess.Popen:
    env = ut.setup_bash_env(ut.install_base())
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONUNBUFFERED'] = '1'
    return subprocess.Popen(['uvms', 'run', str(scenario), '--out', str(out), '--no-progress',
                             *extra], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)


def _wait_for_loop(proc: subprocess.Popen, marker: str = 'running to t =') -> list[str]:
    lines = []
    for line in proc.stdout:
        lines.append(line)
        if marker in line:
            return lines
    raise AssertionError('the run never started its loop:\n' + ''.join(lines)
                         + proc.stderr.read())


@pytest.mark.slow
@pytest.mark.timeout(400)
@pytest.mark.parametrize('node', NODES)
def test_sigstop_of_one_node_fails_the_run_naming_it(tmp_path: Path, node: str):
    out = tmp_path / 'out'
    run_dir = out / 'smoke' / 'udmp_partial'
    # A stopped planner does not stall the loop (it idles after its plan): the run must
    # outlast the bound however fast the loop is (about 60 s of sim time, >= 8 s wall
    # at the fastest lockstep seen, 7x); the others stall it, 10 s of sim time suffice.
    periods = '1.5' if node == names.PLANNER_NODE else '0.25'
    proc = _start(_scenario(tmp_path, periods=periods), out)
    try:
        head = _wait_for_loop(proc)
        pid = _pids(str(run_dir / 'params' / f'{node}.yaml'))
        assert len(pid) == 1, pid
        os.kill(pid[0], signal.SIGSTOP)
        t0 = time.monotonic()
        stdout, stderr = proc.communicate(timeout=120)
        took = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    text = ''.join(head) + stdout + stderr
    print(f'SIGSTOP {node}: uvms run exited {proc.returncode} after {took:.2f} s')
    assert proc.returncode == 1, text
    assert f'node {node} stopped' in stderr, text  # the supervision, not a timeout
    assert _pids(str(run_dir)) == [], 'a node process is left'
    info = json.loads((run_dir / 'run.json').read_text())
    assert info['supervision']['hung'] == node, info['supervision']
    assert info['verdict'].startswith('FAILED: node ' + node), info['verdict']
    # the recorder was stopped cleanly (continued first when it was the one stopped):
    # the bag has its metadata and reads
    assert info['exit_codes'][names.RECORDER_NODE] == 0, info['exit_codes']
    from rosbags.highlevel import AnyReader

    with AnyReader([run_dir / 'bag']) as reader:
        topics = {c.topic for c in reader.connections}
        assert reader.message_count > 0 and names.ACTUATORS_APPLIED_TOPIC in topics


@pytest.mark.slow
@pytest.mark.timeout(400)
def test_realtime_missed_deadlines_show_in_the_verdict_and_can_fail_the_run(tmp_path: Path):
    """The allocator is stopped for 0.6 s of a real-time run: the periods in that time run
    on a stale command; the run completes (0.6 s is far below the supervision bound), its
    verdict and run.json count them, and --fail-on-missed-deadlines turns them into exit 1.
    """
    out = tmp_path / 'out'
    run_dir = out / 'smoke' / 'udmp_partial'
    proc = _start(_scenario(tmp_path, timing='realtime', periods='0.1'), out,
                  '--fail-on-missed-deadlines')
    try:
        head = _wait_for_loop(proc, 'real-time loop running from t = 0')
        pid = _pids(str(run_dir / 'params' / f'{names.ALLOCATOR_NODE}.yaml'))
        assert len(pid) == 1, pid
        time.sleep(0.5)  # the stimulus mid-run (sim time runs from the line above) ...
        os.kill(pid[0], signal.SIGSTOP)
        time.sleep(0.6)  # ... a stalled allocator: 60 periods at 100 Hz, below its 1 s timeout
        os.kill(pid[0], signal.SIGCONT)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    text = ''.join(head) + stdout + stderr
    assert proc.returncode == 1, text
    assert 'MISSED DEADLINES' in stderr and '--fail-on-missed-deadlines' in stderr, text
    assert 'MISSED DEADLINES' in text.split('running to t =')[1]  # the run's own line too
    info = json.loads((run_dir / 'run.json').read_text())
    assert info['error'] is None and info['missed_deadlines'] >= 10, info
    assert info['verdict'].startswith(f'MISSED DEADLINES: {info["missed_deadlines"]} of ')
    assert info['missed_deadlines'] == int(
        info['final_status'][names.SIM_NODE]['missed_deadlines'])
