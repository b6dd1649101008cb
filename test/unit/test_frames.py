"""NED/FRD <-> ENU/FLU conversions: known values and round trips (no ROS graph)."""

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from uvms_msgs_py import frames

RNG = np.random.default_rng(20240602)


def random_eta(n: int) -> np.ndarray:
    eta = np.empty((n, 6))
    eta[:, :3] = RNG.uniform(-50, 50, (n, 3))
    eta[:, 3] = RNG.uniform(-np.pi + 1e-6, np.pi, n)
    eta[:, 4] = RNG.uniform(-np.pi / 2 + 1e-3, np.pi / 2 - 1e-3, n)
    eta[:, 5] = RNG.uniform(-np.pi + 1e-6, np.pi, n)
    return eta


def test_north_is_enu_plus_y_and_down_is_enu_minus_z():
    np.testing.assert_array_equal(frames.ned_to_enu([1.0, 0.0, 0.0]), [0.0, 1.0, 0.0])
    np.testing.assert_array_equal(frames.ned_to_enu([0.0, 1.0, 0.0]), [1.0, 0.0, 0.0])
    np.testing.assert_array_equal(frames.ned_to_enu([0.0, 0.0, 1.0]), [0.0, 0.0, -1.0])


def test_body_right_is_flu_minus_y_and_down_is_minus_z():
    np.testing.assert_array_equal(frames.frd_to_flu([1.0, 2.0, 3.0]), [1.0, -2.0, -3.0])
    np.testing.assert_array_equal(
        frames.body6_frd_to_flu([1, 2, 3, 4, 5, 6]), [1, -2, -3, 4, -5, -6]
    )


@pytest.mark.parametrize(
    ('yaw_ned', 'yaw_enu'),
    [(0.0, np.pi / 2), (np.pi / 2, 0.0), (np.pi, -np.pi / 2), (-np.pi / 2, np.pi)],
)
def test_heading_known_values(yaw_ned, yaw_enu):
    # NED yaw 0 faces north, which is ENU yaw +pi/2; NED yaw +pi/2 (east) is ENU yaw 0.
    _, q = frames.pose_ned_to_enu([0, 0, 0, 0, 0, yaw_ned])
    rpy_enu = frames.euler_from_rotation(frames.rotation_from_quaternion(q))
    assert rpy_enu[:2] == pytest.approx([0.0, 0.0], abs=1e-12)
    assert frames.wrap_angle(rpy_enu[2] - yaw_enu) == pytest.approx(0.0, abs=1e-12)


def test_pitch_up_in_ned_is_pitch_up_in_enu():
    # Positive pitch (Fossen) raises the bow: forward axis points up, i.e. ENU z > 0.
    _, q = frames.pose_ned_to_enu([0, 0, 0, 0, 0.3, 0])
    forward_enu = frames.rotation_from_quaternion(q)[:, 0]
    assert forward_enu[2] == pytest.approx(np.sin(0.3))
    assert forward_enu[1] == pytest.approx(np.cos(0.3))  # still heading north


def test_starboard_roll_known_value():
    # Positive roll (Fossen) lowers the starboard side: the FRD y axis gets +down.
    R = frames.rotation_from_euler(0.2, 0.0, 0.0)
    assert R[2, 1] == pytest.approx(np.sin(0.2))


def test_rotation_from_euler_matches_scipy_zyx():
    from scipy.spatial.transform import Rotation

    for roll, pitch, yaw in random_eta(50)[:, 3:]:
        expected = Rotation.from_euler('ZYX', [yaw, pitch, roll]).as_matrix()
        np.testing.assert_allclose(frames.rotation_from_euler(roll, pitch, yaw), expected,
                                   atol=1e-14)


def test_change_of_basis_matrices_are_proper_involutions():
    for T in (frames.T_ENU_NED, frames.T_FLU_FRD):
        np.testing.assert_array_equal(T @ T, np.eye(3))
        assert np.linalg.det(T) == pytest.approx(1.0)


def test_vector_round_trips():
    p = RNG.normal(size=(20, 3))
    np.testing.assert_array_equal(frames.enu_to_ned(frames.ned_to_enu(p)), p)
    np.testing.assert_array_equal(frames.flu_to_frd(frames.frd_to_flu(p)), p)
    nu = RNG.normal(size=(20, 6))
    np.testing.assert_array_equal(frames.body6_flu_to_frd(frames.body6_frd_to_flu(nu)), nu)


