"""The vehicle-manipulator model: public API over the compiled kernels.

``UvmsModel`` is built once from a validated :class:`~uvms_model.config.ModelConfig`;
it packs the bodies into flat arrays and every query runs one compiled kernel
(:mod:`uvms_model.kernels`). Equation numbers refer to the UDMP paper
(``shared/paper/udmp-uvms-paper.txt``); conventions are stated in ``docs/model.md``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from uvms_model import hydrodynamics as hydro
from uvms_model import kernels as k
from uvms_model.config import as_vec6, load_config, ModelConfig

FloatArray = NDArray[np.float64]

# Butcher tableau (A, b) of the classical Runge-Kutta method (Kutta 1901)
RK4_TABLEAU: tuple[FloatArray, FloatArray] = (
    np.array([[0.0, 0.0, 0.0, 0.0], [0.5, 0.0, 0.0, 0.0], [0.0, 0.5, 0.0, 0.0],
              [0.0, 0.0, 1.0, 0.0]]),
    np.array([1.0, 2.0, 2.0, 1.0]) / 6.0)

_FLOAT64 = np.dtype(np.float64)
VEHICLE_COORDINATES = ("x", "y", "z", "roll", "pitch", "yaw")
VEHICLE_VELOCITIES = ("u", "v", "w", "p", "q", "r")


@dataclass(frozen=True)
class ControlTerms:
    """Model terms of one control period (Eq. 13).

    Attributes
    ----------
    mass_matrix : (6+n, 6+n) ``M(q)``
    bias : (6+n,) ``xi = C w + D w + G`` (N, N m)
    eta : (6+n, p) ``B M^-1 E``
    lambda_dot : (6+n,) ``Bdot w - B M^-1 xi``
    """

    mass_matrix: FloatArray
    bias: FloatArray
    eta: FloatArray
    lambda_dot: FloatArray


class KernelArrays(NamedTuple):
    """The model's packed arrays, in the argument order of :mod:`uvms_model.kernels`.

    What a package with its own compiled loop over the model passes on (the planner's
    kernel, the allocator's step): read-only views, one compiled signature. A NamedTuple,
    so numba takes it as a tuple; compiled code reads the fields by name
    (``mdl.tree``) or unpacks it. ``nb`` = bodies (the vehicle, then the links).
    """

    tree: FloatArray  # (nb, 4, 3) joint frames: rotation to the parent (rows 0-2), origin (m)
    axes: FloatArray  # (nb, 3) joint axes in the body frame (the vehicle's row unused)
    inertia: FloatArray  # (nb, 6, 6) body inertias, rigid body plus added mass (kg, kg m^2)
    restoring: FloatArray  # (nb, 8) [W (N), r_g (m), B (N), r_b (m)] per body
    drag6: FloatArray  # (nb, 12) hull linear and quadratic drag (vehicle row)
    strip: FloatArray  # (nb, nodes, 4) strip-theory drag nodes of the links
    ee: FloatArray  # (4, 3) end-effector frame in the last link: rotation rows, origin (m)
    gravity_dir: FloatArray  # (3,) direction of gravity in world_ned (+z)
    added: FloatArray  # (nb, 6, 6) the added-mass part of ``inertia``
    current: FloatArray  # (3,) water velocity in world_ned (m/s): still water (zeros)


@dataclass(frozen=True)
class EndEffectorKinematics:
    """End-effector pose (``world_ned``), ``J(q)`` and ``Jdot qdot`` for the task space."""

    position: FloatArray  # (3,) m
    rotation: FloatArray  # (3, 3) end-effector frame -> world_ned
    jacobian: FloatArray  # (6, 6+n)
    jdot_qdot: FloatArray  # (6,)


def _body_arrays(cfg: ModelConfig) -> tuple[FloatArray, ...]:
    """Return the per-body arrays of the kernels: vehicle (body 0), then the links.

    Returns ``tree`` (nb, 4, 3) joint origins (rotation rows, then the offset, m),
    ``axes`` (nb, 3), ``inertia`` (nb, 6, 6) rigid body plus added mass (Eq. 8's ``M``
    per body; symmetrized), ``added`` (nb, 6, 6) its added-mass part, ``restoring``
    (nb, 8) ``[W, r_g, B, r_b]`` (N, m), ``drag6`` (nb, 12) the hull's linear and quadratic
    drag and ``strip`` (nb, nodes, 4) the links' strip-theory drag nodes.
    """
    env = cfg.environment
    rho, g = env.water_density, env.gravity
    links = cfg.links
    nb = 1 + len(links)
    nodes = max([lk.quadrature_nodes for lk in links], default=1)
    tree = np.zeros((nb, 4, 3))
    axes = np.zeros((nb, 3))
    inertia = np.zeros((nb, 6, 6))
    added = np.zeros((nb, 6, 6))  # the added-mass part of inertia (water current)
    restoring = np.zeros((nb, 8))
    drag6 = np.zeros((nb, 12))
    strip = np.zeros((nb, nodes, 4))
    tree[0, 0:3] = np.eye(3)
    veh = cfg.vehicle
    inertia[0] = hydro.rigid_body_inertia(veh.mass, veh.center_of_gravity, veh.inertia)
    if cfg.added_mass_enabled:
        added[0] = np.diag(veh.added_mass)
        inertia[0] += added[0]
    restoring[0] = [veh.mass * g, *veh.center_of_gravity,
                    rho * veh.displaced_volume * g, *veh.center_of_buoyancy]
    drag6[0, 0:6] = veh.linear_drag
    drag6[0, 6:12] = veh.quadratic_drag
    for b, lk in enumerate(links, start=1):
        jt = lk.joint
        tree[b, 0:3] = k.rotation_rpy(*jt.origin_rpy)
        tree[b, 3] = jt.origin_xyz
        axes[b] = jt.axis
        inertia[b] = hydro.rigid_body_inertia(lk.mass, lk.center_of_gravity, lk.inertia)
        if cfg.added_mass_enabled:
            added[b] = hydro.cylinder_strip_added_mass(
                lk.radius, lk.length, rho, lk.added_mass_coefficient)
            inertia[b] += added[b]
        restoring[b] = [lk.mass * g, *lk.center_of_gravity,
                        rho * lk.displaced_volume * g, *lk.center_of_buoyancy]
        strip[b, : lk.quadrature_nodes] = hydro.strip_drag_nodes(
            lk.radius, lk.length, rho, lk.normal_drag_coefficient,
            lk.axial_drag_coefficient, lk.quadrature_nodes, lk.linear_drag_coefficient)
    # the kernels read only the upper triangles of the body inertias (kernels.crba)
    if not np.allclose(inertia, inertia.transpose(0, 2, 1), rtol=1e-12, atol=0.0):
        raise ValueError("body inertias must be symmetric (rigid body + added mass)")
    inertia = 0.5 * (inertia + inertia.transpose(0, 2, 1))
    return tree, axes, inertia, added, restoring, drag6, strip


def _actuator_matrix(cfg: ModelConfig) -> FloatArray:
    """Eq. 9's ``E`` (6+n, p): ``[d_i; r_i x d_i]`` per thruster, a unit torque per joint."""
    n_joints = len(cfg.links)
    act = np.zeros((6 + n_joints, len(cfg.thrusters) + n_joints))
    for i, th in enumerate(cfg.thrusters):
        d = np.asarray(th.direction)
        act[0:3, i] = d
        act[3:6, i] = np.cross(np.asarray(th.position), d)
    for j in range(n_joints):
        act[6 + j, len(cfg.thrusters) + j] = 1.0
    return act


class UvmsModel:
    """Kinematics and dynamics of a 6-dof vehicle carrying an n-link revolute arm.

    Coordinates ``q = [x, y, z, roll, pitch, yaw, q_1..q_n]`` (``world_ned``, ZYX Euler
    angles, joint angles; m and rad); quasi-velocities
    ``w = [u, v, w, p, q, r, qdot_1..qdot_n]`` (``base_link_frd``; m/s, rad/s).
    Actuators: the thrusters in config order, then one torque per joint.
    """

    def __init__(self, config: ModelConfig) -> None:
        self.config = config
        self._pack()

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_yaml(cls, path: str | Path) -> UvmsModel:
        """Load, validate and build the model of a YAML file (``config/uvms.yaml``)."""
        return cls(load_config(path))

    def _pack(self) -> None:
        """Pack the bodies, the end effector and the actuators into the kernels' arrays."""
        cfg = self.config
        links = cfg.links
        self.n_joints = len(links)
        self.dof = 6 + self.n_joints
        tree, axes, inertia, added, restoring, drag6, strip = _body_arrays(cfg)
        ee = np.zeros((4, 3))
        ee[0:3] = k.rotation_rpy(*cfg.end_effector_rpy)
        ee[3] = cfg.end_effector_xyz
        act = _actuator_matrix(cfg)
        self._tree, self._axes, self._inertia = tree, axes, inertia
        self._restoring, self._drag6, self._strip, self._ee = restoring, drag6, strip, ee
        self._gravity_dir = np.array([0.0, 0.0, 1.0])  # world_ned: gravity points down (+z)
        self._act = act
        self._added = added
        self._no_current = np.zeros(3)
        # read-only, all of them: one compiled signature per kernel (a writable array is
        # another numba type; the plant's packed constants are read-only views)
        for arr in (tree, axes, inertia, restoring, drag6, strip, ee, act, added,
                    self._gravity_dir, self._no_current):
            arr.setflags(write=False)
        self._pack_names_and_limits()

    def _pack_names_and_limits(self) -> None:
        """Actuator, coordinate, velocity and body names; the actuators' limits (read-only)."""
        cfg = self.config
        links = cfg.links
        self.n_actuators = len(cfg.thrusters) + self.n_joints
        self.actuator_names: tuple[str, ...] = tuple(
            [t.name for t in cfg.thrusters] + [lk.joint.name for lk in links])
        self.coordinate_names: tuple[str, ...] = VEHICLE_COORDINATES + tuple(
            lk.joint.name for lk in links)
        self.velocity_names: tuple[str, ...] = VEHICLE_VELOCITIES + tuple(
            f"{lk.joint.name}_rate" for lk in links)
        self.body_names: tuple[str, ...] = ("vehicle",) + tuple(lk.name for lk in links)
        self.actuator_min = np.array([t.force_min for t in cfg.thrusters]
                                     + [lk.joint.effort_min for lk in links])
        self.actuator_max = np.array([t.force_max for t in cfg.thrusters]
                                     + [lk.joint.effort_max for lk in links])
        self.n_thrusters = len(cfg.thrusters)
        self.actuator_min.setflags(write=False)  # limits of the model: not to be edited
        self.actuator_max.setflags(write=False)

    def kernel_arrays(self) -> KernelArrays:
        """Return the packed arrays the compiled kernels take (read-only views, by name).

        See :class:`KernelArrays`: the argument order of :mod:`uvms_model.kernels` (e.g.
        ``kernels.bias``, ``kernels.inverse_dynamics``); ``current`` is still water.
        """
        return KernelArrays(self._tree, self._axes, self._inertia, self._restoring,
                            self._drag6, self._strip, self._ee, self._gravity_dir,
                            self._added, self._no_current)

    # ------------------------------------------------------------------ helpers
    def _vec(self, x: ArrayLike, size: int, name: str) -> FloatArray:
        """``x`` as the contiguous, writeable float64 vector the kernels are compiled for.

        Any other layout (a strided view, a read-only array, another dtype) would make
        numba compile a new specialization at run time (tens of seconds), so it is copied.
        """
        if type(x) is np.ndarray and x.dtype is _FLOAT64 and x.shape == (size,):
            flags = x.flags
            if flags.c_contiguous and flags.writeable:
                return x
        arr = np.array(x, dtype=np.float64)
        if arr.shape != (size,):
            raise ValueError(f"{name}: expected shape ({size},), got {arr.shape}")
        return arr

    def _current(self, current: ArrayLike | None) -> FloatArray:
        """Water velocity (``world_ned``, m/s) for the kernels; ``None`` is still water."""
        if current is None:
            return self._no_current
        arr = np.array(current, dtype=np.float64)
        if arr.shape != (3,):
            raise ValueError(f"current: expected shape (3,), got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"current must be finite (got {arr.tolist()})")
        arr.setflags(write=False)  # one compiled signature (still water's is read-only)
        return arr

    # ------------------------------------------------------------------ kinematics
    def velocity_transform(self, q: ArrayLike) -> FloatArray:
        """``B(q)`` of Eq. 11, ``qdot = B w``."""
        return k.velocity_transform(self._vec(q, self.dof, "q"))

    def velocity_transform_dot(self, q: ArrayLike, w: ArrayLike) -> FloatArray:
        """``Bdot(q, w)`` of Eq. 12."""
        return k.velocity_transform_dot(self._vec(q, self.dof, "q"), self._vec(w, self.dof, "w"))

    def velocity_transform_inverse(self, q: ArrayLike) -> FloatArray:
        """``B(q)^-1`` of Eq. 11, ``w = B^-1 qdot`` (singular at pitch = +-90 deg)."""
        return k.velocity_transform_inverse(self._vec(q, self.dof, "q"))

    def link_poses(self, q: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """World positions (nb+1, 3) and rotations (nb+1, 3, 3) of every body frame.

        Index 0 is the vehicle (``base_link_frd``), 1..n the joint/link frames, the last
        one the end effector.
        """
        return k.link_poses(self._vec(q, self.dof, "q"), self._tree, self._axes, self._ee)

    def end_effector_pose(self, q: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """End-effector position (m) and rotation matrix (to ``world_ned``)."""
        pos, rot = self.link_poses(q)
        return pos[-1].copy(), rot[-1].copy()

    def end_effector_poses(self, q_rows: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """End-effector positions ``(N, 3)`` (m) and rotations ``(N, 3, 3)`` of ``N`` states.

        Row ``i`` is :meth:`end_effector_pose` of ``q_rows[i]`` bit for bit, in one
        compiled call (the in-process twin's block of periods).
        """
        from uvms_model import batch_kernels

        rows = np.ascontiguousarray(q_rows, dtype=np.float64)
        if rows.ndim != 2 or rows.shape[1] != self.dof:
            raise ValueError(f"q_rows: shape (N, {self.dof}) expected, got {rows.shape}")
        return batch_kernels.end_effector_poses(rows, self._tree, self._axes, self._ee)

    def task_coordinates(self, q: ArrayLike) -> FloatArray:
        """Task-space coordinates ``x = [p_ee; roll, pitch, yaw of the end effector]``."""
        pos, rot = self.end_effector_pose(q)
        return np.concatenate((pos, k.rpy_from_rotation(rot)))

    def end_effector_kinematics(self, q: ArrayLike,
                                qdot: ArrayLike | None = None) -> EndEffectorKinematics:
        """Pose, ``J(q) = dx/dq`` and ``Jdot qdot`` in one kernel call."""
        qv = self._vec(q, self.dof, "q")
        qd = np.zeros(self.dof) if qdot is None else self._vec(qdot, self.dof, "qdot")
        pos, rot, jac, jdqd = k.end_effector_kinematics(qv, qd, self._tree, self._axes,
                                                       self._ee)
        return EndEffectorKinematics(pos, rot, jac, jdqd)

    def jacobian(self, q: ArrayLike) -> FloatArray:
        """Task-space Jacobian ``J(q) = dx/dq``, 6 x (6+n) (Eqs. 3-4)."""
        return self.end_effector_kinematics(q).jacobian

    def jacobian_dot_times_qdot(self, q: ArrayLike, qdot: ArrayLike) -> FloatArray:
        """``Jdot(q, qdot) qdot`` (Eqs. 4, 24, 25), so ``xddot = J qddot + Jdot qdot``."""
        return self.end_effector_kinematics(q, qdot).jdot_qdot

    # ------------------------------------------------------------------ dynamics
    def mass_matrix(self, q: ArrayLike) -> FloatArray:
        """``M(q)`` of Eq. 8, rigid-body plus added mass, (6+n) x (6+n)."""
        return k.mass_matrix(self._vec(q, self.dof, "q"), self._tree, self._axes,
                             self._inertia, self._ee)

    def bias(self, q: ArrayLike, w: ArrayLike, terms: int = k.TERM_ALL,
             current: ArrayLike | None = None) -> FloatArray:
        """``xi(q, w) = C(q, w) w + D(q, w) w + G(q)`` of Eq. 10 (N, N m).

        ``terms`` selects parts by the bit mask of :mod:`uvms_model.kernels`
        (``TERM_CORIOLIS``, ``TERM_DRAG``, ``TERM_RESTORING``). ``current`` is a uniform,
        steady water velocity in ``world_ned`` (m/s; ``None``: still water): drag and the
        added-mass terms then act on the velocity relative to the water
        (``docs/model.md``, "Water current").
        """
        if isinstance(terms, bool) or not isinstance(terms, int) or not (
                0 < terms <= k.TERM_ALL):
            raise ValueError(f"terms: a non-empty combination of the TERM_* bits "
                             f"(1..{k.TERM_ALL}), got {terms!r}")
        return k.bias(self._vec(q, self.dof, "q"), self._vec(w, self.dof, "w"), self._tree,
                      self._axes, self._inertia, self._restoring, self._drag6, self._strip,
                      self._ee, self._gravity_dir, terms, self._added,
                      self._current(current))

    def coriolis(self, q: ArrayLike, w: ArrayLike,
                 current: ArrayLike | None = None) -> FloatArray:
        """``C(q, w) w``, rigid-body and added-mass Coriolis-centripetal terms."""
        return self.bias(q, w, k.TERM_CORIOLIS, current)

    def drag(self, q: ArrayLike, w: ArrayLike, current: ArrayLike | None = None) -> FloatArray:
        """``D(q, w_r) w_r``: the generalized drag force (dissipative, ``w . Dw >= 0``)."""
        return self.bias(q, w, k.TERM_DRAG, current)

    def restoring(self, q: ArrayLike) -> FloatArray:
        """``G(q)``: gravity and buoyancy as generalized forces."""
        return self.bias(q, np.zeros(self.dof), k.TERM_RESTORING)

    def actuator_matrix(self, q: ArrayLike | None = None) -> FloatArray:
        """``E`` of Eq. 9, (6+n) x p; constant in the body-frame formulation.

        Thruster ``i`` contributes ``[d_i; r_i x d_i]`` to the vehicle rows, joint
        actuator ``j`` a unit torque on joint ``j``. ``q`` is accepted for the API's
        symmetry and ignored: thrusters are fixed to the hull.
        """
        if q is not None:
            self._vec(q, self.dof, "q")
        return np.array(self._act)

    def forward_dynamics(self, q: ArrayLike, w: ArrayLike, forces: ArrayLike,
                         current: ArrayLike | None = None) -> FloatArray:
        """Eq. 10: ``wdot = M^-1 (E F - xi)`` for actuator forces ``F`` (N, N m)."""
        return k.forward_dynamics(
            self._vec(q, self.dof, "q"), self._vec(w, self.dof, "w"),
            self._vec(forces, self.n_actuators, "forces"), self._tree, self._axes,
            self._inertia, self._restoring, self._drag6, self._strip, self._ee,
            self._gravity_dir, self._act, self._added, self._current(current))

    def inverse_dynamics(self, q: ArrayLike, w: ArrayLike, wdot: ArrayLike,
                         current: ArrayLike | None = None) -> FloatArray:
        """Eq. 8: generalized force ``tau = M wdot + xi``."""
        return k.inverse_dynamics(
            self._vec(q, self.dof, "q"), self._vec(w, self.dof, "w"),
            self._vec(wdot, self.dof, "wdot"), self._tree, self._axes, self._inertia,
            self._restoring, self._drag6, self._strip, self._ee, self._gravity_dir,
            self._added, self._current(current))

    def rk4_step(self, q: ArrayLike, w: ArrayLike, forces: ArrayLike,
                 dt: float, current: ArrayLike | None = None) -> tuple[FloatArray, FloatArray]:
        """One RK4 step of ``qdot = B w`` (Eq. 11) and Eq. 10 with ``F`` held over ``dt`` (s)."""
        return k.rk4_step(
            self._vec(q, self.dof, "q"), self._vec(w, self.dof, "w"),
            self._vec(forces, self.n_actuators, "forces"), float(dt), self._tree,
            self._axes, self._inertia, self._restoring, self._drag6, self._strip, self._ee,
            self._gravity_dir, self._act, self._added, self._current(current))

    def rk4_steps(self, q: ArrayLike, w: ArrayLike, forces: ArrayLike, dt: float,
                  steps: int, current: ArrayLike | None = None
                  ) -> tuple[FloatArray, FloatArray]:
        """Take ``steps`` RK4 steps of Eqs. 10-11 of ``dt`` with ``F`` held, in one kernel call."""
        if isinstance(steps, bool) or not isinstance(steps, int | np.integer) or steps < 0:
            raise ValueError(f"steps must be an integer >= 0 (got {steps!r})")
        return k.rk4_steps(
            self._vec(q, self.dof, "q"), self._vec(w, self.dof, "w"),
            self._vec(forces, self.n_actuators, "forces"), float(dt), int(steps),
            self._tree, self._axes, self._inertia, self._restoring, self._drag6, self._strip,
            self._ee, self._gravity_dir, self._act, self._added, self._current(current))

    def control_terms(self, q: ArrayLike, w: ArrayLike,
                      current: ArrayLike | None = None) -> ControlTerms:
        """``M``, ``xi``, ``eta = B M^-1 E`` and ``lambda_dot`` (Eq. 13) in one call."""
        m, xi, eta, lam = k.evaluate(
            self._vec(q, self.dof, "q"), self._vec(w, self.dof, "w"), self._tree,
            self._axes, self._inertia, self._restoring, self._drag6, self._strip, self._ee,
            self._gravity_dir, self._act, self._added, self._current(current))
        return ControlTerms(m, xi, eta, lam)

    def eta(self, q: ArrayLike) -> FloatArray:
        """``eta = B M^-1 E`` of Eq. 13, (6+n) x p."""
        return self.control_terms(q, np.zeros(self.dof)).eta

    def lambda_dot(self, q: ArrayLike, w: ArrayLike,
                   current: ArrayLike | None = None) -> FloatArray:
        """``lambda_dot = Bdot w - B M^-1 xi`` of Eq. 13, so ``qddot = eta F + lambda_dot``."""
        return self.control_terms(q, w, current).lambda_dot

    def actuated_steps(self, q: ArrayLike, w: ArrayLike, actuator_state: ArrayLike,
                       command: ArrayLike, dt: float, steps: int, *,
                       kind: ArrayLike, p1: ArrayLike, p2: ArrayLike,
                       efficiency: ArrayLike | None = None,
                       tableau: tuple[ArrayLike, ArrayLike] | None = None,
                       current: ArrayLike | None = None
                       ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Integrate plant and actuator dynamics together in one compiled call.

        The plant's hot path (``uvms_sim``): ``steps`` explicit Runge-Kutta steps of
        ``dt`` (s) of ``qdot = B w`` (Eq. 11), Eq. 10 and the actuator states, with the
        command ``u`` (N, N m; clipped to the limits here) held. ``kind`` per actuator:
        ``kernels.ACTUATOR_IDEAL``, ``ACTUATOR_FIRST_ORDER`` (``p1`` = time constant,
        s) or ``ACTUATOR_YOERGER`` (``p1`` = alpha, 1/rad; ``p2`` = ``C_t``,
        N s^2/rad^2; Yoerger, Cooke & Slotine 1990). ``efficiency`` scales each output
        (1 healthy, 0 failed); ``tableau`` is ``(A, b)`` of the method (default RK4).
        :meth:`actuated_stepper` prepares the same call once for a loop.

        Returns
        -------
        q, w, actuator_state, applied
            State after the steps and the efforts applied at its end (N, N m).
        """
        stepper = self.actuated_stepper(kind, p1, p2, tableau)
        return stepper(q, w, actuator_state, command, dt, steps, efficiency, current)

    def actuated_stepper(self, kind: ArrayLike, p1: ArrayLike, p2: ArrayLike,
                         tableau: tuple[ArrayLike, ArrayLike] | None = None
                         ) -> ActuatedStepper:
        """Validate the actuator models once: the fast callable of :meth:`actuated_steps`."""
        return ActuatedStepper(self, kind, p1, p2, tableau)

    # ------------------------------------------------------------------ energy
    def kinetic_energy(self, q: ArrayLike, w: ArrayLike) -> float:
        """``T = 1/2 w^T M w`` (J), including the fluid's kinetic energy (added mass)."""
        wv = self._vec(w, self.dof, "w")
        return 0.5 * float(wv @ self.mass_matrix(q) @ wv)

    def potential_energy(self, q: ArrayLike) -> float:
        """Potential of weight and buoyancy (J): ``sum(-W z_g + B z_b)``, z down (NED)."""
        pos, rot = self.link_poses(q)
        total = 0.0
        for b in range(len(self.body_names)):
            zg = pos[b, 2] + rot[b, 2] @ self._restoring[b, 1:4]
            zb = pos[b, 2] + rot[b, 2] @ self._restoring[b, 5:8]
            total += -self._restoring[b, 0] * zg + self._restoring[b, 4] * zb
        return total

    def buoyancy_margins(self) -> dict[str, float]:
        """Relative net buoyancy ``(rho V - m) / m`` of each body (0: neutral)."""
        rho = self.config.environment.water_density
        out = {"vehicle": (rho * self.config.vehicle.displaced_volume
                           - self.config.vehicle.mass) / self.config.vehicle.mass}
        for lk in self.config.links:
            out[lk.name] = (rho * lk.displaced_volume - lk.mass) / lk.mass
        return out

    # ------------------------------------------------------------------ model error
    def perturbed(self, scale: float = 0.1, seed: int = 0, *,
                  preserve_trim: bool = True) -> UvmsModel:
        """Return a copy with physical parameters scaled by random factors in ``[1-s, 1+s]``.

        Per body, independent factors scale the mass (and its inertia tensor, so the
        body stays physical), the added mass, the drag coefficients and the displaced
        volume (buoyancy). With ``preserve_trim`` (default) the buoyancy of a body takes
        the factor of its mass, so a trimmed vehicle stays trimmed in the perturbed model:
        a literal 10 % on the hull's buoyancy alone is about 1 kN, more than the vertical
        thrusters of the paper's vehicle can produce (see ``docs/model.md``). Geometry,
        thruster layout and limits are not perturbed.
        """
        if not 0.0 <= scale < 1.0:
            raise ValueError(f"scale must be in [0, 1) (got {scale})")
        rng = np.random.default_rng(seed)
        cfg = self.config

        def factor() -> float:
            return float(1.0 + rng.uniform(-scale, scale))

        def scaled(v: tuple[float, ...], f: float
                   ) -> tuple[float, float, float, float, float, float]:
            return as_vec6([f * x for x in v])

        veh = cfg.vehicle
        fm, fa, fd, fb = factor(), factor(), factor(), factor()
        if preserve_trim:
            fb = fm
        vehicle = dataclasses.replace(
            veh, mass=fm * veh.mass, inertia=scaled(veh.inertia, fm),
            added_mass=scaled(veh.added_mass, fa),
            linear_drag=scaled(veh.linear_drag, fd),
            quadratic_drag=scaled(veh.quadratic_drag, fd),
            displaced_volume=fb * veh.displaced_volume)
        links = []
        for lk in cfg.links:
            fm, fa, fd, fb = factor(), factor(), factor(), factor()
            if preserve_trim:
                fb = fm
            links.append(dataclasses.replace(
                lk, mass=fm * lk.mass, inertia=scaled(lk.inertia, fm),
                added_mass_coefficient=fa * lk.added_mass_coefficient,
                normal_drag_coefficient=fd * lk.normal_drag_coefficient,
                axial_drag_coefficient=fd * lk.axial_drag_coefficient,
                linear_drag_coefficient=fd * lk.linear_drag_coefficient,
                displaced_volume=fb * lk.displaced_volume))
        return UvmsModel(dataclasses.replace(cfg, vehicle=vehicle, links=tuple(links)))

    def with_terms(self, *, added_mass: bool = True, drag: bool = True,
                   buoyancy: bool = True) -> UvmsModel:
        """Return a copy with added mass, drag or buoyancy switched off (tests, analysis)."""
        cfg = self.config
        veh = cfg.vehicle
        zero6 = (0.0,) * 6
        vehicle = dataclasses.replace(
            veh,
            linear_drag=veh.linear_drag if drag else zero6,
            quadratic_drag=veh.quadratic_drag if drag else zero6,
            displaced_volume=veh.displaced_volume if buoyancy else 0.0)
        links = tuple(dataclasses.replace(
            lk,
            normal_drag_coefficient=lk.normal_drag_coefficient if drag else 0.0,
            axial_drag_coefficient=lk.axial_drag_coefficient if drag else 0.0,
            linear_drag_coefficient=lk.linear_drag_coefficient if drag else 0.0,
            displaced_volume=lk.displaced_volume if buoyancy else 0.0) for lk in cfg.links)
        return UvmsModel(dataclasses.replace(
            cfg, vehicle=vehicle, links=links,
            added_mass_enabled=added_mass and cfg.added_mass_enabled))

    def warm_up(self) -> None:
        """Call every kernel once so that numba compiles (or loads from its cache) now.

        The first process after an install compiles for about a minute of CPU (the
        shared helpers once, then each entry point; ``docs/model.md``, "Compile time") and
        writes the cache next to the modules (or to ``NUMBA_CACHE_DIR``); later processes
        load it in well under a second. ``make setup`` calls this so that nodes start
        fast.
        """
        q = np.zeros(self.dof)
        w = np.zeros(self.dof)
        forces = np.zeros(self.n_actuators)
        self.forward_dynamics(q, w, forces)
        self.inverse_dynamics(q, w, w)
        self.rk4_step(q, w, forces, 1e-3)
        self.rk4_steps(q, w, forces, 1e-3, 1)
        ones = np.ones(self.n_actuators)
        self.actuated_steps(q, w, forces, forces, 1e-3, 1, kind=np.zeros(self.n_actuators),
                            p1=ones, p2=ones)
        self.bias(q, w, current=np.array([0.1, 0.0, 0.0]))
        self.control_terms(q, w)
        self.end_effector_kinematics(q, w)
        self.link_poses(q)
        self.end_effector_poses(q[None, :])
        self.mass_matrix(q)
        self.bias(q, w)
        self.velocity_transform_dot(q, w)
        self.velocity_transform_inverse(q)

    def __repr__(self) -> str:
        return (f"UvmsModel(dof={self.dof}, actuators={self.n_actuators}, "
                f"source={self.config.source!r})")



class ActuatedStepper:
    """:meth:`UvmsModel.actuated_steps` with the actuator models validated once.

    Calling it checks only the shapes and finiteness of the state and the command (the
    plant calls it once per control period).
    """

    def __init__(self, model: UvmsModel, kind: ArrayLike, p1: ArrayLike, p2: ArrayLike,
                 tableau: tuple[ArrayLike, ArrayLike] | None = None) -> None:
        p = model.n_actuators
        kinds = np.array(kind, dtype=np.int64)
        if kinds.shape != (p,) or not np.all((kinds >= 0) & (kinds <= k.ACTUATOR_YOERGER)):
            raise ValueError(f"kind: one of 0, 1, 2 per actuator (got {kinds.tolist()})")
        a1 = np.array(model._vec(p1, p, "p1"))
        a2 = np.array(model._vec(p2, p, "p2"))
        used1 = kinds != k.ACTUATOR_IDEAL
        used2 = kinds == k.ACTUATOR_YOERGER
        if not (np.all(np.isfinite(a1)) and np.all(a1[used1] > 0.0)
                and np.all(np.isfinite(a2)) and np.all(a2[used2] > 0.0)):
            raise ValueError("p1, p2: positive and finite for the actuators that use them")
        rk_a, rk_b = RK4_TABLEAU if tableau is None else tableau
        self._a = np.array(rk_a, dtype=np.float64)
        self._b = np.array(rk_b, dtype=np.float64)
        s = self._b.shape[0]
        if self._a.shape != (s, s) or np.any(np.triu(self._a) != 0.0):
            raise ValueError("tableau: an explicit method, A strictly lower triangular (s, s)")
        self._model = model
        self._fmin = np.array(model.actuator_min)
        self._fmax = np.array(model.actuator_max)
        self._ones = np.ones(p)
        m = model
        nb, ns = m._strip.shape[0], m._strip.shape[1]
        # the constants of kernels.plant_period, packed once (layout: see the kernel)
        self._consts = np.concatenate([np.ravel(a) for a in (
            a1, a2, self._fmin, self._fmax, self._a, self._b, m._tree, m._axes, m._inertia,
            m._restoring, m._drag6, m._strip, m._ee, m._gravity_dir, m._act, m._added)])
        self._layout = np.concatenate([np.array([nb, ns, p, s], dtype=np.int64), kinds])
        for arr in (self._consts, self._layout):
            arr.setflags(write=False)

    def __call__(self, q: ArrayLike, w: ArrayLike, actuator_state: ArrayLike,
                 command: ArrayLike, dt: float, steps: int,
                 efficiency: ArrayLike | None = None, current: ArrayLike | None = None
                 ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Take ``steps`` steps of ``dt`` (s); see :meth:`UvmsModel.actuated_steps`."""
        m = self._model
        if isinstance(steps, bool) or not isinstance(steps, int | np.integer) or steps < 0:
            raise ValueError(f"steps must be an integer >= 0 (got {steps!r})")
        if not (float(dt) > 0.0 and np.isfinite(dt)):
            raise ValueError(f"dt must be positive and finite (got {dt!r})")
        p = m.n_actuators
        u = np.array(m._vec(command, p, "command"), dtype=np.float64)  # checked, clipped: kernel
        eff = self._ones if efficiency is None else np.array(
            m._vec(efficiency, p, "efficiency"), dtype=np.float64)
        qc = np.array(m._vec(q, m.dof, "q"), dtype=np.float64)
        wc = np.array(m._vec(w, m.dof, "w"), dtype=np.float64)
        xc = np.array(m._vec(actuator_state, p, "actuator_state"), dtype=np.float64)
        held = np.empty(p)
        applied = np.empty(p)
        self.advance_into(qc, wc, xc, held, applied, u, float(dt), int(steps), eff,
                          m._current(current))
        return qc, wc, xc, applied

    def advance_into(self, q: FloatArray, w: FloatArray, actuator_state: FloatArray,
                     held: FloatArray, applied: FloatArray, command: FloatArray, dt: float,
                     steps: int, efficiency: FloatArray, current: FloatArray | None) -> None:
        """:meth:`__call__` in place, without its argument checks (the caller keeps them).

        ``q``, ``w``, ``actuator_state`` are advanced in place, ``held`` receives the
        command clipped to the limits and ``applied`` the efforts at the end; on an error
        (``ValueError``: a non-finite ``command`` or state, the pitch singularity) none of
        them is written. The caller guarantees the rest of what ``__call__`` checks:
        contiguous float64 vectors of the model's sizes, ``efficiency`` in [0, 1],
        ``dt > 0`` and an integer ``steps >= 0`` (the plant, once per control period:
        the checks, and the boxing of returned arrays, cost a fifth of a 10-step call).
        """
        if current is None:
            current = self._model._no_current
        elif current.flags.writeable:  # one compiled signature: read-only like still water's
            current = current.copy()
            current.setflags(write=False)
        k.plant_period(q, w, actuator_state, held, applied, command, efficiency, current, dt,
                       steps, self._consts, self._layout)
