"""Block encoders (``StreamEncoders.*_block``) = the per-message encoders, byte for byte.

The twin's bag is encoded a block of control periods at a time; the graph's nodes publish
:class:`uvms_msgs_py.streams.StreamEncoders`' per-message bytes (test_streams.py: those
equal rclpy's canonical CDR of the ``convert`` messages). Oracle here: the per-message
encoder on each row. Values from hypothesis (any float64, NaN payloads and signs, zero
signs, infinities), rotations at and next to Shepperd's branch switches (ties of the
trace and the diagonal, 180 degree turns, signed zeros), NaN entries, and matrices that
make the scalar path raise (the block path must raise the same).
"""

from __future__ import annotations

import math
import struct
from types import SimpleNamespace

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from uvms_msgs_py import cdr, frames, names
from uvms_msgs_py.streams import StreamEncoders
from uvms_msgs_py.wire_blocks import ee_pose_wire_block

ACTUATORS = names.actuator_names(3)
JOINTS = names.joint_names(3)
COORDINATES = ['x', 'y', 'z', 'roll', 'pitch', 'yaw', *JOINTS]
ENC = StreamEncoders(ACTUATORS, JOINTS, COORDINATES)
MAX_STAMP = (2**31 - 1) * 1_000_000_000 + 999_999_999
# NaNs with other bit patterns than numpy's default: sign, payload, signalling
ODD_NANS = [struct.unpack('<d', struct.pack('<Q', bits))[0] for bits in (
    0xFFF8000000000000, 0x7FF8000000000001, 0xFFF0000000000001, 0x7FF4000000000000)]

stamps_st = st.integers(0, MAX_STAMP)
any_float = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.sampled_from(
    [0.0, -0.0, *ODD_NANS]))


def rows_st(width: int, max_rows: int = 8):
    """(stamps, values) of 1..max_rows rows of ``width`` floats."""
    return st.integers(1, max_rows).flatmap(lambda n: st.tuples(
        st.lists(stamps_st, min_size=n, max_size=n),
        st.lists(st.lists(any_float, min_size=width, max_size=width), min_size=n,
                 max_size=n)))


def check_rows(block: np.ndarray, want: list[bytes]) -> None:
    assert block.dtype == np.uint8 and block.shape == (len(want), len(want[0]))
    for k, data in enumerate(want):
        assert block[k].tobytes() == data, f'row {k}'


@settings(max_examples=60, deadline=None)
@given(rows_st(13))
def test_odometry_block(rows):
    stamps, values = np.array(rows[0]), np.array(rows[1])
    check_rows(ENC.odometry_wire_block(stamps, values),
               [ENC.odometry_wire(int(s), v.tolist())
                for s, v in zip(stamps, values, strict=True)])
    check_rows(ENC.clock_block(stamps), [ENC.clock(int(s)) for s in stamps])


@settings(max_examples=60, deadline=None)
@given(rows_st(2 * len(JOINTS)), rows_st(len(ACTUATORS)), rows_st(6))
def test_joint_actuator_wrench_blocks(joints, actuators, wrench):
    stamps, v = np.array(joints[0]), np.array(joints[1])
    n = len(JOINTS)
    check_rows(ENC.joints_block(stamps, v[:, :n], v[:, n:]),
               [ENC.joints(int(s), r[:n], r[n:]) for s, r in zip(stamps, v, strict=True)])
    stamps, v = np.array(actuators[0]), np.array(actuators[1])
    check_rows(ENC.actuators_block(stamps, v), [ENC.actuators(int(s), r)
                                                for s, r in zip(stamps, v, strict=True)])
    stamps, v = np.array(wrench[0]), np.array(wrench[1])
    check_rows(ENC.wrench_block(stamps, v), [ENC.wrench(int(s), r)
                                             for s, r in zip(stamps, v, strict=True)])


@settings(max_examples=60, deadline=None)
@given(rows_st(3 * len(COORDINATES)))
def test_setpoint_block(rows):
    stamps, v = np.array(rows[0]), np.array(rows[1])
    n = len(COORDINATES)
    check_rows(ENC.setpoint_block(stamps, v[:, :n], v[:, n:2 * n], v[:, 2 * n:]),
               [ENC.setpoint(int(s), r[:n], r[n:2 * n], r[2 * n:])
                for s, r in zip(stamps, v, strict=True)])


