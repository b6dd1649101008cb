"""Angle wrapping: the one implementation, for numpy callers and compiled kernels alike.

:func:`wrap_angle` maps angles (rad) to ``[-pi, pi)`` with Python's floor modulo
(``np.remainder``); :data:`wrap_angle_jit` is the same function compiled by numba and
inlined into the kernel that calls it (numba's float ``%`` is ``np.remainder``'s
arithmetic: the same bits, ``test/model/test_angles.py``). The message boundary's
``uvms_msgs_py.frames.wrap_angle`` keeps its own ``(-pi, pi]`` convention (a ROS
message's yaw; that package does not depend on this one).
"""

from __future__ import annotations

from typing import Any

import numba
import numpy as np


def wrap_angle(a: Any) -> Any:
    """Wrap angles (rad; a float or an array) to ``[-pi, pi)``."""
    return (a + np.pi) % (2.0 * np.pi) - np.pi


#: :func:`wrap_angle` for numba kernels (inlined; the caller's floating-point flags).
wrap_angle_jit = numba.njit(cache=True, nogil=True, inline="always")(wrap_angle)
