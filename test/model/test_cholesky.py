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
