"""The simulator's publishers and messages (ROS side of ``uvms_sim.SimLoop``'s port).

A part of ``sim_node`` in a file of its own (the ``_node.py`` suffix marks the ROS side:
outside the typed, ROS-free core for mypy and the import-boundary test).

:class:`SimStreams` owns the publishers of ``sim_node``'s streams, writes a state into
pre-built CDR (:class:`uvms_msgs_py.streams.StreamEncoders`: the bytes the in-process twin
records) and the markers into a ``MarkerArray``, keeps the last state's messages for a
lockstep re-send, and counts what it published (``published.<topic>`` on
``/diagnostics``). It publishes only while ``enabled`` (the node is active).
"""

from __future__ import annotations

from typing import Any

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, PoseStamped
from nav_msgs.msg import Odometry
import numpy as np
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from visualization_msgs.msg import Marker, MarkerArray

from uvms_model import UvmsModel
from uvms_msgs_py import names
from uvms_msgs_py.qos import QOS_CLOCK_WRITER, QOS_STREAM_WRITER
from uvms_msgs_py.streams import StreamEncoders
from uvms_sim import markers
from uvms_sim.plant import Plant

STREAMS = {Clock: (names.CLOCK_TOPIC,),
           Odometry: (names.STATE_ODOMETRY_TOPIC, names.GROUND_TRUTH_ODOMETRY_TOPIC),
           JointState: (names.STATE_JOINTS_TOPIC, names.GROUND_TRUTH_JOINTS_TOPIC,
                        names.ACTUATORS_APPLIED_TOPIC),
           PoseStamped: (names.STATE_END_EFFECTOR_TOPIC, names.GROUND_TRUTH_END_EFFECTOR_TOPIC),
           MarkerArray: (names.VISUALIZATION_MARKERS_TOPIC,)}
_MARKER_KINDS = {'ellipsoid': Marker.SPHERE, 'cylinder': Marker.CYLINDER, 'arrow': Marker.ARROW}


def ns_time(ns: int) -> Time:
    """Return a ``builtin_interfaces/Time`` of ``ns`` nanoseconds."""
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


class SimStreams:
    """Publishers and messages of the simulator's streams (``docs/sim.md``).

    The whole port of :class:`uvms_sim.SimLoop`: the publications here, the report
    calls, the log and the status through the node's ``send_report``, ``log`` and
    ``status_changed``.
    """

    def __init__(self, node: Any, actuator_names: tuple[str, ...]) -> None:
        self._node: Node = node
        self.send_report = node.send_report
        self.log = node.log
        self.status_changed = node.status_changed
        self._pubs: dict[str, Any] = {
            topic: node.create_publisher(kind, topic, QOS_CLOCK_WRITER if kind is Clock
                                         else QOS_STREAM_WRITER)
            for kind, topics in STREAMS.items() for topic in topics}
        self.published = dict.fromkeys(self._pubs, 0)
        joints = [n for n in actuator_names if not n.startswith('thruster_')]
        self._enc = StreamEncoders(actuator_names, joints)
        self._cached: list[tuple[str, Any]] = []
        self.plant: Plant | None = None
        self.model: UvmsModel | None = None
        self.enabled = False

    def destroy(self) -> None:
        """Destroy the publishers (cleanup)."""
        self.enabled = False
        for pub in self._pubs.values():
            self._node.destroy_publisher(pub)
        self._pubs = {}

    def _publish(self, topic: str, msg: Any) -> None:
        if not self.enabled or not self._node.context.ok():  # never on a dying context
            return
        self._pubs[topic].publish(msg)
        self.published[topic] += 1

    def publish_loop(self, stamp_ns: int, q_m: np.ndarray, w_m: np.ndarray) -> None:
        """Publish ``/clock`` and the measured odometry and joints (what the loop needs)."""
        enc, ns = self._enc, stamp_ns
        self._cached = [(names.CLOCK_TOPIC, enc.clock(ns)),
                        (names.STATE_ODOMETRY_TOPIC, enc.odometry(ns, q_m[:6], w_m[:6])),
                        (names.STATE_JOINTS_TOPIC, enc.joints(ns, q_m[6:], w_m[6:]))]
        for topic, msg in self._cached:
            self._publish(topic, msg)

    def publish_record(self, stamp_ns: int, q_m: np.ndarray) -> None:
        """Publish the measured end effector, the ground truth and the applied efforts."""
        assert self.plant is not None and self.model is not None
        enc, ns, model = self._enc, stamp_ns, self.model
        q, w = self.plant.true_state()
        rest = [(names.STATE_END_EFFECTOR_TOPIC, enc.ee_pose(ns, *model.end_effector_pose(q_m))),
                (names.GROUND_TRUTH_ODOMETRY_TOPIC, enc.odometry(ns, q[:6], w[:6])),
                (names.GROUND_TRUTH_JOINTS_TOPIC, enc.joints(ns, q[6:], w[6:])),
                (names.GROUND_TRUTH_END_EFFECTOR_TOPIC,
                 enc.ee_pose(ns, *model.end_effector_pose(q))),
                (names.ACTUATORS_APPLIED_TOPIC, enc.actuators(ns, self.plant.applied_efforts()))]
        for topic, msg in rest:
            self._publish(topic, msg)
        self._cached = self._cached + rest

    def republish(self) -> None:
        """Re-send the last state's messages, unchanged."""
        for topic, msg in self._cached:
            self._publish(topic, msg)

    def publish_markers(self, stamp_ns: int) -> None:
        """Publish hull, links and thrusters of the true state (``world`` frame, ENU)."""
        assert self.plant is not None and self.model is not None
        q, _ = self.plant.true_state()
        arr = MarkerArray()
        for i, shape in enumerate(markers.shapes(self.model, q, self.plant.applied_efforts(),
                                                 self.plant.efficiency())):
            points, position, quat = markers.in_enu(shape)
            m = Marker(ns=shape.name, id=i, type=_MARKER_KINDS[shape.kind], action=Marker.ADD,
                       points=[Point(x=float(e[0]), y=float(e[1]), z=float(e[2]))
                               for e in points])
            m.header.stamp, m.header.frame_id = ns_time(stamp_ns), names.WORLD_FRAME
            m.scale.x, m.scale.y, m.scale.z = (float(v) for v in shape.scale)
            m.color.r, m.color.g, m.color.b, m.color.a = shape.color
            m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(v) for v in position)
            o = m.pose.orientation
            o.x, o.y, o.z, o.w = quat
            arr.markers.append(m)
        self._publish(names.VISUALIZATION_MARKERS_TOPIC, arr)
