"""Helpers of the model tests (a module of its own: ``conftest`` is not unique).

Test files import these by name (``from model_support import ...``): with two test
folders each holding a ``conftest.py``, ``from conftest import`` finds whichever pytest
loaded last (``pytest test/model/x.py test/sim/y.py`` failed to collect).
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin  # test-only oracle (requirements-dev.txt); a missing one fails

from uvms_model import kernels as k
from uvms_model import UvmsModel

REPO = Path(__file__).resolve().parents[2]
PAPER_CONFIG = REPO / "config" / "uvms.yaml"


def neutral_dict(base: dict[str, Any], rho: float = 1025.0) -> dict[str, Any]:
    """The paper's system made exactly neutrally buoyant body by body (V = m / rho)."""
    data = copy.deepcopy(base)
    root = data["uvms_model"]
    root["vehicle"]["displaced_volume"] = root["vehicle"]["mass"] / rho
    for link in root["arm"]["links"]:
        link["displaced_volume"] = link["mass"] / rho
    return data


def random_state(model: UvmsModel, rng: np.random.Generator, speed: float = 0.5
                 ) -> tuple[np.ndarray, np.ndarray]:
    """A random configuration (pitch well inside +-90 deg) and quasi-velocity."""
    q = np.empty(model.dof)
    q[0:3] = rng.uniform(-5.0, 5.0, 3)
    q[3] = rng.uniform(-np.pi, np.pi)
    q[4] = rng.uniform(-1.2, 1.2)
    q[5] = rng.uniform(-np.pi, np.pi)
    q[6:] = rng.uniform(-np.pi, np.pi, model.n_joints)
    w = rng.uniform(-speed, speed, model.dof)
    return q, w


def tilted_dict(base: dict[str, Any]) -> dict[str, Any]:
    """The paper's system with every term the planar arm leaves at zero switched on.

    Tilted joint axes and origins, offsets, products of inertia, off-axis centres of
    gravity and a rotated end effector.
    """
    data = copy.deepcopy(base)
    root = data["uvms_model"]
    links = root["arm"]["links"]
    links[1]["joint"]["axis"] = [0.0, 0.6, 0.8]
    links[1]["joint"]["origin_rpy"] = [0.2, -0.1, 0.3]
    links[2]["joint"]["axis"] = [1.0, 0.0, 0.0]
    links[2]["joint"]["origin_xyz"] = [1.0, 0.05, -0.02]
    links[0]["center_of_gravity"] = [0.45, 0.01, -0.02]
    links[0]["inertia"] = [0.2, 2.7, 2.8, 0.05, -0.03, 0.02]
    root["vehicle"]["inertia"] = [110.0, 270.0, 265.0, 3.0, -5.0, 1.0]
    root["vehicle"]["center_of_gravity"] = [0.02, -0.01, 0.05]
    root["arm"]["end_effector"]["origin_rpy"] = [0.3, -0.2, 0.5]
    links[1]["linear_drag_coefficient"] = 4.0  # exercise the optional linear strip drag
    root["vehicle"]["linear_drag"] = [30.0, 60.0, 60.0, 10.0, 20.0, 20.0]
    return data


def pinocchio_chain(model: UvmsModel) -> Any:
    """The rigid-body part of ``model`` as a Pinocchio floating-base chain (NED gravity)."""
    cfg = model.config
    pm = pin.Model()
    pm.gravity = pin.Motion(np.array([0.0, 0.0, cfg.environment.gravity, 0.0, 0.0, 0.0]))

    def inertia(mass: float, com: tuple[float, ...], i6: tuple[float, ...]) -> Any:
        ixx, iyy, izz, ixy, ixz, iyz = i6
        tensor = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        return pin.Inertia(mass, np.array(com), tensor)

    parent = pm.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "vehicle")
    veh = cfg.vehicle
    pm.appendBodyToJoint(parent, inertia(veh.mass, veh.center_of_gravity, veh.inertia),
                         pin.SE3.Identity())
    for lk in cfg.links:
        jt = lk.joint
        placement = pin.SE3(k.rotation_rpy(*jt.origin_rpy), np.array(jt.origin_xyz))
        parent = pm.addJoint(parent, pin.JointModelRevoluteUnaligned(np.array(jt.axis)),
                             placement, jt.name)
        pm.appendBodyToJoint(parent, inertia(lk.mass, lk.center_of_gravity, lk.inertia),
                             pin.SE3.Identity())
    return pm


def pinocchio_q(q: np.ndarray) -> np.ndarray:
    """Our coordinates as Pinocchio's: position, quaternion (x, y, z, w), joints."""
    quat = pin.Quaternion(k.rotation_rpy(*q[3:6])).coeffs()
    return np.concatenate((q[0:3], quat, q[6:]))


def pinocchio_mass_matrix(pm: Any, data: Any, q: np.ndarray) -> np.ndarray:
    """Pinocchio's CRBA fills the upper triangle only: symmetrize."""
    m = pin.crba(pm, data, pinocchio_q(q))
    return np.triu(m) + np.triu(m, 1).T