def test_pose_round_trip():
    for eta in random_eta(200):
        p, q = frames.pose_ned_to_enu(eta)
        assert np.linalg.norm(q) == pytest.approx(1.0)
        assert q[3] >= 0.0
        back = frames.pose_enu_to_ned(p, q)
        np.testing.assert_allclose(back[:3], eta[:3], atol=1e-12)
        np.testing.assert_allclose(frames.wrap_angle(back[3:] - eta[3:]), 0.0, atol=1e-9)


def test_quaternion_round_trip_all_branches():
    # Rotations near pi about each axis exercise every branch of Shepperd's method.
    angles = [(0.0, 0.0, 0.0), (np.pi - 1e-3, 0, 0), (0, np.pi / 2 - 1e-3, 0),
              (0, 0, np.pi - 1e-3), (3.0, 1.2, -2.9)]
    for roll, pitch, yaw in [*angles, *random_eta(100)[:, 3:]]:
        R = frames.rotation_from_euler(roll, pitch, yaw)
        q = frames.quaternion_from_rotation(R)
        np.testing.assert_allclose(frames.rotation_from_quaternion(q), R, atol=1e-12)


def test_attitude_conversion_maps_vectors_consistently():
    # R_enu_flu @ v_flu must equal T @ (R_ned_frd @ v_frd) for any body vector.
    for eta in random_eta(20):
        R_ned = frames.rotation_from_euler(*eta[3:])
        R_enu = frames.rotation_ned_frd_to_enu_flu(R_ned)
        v_frd = RNG.normal(size=3)
        np.testing.assert_allclose(
            R_enu @ frames.frd_to_flu(v_frd), frames.ned_to_enu(R_ned @ v_frd), atol=1e-12
        )
        np.testing.assert_allclose(frames.rotation_enu_flu_to_ned_frd(R_enu), R_ned, atol=1e-15)


def test_bad_shapes_name_the_argument():
    with pytest.raises(ValueError, match='p_ned'):
        frames.ned_to_enu([1.0, 2.0])
    with pytest.raises(ValueError, match='eta'):
        frames.pose_ned_to_enu([0.0] * 5)
    with pytest.raises(ValueError, match='q_xyzw'):
        frames.rotation_from_quaternion([0.0, 0.0, 0.0, 0.0])


def test_wrap_angle():
    assert frames.wrap_angle(3 * np.pi) == pytest.approx(np.pi)
    assert frames.wrap_angle(-np.pi) == pytest.approx(np.pi)
    np.testing.assert_allclose(frames.wrap_angle(np.array([0.1, 2 * np.pi + 0.1])), [0.1, 0.1])


def test_scalar_quaternion_path_matches_matrix_path():
    for roll, pitch, yaw in random_eta(100)[:, 3:]:
        R = frames.rotation_from_euler(roll, pitch, yaw)
        q = np.array(frames.quaternion_from_euler(roll, pitch, yaw))
        q_matrix = frames.quaternion_from_rotation(R)
        np.testing.assert_allclose(q * np.sign(q[3]), q_matrix, atol=1e-12)
        np.testing.assert_allclose(frames.euler_from_quaternion(tuple(q)),
                                   frames.euler_from_rotation(R), atol=1e-9)
        _, q_enu = frames.pose_ned_to_enu([0, 0, 0, roll, pitch, yaw])
        np.testing.assert_allclose(frames.rotation_from_quaternion(q_enu),
                                   frames.rotation_ned_frd_to_enu_flu(R), atol=1e-12)


