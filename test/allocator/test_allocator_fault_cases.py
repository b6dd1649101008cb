"""Issue 14, cases 1 and 2: more faults than the allocator can span, and wrong fault reports.

The allocator core in closed loop with the plant's own kernel (Yoerger thrusters,
first-order joint motors, ``allocator_support.run_loop``), on a smooth joint-space plan.
Case 1: thrusters 1-4 fail (x, y and yaw are lost), are restored later. Case 2: a fault
reported for a healthy thruster; a real fault never reported; a real fault reported
late. What each does is in ``docs/robustness.md``; the bounds asserted here are wide
margins around what was measured there (the tests check the behaviour's kind: finite,
within limits, failed actuators at exactly 0, bounded error, recovery).
"""

import allocator_support as s
import numpy as np
import pytest

from uvms_allocator import Allocator, AllocatorConfig

MODEL = s.load_model()
N, P = MODEL.dof, MODEL.n_actuators
Q0 = s.rest_pose(MODEL)
AMP = np.array([0.5, 0.3, 0.2, 0, 0, 0.2, 0.1, -0.1, 0.1])
T = 0.01  # s, the default control period
FOUR = ('thruster_1', 'thruster_2', 'thruster_3', 'thruster_4')


def _plan(alloc: Allocator, duration: float) -> None:
    times, q, qd, qdd = s.smooth_joint_plan(Q0, duration, AMP, 20.0)
    alloc.set_trajectory(0.0, times, q, qd, qdd)


def _in_limits(command: np.ndarray) -> bool:
    return bool(np.all(command >= MODEL.actuator_min) and np.all(command <= MODEL.actuator_max))


def _error(log: s.LoopLog, start: int, stop: int | None = None) -> np.ndarray:
    """Largest |q_d - q| per coordinate over steps [start, stop)."""
    return np.abs(log.q_d[start:stop] - log.q[start:stop]).max(axis=0)


@pytest.fixture(scope='module')
def healthy() -> s.LoopLog:
    alloc = Allocator(MODEL, AllocatorConfig())
    _plan(alloc, 20.0)
    return s.run_loop(MODEL, alloc, Q0, 14.0, keep_outputs=True)


def test_case1_more_faults_than_the_allocator_spans_then_restored():
    alloc = Allocator(MODEL, AllocatorConfig())
    _plan(alloc, 20.0)

    def fail(a, eff):
        for name in FOUR:
            a.report_fault(name, 0.0)
        eff[:4] = 0.0

    def restore(a, eff):
        for name in FOUR:
            a.report_fault(name, 1.0)
        eff[:4] = 1.0

    log = s.run_loop(MODEL, alloc, Q0, 14.0, events={300: fail, 600: restore},
                     keep_outputs=True)
    assert np.all(np.isfinite(log.command)) and all(_in_limits(c) for c in log.command)
    assert np.all(log.command[300:600, :4] == 0.0)  # failed: exactly 0, every step
    during = log.outputs[301:600]
    # graceful degradation, reported: the lost directions named, no safe output
    assert all(o.status.lost_directions for o in during)
    lost = ' '.join(during[-1].status.lost_directions)
    assert all(c in lost for c in ('x', 'y', 'yaw')), lost
    assert not any(o.status.safe_output for o in log.outputs)
    # while degraded: roll and pitch (the top priority) stay bounded (measured 4.2 deg)
    assert np.abs(log.q[300:, 3:5]).max() < np.radians(10.0)
    # restored: lost directions cleared, tracking recovers (5 s after: measured 1.0 cm,
    # against 3.7 cm while degraded; before issue 24: 1.8 cm against 0.47 rad, the
    # lost directions then handled by the weighted law's damping, now by the strict
    # priority)
    assert not log.outputs[610].status.lost_directions
    during, after = _error(log, 300, 600), _error(log, 1100)
    assert np.all(after < 0.03) and after.max() < 0.5 * during.max(), (after, during)


def test_case2_fault_reported_for_a_healthy_thruster(healthy):
    """The allocator believes thruster 1 failed; the plant's is fine: it gets exactly 0,
    the others carry its share, tracking is as good as with a real fault."""
    alloc = Allocator(MODEL, AllocatorConfig())
    _plan(alloc, 20.0)
    log = s.run_loop(MODEL, alloc, Q0, 14.0, keep_outputs=True,
                     events={300: lambda a, _eff: a.report_fault('thruster_1', 0.0)})
    assert np.all(log.command[300:, 0] == 0.0) and np.any(log.command[:300, 0] != 0.0)
    assert all(_in_limits(c) for c in log.command)
    assert not any(o.status.safe_output for o in log.outputs)
    err, reference = _error(log, 350), _error(healthy, 350)
    assert np.all(err <= reference + 0.01), (err, reference)


@pytest.mark.parametrize('delay_steps', [None, 20, 100])
def test_case2_real_fault_never_or_late_reported(healthy, delay_steps):
    """Thrusters 1 and 5 (a bracket) fail in the plant at 3 s; the allocator is told
    never (detection off) or 0.2 s / 1 s later. Unreported, it keeps commanding them
    (the plant gives nothing): the error grows but stays bounded (feedback and
    integral action on the other six), commands stay finite and within limits. Once
    reported they get exactly 0 and tracking recovers."""
    alloc = Allocator(MODEL, AllocatorConfig())
    _plan(alloc, 20.0)

    def fail(_a, eff):
        eff[[0, 4]] = 0.0

    def report(a, _eff):
        a.report_fault('thruster_1', 0.0)
        a.report_fault('thruster_5', 0.0)

    events = {300: fail}
    if delay_steps is not None:
        events[300 + delay_steps] = report
    log = s.run_loop(MODEL, alloc, Q0, 14.0, keep_outputs=True, events=events)
    assert np.all(np.isfinite(log.command)) and all(_in_limits(c) for c in log.command)
    assert not any(o.status.safe_output for o in log.outputs)
    err = _error(log, 300)
    # bounded: 5 cm / 0.1 rad at most (measured: docs/robustness.md, case 2)
    assert np.all(err[:3] < 0.05) and np.all(err[3:] < 0.1), err
    if delay_steps is None:
        assert np.any(log.command[300:, [0, 4]] != 0.0)  # it never learns
    else:
        assert np.all(log.command[300 + delay_steps:, [0, 4]] == 0.0)
        late, reference = _error(log, 900), _error(healthy, 900)
        assert np.all(late <= reference + 0.01), (late, reference)
