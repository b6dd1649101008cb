"""Case 5 on the recorder's side (issue 14): bad messages are recorded as they came.

The recorder subscribes to every contract topic and stores what it reads, bad values
included, by design (a bag is the evidence of what was on the wire). What must hold is
that nothing downstream breaks on them: ``load_run`` and ``uvms report`` skip what the
contract's decoder refuses and count it per topic (``malformed``), a stamp far out of
sequence is an outlier of the loss check, not hundreds of "lost" periods, and every other
number is the number of the same bag without the bad messages.
"""

from __future__ import annotations

import math

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
import numpy as np
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
import synthbag
from trajectory_msgs.msg import JointTrajectory

from uvms_bringup import metrics as mt
from uvms_bringup import report
from uvms_bringup.rundata import load_run
from uvms_msgs_py import convert, names

AT = 150  # the bad messages are written after sample 150 (t = 3 s)
T_BAD = AT / synthbag.RATE_HZ
NS = 10**9


def _stamp(t: float) -> Time:
    return convert.time_to_msg(t)


def _odometry(t: float, *, x: float = 0.0, qw: float = 1.0, qx: float = 0.0) -> Odometry:
    msg = convert.odometry_to_msg(np.zeros(6), np.zeros(6), _stamp(t))
    msg.pose.pose.position.x = x
    msg.pose.pose.orientation.x, msg.pose.pose.orientation.y = qx, 0.0
    msg.pose.pose.orientation.z, msg.pose.pose.orientation.w = 0.0, qw
    return msg


def _joints(t: float, name: list[str], position: list[float]) -> JointState:
    msg = JointState(name=name, position=position)
    msg.header.stamp = _stamp(t)
    msg.velocity = [math.nan] * len(position)  # never empty: rosbags cannot read float64[0]
    msg.effort = [math.nan] * len(position)
    return msg


def _pose(t: float, *, x: float = 2.0, q: tuple = (0.0, 0.0, 0.0, 1.0)) -> PoseStamped:
    msg = PoseStamped()
    msg.header.stamp = _stamp(t)
    msg.pose.position.x = x
    o = msg.pose.orientation
    o.x, o.y, o.z, o.w = q
    return msg


def _no_point(t: float) -> JointTrajectory:
    msg = JointTrajectory(joint_names=['a'])  # a setpoint without its one point
    msg.header.stamp = _stamp(t)
    return msg


def bad_messages() -> tuple[list[tuple], dict[str, int]]:
    """Return the bad messages and, per topic, how many the decoder must refuse."""
    act = list(synthbag.ACTUATORS)
    jn = names.joint_names(3)
    t = T_BAD
    malformed = [  # refused by the contract's decoder: skipped and counted
        (names.GROUND_TRUTH_ODOMETRY_TOPIC, _odometry(t, qw=0.0)),  # zero quaternion
        (names.GROUND_TRUTH_ODOMETRY_TOPIC, _odometry(t, qw=2.0)),  # not a unit quaternion
        (names.GROUND_TRUTH_ODOMETRY_TOPIC, _odometry(t, x=math.nan)),
        (names.GROUND_TRUTH_JOINTS_TOPIC, _joints(t, jn[:1], [1.0, 2.0])),  # lengths differ
        (names.GROUND_TRUTH_JOINTS_TOPIC, _joints(t, ['elbow', 'wrist', 'x'], [0.0] * 3)),
        (names.GROUND_TRUTH_JOINTS_TOPIC, _joints(t, [], [])),  # no names
        (names.GROUND_TRUTH_END_EFFECTOR_TOPIC, _pose(t, q=(0.0, 0.0, 0.0, 0.0))),
        (names.ACTUATORS_COMMAND_TOPIC, _joints(t, [f'nope_{k}' for k in range(11)],
                                                [0.0] * 11)),
        (names.ACTUATORS_COMMAND_TOPIC, _joints(t, act, [1.0] * 3)),  # too few values
        (names.ACTUATORS_APPLIED_TOPIC, _joints(t, act + act[:1], [0.0] * 12)),  # a name twice
        (names.REFERENCE_SETPOINT_TOPIC, _no_point(t)),
    ]
    valued = [  # decodable, values bad or stamps out of sequence: recorded and scored as is
        (names.GROUND_TRUTH_END_EFFECTOR_TOPIC, _pose(1e7)),  # a stamp in the future
        (names.GROUND_TRUTH_END_EFFECTOR_TOPIC, _pose(0.5)),  # ... and one in the past
        (names.ACTUATORS_APPLIED_TOPIC,
         convert.actuators_to_msg(act, np.zeros(11), _stamp(t + 1e7))),
        (names.CLOCK_TOPIC, Clock(clock=_stamp(1.0))),  # the clock jumps backwards
        (names.DIAGNOSTICS_TOPIC, DiagnosticArray(status=[DiagnosticStatus(
            name='/sim_node', values=[KeyValue(key='published.x', value='many')])])),
    ]
    counts: dict[str, int] = {}
    for topic, _ in malformed:
        counts[topic] = counts.get(topic, 0) + 1
    extra = []
    for topic, msg in malformed + valued:
        st = getattr(getattr(msg, 'header', None), 'stamp', None) or getattr(msg, 'clock', None)
        stamp_ns = st.sec * NS + st.nanosec if st is not None else int(t * NS)
        extra.append((AT, topic, msg, stamp_ns))
    return extra, counts


