"""Attitude the working thrusters cannot hold (issue 23 item 3, campaign finding).

Where the working actuators' own heave, roll and pitch have rank below 3 (two or three
of the four vertical thrusters lost), the strict priority's attitude level held roll and
pitch exactly with what was left and by pinning the other thrusters through the
coupling: the campaign's vehicle sank, rose or drifted at 0.23-0.33 m/s with every
horizontal thruster healthy (3.3-5.7 m RMS after the fault). Roll and pitch then join
the vehicle's level and the hull's restoring moment holds the attitude
(``kernels.attitude_uncontrolled``).
Oracles: numpy's matrix rank of the working columns; the plant kernel's closed loop.
"""

from itertools import combinations

import allocator_support as s
import numpy as np
import pytest

from uvms_allocator import Allocator, AllocatorConfig, kernels
from uvms_model import kernels as mk

MODEL = s.load_model()
N, P = MODEL.dof, MODEL.n_actuators
E = np.ascontiguousarray(MODEL.actuator_matrix(), dtype=np.float64)
THRUSTERS = range(8)


def _rank_lost(failed):
    working = [i for i in range(P) if i not in failed]
    return np.linalg.matrix_rank(E[2:5, working], tol=1e-9) < 3


@pytest.mark.parametrize('size', [0, 1, 2, 3, 4])
def test_attitude_uncontrolled_is_the_rank_of_the_working_moments(size):
    seen = set()
    for failed in combinations(THRUSTERS, size):
        e = np.ones(P)
        e[list(failed)] = 0.0
        got = kernels.attitude_uncontrolled(E, e)
        assert got == _rank_lost(failed), failed
        seen.add(got)
        # a partial efficiency is still a working thruster
        e[list(failed)] = 0.25
        assert not kernels.attitude_uncontrolled(E, e)
    if size == 3:
        assert seen == {True, False}  # both cases among the three-thruster sets


def _faulted_loop(q0, plan, failed, duration, at_step):
    """Follow ``plan`` (times, Q, QD, QDD) with noise; ``failed`` lost at ``at_step``."""
    alloc = Allocator(MODEL, AllocatorConfig())
    alloc.set_trajectory(0.0, *plan)

    def fail(a, eff):
        for i in failed:
            a.report_fault(i, 0.0)
        eff[list(failed)] = 0.0

    rng = np.random.default_rng(3)

    def noise(q, w):
        return q + 1e-3 * rng.standard_normal(N), w + 1e-3 * rng.standard_normal(N)

    return s.run_loop(MODEL, alloc, q0, duration, events={at_step: fail}, noise=noise)


def _hover_loop(failed, duration=20.0):
    """Hold the rest pose with noise; ``failed`` thrusters lost at step 200 (2 s)."""
    q0 = s.rest_pose(MODEL)
    plan = (np.array([0.0, duration + 1.0]), np.vstack([q0, q0]), np.zeros((2, N)),
            np.zeros((2, N)))
    return q0, _faulted_loop(q0, plan, failed, duration, 200)


@pytest.mark.parametrize('failed', [(4, 5, 7), (1, 4, 7), (0, 4, 5)],
                         ids=['three_vertical', 'diagonal', 'front_pair'])
def test_the_vehicle_holds_its_place_when_the_attitude_is_left_to_the_hull(failed):
    """Three vertical thrusters lost, or thruster 2 and the vertical pair 5/8, or thruster
    1 and the front pair 5/6: the pose is held (horizontal within 5 cm, depth within
    10 cm after the fault), roll and pitch within 10 deg by the restoring moment, and
    the vehicle comes to rest."""
    e = np.ones(P)
    e[list(failed)] = 0.0
    assert kernels.attitude_uncontrolled(E, e)
    q0, log = _hover_loop(failed)
    after = log.t >= log.t[200]
    err = log.q[after, :3] - q0[:3]
    print('max |x y| error', np.abs(err[:, :2]).max(), 'max |z| error', np.abs(err[:, 2]).max(),
          'max tilt deg', np.degrees(np.abs(log.q[after, 3:5]).max()))
    assert np.abs(err[:, :2]).max() <= 0.05
    assert np.abs(err[:, 2]).max() <= 0.10
    assert np.degrees(np.abs(log.q[after, 3:5]).max()) <= 10.0
    assert np.linalg.norm(log.w[-1, :3]) <= 0.01  # m/s


def _square_loop(failed):
    """The test square with noise; ``failed`` lost at step 300 (3 s), the square goes on."""
    q0 = s.rest_pose(MODEL)
    times, Q, QD, QDD, _ = s.clik_square(MODEL, q0, 15.0, 20.0, dt=0.005, every=4)
    return _faulted_loop(q0, (times, Q, QD, QDD), failed, 16.0, 300)


@pytest.mark.parametrize('failed', [(0, 1, 4), (1, 3, 4)], ids=['1_2_5', '2_4_5'])
def test_yaw_first_where_a_horizontal_direction_is_lost(failed):
    """Beyond redundancy in the horizontal plane (sway or surge tied to yaw) the square the
    allocator is still asked for cannot be followed; yaw weighs 3x in the vehicle's level
    (``kernels.LOST_YAW_WEIGHT``), so the end effector, 3 m ahead, is not swung around:
    yaw error at most 0.3 rad (measured 0.13 / 0.09 rad; weight 1: 1.08 / 1.25 rad), the
    end effector at most 1 m RMS off the square's (measured 0.67 / 0.86 m; weight 1: 1.80
    / 2.02 m), positions by the model's kinematics on the plant kernel's poses."""
    log = _square_loop(failed)
    k = log.t >= 3.0
    yaw = np.abs(log.q[k, 5] - log.q_d[k, 5]).max()
    mdl = MODEL.kernel_arrays()
    zero = np.zeros(N)
    err = [np.linalg.norm(mk.end_effector_kinematics(q, zero, mdl.tree, mdl.axes, mdl.ee)[0]
                          - mk.end_effector_kinematics(qd, zero, mdl.tree, mdl.axes,
                                                       mdl.ee)[0])
           for q, qd in zip(log.q[k][::10], log.q_d[k][::10], strict=True)]
    rms = float(np.sqrt(np.mean(np.square(err))))
    print('yaw error max', yaw, 'EE RMS', rms)
    assert yaw <= 0.3
    assert rms <= 1.0
