"""Every physical parameter of the model config reaches ``M``, ``xi``, ``E`` or the kinematics.

Why this module exists (issue 8, "The model's tests, where an independent check found
them weak"): mutation testing of ``uvms_model`` caught every kernel bug but missed
config/packing bugs, because the older tests take their expected values from the loaded
model itself (the Munk test), from the model's own packed arrays (``uvms_model.reference``),
from the same kinematics kernel (finite-difference Jacobian) or test the rigid body only
(Pinocchio ``M``). Here every expected value is computed from the *config numbers* of a
deliberately varied configuration (no default value, no symmetry, no 1.0 coefficient),
never from ``UvmsModel``'s packed arrays or kernels:

* kinematics (link frames, end-effector pose, ``J``, ``Jdot qdot``): Pinocchio, on a
  floating-base chain built here from the raw config numbers (joint placements from
  ``origin_xyz`` / ``origin_rpy`` via ``pin.rpy``, ``JointModelRevoluteUnaligned`` about the
  normalized axis, an operational frame for the end effector); ``J`` and ``Jdot qdot`` also
  by central differences of Pinocchio's forward kinematics;
* ``M``: ``sum_b J_b^T (M_RB,b + M_A,b) J_b`` with Pinocchio's body Jacobians (LOCAL frame),
  the rigid-body inertia written out here (Fossen Eq. 3.44), the hull's added mass from
  Lamb's k-factors evaluated by quadrature of the ellipsoidal integrals with the
  *semi-axes* ``L/2``, ``D/2`` (``m_A = k rho V``, ``k' rho V (a^2 + b^2)/5``), the links'
  strip-theory added mass ``C_a rho pi r^2 [L, L^2/2, L^3/3]``;
* ``C w``: Kirchhoff's equations ``sum_b J_b^T (I_b a_b + v_b x* I_b v_b)`` with Pinocchio's
  body velocities and (``wdot = 0``) accelerations;
* ``D w``: the hull's ``(D_l + D_q |w|) w`` and each link's strip drag (cross-flow
  ``1/2 rho C_D 2r |v_n| v_n``, axial ``1/2 rho C_f 2 pi r |v_x| v_x``, linear ``b' v``)
  integrated by a 200-node rule of the oracle's own, not the model's nodes;
* ``G``: weight ``m g`` at the CG and buoyancy ``rho g V`` at the CB of every body, ``V``
  ``4/3 pi a b^2`` (hull) and ``pi r^2 L`` (links) where the config omits it;
* ``E``: ``[d/|d|; p x d/|d|]`` per thruster, unit torque per joint; actuator limits.

``test_each_parameter_reaches_the_model`` then changes one parameter at a time and
requires (a) that the model's output changes and (b) that it still equals the oracle.

Mutation check (issue 8): each bug planted in a scratch copy of ``src/uvms_model`` in
the worktree, ``make setup``, ``pytest test/model``, then ``git checkout src``. "older
tests" = the other files of test/model (352 tests before this module) that failed;
"here" = the tests of this module that failed: ``oracle`` =
``test_model_matches_the_oracle`` (3 states), ``reach`` =
``test_each_parameter_reaches_the_model`` (64 one-parameter variants; those that still
pass are the variants that remove the planted bug's input, e.g. ``added_mass_enabled:
false`` for M1), then the readable closed-form tests:

M1  Lamb's factors fed the full axes L, D (hull M_A ~8x)
    older tests: none (*); here: oracle 3/3, reach 62/64,
    test_hull_added_mass_is_lamb_with_the_semi_axes,
    test_link_added_mass_is_strip_theory_with_its_coefficient
M2  links' added_mass_coefficient ignored
    older tests: none; here: oracle 3/3, reach 63/64,
    test_link_added_mass_is_strip_theory_with_its_coefficient
M3  vehicle linear drag not packed
    older tests: none; here: oracle 3/3, reach 64/64,
    test_hull_linear_and_quadratic_drag_at_known_velocities
M4  vehicle CG and CB swapped in the restoring pack
    older tests: restoring moment; Pinocchio bias; here: oracle 3/3, reach 64/64,
    test_hull_buoyancy_is_rho_g_v_at_the_centre_of_buoyancy
M5  link radius ignored in the default volume (r = 0.1)
    older tests: neutral-buoyancy margins; here: oracle 3/3, reach 64/64
M6  thruster direction not normalized (nor checked)
    older tests: invalid-config messages; here: oracle 3/3, reach 64/64,
    test_thruster_columns_and_limits_from_the_config_numbers
M7  joint origin_rpy rotation transposed
    older tests: Pinocchio M and bias (tilted arm); here: oracle 3/3, reach 64/64,
    test_jacobian_and_jdot_qdot_match_differences_of_pinocchio_fk
M8  end-effector origin_rpy ignored
    older tests: task-acceleration identity; here: oracle 3/3, reach 64/64,
    test_jacobian_and_jdot_qdot_match_differences_of_pinocchio_fk
M9  thruster moment d x r instead of r x d
    older tests: actuator-matrix structure; here: oracle 3/3, reach 64/64,
    test_thruster_columns_and_limits_from_the_config_numbers
M10 buoyancy with g = 9.81 hard-coded
    older tests: none; here: oracle 3/3, reach 64/64,
    test_hull_buoyancy_is_rho_g_v_at_the_centre_of_buoyancy
M11 link normal and axial drag coefficients swapped
    older tests: link strip drag closed form; here: oracle 3/3, reach 64/64
M12 link linear_drag_coefficient not packed
    older tests: link linear drag closed form; here: oracle 3/3, reach 64/64
M13 joint effort_min taken as -effort_max
    older tests: none; here: oracle 3/3, reach 64/64,
    test_thruster_columns_and_limits_from_the_config_numbers
M14 arm mount ignored (first joint at the hull centre)
    older tests: planar-arm FK; link poses; here: oracle 3/3, reach 63/64,
    test_jacobian_and_jdot_qdot_match_differences_of_pinocchio_fk
M15 default joint origin 1 m, not the previous length
    older tests: none; here: oracle 3/3, reach 63/64,
    test_jacobian_and_jdot_qdot_match_differences_of_pinocchio_fk
M16 link CB ignored (buoyancy at the CG)
    older tests: link buoyancy couple; here: oracle 3/3, reach 64/64
M17 default link inertia: radius and length swapped
    older tests: arm mass-matrix closed form; here: oracle 3/3, reach 64/64
M18 link added mass with rho = 1025 hard-coded
    older tests: none; here: oracle 3/3, reach 63/64,
    test_link_added_mass_is_strip_theory_with_its_coefficient

(*) M1: the only older test that fails now is ``test_munk_moment_of_the_hull``, whose
expected value this change rewrote from the loaded model to Lamb's published factors.
M1-M3, M10, M13, M15 and M18 pass the whole older suite; every planted bug fails
``test_model_matches_the_oracle`` at all three states. Harness: 18 mutants, about 100 s
each on the shared 2-core host (``make setup`` 55 s + ``pytest test/model`` 20-70 s).
"""

