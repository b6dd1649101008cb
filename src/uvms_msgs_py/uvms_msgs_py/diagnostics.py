"""One ``DiagnosticStatus`` per node on ``/diagnostics``: 1 Hz and on every change."""

from __future__ import annotations

from collections.abc import Callable, Mapping

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from uvms_msgs_py.names import DIAGNOSTICS_TOPIC
from uvms_msgs_py.qos import QOS_DIAGNOSTICS

OK = DiagnosticStatus.OK
WARN = DiagnosticStatus.WARN
ERROR = DiagnosticStatus.ERROR
STALE = DiagnosticStatus.STALE
HARDWARE_ID = 'uvms'


class StatusReporter:
    """Publishes the node's status on ``/diagnostics``.

    The period runs on the steady clock, so the status goes out before ``/clock``
    exists (the header stamp is the node's clock, sim time where ``use_sim_time``).

    Parameters
    ----------
    node : rclpy.node.Node
        The node that reports.
    role : str
        What the node is for in the system (a ``role`` key of every status).
    period_s : float
        Publication period (s).
    stamp : callable, optional
        Returns the header stamp; default the node's clock. The simulator, which owns
        sim time and runs on the wall clock itself, passes its sim-time stamp, so every
        ``/diagnostics`` message of a run is on the same (sim) time axis.
    """

    def __init__(self, node: Node, role: str, period_s: float = 1.0,
                 stamp: Callable[[], Time] | None = None) -> None:
        self._node = node
        self._stamp = stamp if stamp is not None else lambda: node.get_clock().now().to_msg()
        self._role = role
        self._level = OK
        self._message = 'starting'
        self._values: dict[str, str] = {}
        self._pub = node.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, QOS_DIAGNOSTICS)
        self._timer = node.create_timer(
            period_s, self.publish, clock=Clock(clock_type=ClockType.STEADY_TIME)
        )

    def set(self, level: bytes, message: str, values: Mapping[str, object] | None = None) -> None:
        """Set the status and publish it at once if it changed."""
        new_values = {str(k): str(v) for k, v in (values or {}).items()}
        changed = (level, message, new_values) != (self._level, self._message, self._values)
        self._level, self._message, self._values = level, message, new_values
        if changed:
            self.publish()

    def status(self) -> DiagnosticStatus:
        """Return the current status message."""
        values = [KeyValue(key='role', value=self._role)]
        values += [KeyValue(key=k, value=v) for k, v in self._values.items()]
        return DiagnosticStatus(
            level=self._level,
            name=self._node.get_fully_qualified_name(),
            message=self._message,
            hardware_id=HARDWARE_ID,
            values=values,
        )

    def publish(self) -> None:
        """Publish the current status now."""
        msg = DiagnosticArray()
        msg.header.stamp = self._stamp()
        msg.status = [self.status()]
        self._pub.publish(msg)
