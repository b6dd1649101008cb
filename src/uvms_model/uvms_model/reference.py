"""Naive pure-numpy reference implementation of the vehicle-manipulator model.

This module is a **test and benchmark reference**, not for the hot path: it recomputes
everything :mod:`uvms_model.kernels` computes, written as plainly as possible (Python
loops over bodies, dense 6x6 numpy matrices, ``np.linalg.solve``) and without calling
the compiled kernels. It reads only the packed parameter arrays of a
:class:`~uvms_model.model.UvmsModel` (``_tree``, ``_axes``, ``_inertia``,
``_restoring``, ``_drag6``, ``_strip``, ``_ee``, ``_gravity_dir``, ``_act``).

Where it can, it uses a different formulation from the kernels, so that the comparison
is a semi-independent cross-check rather than a copy:

* ``M(q) = sum_b J_b^T I_b J_b`` with the body Jacobians ``J_b`` (6 x dof, body-b frame)
  built column by column from the relative poses of the frames (the kernels use the
  composite-rigid-body algorithm);
* the task Jacobian is formed w.r.t. ``qdot`` directly from the world-frame ZYX Euler
  axes (the kernels go through the quasi-velocities and ``B(q)^-1``);
* rotations are rebuilt from elementary rotations ``Rz Ry Rx`` and ``I + sin S + (1 -
  cos) S^2`` (Rodrigues) here.

The bias ``xi`` is the textbook recursive Newton-Euler algorithm with 6x6 cross-product
operators; the external wrench (weight, buoyancy, diagonal and strip drag) follows the
kernels' documented model (Fossen 2011 Eq. 4.5-4.6 and 6.61; Morison-type strip drag).

Conventions are those of :mod:`uvms_model.kernels`: spatial vectors ``[linear;
angular]`` in body frames, ``world_ned``, ``base_link_frd``,
``q = [x, y, z, roll, pitch, yaw, q_1..q_n]``, ``w = [u, v, w, p, q, r, qdot_1..]``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from uvms_model.model import ControlTerms

if TYPE_CHECKING:
    from uvms_model.model import UvmsModel

FloatArray = NDArray[np.float64]


# ---------------------------------------------------------------------- small helpers
def skew(v: FloatArray) -> FloatArray:
    """Return the cross-product matrix ``S(v)`` with ``S(v) x = v x x``.

    Parameters
    ----------
    v : (3,) array
        The vector.

    Returns
    -------
    (3, 3) array
        Skew-symmetric matrix.
    """
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def rot_x(a: float) -> FloatArray:
    """Return the elementary rotation about x by ``a`` (rad)."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> FloatArray:
    """Return the elementary rotation about y by ``a`` (rad)."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> FloatArray:
    """Return the elementary rotation about z by ``a`` (rad)."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rotation_zyx(roll: float, pitch: float, yaw: float) -> FloatArray:
    """Return ``Rz(yaw) Ry(pitch) Rx(roll)`` (body -> world, Fossen Eq. 2.18)."""
    return rot_z(yaw) @ rot_y(pitch) @ rot_x(roll)


def axis_angle(axis: FloatArray, angle: float) -> FloatArray:
    """Return the rotation by ``angle`` about the unit ``axis`` (Rodrigues' formula)."""
    s = skew(axis)
    return np.eye(3) + np.sin(angle) * s + (1.0 - np.cos(angle)) * (s @ s)


def zyx_angles(r: FloatArray) -> FloatArray:
    """Return the ZYX Euler angles ``[roll, pitch, yaw]`` of a rotation matrix."""
    return np.array([np.arctan2(r[2, 1], r[2, 2]),
                     -np.arcsin(np.clip(r[2, 0], -1.0, 1.0)),
                     np.arctan2(r[1, 0], r[0, 0])])


def zyx_world_axes(roll: float, pitch: float, yaw: float) -> FloatArray:
    """Return the world-frame axes of the ZYX Euler rates as columns.

    ``omega_world = A [roll_dot, pitch_dot, yaw_dot]`` with the columns
    ``Rz Ry e_x``, ``Rz e_y`` and ``e_z``.
    """
    del roll  # the roll axis is the last one applied: it does not depend on roll
    rz = rot_z(yaw)
    return np.column_stack((rz @ rot_y(pitch) @ np.array([1.0, 0.0, 0.0]),
                            rz @ np.array([0.0, 1.0, 0.0]),
                            np.array([0.0, 0.0, 1.0])))