from __future__ import annotations

import copy
from functools import cache
import math
from typing import Any

import numpy as np
import pinocchio as pin  # test-only oracle (requirements-dev.txt)
import pytest
from scipy import integrate

from uvms_model import config_from_dict, UvmsModel

# --------------------------------------------------------------------------- config

# Near-unit vectors (norm 1 + 9e-7, accepted by the loader and normalized there): an
# un-normalized direction or axis would change E or the kinematics by ~1e-6, far above
# the tolerances below.
_NEAR = 1.0 + 9e-7


def varied_dict() -> dict[str, Any]:
    """A configuration in which every physical parameter has its own, non-default value."""
    return {"uvms_model": {
        "environment": {"gravity": 9.79, "water_density": 1010.0},
        "added_mass_enabled": True,
        "vehicle": {
            "mass": 950.0, "length": 2.4, "diameter": 0.8,   # 3:1 spheroid, a=1.2, b=0.4
            "center_of_gravity": [0.03, -0.02, 0.06],
            "center_of_buoyancy": [-0.05, 0.01, -0.02],
            "inertia": [40.0, 250.0, 260.0, 2.0, -3.0, 1.5],
            # displaced_volume omitted: 4/3 pi a b^2 from the semi-axes
            "added_mass": "lamb",
            "quadratic_drag": [70.0, 400.0, 420.0, 15.0, 90.0, 85.0],
            "linear_drag": [25.0, 40.0, 45.0, 6.0, 12.0, 14.0],
        },
        "arm": {
            "mount": {"origin_xyz": [0.9, 0.05, 0.25]},
            "links": [
                {"name": "a1", "length": 0.9, "radius": 0.09, "mass": 24.0,
                 # origin_xyz omitted: the mount; inertia, CB, volume omitted: defaults
                 "joint": {"name": "j1", "origin_rpy": [0.1, 0.0, -0.2],
                           "axis": [0.0, 0.96, 0.28], "effort_limits": [-150.0, 180.0]},
                 "center_of_gravity": [0.42, 0.01, -0.005],
                 "added_mass_coefficient": 0.85, "normal_drag_coefficient": 1.05,
                 "axial_drag_coefficient": 0.006, "linear_drag_coefficient": 3.0,
                 "quadrature_nodes": 16},
                {"name": "a2", "length": 0.7, "radius": 0.06, "mass": 9.0,
                 # origin_xyz omitted: the tip of a1 (its length along x)
                 "joint": {"name": "j2", "origin_rpy": [0.0, 0.15, 0.05],
                           "axis": [0.6, 0.0, 0.8], "effort_limits": [-80.0, 60.0]},
                 "center_of_buoyancy": [0.4, 0.005, 0.0],
                 "inertia": [0.02, 0.4, 0.41, 0.001, -0.002, 0.0015],
                 "displaced_volume": 0.0075,
                 "added_mass_coefficient": 1.25, "normal_drag_coefficient": 1.2,
                 "axial_drag_coefficient": 0.01, "linear_drag_coefficient": 1.5,
                 "quadrature_nodes": 20},
                {"name": "a3", "length": 0.5, "radius": 0.05, "mass": 4.5,
                 "joint": {"name": "j3", "origin_xyz": [0.72, 0.01, -0.015],
                           "origin_rpy": [-0.1, 0.05, 0.2],
                           "axis": [0.0, 0.0, _NEAR], "effort_limits": [-30.0, 45.0]},
                 "center_of_gravity": [0.23, -0.004, 0.003],
                 "center_of_buoyancy": [0.27, 0.002, 0.001],
                 "added_mass_coefficient": 0.7, "normal_drag_coefficient": 0.9,
                 "axial_drag_coefficient": 0.003, "linear_drag_coefficient": 0.8,
                 "quadrature_nodes": 24},
            ],
            "end_effector": {"origin_xyz": [0.52, 0.015, -0.01],
                             "origin_rpy": [0.2, -0.3, 0.4]},
        },
        "thrusters": [
            {"name": "t1", "position": [0.7, 0.3, 0.05], "direction": [0.8, -0.6, 0.0],
             "force_limits": [-300.0, 350.0]},
            {"name": "t2", "position": [0.65, -0.32, -0.04], "direction": [0.0, 0.6, 0.8],
             "force_limits": [-250.0, 275.0]},
            {"name": "t3", "position": [-0.6, 0.28, 0.1],
             "direction": [0.48, 0.6, 0.64], "force_limits": [-200.0, 220.0]},
            {"name": "t4", "position": [-0.55, -0.3, -0.08],
             "direction": [-0.36, 0.48, 0.8], "force_limits": [-180.0, 190.0]},
            {"name": "t5", "position": [0.1, 0.2, 0.3], "direction": [0.0, 0.0, 1.0],
             "force_limits": [-120.0, 150.0]},
            {"name": "t6", "position": [-0.2, -0.15, -0.25],
             "direction": [0.6 * _NEAR, 0.8 * _NEAR, 0.0], "force_limits": [-90.0, 110.0]},
        ],
    }}


