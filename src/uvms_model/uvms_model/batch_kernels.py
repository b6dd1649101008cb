"""Compiled kernels over many states at once (numba), on the single-state kernels.

In a module of its own: numba's cache is per source file, so adding a kernel here does
not invalidate the compiled cache of :mod:`uvms_model.kernels` (a minute of compile).
The loops only call the single-state kernels and copy their results, so every row is
bit for bit what the single-state call gives (tested).
"""

from __future__ import annotations

import numba
import numpy as np

from uvms_model.kernels import kinematics

# No floating point of its own here (copies only): strict flags.
_jit = numba.njit(cache=True, nogil=True)


@_jit
def end_effector_poses(q_rows: np.ndarray, tree: np.ndarray, axes: np.ndarray,
                       ee: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """End-effector positions ``(N, 3)`` and rotations ``(N, 3, 3)`` of ``N`` states.

    Row ``i`` is :func:`uvms_model.kernels.link_poses` of ``q_rows[i]``, last frame.
    """
    nb = tree.shape[0]
    n = q_rows.shape[0]
    xforms = np.empty((nb + 1, 4, 3))
    rot_world = np.empty((nb + 1, 3, 3))
    pos_world = np.empty((nb + 1, 3))
    positions = np.empty((n, 3))
    rotations = np.empty((n, 3, 3))
    for i in range(n):
        q = q_rows[i]
        for j in range(q.shape[0]):
            if not np.isfinite(q[j]):
                raise ValueError("end_effector_poses: q must be finite")
        kinematics(q, tree, axes, ee, xforms, rot_world, pos_world)
        positions[i] = pos_world[nb]
        rotations[i] = rot_world[nb]
    return positions, rotations
