"""The per-period contract streams as CDR bytes: what the nodes publish and the twin records.

The simulator and the allocator publish a dozen fixed-layout messages every control
period. Building each as an rclpy message and handing it to ``Publisher.publish`` costs
15-40 us a message in rclpy's Python-to-C conversion alone (issue 17: half of the
simulator's CPU); ``Publisher.publish`` also takes the serialized bytes
(``publish_raw``), 2-8 us. :class:`StreamEncoders` builds those bytes from the nodes'
values with :mod:`uvms_msgs_py.cdr` (the layout laid out once, one ``struct`` call a
message) and the wire values of :mod:`uvms_msgs_py.convert` (the frame conversions of
the ``*_to_msg`` functions), so the graph's nodes and the in-process twin
(``uvms_bringup.cores.StepRecorder``) send and record the same bytes by construction.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from uvms_msgs_py import cdr, convert, frames, wire_blocks

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64] | cdr.StampBlock  # the stamps (ns) of a block
ByteRows = NDArray[np.uint8]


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
        self._n_joints = len(joint_names)
        self._clock = cdr.clock()
        self._odom = cdr.odometry()
        # joint states carry no effort, actuator streams only the effort (NaN-filled)
        self._joints = cdr.joint_state(list(joint_names), nan_fields=('effort',))
        self._pose = cdr.pose_stamped()
        self._act = cdr.joint_state(list(actuator_names), nan_fields=('position', 'velocity'))
        self._setpoint = cdr.setpoint(list(coordinate_names))
        self._wrench = cdr.wrench_stamped()

    def clock(self, stamp_ns: int) -> bytes:
        """``rosgraph_msgs/Clock`` of a stamp (ns, as every encoder below)."""
        return self._clock.pack(stamp_ns, ())

    def odometry_wire(self, stamp_ns: int, wire: Sequence[float]) -> bytes:
        """``nav_msgs/Odometry`` of the 13 wire values of :func:`convert.odometry_wire`."""
        return self._odom.pack(stamp_ns, wire)

    def odometry(self, stamp_ns: int, eta: FloatArray, nu: FloatArray) -> bytes:
        """``nav_msgs/Odometry`` of a pose ``eta`` (world_ned) and twist ``nu`` (FRD)."""
        return self._odom.pack(stamp_ns, convert.odometry_wire(eta, nu))

    def joints(self, stamp_ns: int, position: FloatArray, velocity: FloatArray) -> bytes:
        """``sensor_msgs/JointState`` of the arm (effort NaN, as ``joint_state_to_msg``)."""
        if len(position) != self._n_joints or len(velocity) != self._n_joints:
            raise ValueError(f'{self._n_joints} joint positions and velocities expected, '
                             f'got {len(position)} and {len(velocity)}')
        return self._joints.pack(stamp_ns, np.concatenate(
            (position, velocity), dtype=np.float64).tolist())

    def ee_pose(self, stamp_ns: int, position: FloatArray, rotation: FloatArray) -> bytes:
        """``geometry_msgs/PoseStamped`` of an end-effector pose (world_ned)."""
        return self._pose.pack(stamp_ns, convert.ee_pose_wire(position, rotation))

    def actuators(self, stamp_ns: int, efforts: FloatArray) -> bytes:
        """``sensor_msgs/JointState`` of actuator efforts (as ``actuators_to_msg``)."""
        return self._act.pack(stamp_ns, np.asarray(efforts, dtype=np.float64).tolist())

    def setpoint(self, stamp_ns: int, q: FloatArray, qd: FloatArray, qdd: FloatArray
                 ) -> bytes:
        """One-point ``trajectory_msgs/JointTrajectory`` (as ``setpoint_to_msg``)."""
        return self._setpoint.pack(stamp_ns, np.concatenate((q, qd, qdd),
                                                            dtype=np.float64).tolist())

    def wrench(self, stamp_ns: int, wrench_frd: FloatArray) -> bytes:
        """``geometry_msgs/WrenchStamped`` of a body wrench (FRD; as ``wrench_to_msg``)."""
        return self._wrench.pack(stamp_ns, convert.wrench_values(wrench_frd).tolist())

    # --- N messages at once (the twin's bag blocks) --------------------------------------
    def clock_block(self, stamps_ns: IntArray) -> ByteRows:
        """:meth:`clock` of N stamps: (N, size) bytes."""
        return self._clock.pack_block(stamps_ns, np.empty((len(stamps_ns), 0)))

    def odometry_wire_block(self, stamps_ns: IntArray, wire: FloatArray) -> ByteRows:
        """:meth:`odometry_wire` of N rows of the 13 wire values."""
        return self._odom.pack_block(stamps_ns, wire)

    def joints_block(self, stamps_ns: IntArray, position: FloatArray, velocity: FloatArray
                     ) -> ByteRows:
        """:meth:`joints` of N rows of joint positions and velocities, (N, n) each."""
        n = len(stamps_ns)
        if np.shape(position) != (n, self._n_joints) or np.shape(velocity) != (
                n, self._n_joints):
            raise ValueError(f'({n}, {self._n_joints}) joint positions and velocities '
                             f'expected, got {np.shape(position)} and {np.shape(velocity)}')
        return self._joints.pack_block(stamps_ns, np.hstack((position, velocity)))

    def ee_pose_block(self, stamps_ns: IntArray, positions: FloatArray,
                      rotations: FloatArray) -> ByteRows:
        """:meth:`ee_pose` of N poses: positions (N, 3), rotations (N, 3, 3)."""
        return self._pose.pack_block(stamps_ns,
                                     wire_blocks.ee_pose_wire_block(positions, rotations))

    def ee_pose_wire_block(self, stamps_ns: IntArray, wire: FloatArray) -> ByteRows:
        """:meth:`ee_pose` of N rows of 7 wire values (``wire_blocks.ee_pose_wire_block``)."""
        return self._pose.pack_block(stamps_ns, wire)

    def actuators_block(self, stamps_ns: IntArray, efforts: FloatArray) -> ByteRows:
        """:meth:`actuators` of N rows of actuator efforts."""
        return self._act.pack_block(stamps_ns, efforts)

    def setpoint_block(self, stamps_ns: IntArray, q: FloatArray, qd: FloatArray,
                       qdd: FloatArray) -> ByteRows:
        """:meth:`setpoint` of N rows of ``q``, ``qd``, ``qdd``."""
        return self._setpoint.pack_block(stamps_ns, np.hstack((q, qd, qdd)))

    def wrench_block(self, stamps_ns: IntArray, wrench_frd: FloatArray) -> ByteRows:
        """:meth:`wrench` of N body wrenches (FRD), (N, 6).

        ``frames.body6_frd_to_flu`` of all rows at once: the same function (a product
        with the constant sign vector) as the per-message ``convert.wrench_values``.
        """
        w = np.asarray(wrench_frd, dtype=np.float64)
        if w.shape != (len(stamps_ns), 6):
            raise ValueError(f'wrench_frd must have shape ({len(stamps_ns)}, 6), got {w.shape}')
        return self._wrench.pack_block(stamps_ns, frames.body6_frd_to_flu(w))
