"""ROS node of the motion planner (``ros2 run uvms_planner planner_node``), a managed node.

``configure`` validates the parameters (:mod:`uvms_planner.parameters`) and builds the
core (:class:`uvms_planner.service.PlannerService`; a bad parameter: unconfigured, the
field in the answer, the log and ``/diagnostics``); ``activate`` plans and publishes the
plan, the target path and the exact path (latched); ``deactivate`` stops publishing and
re-planning; ``cleanup``/``shutdown`` release everything; ``autostart`` (default)
configures and activates at start. ``~/replan`` plans from the measured state; a
``ros2 param set`` is validated and taken at the next replan. Messages:
:mod:`uvms_planner.planner_messages_node`. SIGINT/SIGTERM: exit 0 in every state.
"""

from __future__ import annotations

import threading
from typing import Any

from nav_msgs.msg import Path
from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from uvms_model import ModelConfigError
from uvms_msgs_py import convert, diagnostics, names, paths, qos, ros_parameters
from uvms_msgs_py.managed import spin_managed
from uvms_msgs_py.parameter_spec import ParameterSpec
import uvms_planner as up
from uvms_planner import parameters, replan, service
from uvms_planner.config import parameter_specs
from uvms_planner.planner_messages_node import (  # noqa: F401 - the names bringup imports here
    decision_diagnostics,
    exact_path_message,
    load_model,
    plan_messages,
    ROLE,
)
from uvms_planner.planner_worker_node import ReplanWorker

SUCCESS, FAILURE = TransitionCallbackReturn.SUCCESS, TransitionCallbackReturn.FAILURE
_CONFIG_ERRORS = (ValueError, ModelConfigError, paths.ConfigNotFoundError)  # Planner..Error
_LEVELS = {service.OK: diagnostics.OK, service.WARN: diagnostics.WARN,
           service.ERROR: diagnostics.ERROR}
_EMPTY = {'double': Parameter.Type.DOUBLE, 'double[]': Parameter.Type.DOUBLE_ARRAY,
          'string[]': Parameter.Type.STRING_ARRAY}  # declared by type: no default value


