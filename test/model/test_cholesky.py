"""The block Cholesky solve of the forward dynamics against numpy's dense solver."""

from __future__ import annotations

import numpy as np
import pytest

from uvms_model import kernels as k


@pytest.mark.parametrize('n', [6, 7, 9, 12, 18])
def test_block_cholesky_solves_like_numpy(n: int) -> None:
    # n = 6 + joints: the vehicle block is written out, the joint block runs in loops
    rng = np.random.default_rng(n)
    a = rng.normal(size=(n, n))
    m = a @ a.T + n * np.eye(n)
    b = rng.normal(size=n)
    expected = np.linalg.solve(m, b)
    # only the upper triangle may be read: garbage below it must not matter
    packed = np.triu(m) + np.tril(rng.normal(size=(n, n)) * 1e3, -1)
    x = b.copy()
    k._cholesky_solve_inplace(packed, x)
    cond = np.linalg.cond(m)
    assert np.max(np.abs(x - expected)) <= 1e-15 * cond * np.max(np.abs(expected)) * n


@pytest.mark.parametrize('bad', [(2, 2), (7, 7), (8, 8)])
def test_block_cholesky_refuses_a_matrix_that_is_not_positive_definite(bad: tuple) -> None:
    # a non-positive pivot in the vehicle block and in the joint block
    m = np.eye(9)
    m[bad] = -1.0
    with pytest.raises(ValueError, match='positive definite'):
        k._cholesky_solve_inplace(m, np.ones(9))
    m = np.eye(9)
    m[bad] = np.nan
    with pytest.raises(ValueError, match='positive definite'):
        k._cholesky_solve_inplace(m, np.ones(9))


def test_crba_writes_every_entry_of_the_mass_matrix(paper_model) -> None:
    model = paper_model
    # _crba_into does not zero M first (a serial chain writes every entry): a scratch
    # matrix full of NaN must come out equal to the freshly computed, symmetric M
    rng = np.random.default_rng(3)
    q = rng.uniform(-0.5, 0.5, model.dof)
    nb = model.n_joints + 1
    xforms, rot_world, pos_world = np.empty((nb + 1, 4, 3)), np.empty((nb + 1, 3, 3)), \
        np.empty((nb + 1, 3))
    k.kinematics(q, model._tree, model._axes, model._ee, xforms, rot_world, pos_world)
    m = np.full((model.dof, model.dof), np.nan)
    k._crba_into(model._tree, model._axes, model._inertia, xforms,
                 np.full((nb + 3, 6, 6), np.nan), m)
    assert np.all(np.isfinite(m))
    np.testing.assert_allclose(m, model.mass_matrix(q), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(m, m.T)