def branch_rotations() -> list[np.ndarray]:
    """Rotations at Shepperd's branch switches (exact ties), and one ULP off them.

    In the scalar path the matrix is ``T_ENU_NED @ R``; ties of its trace and diagonal:
    180 degree turns about the axes and the diagonals, quarter turns (exact zeros and
    signs), the turn of trace = diagonal (120 degrees about (1, 1, 1)), and each
    perturbed by one ULP in each diagonal entry (the comparison flips).
    """
    base = []
    for axis in ([1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [1, 0, 1], [0, 1, 1],
                 [1, 1, 1], [1, -1, 0], [1, 1, -1]):
        a = np.array(axis, dtype=float) / np.linalg.norm(axis)
        for angle in (math.pi, math.pi / 2, -math.pi / 2, 2 * math.pi / 3, 0.0,
                      math.pi - 1e-9):
            K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
            base.append(np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K)
    base += [np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]),
             np.diag([-1.0, -1.0, 1.0]), frames.T_ENU_NED.copy(), frames.T_FLU_FRD.copy(),
             np.array([[0.0, -0.0, 1.0], [-0.0, -1.0, 0.0], [1.0, 0.0, -0.0]])]
    out = list(base)
    for R in base:
        for i in range(3):
            for direction in (math.inf, -math.inf):
                P = R.copy()
                P[i, i] = math.nextafter(P[i, i], direction)
                out.append(P)
    return out


def ee_reference(positions, rotations) -> list[bytes]:
    return [ENC.ee_pose(0, p, R) for p, R in zip(positions, rotations, strict=True)]


def test_ee_pose_block_at_branch_switches():
    rotations = np.array(branch_rotations())
    n = len(rotations)
    positions = np.random.default_rng(3).normal(size=(n, 3))
    stamps = np.zeros(n, dtype=np.int64)
    check_rows(ENC.ee_pose_block(stamps, positions, rotations),
               ee_reference(positions, rotations))
    # every branch of the scalar function ran (the set would be smaller otherwise)
    branches = set()
    for R in rotations:
        m = (frames.T_ENU_NED @ R).ravel().tolist()
        trace = m[0] + m[4] + m[8]
        branches.add(0 if trace > max(m[0], m[4], m[8]) else 1 if (
            m[0] >= m[4] and m[0] >= m[8]) else 2 if m[4] >= m[8] else 3)
    assert branches == {0, 1, 2, 3}


rotation_st = st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4).filter(
    lambda q: sum(x * x for x in q) > 1e-6)


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(rotation_st, st.lists(any_float, min_size=3, max_size=3),
                          st.lists(st.tuples(st.integers(0, 8), st.sampled_from(
                              [math.nan, *ODD_NANS, math.inf])), max_size=2)),
                min_size=1, max_size=8))