class PlannerNode(LifecycleNode):
    """Plans on activate (or on the first measured state) and on ``~/replan``."""

    def __init__(self, stop: threading.Event | None = None) -> None:
        super().__init__(names.PLANNER_NODE)
        self._stop = stop or threading.Event()  # a dead worker thread stops the node
        self.status = diagnostics.StatusReporter(self, ROLE)
        self.service: service.PlannerService | None = None
        self.refusal = ''  # why configure failed
        self._entities: list[tuple[Any, Any]] = []  # (destroy, entity)
        self.worker: ReplanWorker | None = None
        self._publish_lock = threading.Lock()
        self._closed = False
        # ROS refuses a value outside a declared range here (main exits with 1)
        self._core, values = self._declare()
        self.autostart = bool(values['autostart'])
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.report(service.OK, 'unconfigured', {'plan': 'none'})

    def _declare(self) -> tuple[tuple[ParameterSpec, ...], dict[str, Any]]:
        """Declare every parameter of :func:`parameters.table`; return the core's specs."""
        spec = parameters.SPECS['subsystems.names']
        subs = list(self.declare_parameter(spec.name, spec.default,
                                           ros_parameters.descriptor(spec)).value)
        table = parameters.table(subs)
        for spec in table:
            if spec.name != 'subsystems.names':
                default = _EMPTY[spec.type] if spec.default in ([], None) else spec.default
                self.declare_parameter(spec.name, default, ros_parameters.descriptor(spec))
        core = parameter_specs(subs)
        return core, ros_parameters.values(self, table)

    # ------------------------------------------------------------------ lifecycle
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Validate the parameters, load the model, build the core, topics and services."""
        try:
            config = up.PlannerConfig.from_parameters(ros_parameters.values(self, self._core))
            model = load_model(config.model_config)
            service.check_against_model(config, model)
            response = replan.FaultResponseConfig.from_parameters(
                ros_parameters.values(self, replan.FAULT_RESPONSE_SPECS))
        except _CONFIG_ERRORS as exc:
            self.refusal = str(exc)
            self.get_logger().error(f'configure refused: {exc}')
            self.report(service.ERROR, f'unconfigured: {exc}', {'plan': 'none'})
            return FAILURE
        settings = service.NodeSettings.from_parameters(
            ros_parameters.values(self, parameters.NODE_SPECS))
        self.service = service.PlannerService(config, model, response, settings, self,
                                              paths.model_file)
        self._model = model
        self.refusal, self._closed = '', False
        self._make_entities()
        self.report(service.OK, 'inactive', {'plan': 'none'})
        return SUCCESS

    def _make_entities(self) -> None:
        keep = self._entities.append
        self.traj_pub = self.create_publisher(JointTrajectory, names.REFERENCE_TRAJECTORY_TOPIC,
                                              qos.QOS_LATCHED)
        self.path_pub = self.create_publisher(Path, names.REFERENCE_TASK_PATH_TOPIC,
                                              qos.QOS_LATCHED)
        self.exact_pub = self.create_publisher(Path, names.REFERENCE_EXACT_TASK_PATH_TOPIC,
                                               qos.QOS_LATCHED)
        for pub in (self.traj_pub, self.path_pub, self.exact_pub):
            keep((self.destroy_publisher, pub))
        keep((self.destroy_subscription, self.create_subscription(
            JointState, names.ACTUATORS_AVAILABILITY_TOPIC, self._on_availability,
            qos.QOS_LATCHED)))
        self.worker = ReplanWorker(self, self.service, lambda: self.report(*self._status),
                                   self._stop.set)

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Plan (once) and publish; answer the availability changes."""
        assert self.service is not None
        self.service.activate()
        return SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop publishing and re-planning (the latched plan stays on its topics)."""
        if self.service is not None:
            self.service.deactivate()
            level, message, values = self._status
            self.report(level, f'inactive ({message})', values)
        return SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Release the core, the topics, the worker and its services (unconfigured)."""
        self.release()
        self.report(service.OK, 'unconfigured', {'plan': 'none'})
        return SUCCESS

    on_shutdown = on_cleanup  # release everything, from any state

    def release(self) -> None:
        """Stop publishing (waits for a publish), the worker, destroy every entity."""
        self.close()
        if self.worker is not None:
            self.worker.destroy()
        self.worker = None
        for destroy, entity in reversed(self._entities):
            destroy(entity)
        self._entities, self.service = [], None

    def close(self) -> None:
        """Stop publishing (waits for a publish under way)."""
        with self._publish_lock:
            self._closed = True
            if self.service is not None:
                self.service.closed = True
                self.service.active = False

    # ------------------------------------------------------------------ the core's port
    def publish(self, plan: up.Plan) -> None:
        """Publish the plan's three latched messages (nothing after shutdown)."""
        model = self._model
        trajectory, path = plan_messages(plan, model)
        exact = exact_path_message(plan, model)
        with self._publish_lock:  # close() cannot run between the check and the publish
            if self._closed or not rclpy.ok(context=self.context):
                return
            self.traj_pub.publish(trajectory)
            self.path_pub.publish(path)
            self.exact_pub.publish(exact)

    def report(self, level: str, message: str, values: dict[str, Any]) -> None:
        """Set the status; every report says whether the state subscription is on."""
        self._status = (level, message, dict(values))
        self.status.set(_LEVELS[level], message, {
            **values, 'state_subscription': 'on' if self.worker and self.worker.subs else 'off'})

    def log(self, level: str, message: str) -> None:
        """Log a line (warnings throttled to one per 5 s)."""
        if level == 'info':  # one call site per severity: rclpy refuses a change
            self.get_logger().info(message)
        elif level == 'error':
            self.get_logger().error(message)
        else:
            self.get_logger().warning(message, throttle_duration_sec=5.0)

    def now(self) -> float:
        """Return the node's clock (s; sim time where ``use_sim_time``)."""
        return self.get_clock().now().nanoseconds * 1e-9

    # ------------------------------------------------------------------ callbacks
    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        if self.service is None:  # unconfigured: configure validates them
            return SetParametersResult(successful=True)
        candidate = ros_parameters.values(self, self._core)
        core = {spec.name for spec in self._core}
        for p in params:
            if p.name in core:
                candidate[p.name] = list(p.value) if isinstance(p.value, tuple | list) \
                    else p.value
        reason = self.service.accept(candidate)
        if reason is not None:
            return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True,
                                   reason='accepted; takes effect at the next replan')

    def _on_availability(self, msg: JointState) -> None:
        try:
            t, _, eff = convert.availability_from_msg(msg, self._model.actuator_names)
        except (KeyError, ValueError) as exc:
            self.get_logger().warning(f'ignoring availability: {exc}')
            return
        if self.service is not None:
            self.service.on_availability(t, eff)


def main(args: list[str] | None = None) -> None:
    """Run until SIGINT or SIGTERM (exit 0); exit 1 on invalid config or arguments."""
    spin_managed('planner_node', PlannerNode, PlannerNode.release, invalid_exit=1, args=args,
                 config_errors=(ValueError,))


if __name__ == '__main__':
    main()