# --- the scalar per-message path (frames.quaternion_from_matrix, *_values_*) --------------
def reference_quaternion_from_rotation(R: np.ndarray) -> np.ndarray:
    """The numpy implementation the scalar one replaced (Shepperd, np.linalg.norm)."""
    m00, m11, m22 = R[0, 0], R[1, 1], R[2, 2]
    trace = m00 + m11 + m22
    if trace > max(m00, m11, m22):
        s = 2.0 * np.sqrt(1.0 + trace)
        q = [(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s,
             0.25 * s]
    elif m00 >= m11 and m00 >= m22:
        s = 2.0 * np.sqrt(1.0 + m00 - m11 - m22)
        q = [0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s,
             (R[2, 1] - R[1, 2]) / s]
    elif m11 >= m22:
        s = 2.0 * np.sqrt(1.0 - m00 + m11 - m22)
        q = [(R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s,
             (R[0, 2] - R[2, 0]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 - m00 - m11 + m22)
        q = [(R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s,
             (R[1, 0] - R[0, 1]) / s]
    quat = np.asarray(q, dtype=np.float64)
    quat /= np.linalg.norm(quat)
    return -quat if quat[3] < 0.0 else quat


def edge_rotations():
    """Matrices with exact zeros, +-0.0 entries and every Shepperd branch (rounded ones
    need not be rotations: the bit-for-bit checks hold for any input)."""
    import itertools

    angles = [0.0, -0.0, np.pi / 2, -np.pi / 2, np.pi, -np.pi, np.pi / 4]
    for rpy in itertools.product(angles, repeat=3):
        R = frames.rotation_from_euler(*rpy)
        yield R
        yield np.round(R)  # exact 0 / +-1 entries, signed zeros
        yield -np.round(R) * np.array([1.0, 1.0, -1.0])


def test_quaternion_from_matrix_against_scipy_and_the_numpy_version():
    from scipy.spatial.transform import Rotation

    Rs = [*Rotation.random(500, random_state=3).as_matrix(), *edge_rotations()]
    for R in Rs:
        q = frames.quaternion_from_rotation(R)
        assert q.tobytes() == reference_quaternion_from_rotation(R).tobytes()
        if np.allclose(R @ R.T, np.eye(3)) and np.linalg.det(R) > 0:  # scipy: rotations
            want = Rotation.from_matrix(R).as_quat()
            want = -want if want[3] < 0 else want
            np.testing.assert_allclose(q, want, atol=1e-15 * 8)
            assert q[3] >= 0.0
    with pytest.raises(ValueError, match='R must have shape'):
        frames.quaternion_from_rotation(np.eye(3)[None])


def test_ee_pose_values_equal_the_matrix_path_bit_for_bit():
    """``ee_pose_values_ned_to_enu`` = ned_to_enu + quaternion of ``T_ENU_NED @ R``.

    Reference: the numpy matrix product and the numpy quaternion (signed zeros included,
    so the wire bytes did not change with the scalar path).
    """
    from scipy.spatial.transform import Rotation

    positions = [RNG.normal(size=3) * 10, np.array([0.0, -0.0, 1.0]),
                 np.array([-0.0, 0.0, -0.0])]
    Rs = [*Rotation.random(300, random_state=4).as_matrix(), *edge_rotations()]
    for i, R in enumerate(Rs):
        p = positions[i % len(positions)]
        got = np.array(frames.ee_pose_values_ned_to_enu(p, R))
        want = np.concatenate([np.stack((p[1], p[0], -p[2])),
                               reference_quaternion_from_rotation(frames.T_ENU_NED @ R)])
        assert got.tobytes() == want.tobytes()
    with pytest.raises(ValueError, match='position'):
        frames.ee_pose_values_ned_to_enu(np.zeros(2), np.eye(3))
    with pytest.raises(ValueError, match='rotation'):
        frames.ee_pose_values_ned_to_enu(np.zeros(3), np.eye(2))


def test_ned_to_enu_fast_path_equals_the_general_one():
    for p in [RNG.normal(size=3), np.array([0.0, -0.0, 0.0]), np.array([-0.0, 1.0, -0.0])]:
        want = np.stack((p[..., 1], p[..., 0], -p[..., 2]), axis=-1)
        assert frames.ned_to_enu(p).tobytes() == want.tobytes()
        assert frames.ned_to_enu(p[None])[0].tobytes() == want.tobytes()  # batch path


@given(st.floats(-50, 50), st.floats(-50, 50), st.floats(-50, 50),
       st.floats(-np.pi, np.pi), st.floats(-1.5, 1.5), st.floats(-np.pi, np.pi))
@settings(max_examples=200, deadline=None)
def test_pose_values_against_the_rotation_matrix(x, y, z, roll, pitch, yaw):
    """Closed form: ``R(q_enu_flu) = T_ENU_NED R_zyx T_FLU_FRD``, position ``(y, x, -z)``;
    and the inverse gives the pose back."""
    v = frames.pose_values_ned_to_enu(x, y, z, roll, pitch, yaw)
    assert v[:3] == (y, x, -z)
    q = np.array(v[3:])
    assert q[3] >= 0.0 and abs(np.linalg.norm(q) - 1.0) < 1e-15 * 4
    R = frames.T_ENU_NED @ frames.rotation_from_euler(roll, pitch, yaw) @ frames.T_FLU_FRD
    np.testing.assert_allclose(frames.rotation_from_quaternion(q), R, atol=1e-14)
    back = frames.pose_values_enu_to_ned(*v)
    assert back[:3] == (x, y, z)
    R_back = frames.rotation_from_euler(*back[3:])
    np.testing.assert_allclose(R_back, frames.rotation_from_euler(roll, pitch, yaw),
                               atol=1e-12)
    p_arr, q_arr = frames.pose_ned_to_enu([x, y, z, roll, pitch, yaw])
    assert p_arr.tobytes() + q_arr.tobytes() == np.array(v).tobytes()