def motion_transform(rot: FloatArray, pos: FloatArray) -> FloatArray:
    """Return the 6x6 motion transform from frame A to frame B.

    Parameters
    ----------
    rot, pos : (3, 3), (3,) arrays
        Orientation and origin of frame B expressed in frame A.

    Returns
    -------
    (6, 6) array
        ``X`` with ``v_B = X v_A`` for ``[linear; angular]`` motion vectors:
        ``[[R^T, -R^T S(p)], [0, R^T]]``.
    """
    x = np.zeros((6, 6))
    x[0:3, 0:3] = rot.T
    x[0:3, 3:6] = -rot.T @ skew(pos)
    x[3:6, 3:6] = rot.T
    return x


def cross_motion(v: FloatArray) -> FloatArray:
    """Return the 6x6 operator ``v x`` on motion vectors (``[linear; angular]``)."""
    out = np.zeros((6, 6))
    out[0:3, 0:3] = skew(v[3:6])
    out[0:3, 3:6] = skew(v[0:3])
    out[3:6, 3:6] = skew(v[3:6])
    return out


def cross_force(v: FloatArray) -> FloatArray:
    """Return the 6x6 operator ``v x*`` on force vectors, ``-(v x)^T``."""
    return -cross_motion(v).T


def euler_rate_matrix(roll: float, pitch: float) -> FloatArray:
    """Return ``T(Theta)`` with ``Theta_dot = T omega_body`` (Fossen Eq. 2.29)."""
    cr, sr = np.cos(roll), np.sin(roll)
    cp, tp = np.cos(pitch), np.tan(pitch)
    return np.array([[1.0, sr * tp, cr * tp], [0.0, cr, -sr], [0.0, sr / cp, cr / cp]])


def euler_rate_matrix_dot(roll: float, pitch: float, roll_dot: float,
                          pitch_dot: float) -> FloatArray:
    """Return the time derivative of :func:`euler_rate_matrix` for given angle rates."""
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp, tp = np.cos(pitch), np.sin(pitch), np.tan(pitch)
    sec2 = 1.0 / cp**2
    return np.array([
        [0.0, cr * tp * roll_dot + sr * sec2 * pitch_dot,
         -sr * tp * roll_dot + cr * sec2 * pitch_dot],
        [0.0, -sr * roll_dot, -cr * roll_dot],
        [0.0, cr / cp * roll_dot + sr * sp / cp**2 * pitch_dot,
         -sr / cp * roll_dot + cr * sp / cp**2 * pitch_dot],
    ])


