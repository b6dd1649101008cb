"""The per-period contract streams as CDR bytes: what the nodes publish and the twin records.

The simulator and the allocator publish a dozen fixed-layout messages every control
period. Building each as an rclpy message and handing it to ``Publisher.publish`` costs
15-40 us a message in rclpy's Python-to-C conversion alone (issue 17: half of the
simulator's CPU); ``Publisher.publish`` also takes the serialized bytes
(``publish_raw``), 2-8 us. :class:`StreamEncoders` builds those bytes from the nodes'
values with :mod:`uvms_msgs_py.cdr` (the layout laid out once) and the wire values of
:mod:`uvms_msgs_py.convert` (the frame conversions of the ``*_to_msg`` functions), so the
graph's nodes and the in-process twin send and record the same bytes by construction.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from uvms_msgs_py import cdr, convert

FloatArray = NDArray[np.float64]


class StreamEncoders:
    """CDR of the contract's per-period streams of one run (names fixed at construction).

    Parameters
    ----------
    actuator_names : sequence of str
        Actuator order of the actuator streams (command, demand, applied).
    joint_names : sequence of str
        The arm's joint names (``/uvms/state/joints``, ground-truth joints).
    coordinate_names : sequence of str
        The setpoint's coordinate names (``/uvms/reference/setpoint``).
    """

    def __init__(self, actuator_names: Sequence[str], joint_names: Sequence[str] = (),
                 coordinate_names: Sequence[str] = ()) -> None:
        self._clock = cdr.clock()
        self._odom = cdr.odometry()
        self._joints = cdr.joint_state(list(joint_names))
        self._pose = cdr.pose_stamped()
        self._act = cdr.joint_state(list(actuator_names))
        self._setpoint = cdr.setpoint(list(coordinate_names))
        self._wrench = cdr.wrench_stamped()
        self._nan_joints = cdr.f64(np.full(len(joint_names), np.nan))
        self._nan_act = cdr.f64(np.full(len(actuator_names), np.nan))

    @staticmethod
    def stamp(stamp_ns: int) -> bytes:
        """Return the CDR of a stamp (ns): the first argument of every encoder below."""
        return cdr.stamp_bytes(stamp_ns)

    def clock(self, sb: bytes) -> bytes:
        """``rosgraph_msgs/Clock``."""
        return self._clock.encode(sb)

    def odometry_values(self, sb: bytes, values: tuple[FloatArray, FloatArray, FloatArray]
                        ) -> bytes:
        """``nav_msgs/Odometry`` of :func:`convert.odometry_values`' wire values."""
        p, q, twist = values
        return self._odom.encode(sb, cdr.f64(p, q), cdr.f64(twist))

    def odometry(self, sb: bytes, eta: FloatArray, nu: FloatArray) -> bytes:
        """``nav_msgs/Odometry`` of a pose ``eta`` (world_ned) and twist ``nu`` (FRD)."""
        return self.odometry_values(sb, convert.odometry_values(eta, nu))

    def joints(self, sb: bytes, position: FloatArray, velocity: FloatArray) -> bytes:
        """``sensor_msgs/JointState`` of the arm (effort NaN, as ``joint_state_to_msg``)."""
        return self._joints.encode(sb, cdr.f64(position), cdr.f64(velocity),
                                   self._nan_joints)

    def ee_pose(self, sb: bytes, position: FloatArray, rotation: FloatArray) -> bytes:
        """``geometry_msgs/PoseStamped`` of an end-effector pose (world_ned)."""
        return self._pose.encode(sb, cdr.f64(*convert.ee_pose_values(position, rotation)))

    def actuators(self, sb: bytes, efforts: FloatArray) -> bytes:
        """``sensor_msgs/JointState`` of actuator efforts (as ``actuators_to_msg``)."""
        return self._act.encode(sb, self._nan_act, self._nan_act, cdr.f64(efforts))

    def setpoint(self, sb: bytes, q: FloatArray, qd: FloatArray, qdd: FloatArray) -> bytes:
        """One-point ``trajectory_msgs/JointTrajectory`` (as ``setpoint_to_msg``)."""
        return self._setpoint.encode(sb, cdr.f64(q), cdr.f64(qd), cdr.f64(qdd))

    def wrench(self, sb: bytes, wrench_frd: FloatArray) -> bytes:
        """``geometry_msgs/WrenchStamped`` of a body wrench (FRD; as ``wrench_to_msg``)."""
        return self._wrench.encode(sb, cdr.f64(convert.wrench_values(wrench_frd)))
