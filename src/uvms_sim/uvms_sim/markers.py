"""Geometry of the visualization markers (hull, links, thrusters) in ``world_ned``.

Pure numpy: :func:`in_enu` gives a shape in the ROS ``world`` frame (ENU, through
:mod:`uvms_msgs_py.frames`), which ``sim_node`` writes into a ``visualization_msgs/Marker``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from uvms_model.model import UvmsModel
from uvms_msgs_py import frames

FloatArray = NDArray[np.float64]

# A cylinder marker's axis is its local z; a link runs along its frame's x: Ry(+90 deg).
_Z_TO_X = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])


@dataclass(frozen=True)
class Shape:
    """One marker: ``kind`` 'ellipsoid' | 'cylinder' | 'arrow', pose or end points (NED)."""

    kind: str
    name: str
    position: FloatArray  # (3,) m, centre (ellipsoid, cylinder) or arrow start
    rotation: FloatArray  # (3, 3) shape axes in world_ned
    scale: FloatArray  # (3,) m: diameters/length; arrow: shaft, head diameters, head length
    color: tuple[float, float, float, float]  # r, g, b, a in [0, 1]
    end: FloatArray | None = None  # arrow end (m)


def load_color(load: float, failed: bool) -> tuple[float, float, float, float]:
    """Green (idle) to yellow to red (at its limit); grey when failed. ``load`` in [0, 1]."""
    if failed:
        return (0.4, 0.4, 0.4, 1.0)
    x = min(1.0, max(0.0, load))
    return (min(1.0, 2.0 * x), min(1.0, 2.0 * (1.0 - x)), 0.0, 1.0)


def shapes(model: UvmsModel, q: FloatArray, applied: FloatArray,
           efficiency: FloatArray, arrow_m_per_n: float = 0.002) -> list[Shape]:
    """Return the hull, the links and one arrow per thruster (length ~ thrust) at ``q``.

    The arrow points along the thrust the thruster applies to the hull (m per N scale).
    """
    cfg = model.config
    pos, rot = model.link_poses(q)
    veh = cfg.vehicle
    out = [Shape('ellipsoid', 'hull', pos[0].copy(), rot[0].copy(),
                 np.array([veh.length, veh.diameter, veh.diameter]), (0.9, 0.6, 0.1, 0.8))]
    nt = model.n_thrusters
    for j, lk in enumerate(cfg.links):
        r = rot[1 + j]
        centre = pos[1 + j] + r @ np.array([0.5 * lk.length, 0.0, 0.0])
        i = nt + j
        limit = max(abs(model.actuator_min[i]), abs(model.actuator_max[i]))
        out.append(Shape('cylinder', lk.name, centre, r @ _Z_TO_X,
                         np.array([2 * lk.radius, 2 * lk.radius, lk.length]),
                         load_color(abs(applied[i]) / limit, efficiency[i] == 0.0)))
    for i, th in enumerate(cfg.thrusters):
        start = pos[0] + rot[0] @ np.asarray(th.position)
        direction = rot[0] @ np.asarray(th.direction)
        limit = max(abs(model.actuator_min[i]), abs(model.actuator_max[i]))
        end = start + direction * applied[i] * arrow_m_per_n
        if np.linalg.norm(end - start) < 1e-3:  # an idle thruster still shows
            end = start + direction * 1e-3
        out.append(Shape('arrow', th.name, start, np.eye(3), np.array([0.04, 0.08, 0.08]),
                         load_color(abs(applied[i]) / limit, efficiency[i] == 0.0), end))
    return out


def in_enu(shape: Shape) -> tuple[list[FloatArray], FloatArray, tuple[float, ...]]:
    """Return ``(points, position, quaternion)`` of ``shape`` in the ROS world frame (ENU).

    An arrow is its two end points (position 0, identity orientation); any other shape
    its centre and the orientation ``(x, y, z, w)`` of its axes.
    """
    if shape.end is not None:
        return ([frames.ned_to_enu(shape.position), frames.ned_to_enu(shape.end)],
                np.zeros(3), (0.0, 0.0, 0.0, 1.0))
    quat = frames.quaternion_from_rotation(frames.rotation_ned_to_enu(shape.rotation))
    return [], frames.ned_to_enu(shape.position), tuple(float(v) for v in quat)