def test_ee_pose_block_random_rotations_and_nan(cases):
    """Random rotations (quaternion -> matrix) and positions, some entries NaN or inf."""
    positions, rotations = [], []
    for quat, pos, bad in cases:
        R = frames.rotation_from_quaternion(quat)
        for index, value in bad:
            R[index // 3, index % 3] = value
        positions.append(pos)
        rotations.append(R)
    P, R = np.array(positions, dtype=float), np.array(rotations)
    got = ENC.ee_pose_block(np.arange(len(P)), P, R)
    want = [ENC.ee_pose(k, p, r) for k, (p, r) in enumerate(zip(P, R, strict=True))]
    check_rows(got, want)


@settings(max_examples=100, deadline=None)
@given(st.lists(st.lists(any_float, min_size=9, max_size=9), min_size=1, max_size=6))
def test_ee_pose_block_any_matrix_raises_as_the_scalar_path(matrices):
    """Any 3x3 floats: the same bytes, or the same exception as the per-message path."""
    R = np.array(matrices).reshape(-1, 3, 3)
    P = np.zeros((len(R), 3))
    want, error = [], None
    for r in R:
        try:
            want.append(frames.ee_pose_values_ned_to_enu(np.zeros(3), r))
        except (ValueError, ZeroDivisionError) as exc:
            error = type(exc)
            break
    if error is not None:
        with pytest.raises(error):
            ee_pose_wire_block(P, R)
    else:
        got = ee_pose_wire_block(P, R)
        assert got.view(np.uint64).tolist() == np.array(want).view(np.uint64).tolist()


def test_pack_block_checks_its_input():
    enc = cdr.odometry()
    with pytest.raises(ValueError, match=r'shape \(2, 13\)'):
        enc.pack_block(np.array([0, 1]), np.zeros((2, 12)))
    with pytest.raises(ValueError, match='>= 0 ns'):
        enc.pack_block(np.array([-1]), np.zeros((1, 13)))
    with pytest.raises(ValueError, match='int32'):
        enc.pack_block(np.array([MAX_STAMP + 1]), np.zeros((1, 13)))
    with pytest.raises(ValueError, match='integer'):
        enc.pack_block(np.array([0.5]), np.zeros((1, 13)))
    assert enc.pack_block(np.array([], dtype=np.int64), np.zeros((0, 13))).shape == (
        0, enc.size)
    with pytest.raises(ValueError, match=r'\(2, 3\) joint positions'):
        ENC.joints_block(np.array([0, 1]), np.zeros((2, 2)), np.zeros((2, 3)))
    with pytest.raises(ValueError, match='wrench_frd'):
        ENC.wrench_block(np.array([0]), np.zeros((1, 5)))
    with pytest.raises(ValueError, match='rotations'):
        ENC.ee_pose_block(np.array([0]), np.zeros((1, 3)), np.zeros((1, 3)))


# --- the twin's recorder: its blocks = the per-period messages it wrote before ------------
def per_period_reference(enc: StreamEncoders, model, stamp_ns, odom_m, q_m, w_m, q_t, w_t,
                         pose_t, applied, out) -> list[bytes]:
    """The twin's former per-period path (one StreamEncoders call a message)."""
    sp = out.setpoint
    return [enc.clock(stamp_ns), enc.odometry_wire(stamp_ns, odom_m),
            enc.joints(stamp_ns, q_m[6:], w_m[6:]),
            enc.ee_pose(stamp_ns, *model.end_effector_pose(q_m)),
            enc.odometry(stamp_ns, q_t[:6], w_t[:6]), enc.joints(stamp_ns, q_t[6:], w_t[6:]),
            enc.ee_pose(stamp_ns, *pose_t), enc.actuators(stamp_ns, applied),
            enc.actuators(stamp_ns, out.command), enc.actuators(stamp_ns, out.demand),
            enc.setpoint(stamp_ns, sp[0], sp[1], sp[2]), enc.wrench(stamp_ns, out.wrench)]


def test_step_recorder_blocks_equal_the_per_period_messages():
    from uvms_bringup.cores import StepRecorder
    from uvms_model import UvmsModel
    from uvms_msgs_py import convert
    from uvms_msgs_py.paths import model_config_path

    model = UvmsModel.from_yaml(model_config_path())
    acts = tuple(model.actuator_names)
    cores = SimpleNamespace(actuator_names=acts, n_joints=model.n_joints, plant_model=model)
    enc = StreamEncoders(acts, names.joint_names(model.n_joints), model.coordinate_names)
    rec = StepRecorder(cores, block_periods=7)  # type: ignore[arg-type]
    rng = np.random.default_rng(8)
    dof, p = model.dof, len(acts)
    want: list[list[bytes]] = []
    stamps, ee_true = [], []
    for k in range(10):
        q_m, w_m = rng.uniform(-3, 3, dof), rng.normal(size=dof)
        q_t, w_t = q_m + rng.normal(size=dof) * 1e-3, w_m + rng.normal(size=dof) * 1e-3
        if k == 4:  # quarter-turn attitudes: exact zeros in the rotation
            q_m[3:6] = q_t[3:6] = (math.pi / 2, 0.0, -math.pi)
        out = SimpleNamespace(command=rng.normal(size=p), demand=rng.normal(size=p),
                              wrench=rng.normal(size=6), setpoint=tuple(
                                  rng.normal(size=dof) for _ in range(4)))
        if k == 5:
            out.demand[2] = math.nan
        applied = rng.normal(size=p)
        stamp_ns = convert.time_to_ns(k * 0.01)
        odom_m = convert.odometry_wire(q_m[:6], w_m[:6])
        pose_t = model.end_effector_pose(q_t)
        want.append(per_period_reference(enc, model, stamp_ns, odom_m, q_m, w_m, q_t, w_t,
                                         pose_t, applied, out))
        ee_true.append(pose_t[0])
        stamps.append(stamp_ns)
        full = rec.record(stamp_ns, odom_m, q_m, w_m, q_t, w_t, applied, out)
        assert full is (k == 6)
        # the recorder copied the values: changing the caller's arrays changes nothing
        out.command[:] = out.demand[:] = q_m[:] = 1e9
        if full:
            with pytest.raises(RuntimeError, match='full'):
                rec.record(stamp_ns, odom_m, q_m, w_m, q_t, w_t, applied, out)
            first = rec.take()
    assert rec.pending == 3
    second = rec.take()
    got_stamps = np.concatenate([first.stamps_ns, second.stamps_ns])
    assert got_stamps.tolist() == stamps and rec.pending == 0
    got_ee = np.concatenate([first.ee_true, second.ee_true])
    assert got_ee.tobytes() == np.array(ee_true).tobytes()
    for i in range(len(rec.topics)):
        rows = np.concatenate([first.payloads[i], second.payloads[i]])
        assert [r.tobytes() for r in rows] == [w[i] for w in want], rec.topics[i]
