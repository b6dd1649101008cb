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


def _hover_loop(failed, duration=20.0):
    """Hold the rest pose with noise; ``failed`` thrusters lost at step 200 (2 s)."""
    q0 = s.rest_pose(MODEL)
    times = np.array([0.0, duration + 1.0])
    Q = np.vstack([q0, q0])
    alloc = Allocator(MODEL, AllocatorConfig())
    alloc.set_trajectory(0.0, times, Q, np.zeros((2, N)), np.zeros((2, N)))

    def fail(a, eff):
        for i in failed:
            a.report_fault(i, 0.0)
        eff[list(failed)] = 0.0

    rng = np.random.default_rng(3)

    def noise(q, w):
        return q + 1e-3 * rng.standard_normal(N), w + 1e-3 * rng.standard_normal(N)

    return q0, s.run_loop(MODEL, alloc, q0, duration, events={200: fail}, noise=noise)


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