def test_report_skips_and_counts_what_it_cannot_decode(tmp_path):
    clean_bag, bad_bag = tmp_path / 'clean', tmp_path / 'bad'
    synthbag.write_synthetic_bag(clean_bag)
    extra, malformed = bad_messages()
    synthbag.write_synthetic_bag(bad_bag, extra=tuple(extra))

    clean, bad = load_run(clean_bag), load_run(bad_bag)
    assert bad.malformed.counts == malformed
    for topic, reason in bad.malformed.reasons.items():
        assert reason.startswith(f't = {T_BAD:.3f} s: '), (topic, reason)
    assert not clean.malformed.counts

    m0, m1 = report.compute_metrics(clean), report.compute_metrics(bad)
    assert m1['malformed_messages'] == sum(malformed.values())
    assert set(m1['malformed']) == set(malformed)
    # The stamps out of sequence are outliers of the loss check, not lost periods.
    assert m1['lost_messages'] == m0['lost_messages'] == 0
    ee = m1['messages'][names.GROUND_TRUTH_END_EFFECTOR_TOPIC]
    # A bag is read in stamp order: the future pose (after the last /clock) is an outlier,
    # the past one (0.5 s, a grid point) a repeat of its stamp.
    ee0 = m0['messages'][names.GROUND_TRUTH_END_EFFECTOR_TOPIC]
    assert ee['outliers'] == 1 and ee['grid_gaps'] == 0
    assert ee['repeats'] == ee0['repeats'] + 2  # the past pose and the zero-quaternion one
    # The valid samples are scored as without the bad messages: a refused message never
    # takes the place of the valid one of its stamp, the future/past poses have no
    # odometry or joints of their stamp and are not ground-truth samples.
    for key in ('ee_rms_error_m', 'ee_max_error_m', 'ee_after_fault_rms_error_m',
                'ee_rms_path_distance_m', 'limit_violations', 'vehicle_travel_m',
                'actuator_energy_J'):
        assert m1[key] == m0[key], key
    assert np.array_equal(bad.ground_truth.t, clean.ground_truth.t)
    assert np.array_equal(bad.command.effort, clean.command.effort)
    # the future-stamped applied sample is an extra sample; every other one is unchanged
    keep = bad.applied.t < 1e6
    assert np.array_equal(bad.applied.effort[keep], clean.applied.effort)
    # the report's table names the skipped messages
    rows = dict(report.table_rows([m1]))
    assert names.ACTUATORS_COMMAND_TOPIC in rows['malformed messages (skipped)'][0]


def test_grid_check_outliers_closed_form():
    T = 10_000_000
    on_time = np.arange(100, dtype=np.int64) * T
    future = np.insert(on_time, 50, 10**16)  # one stamp in the future among on-time ones
    past = np.insert(on_time, 50, 3 * T)  # one in the past
    for stamps in (future, past):
        g = mt.grid_gaps(stamps)
        assert (g.period_ns, g.missing, g.outliers, g.out_of_order) == (T, 0, 1, 0)
    # a real gap stays a gap (the stamp after it is on time again: no outlier)
    gap = np.delete(on_time, [40, 41, 42])
    g = mt.grid_gaps(gap)
    assert (g.missing, g.outliers) == (3, 0) and g.gap_starts_ns.tolist() == [39 * T]
    # a jump backwards that stays (a reset to t = 0) is out of order, not an outlier
    reset = np.concatenate([on_time, on_time[:10]])
    g = mt.grid_gaps(reset)
    assert (g.missing, g.out_of_order) == (0, 1)
    # an off-grid stamp does not halve the grid (the median step is the period)
    off = np.insert(on_time, 50, 49 * T + T // 2)
    assert mt.grid_gaps(off).period_ns == T and mt.grid_gaps(off).missing == 0