# ---------------------------------------------------------------------- the model
class ReferenceModel:
    """Plain numpy evaluation of a :class:`~uvms_model.model.UvmsModel`'s equations.

    Parameters
    ----------
    model : UvmsModel
        The compiled model whose packed parameter arrays are evaluated.
    """

    def __init__(self, model: UvmsModel) -> None:
        self.model = model
        self.dof = int(model.dof)
        self.nb = int(model._tree.shape[0])
        self.tree = np.asarray(model._tree, dtype=np.float64)
        self.axes = np.asarray(model._axes, dtype=np.float64)
        self.inertia = np.asarray(model._inertia, dtype=np.float64)
        self.restoring_params = np.asarray(model._restoring, dtype=np.float64)
        self.drag6 = np.asarray(model._drag6, dtype=np.float64)
        self.strip = np.asarray(model._strip, dtype=np.float64)
        self.ee = np.asarray(model._ee, dtype=np.float64)
        self.gravity_dir = np.asarray(model._gravity_dir, dtype=np.float64)
        self.act = np.asarray(model._act, dtype=np.float64)

    # ------------------------------------------------------------------ kinematics
    def _vec(self, x: ArrayLike, size: int) -> FloatArray:
        arr = np.asarray(x, dtype=np.float64)
        if arr.shape != (size,):
            raise ValueError(f"expected shape ({size},), got {arr.shape}")
        return arr

    def joint_frame(self, b: int, angle: float) -> tuple[FloatArray, FloatArray]:
        """Return the pose of body ``b``'s frame in its parent's frame.

        Parameters
        ----------
        b : int
            Body index, ``1 <= b < nb``.
        angle : float
            Joint angle ``q_b`` (rad).

        Returns
        -------
        rot, pos : (3, 3), (3,) arrays
            Orientation and origin of frame ``b`` in frame ``b - 1``.
        """
        rot = self.tree[b, 0:3, :] @ axis_angle(self.axes[b], angle)
        return rot, self.tree[b, 3, :].copy()

    def poses_in_vehicle(self, q: ArrayLike) -> list[FloatArray]:
        """Return the 4x4 homogeneous pose of every frame in the vehicle frame.

        Index 0 is the vehicle (identity), 1..n the link frames, the last entry the
        end effector.
        """
        qv = self._vec(q, self.dof)
        poses = [np.eye(4)]
        for b in range(1, self.nb + 1):
            rel = np.eye(4)
            if b < self.nb:
                rel[0:3, 0:3], rel[0:3, 3] = self.joint_frame(b, float(qv[5 + b]))
            else:
                rel[0:3, 0:3] = self.ee[0:3, :]
                rel[0:3, 3] = self.ee[3, :]
            poses.append(poses[-1] @ rel)
        return poses

    def world_poses(self, q: ArrayLike) -> list[FloatArray]:
        """Return the 4x4 homogeneous pose of every frame in ``world_ned``."""
        qv = self._vec(q, self.dof)
        base = np.eye(4)
        base[0:3, 0:3] = rotation_zyx(float(qv[3]), float(qv[4]), float(qv[5]))
        base[0:3, 3] = qv[0:3]
        return [base @ p for p in self.poses_in_vehicle(qv)]

    def end_effector_pose(self, q: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Return the end-effector position (m) and rotation (to ``world_ned``)."""
        pose = self.world_poses(q)[-1]
        return pose[0:3, 3].copy(), pose[0:3, 0:3].copy()

    def task_coordinates(self, q: ArrayLike) -> FloatArray:
        """Return ``x = [p_ee; roll, pitch, yaw of the end effector]``."""
        pos, rot = self.end_effector_pose(q)
        return np.concatenate((pos, zyx_angles(rot)))

    def body_jacobians(self, q: ArrayLike) -> list[FloatArray]:
        """Return the body Jacobians ``J_b`` with ``v_b = J_b w`` (body-b frame).

        Column block 0:6 maps the vehicle's velocity to body ``b``, ``X_{b<-0}``;
        column ``5 + j`` (joint ``j <= b``) is ``X_{b<-j} [0; axis_j]``. Each transform
        comes directly from the relative pose ``T_j^-1 T_b`` of the two frames.
        """
        poses = self.poses_in_vehicle(q)
        jacobians = []
        for b in range(self.nb):
            jac = np.zeros((6, self.dof))
            for j in range(b + 1):
                rel = np.linalg.inv(poses[j]) @ poses[b]  # frame b in frame j
                x_bj = motion_transform(rel[0:3, 0:3], rel[0:3, 3])
                if j == 0:
                    jac[:, 0:6] = x_bj
                else:
                    jac[:, 5 + j] = x_bj @ np.concatenate((np.zeros(3), self.axes[j]))
            jacobians.append(jac)
        return jacobians

    def velocity_transform(self, q: ArrayLike) -> FloatArray:
        """Return ``B(q) = diag(R, T, I_n)``, ``qdot = B w`` (Eq. 11)."""
        qv = self._vec(q, self.dof)
        bmat = np.eye(self.dof)
        bmat[0:3, 0:3] = rotation_zyx(float(qv[3]), float(qv[4]), float(qv[5]))
        bmat[3:6, 3:6] = euler_rate_matrix(float(qv[3]), float(qv[4]))
        return bmat

    def velocity_transform_dot(self, q: ArrayLike, w: ArrayLike) -> FloatArray:
        """Return ``Bdot(q, w) = diag(R S(omega), Tdot, 0)`` (Eq. 12)."""
        qv, wv = self._vec(q, self.dof), self._vec(w, self.dof)
        rates = euler_rate_matrix(float(qv[3]), float(qv[4])) @ wv[3:6]
        bdot = np.zeros((self.dof, self.dof))
        bdot[0:3, 0:3] = rotation_zyx(float(qv[3]), float(qv[4]), float(qv[5])) @ skew(wv[3:6])
        bdot[3:6, 3:6] = euler_rate_matrix_dot(float(qv[3]), float(qv[4]), float(rates[0]),
                                               float(rates[1]))
        return bdot

    def jacobian(self, q: ArrayLike) -> FloatArray:
        """Return the task-space Jacobian ``J = dx/dq`` (6 x dof).

        Formed w.r.t. ``qdot`` directly: the world angular velocity of the vehicle is
        ``A(Theta) Theta_dot`` with the ZYX axes of :func:`zyx_world_axes`, a joint adds
        ``R_j axis_j qdot_j``, and the end effector's Euler rates are
        ``A(Theta_ee)^-1 omega_world``.
        """
        qv = self._vec(q, self.dof)
        poses = self.world_poses(qv)
        p_ee = poses[-1][0:3, 3]
        ang = np.zeros((3, self.dof))  # world angular velocity per qdot
        lin = np.zeros((3, self.dof))  # world velocity of the end-effector origin per qdot
        lin[:, 0:3] = np.eye(3)
        ang[:, 3:6] = zyx_world_axes(float(qv[3]), float(qv[4]), float(qv[5]))
        for k in range(3, 6):
            lin[:, k] = np.cross(ang[:, k], p_ee - poses[0][0:3, 3])
        for j in range(1, self.nb):
            axis_world = poses[j][0:3, 0:3] @ self.axes[j]
            ang[:, 5 + j] = axis_world
            lin[:, 5 + j] = np.cross(axis_world, p_ee - poses[j][0:3, 3])
        rpy = zyx_angles(poses[-1][0:3, 0:3])
        jac = np.empty((6, self.dof))
        jac[0:3] = lin
        jac[3:6] = np.linalg.solve(zyx_world_axes(float(rpy[0]), float(rpy[1]),
                                                  float(rpy[2])), ang)
        return jac

    # ------------------------------------------------------------------ dynamics
    def mass_matrix(self, q: ArrayLike) -> FloatArray:
        """Return ``M(q) = sum_b J_b^T I_b J_b`` (Eq. 8, rigid body plus added mass)."""
        m = np.zeros((self.dof, self.dof))
        for b, jac in enumerate(self.body_jacobians(q)):
            m += jac.T @ self.inertia[b] @ jac
        return m

    def external_wrench(self, b: int, v: FloatArray, rot_world: FloatArray) -> FloatArray:
        """Return the hydrostatic plus drag wrench on body ``b`` at its origin (body frame).

        Parameters
        ----------
        b : int
            Body index.
        v : (6,) array
            Spatial velocity of body ``b`` (body frame).
        rot_world : (3, 3) array
            Orientation of body ``b`` in ``world_ned``.

        Returns
        -------
        (6,) array
            ``[force; moment]`` (N, N m): weight at ``r_g`` and buoyancy at ``r_b`` along
            the world gravity direction, diagonal linear + quadratic drag, and strip drag
            ``[-c_a |u| u, -c_n |v_n| v_n] - c_l v`` of the points ``s e_x`` of a link.
        """
        par = self.restoring_params[b]
        g_body = rot_world.T @ self.gravity_dir
        weight, buoy = par[0] * g_body, -par[4] * g_body
        out = np.zeros(6)
        out[0:3] = weight + buoy
        out[3:6] = np.cross(par[1:4], weight) + np.cross(par[5:8], buoy)
        out -= (self.drag6[b, 0:6] + self.drag6[b, 6:12] * np.abs(v)) * v
        for s, c_normal, c_axial, c_linear in self.strip[b]:
            point = np.array([s, 0.0, 0.0])
            vp = v[0:3] + np.cross(v[3:6], point)
            vn = np.hypot(vp[1], vp[2])
            f = np.array([-c_axial * abs(vp[0]) * vp[0], -c_normal * vn * vp[1],
                          -c_normal * vn * vp[2]]) - c_linear * vp
            out[0:3] += f
            out[3:6] += np.cross(point, f)
        return out

    def inverse_dynamics(self, q: ArrayLike, w: ArrayLike, wdot: ArrayLike) -> FloatArray:
        """Return ``tau = M wdot + xi`` by the textbook recursive Newton-Euler algorithm."""
        qv, wv, wd = self._vec(q, self.dof), self._vec(w, self.dof), self._vec(wdot, self.dof)
        poses = self.world_poses(qv)
        vel = [wv[0:6].copy()]
        acc = [wd[0:6].copy()]
        xforms = [np.eye(6)]
        for b in range(1, self.nb):
            rot, pos = self.joint_frame(b, float(qv[5 + b]))
            x = motion_transform(rot, pos)
            s = np.concatenate((np.zeros(3), self.axes[b]))
            v = x @ vel[b - 1] + s * wv[5 + b]
            a = x @ acc[b - 1] + s * wd[5 + b] + cross_motion(v) @ (s * wv[5 + b])
            xforms.append(x)
            vel.append(v)
            acc.append(a)
        force = []
        for b in range(self.nb):
            ib = self.inertia[b]
            f = ib @ acc[b] + cross_force(vel[b]) @ (ib @ vel[b])
            force.append(f - self.external_wrench(b, vel[b], poses[b][0:3, 0:3]))
        tau = np.zeros(self.dof)
        for b in range(self.nb - 1, 0, -1):
            tau[5 + b] = self.axes[b] @ force[b][3:6]
            force[b - 1] = force[b - 1] + xforms[b].T @ force[b]
        tau[0:6] = force[0]
        return tau

    def bias(self, q: ArrayLike, w: ArrayLike) -> FloatArray:
        """Return ``xi(q, w) = C w + D w + G`` (Eq. 10): inverse dynamics at ``wdot = 0``."""
        return self.inverse_dynamics(q, w, np.zeros(self.dof))

    def forward_dynamics(self, q: ArrayLike, w: ArrayLike, forces: ArrayLike) -> FloatArray:
        """Return ``wdot = M^-1 (E F - xi)`` (Eq. 10) via ``np.linalg.solve``."""
        fv = self._vec(forces, self.act.shape[1])
        rhs = self.act @ fv - self.bias(q, w)
        return np.asarray(np.linalg.solve(self.mass_matrix(q), rhs), dtype=np.float64)

    def rk4_step(self, q: ArrayLike, w: ArrayLike, forces: ArrayLike,
                 dt: float) -> tuple[FloatArray, FloatArray]:
        """Return ``(q, w)`` after one classical RK4 step of ``qdot = B w`` and Eq. 10."""
        q0, w0 = self._vec(q, self.dof), self._vec(w, self.dof)

        def deriv(qs: FloatArray, ws: FloatArray) -> tuple[FloatArray, FloatArray]:
            return self.velocity_transform(qs) @ ws, self.forward_dynamics(qs, ws, forces)

        k1q, k1w = deriv(q0, w0)
        k2q, k2w = deriv(q0 + 0.5 * dt * k1q, w0 + 0.5 * dt * k1w)
        k3q, k3w = deriv(q0 + 0.5 * dt * k2q, w0 + 0.5 * dt * k2w)
        k4q, k4w = deriv(q0 + dt * k3q, w0 + dt * k3w)
        return (q0 + dt / 6.0 * (k1q + 2.0 * k2q + 2.0 * k3q + k4q),
                w0 + dt / 6.0 * (k1w + 2.0 * k2w + 2.0 * k3w + k4w))

    def control_terms(self, q: ArrayLike, w: ArrayLike) -> ControlTerms:
        """Return ``M``, ``xi``, ``eta = B M^-1 E`` and ``lambda_dot`` (Eq. 13).

        ``lambda_dot = Bdot w - B M^-1 xi``, so that ``qddot = eta F + lambda_dot``.
        """
        m = self.mass_matrix(q)
        xi = self.bias(q, w)
        bmat = self.velocity_transform(q)
        eta = bmat @ np.linalg.solve(m, self.act)
        lam = self.velocity_transform_dot(q, w) @ self._vec(w, self.dof) - \
            bmat @ np.linalg.solve(m, xi)
        return ControlTerms(m, xi, eta, lam)
