"""Per-actuator fault services (``std_srvs/SetBool``) with the fault set they maintain."""

from __future__ import annotations

from collections.abc import Callable, Sequence

from rclpy.node import Node
from std_srvs.srv import SetBool


class FaultServices:
    """Serves one ``SetBool`` per actuator and keeps the set of faulty actuators.

    ``data=true`` marks the actuator faulty, ``data=false`` healthy. The answer is
    ``success=true`` with a message that says what changed (or that nothing did).

    Parameters
    ----------
    node : rclpy.node.Node
        The serving node.
    actuators : sequence of str
        Actuator names (``thruster_1..``, ``joint_1..``).
    service_name : callable
        Maps an actuator name to its service name (see :mod:`uvms_msgs_py.names`).
    verb : str
        What ``true`` means, for messages and logs (e.g. ``'failed'``, ``'reported faulty'``).
    on_change : callable, optional
        Called with ``(actuator, faulty)`` after a change.
    """

    def __init__(
        self,
        node: Node,
        actuators: Sequence[str],
        service_name: Callable[[str], str],
        verb: str,
        on_change: Callable[[str, bool], None] | None = None,
    ) -> None:
        if len(set(actuators)) != len(actuators) or not actuators:
            raise ValueError(f'actuator names must be unique and non-empty: {list(actuators)}')
        self._node = node
        self._verb = verb
        self._on_change = on_change
        self._faulty: dict[str, bool] = dict.fromkeys(actuators, False)
        self._services = [
            node.create_service(SetBool, service_name(name), self._handler(name))
            for name in actuators
        ]

    @property
    def faulty(self) -> tuple[str, ...]:
        """Names of the actuators currently marked faulty, in actuator order."""
        return tuple(name for name, bad in self._faulty.items() if bad)

    def _handler(
        self, actuator: str
    ) -> Callable[[SetBool.Request, SetBool.Response], SetBool.Response]:
        def handle(request: SetBool.Request, response: SetBool.Response) -> SetBool.Response:
            faulty = bool(request.data)
            state = self._verb if faulty else 'healthy'
            if self._faulty[actuator] == faulty:
                response.success = True
                response.message = f'{actuator} already {state}'
                return response
            self._faulty[actuator] = faulty
            response.success = True
            response.message = f'{actuator} {state}'
            self._node.get_logger().info(response.message)
            if self._on_change is not None:
                self._on_change(actuator, faulty)
            return response

        return handle