# --------------------------------------------------------------------------- oracle


@cache
def lamb_factors_by_quadrature(a: float, b: float) -> tuple[float, float, float]:
    """``(k1, k2, k')`` of a prolate spheroid with SEMI-axes ``a > b`` (Lamb 1932, Sec. 373).

    ``alpha0``, ``beta0`` are the defining ellipsoidal integrals (Lamb Sec. 114), so no
    closed form of the model is reused; ``k'`` from the rotational added inertia of the
    general ellipsoid (Lamb Sec. 115) over the displaced fluid's ``(a^2 + b^2)/5``.
    """
    alpha0 = a * b * b * integrate.quad(
        lambda lam: 1.0 / ((a * a + lam) ** 1.5 * (b * b + lam)), 0, np.inf)[0]
    beta0 = a * b * b * integrate.quad(
        lambda lam: 1.0 / ((a * a + lam) ** 0.5 * (b * b + lam) ** 2), 0, np.inf)[0]
    lam55 = (b * b - a * a) ** 2 * (alpha0 - beta0) / (
        2 * (b * b - a * a) + (b * b + a * a) * (beta0 - alpha0))
    return alpha0 / (2 - alpha0), beta0 / (2 - beta0), lam55 / (a * a + b * b)


# A fine Gauss-Legendre rule of the oracle's own (200 nodes), independent of the model's
# per-link nodes (16-24 in the varied config); the integrands are smooth at the test
# states (the cross-flow does not vanish on a link), so both are exact to ~1e-12.
_FINE_NODES, _FINE_WEIGHTS = np.polynomial.legendre.leggauss(200)


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _rigid(mass: float, com: np.ndarray, i6: list[float]) -> np.ndarray:
    """Fossen Eq. 3.44 at the body origin, ``[lin; ang]``."""
    ixx, iyy, izz, ixy, ixz, iyz = i6
    ig = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    s = _skew(com)
    out = np.zeros((6, 6))
    out[0:3, 0:3] = mass * np.eye(3)
    out[0:3, 3:6] = -mass * s
    out[3:6, 0:3] = mass * s
    out[3:6, 3:6] = ig - mass * s @ s
    return out


def _unit(v: list[float]) -> np.ndarray:
    arr = np.asarray(v, dtype=float)
    return arr / np.linalg.norm(arr)


def _euler_rate_matrix(roll: float, pitch: float) -> np.ndarray:
    """``T(Theta)`` of Fossen Eq. 2.29: ``Theta_dot = T omega_body``."""
    sr, cr, tp, cp = math.sin(roll), math.cos(roll), math.tan(pitch), math.cos(pitch)
    return np.array([[1.0, sr * tp, cr * tp], [0.0, cr, -sr], [0.0, sr / cp, cr / cp]])


