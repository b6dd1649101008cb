"""UvmsModel.end_effector_poses: each row bit for bit the single-state end_effector_pose."""

from __future__ import annotations

import numpy as np
import pytest

from uvms_model import UvmsModel


@pytest.fixture(scope='module')
def model(paper_model: UvmsModel) -> UvmsModel:
    return paper_model


def test_each_row_equals_the_single_state_pose_bit_for_bit(model):
    rng = np.random.default_rng(7)
    q = rng.uniform(-3.0, 3.0, (257, model.dof))
    q[:, 4] = rng.uniform(-1.5, 1.5, 257)  # pitch away from the singularity
    q[0] = 0.0
    positions, rotations = model.end_effector_poses(q)
    assert positions.shape == (257, 3) and rotations.shape == (257, 3, 3)
    for i in range(q.shape[0]):
        p, R = model.end_effector_pose(q[i])
        assert positions[i].tobytes() == p.tobytes()
        assert rotations[i].tobytes() == R.tobytes()
    # a strided view (the twin's block columns) gives the same rows
    wide = np.zeros((257, model.dof + 5))
    wide[:, 2:2 + model.dof] = q
    p2, R2 = model.end_effector_poses(wide[:, 2:2 + model.dof])
    assert p2.tobytes() == positions.tobytes() and R2.tobytes() == rotations.tobytes()


def test_empty_block_and_bad_input(model):
    p, R = model.end_effector_poses(np.zeros((0, model.dof)))
    assert p.shape == (0, 3) and R.shape == (0, 3, 3)
    with pytest.raises(ValueError, match='q_rows'):
        model.end_effector_poses(np.zeros((3, model.dof + 1)))
    q = np.zeros((3, model.dof))
    q[1, 7] = np.nan
    with pytest.raises(ValueError, match='finite'):
        model.end_effector_poses(q)
