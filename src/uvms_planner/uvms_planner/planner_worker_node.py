"""The planner's second node: ``~/replan`` and the state subscriptions, spun in a thread.

``~/replan`` blocks until it has planned (its answer says how it went) and waits for a
measured state meanwhile, so it and the state subscriptions live on a node of their
own, spun by a multi-threaded executor in a thread of its own; ``planner_node`` itself
spins the single-threaded events executor every node spins (rclpy's
MultiThreadedExecutor cost about 1 ms of CPU per ``/clock`` message, issue 17). Idle
(:meth:`uvms_planner.service.PlannerService.wants_state`), the state subscriptions are
dropped: the 100 Hz state is then not delivered to this process at all.
"""

from __future__ import annotations

from collections.abc import Callable
import threading
from typing import Any

from nav_msgs.msg import Odometry
import rclpy
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from uvms_msgs_py import convert, names, qos
from uvms_planner.service import PlannerService


class ReplanWorker:
    """``~/replan`` and the state subscriptions of ``node`` for the core ``svc``.

    ``on_change``: called when the subscriptions change (the node reports it);
    ``on_death``: called when the spinning thread ends by itself (the node stops).
    """

    def __init__(self, node: Node, svc: PlannerService, on_change: Callable[[], None],
                 on_death: Callable[[], None]) -> None:
        self.node = Node(f'{node.get_name()}_replan', namespace=node.get_namespace(),
                         context=node.context, start_parameter_services=False,
                         parameter_overrides=[Parameter('use_sim_time', value=False)])
        self._svc, self._on_change, self._on_death = svc, on_change, on_death
        self._logger = node.get_logger()  # the planner's log, not the worker's
        self._joint_names = svc.model.coordinate_names[6:]
        self._group = ReentrantCallbackGroup()
        self.subs: list[Any] = []
        self.update()
        self.node.create_service(Trigger, f'{node.get_fully_qualified_name()}/replan',
                                 self._on_replan, callback_group=self._group)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, name='planner-replan', daemon=True)
        self._thread.start()

    def update(self) -> None:
        """Drop or make the state subscriptions (:meth:`PlannerService.wants_state`).

        Only from the spinning thread between ``spin_once`` calls (or before it starts):
        entities made or destroyed from a callback while the executor waits are not
        safe in rclpy.
        """
        want = self._svc.wants_state()
        if not want and self.subs:
            for sub in self.subs:
                self.node.destroy_subscription(sub)
            self.subs = []
            self._svc.unsubscribed()
            self._on_change()
        elif want and not self.subs:
            self.subs = [
                self.node.create_subscription(Odometry, names.STATE_ODOMETRY_TOPIC,
                                              self._on_odom, qos.QOS_STREAM,
                                              callback_group=self._group),
                self.node.create_subscription(JointState, names.STATE_JOINTS_TOPIC,
                                              self._on_joints, qos.QOS_STREAM,
                                              callback_group=self._group)]
            self._on_change()

    def _spin(self) -> None:
        executor = MultiThreadedExecutor(num_threads=3, context=self.node.context)
        executor.add_node(self.node)
        try:
            while not self._stop.is_set() and rclpy.ok(context=self.node.context):
                executor.spin_once(timeout_sec=0.05)
                self.update()
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        finally:
            if not self._stop.is_set():
                self._on_death()  # a dead worker stops the node, never leaves it half up
            executor.shutdown()

    def destroy(self) -> None:
        """Stop the thread (waits for a replan under way, 10 s at most), destroy the node."""
        self._stop.set()
        self._thread.join(timeout=10.0)
        self.node.destroy_node()

    def _on_odom(self, msg: Odometry) -> None:
        try:  # a zero-norm quaternion raised here and killed the node (issue 14)
            eta, _ = convert.odometry_from_msg_checked(msg)
        except (ValueError, TypeError) as exc:
            self._logger.warning(f'ignoring odometry: {exc}', throttle_duration_sec=5.0)
            return
        self._svc.on_odometry(eta)

    def _on_joints(self, msg: JointState) -> None:
        try:
            _, pos, _, _ = convert.joint_state_from_msg(msg, self._joint_names)
        except (KeyError, ValueError) as exc:
            self._logger.warning(f'ignoring joint state: {exc}', throttle_duration_sec=5.0)
            return
        self._svc.on_joints(pos)

    def _on_replan(self, _request: Trigger.Request, response: Trigger.Response
                   ) -> Trigger.Response:
        response.success, response.message = self._svc.replan(subscribed=bool(self.subs))
        return response