class Oracle:
    """The expected model, computed from the raw config numbers (see the module doc)."""

    def __init__(self, data: dict[str, Any]) -> None:
        root = data["uvms_model"]
        env = root["environment"]
        self.g, self.rho = float(env["gravity"]), float(env["water_density"])
        rho = self.rho
        added_on = root.get("added_mass_enabled", True)
        veh = root["vehicle"]
        a, b = 0.5 * veh["length"], 0.5 * veh["diameter"]
        volume = veh.get("displaced_volume", 4.0 / 3.0 * math.pi * a * b * b)
        cg = np.asarray(veh.get("center_of_gravity", [0.0] * 3), dtype=float)
        cb = np.asarray(veh.get("center_of_buoyancy", [0.0] * 3), dtype=float)
        inertia = _rigid(veh["mass"], cg, veh["inertia"])
        if added_on:
            if veh.get("added_mass", "lamb") == "lamb":
                k1, k2, kr = lamb_factors_by_quadrature(a, b)
                md = rho * 4.0 / 3.0 * math.pi * a * b * b  # displaced mass of the shape
                iy = md * (a * a + b * b) / 5.0
                inertia = inertia + np.diag([k1 * md, k2 * md, k2 * md, 0.0, kr * iy, kr * iy])
            else:
                inertia = inertia + np.diag(veh["added_mass"])
        self.hull_linear = np.asarray(veh.get("linear_drag", [0.0] * 6), dtype=float)
        self.hull_quadratic = np.asarray(veh.get("quadratic_drag", [0.0] * 6), dtype=float)
        self.inertias = [inertia]
        self.weights = [(veh["mass"] * self.g, cg, rho * volume * self.g, cb)]
        self.strips: list[tuple[float, float, float, float]] = []  # L, c_n, c_a, b'

        pm = pin.Model()
        parent = pm.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "vehicle")
        self.joint_ids = [parent]
        arm = root["arm"]
        links = arm.get("links") or []
        prev_tip = None
        for lk in links:
            jt = lk["joint"]
            if "origin_xyz" in jt:
                origin = np.asarray(jt["origin_xyz"], dtype=float)
            elif prev_tip is None:
                origin = np.asarray(arm["mount"]["origin_xyz"], dtype=float)
            else:
                origin = prev_tip
            placement = pin.SE3(pin.rpy.rpyToMatrix(*jt.get("origin_rpy", [0.0] * 3)), origin)
            parent = pm.addJoint(parent, pin.JointModelRevoluteUnaligned(_unit(jt["axis"])),
                                 placement, jt.get("name", "j"))
            self.joint_ids.append(parent)
            length, r, m = lk["length"], lk["radius"], lk["mass"]
            mid = [0.5 * length, 0.0, 0.0]
            lcg = np.asarray(lk.get("center_of_gravity", mid), dtype=float)
            lcb = np.asarray(lk.get("center_of_buoyancy", mid), dtype=float)
            i6 = lk.get("inertia", [0.5 * m * r * r, m * (3 * r * r + length**2) / 12,
                                    m * (3 * r * r + length**2) / 12, 0.0, 0.0, 0.0])
            body = _rigid(m, lcg, i6)
            if added_on:
                # strip theory: m' = C_a rho pi r^2 across the axis, at s in [0, L]
                mp = lk.get("added_mass_coefficient", 1.0) * rho * math.pi * r * r
                body[1, 1] += mp * length
                body[2, 2] += mp * length
                body[1, 5] += mp * length**2 / 2
                body[5, 1] += mp * length**2 / 2
                body[2, 4] -= mp * length**2 / 2
                body[4, 2] -= mp * length**2 / 2
                body[4, 4] += mp * length**3 / 3
                body[5, 5] += mp * length**3 / 3
            self.inertias.append(body)
            lvol = lk.get("displaced_volume", math.pi * r * r * length)
            self.weights.append((m * self.g, lcg, rho * lvol * self.g, lcb))
            self.strips.append((length,
                                0.5 * rho * lk.get("normal_drag_coefficient", 0.0) * 2 * r,
                                0.5 * rho * lk.get("axial_drag_coefficient", 0.0)
                                * 2 * math.pi * r,
                                lk.get("linear_drag_coefficient", 0.0)))
            prev_tip = np.array([length, 0.0, 0.0])
        ee = arm.get("end_effector", {})
        ee_xyz = ee.get("origin_xyz", [links[-1]["length"], 0, 0] if links else [0, 0, 0])
        self.ee_frame = pm.addFrame(pin.Frame(
            "ee", parent, pin.SE3(pin.rpy.rpyToMatrix(*ee.get("origin_rpy", [0.0] * 3)),
                                  np.asarray(ee_xyz, dtype=float)),
            pin.FrameType.OP_FRAME))
        self.pm, self.pd = pm, pm.createData()
        self.dof = 6 + len(links)

        thr = root["thrusters"]
        self.E = np.zeros((self.dof, len(thr) + len(links)))
        for i, t in enumerate(thr):
            d = _unit(t["direction"])
            self.E[0:3, i] = d
            self.E[3:6, i] = np.cross(np.asarray(t["position"], dtype=float), d)
        for j in range(len(links)):
            self.E[6 + j, len(thr) + j] = 1.0
        self.lower = np.array([t["force_limits"][0] for t in thr]
                              + [lk["joint"]["effort_limits"][0] for lk in links])
        self.upper = np.array([t["force_limits"][1] for t in thr]
                              + [lk["joint"]["effort_limits"][1] for lk in links])

    # ------------------------------------------------------------------ kinematics
    @staticmethod
    def pin_q(q: np.ndarray) -> np.ndarray:
        quat = pin.Quaternion(pin.rpy.rpyToMatrix(*q[3:6])).coeffs()  # x, y, z, w
        return np.concatenate((q[0:3], quat, q[6:]))

    def _kinematics(self, q: np.ndarray, w: np.ndarray | None = None) -> None:
        v = np.zeros(self.dof) if w is None else w
        pin.forwardKinematics(self.pm, self.pd, self.pin_q(q), v, np.zeros(self.dof))
        pin.updateFramePlacements(self.pm, self.pd)
        pin.computeJointJacobians(self.pm, self.pd, self.pin_q(q))

    def poses(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World positions and rotations of the vehicle, the link frames and the EE."""
        self._kinematics(q)
        placements = [self.pd.oMi[j] for j in self.joint_ids] + [self.pd.oMf[self.ee_frame]]
        return (np.array([p.translation for p in placements]),
                np.array([p.rotation for p in placements]))

    def task(self, q: np.ndarray) -> np.ndarray:
        pos, rot = self.poses(q)
        return np.concatenate((pos[-1], pin.rpy.matrixToRpy(rot[-1])))

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """``dx/dq`` from Pinocchio's frame Jacobian (``LOCAL_WORLD_ALIGNED``, per ``w``)."""
        self._kinematics(q)
        jg = pin.getFrameJacobian(self.pm, self.pd, self.ee_frame,
                                  pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        rot_ee = self.pd.oMf[self.ee_frame].rotation
        rpy_ee = pin.rpy.matrixToRpy(rot_ee)
        left = np.eye(6)
        left[3:6, 3:6] = _euler_rate_matrix(rpy_ee[0], rpy_ee[1]) @ rot_ee.T
        binv = np.eye(self.dof)  # w = B^-1 qdot, B = diag(R, T, I)
        binv[0:3, 0:3] = pin.rpy.rpyToMatrix(*q[3:6]).T
        binv[3:6, 3:6] = np.linalg.inv(_euler_rate_matrix(q[3], q[4]))
        return left @ jg @ binv

    def task_derivatives(self, q: np.ndarray, qdot: np.ndarray, h: float = 1e-4
                         ) -> tuple[np.ndarray, np.ndarray]:
        """``J`` and ``Jdot qdot`` by central differences of Pinocchio's FK (not our kernel)."""
        def wrap(d: np.ndarray) -> np.ndarray:
            d = d.copy()
            d[3:6] = (d[3:6] + np.pi) % (2 * np.pi) - np.pi
            return d

        eye = np.eye(self.dof)
        jac = np.column_stack([wrap(self.task(q + h * e) - self.task(q - h * e)) / (2 * h)
                               for e in eye])
        hh = 1e-3
        x0 = self.task(q)
        jdqd = (wrap(self.task(q + hh * qdot) - x0) + wrap(self.task(q - hh * qdot) - x0)) \
            / hh**2
        return jac, jdqd

    # ------------------------------------------------------------------ dynamics
    def _body_jacobians(self, q: np.ndarray, w: np.ndarray) -> list[np.ndarray]:
        self._kinematics(q, w)
        return [pin.getJointJacobian(self.pm, self.pd, j, pin.ReferenceFrame.LOCAL)
                for j in self.joint_ids]

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        jacs = self._body_jacobians(q, np.zeros(self.dof))
        return sum(jb.T @ ib @ jb for jb, ib in zip(jacs, self.inertias, strict=True))

    def coriolis(self, q: np.ndarray, w: np.ndarray) -> np.ndarray:
        jacs = self._body_jacobians(q, w)
        out = np.zeros(self.dof)
        for jb, ib, jid in zip(jacs, self.inertias, self.joint_ids, strict=True):
            v = self.pd.v[jid].vector  # body twist [lin; ang], body frame
            acc = self.pd.a[jid].vector  # spatial acceleration with wdot = 0
            h = ib @ v
            cross = np.concatenate((np.cross(v[3:6], h[0:3]),
                                    np.cross(v[0:3], h[0:3]) + np.cross(v[3:6], h[3:6])))
            out += jb.T @ (ib @ acc + cross)
        return out

    def drag(self, q: np.ndarray, w: np.ndarray) -> np.ndarray:
        jacs = self._body_jacobians(q, w)
        out = np.zeros(self.dof)
        out[0:6] += (self.hull_linear + self.hull_quadratic * np.abs(w[0:6])) * w[0:6]
        for jb, jid, (length, cn, ca, lin) in zip(jacs[1:], self.joint_ids[1:], self.strips,
                                                   strict=True):
            v = self.pd.v[jid].vector
            # sections s in [0, L], vectorized: velocity v_lin + omega x (s e_x)
            s = 0.5 * length * (_FINE_NODES + 1.0)
            vs = v[0:3][None, :] + np.cross(v[3:6][None, :], np.outer(s, [1.0, 0.0, 0.0]))
            vn = vs.copy()
            vn[:, 0] = 0.0
            f = -cn * np.linalg.norm(vn, axis=1)[:, None] * vn - lin * vs
            f[:, 0] -= ca * np.abs(vs[:, 0]) * vs[:, 0]
            moment = np.cross(np.outer(s, [1.0, 0.0, 0.0]), f)
            weights = 0.5 * length * _FINE_WEIGHTS
            total = np.concatenate((weights @ f, weights @ moment))
            out -= jb.T @ total  # D w is minus the generalized drag force
        return out

    def restoring(self, q: np.ndarray) -> np.ndarray:
        jacs = self._body_jacobians(q, np.zeros(self.dof))
        out = np.zeros(self.dof)
        for jb, jid, (weight, cg, buoy, cb) in zip(jacs, self.joint_ids, self.weights,
                                                    strict=True):
            down = self.pd.oMi[jid].rotation.T @ np.array([0.0, 0.0, 1.0])  # NED down, body
            fg, fb = weight * down, -buoy * down
            wrench = np.concatenate((fg + fb, np.cross(cg, fg) + np.cross(cb, fb)))
            out -= jb.T @ wrench  # G is minus the generalized restoring force (Fossen 4.5)
        return out


# --------------------------------------------------------------------------- comparison

STATES_SEED = 11


def _states(dof: int, count: int) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(STATES_SEED)
    out = []
    for _ in range(count):
        q = np.concatenate((rng.uniform(-3, 3, 3), rng.uniform(-1.0, 1.0, 3),
                            rng.uniform(-1.5, 1.5, dof - 6)))
        w = rng.uniform(-0.6, 0.6, dof)
        out.append((q, w))
    return out


def observe(model: UvmsModel, q: np.ndarray, w: np.ndarray) -> dict[str, np.ndarray]:
    """What the model exposes: ``M``, the parts of ``xi``, ``E``, limits, poses, ``J``."""
    pos, rot = model.link_poses(q)
    kin = model.end_effector_kinematics(q, model.velocity_transform(q) @ w)
    return {"M": model.mass_matrix(q), "Cw": model.coriolis(q, w), "Dw": model.drag(q, w),
            "G": model.restoring(q), "E": model.actuator_matrix(),
            "limits": np.concatenate((model.actuator_min, model.actuator_max)),
            "positions": pos, "rotations": rot, "J": kin.jacobian}


def expect(oracle: Oracle, q: np.ndarray, w: np.ndarray) -> dict[str, np.ndarray]:
    pos, rot = oracle.poses(q)
    return {"M": oracle.mass_matrix(q), "Cw": oracle.coriolis(q, w),
            "Dw": oracle.drag(q, w), "G": oracle.restoring(q), "E": oracle.E,
            "limits": np.concatenate((oracle.lower, oracle.upper)),
            "positions": pos, "rotations": rot, "J": oracle.jacobian(q)}


# relative to the largest entry (measured at the three states: 8e-15 or less for every
# quantity); the drag oracle's 200-node rule and the model's 16-24 nodes agree because
# the cross-flow does not vanish on a link at these states (smooth integrands)
TOLERANCE = {"M": 1e-11, "Cw": 1e-10, "Dw": 1e-10, "G": 1e-11, "E": 1e-13, "limits": 0.0,
             "positions": 1e-12, "rotations": 1e-12, "J": 1e-11}


def assert_agree(got: dict[str, np.ndarray], want: dict[str, np.ndarray], what: str) -> None:
    for key, tol in TOLERANCE.items():
        scale = max(1.0, float(np.abs(want[key]).max()))
        np.testing.assert_allclose(got[key], want[key], rtol=0, atol=tol * scale,
                                   err_msg=f"{what}: {key}")


# --------------------------------------------------------------------------- tests


@pytest.fixture(scope="module")
def varied() -> tuple[UvmsModel, Oracle]:
    data = varied_dict()
    return UvmsModel(config_from_dict(data)), Oracle(data)


def test_the_varied_config_is_what_the_oracle_assumes(varied: tuple[UvmsModel, Oracle]) -> None:
    # guard the test itself: nothing is at a default that would hide a dropped parameter
    model, _ = varied
    cfg = model.config
    assert cfg.added_mass_enabled and len(cfg.links) == 3 and len(cfg.thrusters) == 6
    assert all(x != 0.0 for x in cfg.vehicle.linear_drag + cfg.vehicle.quadratic_drag)
    coefficients = [(lk.added_mass_coefficient, lk.normal_drag_coefficient,
                     lk.axial_drag_coefficient, lk.linear_drag_coefficient)
                    for lk in cfg.links]
    assert all(c not in (0.0, 1.0) for row in coefficients for c in row)
    assert len({c for row in coefficients for c in row}) == 12  # all different
    assert cfg.vehicle.center_of_gravity != cfg.vehicle.center_of_buoyancy


@pytest.mark.parametrize("index", range(3))
def test_model_matches_the_oracle(varied: tuple[UvmsModel, Oracle], index: int) -> None:
    model, oracle = varied
    q, w = _states(model.dof, 3)[index]
    assert_agree(observe(model, q, w), expect(oracle, q, w), f"state {index}")


def test_jacobian_and_jdot_qdot_match_differences_of_pinocchio_fk(
        varied: tuple[UvmsModel, Oracle]) -> None:
    model, oracle = varied
    for q, w in _states(model.dof, 2):
        qdot = model.velocity_transform(q) @ w
        kin = model.end_effector_kinematics(q, qdot)
        jac, jdqd = oracle.task_derivatives(q, qdot)
        np.testing.assert_allclose(kin.jacobian, jac, rtol=0, atol=1e-7)
        np.testing.assert_allclose(kin.jdot_qdot, jdqd, rtol=0,
                                   atol=2e-5 * max(1.0, np.abs(jdqd).max()))
        np.testing.assert_allclose(model.task_coordinates(q)[0:3], oracle.task(q)[0:3],
                                   atol=1e-12)


# Each physical parameter, changed on its own. The model's output must change (the
# parameter reaches M, xi, E, the limits or the kinematics) and still equal the oracle.
def _set(path: str, value: Any) -> tuple[str, Any]:
    return path, value


PERTURBATIONS = [
    _set("environment.gravity", 9.5),
    _set("environment.water_density", 1030.0),
    _set("added_mass_enabled", False),
    _set("vehicle.mass", 990.0),
    _set("vehicle.length", 2.2),
    _set("vehicle.diameter", 0.9),
    _set("vehicle.center_of_gravity", [0.01, 0.02, 0.04]),
    _set("vehicle.center_of_buoyancy", [0.02, -0.03, -0.01]),
    _set("vehicle.inertia", [45.0, 240.0, 255.0, -1.0, 2.5, -2.0]),
    _set("vehicle.displaced_volume", 0.93),
    _set("vehicle.added_mass", [150.0, 600.0, 650.0, 5.0, 70.0, 75.0]),
    _set("vehicle.quadratic_drag", [75.0, 380.0, 440.0, 12.0, 95.0, 80.0]),
    _set("vehicle.linear_drag", [20.0, 45.0, 40.0, 8.0, 10.0, 16.0]),
    _set("arm.mount.origin_xyz", [0.85, -0.04, 0.3]),
    _set("arm.end_effector.origin_xyz", [0.45, -0.02, 0.03]),
    _set("arm.end_effector.origin_rpy", [-0.1, 0.25, -0.3]),
    _set("thrusters.0.position", [0.75, 0.25, -0.05]),
    _set("thrusters.2.direction", [0.0, 0.8, -0.6]),
    _set("thrusters.3.force_limits", [-170.0, 200.0]),
] + [item for i in range(3) for item in (
    _set(f"arm.links.{i}.length", [0.95, 0.75, 0.55][i]),
    _set(f"arm.links.{i}.radius", [0.085, 0.065, 0.045][i]),
    _set(f"arm.links.{i}.mass", [26.0, 8.0, 5.0][i]),
    _set(f"arm.links.{i}.center_of_gravity", [[0.5, -0.01, 0.01], [0.33, 0.0, 0.01],
                                              [0.2, 0.003, -0.002]][i]),
    _set(f"arm.links.{i}.center_of_buoyancy", [[0.44, 0.0, 0.02], [0.3, -0.01, 0.0],
                                               [0.3, 0.0, 0.004]][i]),
    _set(f"arm.links.{i}.inertia", [[0.1, 1.7, 1.75, 0.01, 0.0, -0.01],
                                    [0.015, 0.38, 0.39, 0.0, 0.001, 0.0],
                                    [0.012, 0.1, 0.105, 0.0005, 0.0, 0.0]][i]),
    _set(f"arm.links.{i}.displaced_volume", [0.021, 0.008, 0.0041][i]),
    _set(f"arm.links.{i}.added_mass_coefficient", [0.95, 1.1, 0.5][i]),
    _set(f"arm.links.{i}.normal_drag_coefficient", [1.15, 1.0, 1.2][i]),
    _set(f"arm.links.{i}.axial_drag_coefficient", [0.02, 0.004, 0.01][i]),
    _set(f"arm.links.{i}.linear_drag_coefficient", [2.0, 2.5, 1.8][i]),
    _set(f"arm.links.{i}.joint.origin_xyz", [[0.95, 0.0, 0.2], [0.72, 0.02, 0.0],
                                             [0.7, -0.01, 0.01]][i]),
    _set(f"arm.links.{i}.joint.origin_rpy", [[0.0, 0.1, 0.1], [0.1, -0.1, 0.0],
                                             [0.0, 0.2, -0.1]][i]),
    _set(f"arm.links.{i}.joint.axis", [[0.0, 1.0, 0.0], [0.0, 0.8, 0.6],
                                       [0.6, 0.0, 0.8]][i]),
    _set(f"arm.links.{i}.joint.effort_limits", [[-140.0, 170.0], [-70.0, 90.0],
                                                [-35.0, 40.0]][i]),
)]


def _apply(data: dict[str, Any], path: str, value: Any) -> dict[str, Any]:
    out = copy.deepcopy(data)
    node: Any = out["uvms_model"]
    keys = path.split(".")
    for key in keys[:-1]:
        node = node[int(key)] if key.isdigit() else node[key]
    node[keys[-1]] = value
    return out


@pytest.fixture(scope="module")
def base_observation(varied: tuple[UvmsModel, Oracle]) -> dict[str, np.ndarray]:
    model, _ = varied
    q, w = _states(model.dof, 1)[0]
    return observe(model, q, w)


@pytest.mark.parametrize(("path", "value"), PERTURBATIONS, ids=[p for p, _ in PERTURBATIONS])
def test_each_parameter_reaches_the_model(base_observation: dict[str, np.ndarray],
                                          path: str, value: Any) -> None:
    data = _apply(varied_dict(), path, value)
    model = UvmsModel(config_from_dict(data))
    q, w = _states(model.dof, 1)[0]
    got = observe(model, q, w)
    changed = [key for key in got
               if not np.allclose(got[key], base_observation[key], rtol=0, atol=1e-9)]
    assert changed, f"changing {path} changed none of M, xi, E, the limits or the kinematics"
    assert_agree(got, expect(Oracle(data), q, w), path)


# ------------------------------------------------------------- readable closed forms


def _hull_dict(**vehicle: Any) -> dict[str, Any]:
    data = varied_dict()
    root = data["uvms_model"]
    root["arm"] = {"links": [], "end_effector": {}}
    root["vehicle"].update(vehicle)
    return data


def test_hull_added_mass_is_lamb_with_the_semi_axes() -> None:
    # 3:1 spheroid L = 2.4 m, D = 0.8 m: a = 1.2, b = 0.4 (semi-axes), rho = 1010.
    data = _hull_dict(center_of_gravity=[0.0, 0.0, 0.0], inertia=[40, 250, 260, 0, 0, 0])
    model = UvmsModel(config_from_dict(data))
    a, b, rho = 1.2, 0.4, 1010.0
    k1, k2, kr = lamb_factors_by_quadrature(a, b)
    # Lamb's table (1932, Sec. 373), row a/b = 2.99: k1 = 0.122, k2 = 0.803, k' = 0.465
    assert (k1, k2, kr) == pytest.approx((0.122, 0.803, 0.465), abs=1.5e-3)
    displaced = rho * 4 / 3 * math.pi * a * b * b  # 812.3 kg
    iy = displaced * (a * a + b * b) / 5
    expected = np.diag([950 + k1 * displaced, 950 + k2 * displaced, 950 + k2 * displaced,
                        40.0, 250 + kr * iy, 260 + kr * iy])
    np.testing.assert_allclose(model.mass_matrix(np.zeros(6)), expected, rtol=1e-10,
                               atol=1e-9)
    # Munk moment (m11 - m33) u w of the pure translation (Fossen 2011, Eq. 6.45)
    u, wv = 1.1, -0.3
    xi = model.coriolis(np.zeros(6), np.array([u, 0.0, wv, 0.0, 0.0, 0.0]))
    assert xi[4] == pytest.approx((k1 - k2) * displaced * u * wv, rel=1e-10)


def test_hull_linear_and_quadratic_drag_at_known_velocities() -> None:
    model = UvmsModel(config_from_dict(_hull_dict()))
    linear = np.array([25.0, 40.0, 45.0, 6.0, 12.0, 14.0])
    quadratic = np.array([70.0, 400.0, 420.0, 15.0, 90.0, 85.0])
    for speed in (0.05, -0.3, 1.2):
        for axis in range(6):
            w = np.zeros(6)
            w[axis] = speed
            expected = np.zeros(6)
            expected[axis] = linear[axis] * speed + quadratic[axis] * abs(speed) * speed
            np.testing.assert_allclose(model.drag(np.zeros(6), w), expected, atol=1e-12)


def test_hull_buoyancy_is_rho_g_v_at_the_centre_of_buoyancy() -> None:
    # level hull: heave force W - B with V = 4/3 pi a b^2; moments from CG and CB offsets
    model = UvmsModel(config_from_dict(_hull_dict()))
    g, rho = 9.79, 1010.0
    weight, buoy = 950.0 * g, rho * g * 4 / 3 * math.pi * 1.2 * 0.4**2
    cg, cb = np.array([0.03, -0.02, 0.06]), np.array([-0.05, 0.01, -0.02])
    down = np.array([0.0, 0.0, 1.0])
    expected = -np.concatenate(((weight - buoy) * down,
                                np.cross(cg, weight * down) - np.cross(cb, buoy * down)))
    np.testing.assert_allclose(model.restoring(np.zeros(6)), expected, atol=1e-9)


def test_link_added_mass_is_strip_theory_with_its_coefficient() -> None:
    # One horizontal link along body x, joint axis body y, vehicle translation and the
    # joint rate: the fluid adds m' L to heave, -m' L^2/2 ... (sign: +z down, rotation
    # about +y moves the tip up) and m' L^3/3 to the joint, m' = C_a rho pi r^2.
    data = varied_dict()
    root = data["uvms_model"]
    link = copy.deepcopy(root["arm"]["links"][0])
    link["joint"] = {"origin_xyz": [0.9, 0.0, 0.25], "axis": [0.0, 1.0, 0.0],
                     "effort_limits": [-1.0, 1.0]}
    link.pop("center_of_gravity")
    root["arm"] = {"links": [link], "end_effector": {}, "mount": {"origin_xyz": [0, 0, 0]}}
    with_fluid = UvmsModel(config_from_dict(data)).mass_matrix(np.zeros(7))
    root["added_mass_enabled"] = False
    rigid = UvmsModel(config_from_dict(data)).mass_matrix(np.zeros(7))
    length, r, ca, rho = 0.9, 0.09, 0.85, 1010.0
    mp = ca * rho * math.pi * r * r
    fluid = with_fluid - rigid
    k1, k2, kr = lamb_factors_by_quadrature(1.2, 0.4)
    md = rho * 4 / 3 * math.pi * 1.2 * 0.4**2
    assert fluid[2, 2] == pytest.approx(k2 * md + mp * length, rel=1e-12)  # heave
    assert fluid[6, 6] == pytest.approx(mp * length**3 / 3, rel=1e-12)  # joint
    assert fluid[2, 6] == pytest.approx(-mp * length**2 / 2, rel=1e-12)  # heave-joint
    assert fluid[0, 0] == pytest.approx(k1 * md, rel=1e-12)  # nothing along the axis
    # joint on the hull at x0 = 0.9, z0 = 0.25: pitch-joint coupling includes the
    # lever arm of the joint, m' int (s + x0) s ds
    assert fluid[4, 6] == pytest.approx(mp * (length**3 / 3 + 0.9 * length**2 / 2),
                                        rel=1e-12)


def test_thruster_columns_and_limits_from_the_config_numbers() -> None:
    model = UvmsModel(config_from_dict(varied_dict()))
    e = model.actuator_matrix()
    # t6: direction (0.6, 0.8, 0) (given with norm 1 + 9e-7), position (-0.2, -0.15, -0.25)
    d = np.array([0.6, 0.8, 0.0])
    np.testing.assert_allclose(e[0:3, 5], d, rtol=0, atol=1e-15)
    np.testing.assert_allclose(e[3:6, 5], [0.25 * 0.8, -0.25 * 0.6, -0.2 * 0.8 + 0.15 * 0.6],
                               rtol=0, atol=1e-15)
    np.testing.assert_array_equal(model.actuator_min,
                                  [-300, -250, -200, -180, -120, -90, -150, -80, -30])
    np.testing.assert_array_equal(model.actuator_max,
                                  [350, 275, 220, 190, 150, 110, 180, 60, 45])
