"""ROS node of the simulator (``ros2 run uvms_sim sim_node``), a managed (lifecycle) node.

``configure`` validates the parameters and builds the plant, streams and services (a bad
parameter: unconfigured, the field in the log and on ``/diagnostics``); ``activate`` steps
and publishes; ``deactivate`` pauses the simulator; ``cleanup``/``shutdown`` release it
all; ``autostart`` (default) configures and activates at start. Every decision is in the
core (``uvms_sim.SimLoop``, ``Plant``, ``parameters``; ``docs/sim.md``). SIGINT/SIGTERM
end the spin loop (exit 0 in every state) before the context is shut down.
"""

from __future__ import annotations

from collections.abc import Callable
import threading
from typing import Any

from builtin_interfaces.msg import Time
import rcl_interfaces.msg as rcl
from rclpy.clock import Clock as RclpyClock
from rclpy.clock import ClockType
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool, Trigger

from uvms_model import ModelConfigError, UvmsModel
from uvms_msgs_py import diagnostics, names, paths, ros_parameters
from uvms_msgs_py.faults import FaultServices
from uvms_msgs_py.managed import spin_managed
from uvms_msgs_py.qos import QOS_STREAM
from uvms_sim import parameters
from uvms_sim.config import SimConfig, SimConfigError
from uvms_sim.loop import SimLoop
from uvms_sim.plant import Plant, plant_model
from uvms_sim.sim_streams_node import ns_time, SimStreams

ROLE = ('simulates the plant: /clock, measured and ground-truth state, applied actuator '
        f'efforts ({names.ACTUATORS_APPLIED_TOPIC}); injects actuator faults')
PARAMETERS = parameters.PARAMETERS  # bringup reads the declarations here
SUCCESS, FAILURE = TransitionCallbackReturn.SUCCESS, TransitionCallbackReturn.FAILURE
_CONFIG_ERRORS = (SimConfigError, ModelConfigError, paths.ConfigNotFoundError)


def _succeeded(future: Any) -> bool:
    """Whether a report call was answered with success (a failed call: not)."""
    try:
        return bool(future.result().success)
    except Exception:  # noqa: BLE001 - a failed call is an unanswered report
        return False


class SimNode(LifecycleNode):
    """Simulator node: plant, sim time, state streams, faults, lockstep or real time."""

    def __init__(self) -> None:
        super().__init__(names.SIM_NODE)
        # ROS refuses a value outside a declared range here (the caller exits with 2)
        self.autostart = bool(self._declare().get('autostart', True))
        self._lock = threading.RLock()  # a done callback may run inside a locked call
        self._stopping, self.refusal = False, ''  # refusal: why configure failed
        self.loop: SimLoop | None = None
        self.streams: SimStreams | None = None
        self._entities: list[tuple[Callable[[Any], Any], Any]] = []  # (destroy, entity)
        self._timer: Any = None
        self.status = diagnostics.StatusReporter(self, ROLE, stamp=self._status_stamp)  # sim t
        self.create_timer(1.0, self.status_changed,
                          clock=RclpyClock(clock_type=ClockType.STEADY_TIME))
        self.add_on_set_parameters_callback(self._on_set_parameters)

    def _declare(self) -> dict[str, Any]:
        """Declare every parameter of :data:`PARAMETERS`; return the values set."""
        return ros_parameters.declare(self, PARAMETERS)

    def _values(self) -> dict[str, Any]:
        """Return the parameters' present values (an unset empty array: left out)."""
        return ros_parameters.values(self, PARAMETERS)

    def _locked(self, call: Callable[..., Any]) -> Callable[..., Any]:
        def run(*args: Any) -> Any:
            with self._lock:
                return call(*args)
        return run

    def _keep(self, destroy: Callable[[Any], Any], entity: Any) -> Any:
        self._entities.append((destroy, entity))
        return entity

    def _status_stamp(self) -> Time:
        return ns_time(self.loop.now_ns) if self.loop is not None else Time()  # sim time

    # ------------------------------------------------------------------ lifecycle
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Validate the parameters, build the plant, its streams and services."""
        try:
            cfg = self.config = SimConfig.from_parameters(self._values())
            # publishers first: the topics are on the graph while numba loads or, on a
            # fresh install, compiles the kernels (minutes)
            self.streams = SimStreams(self, cfg.actuator_names)
            model = plant_model(UvmsModel.from_yaml(
                paths.resolve_config(cfg.model_config, 'uvms_model')), cfg)
            model.warm_up()  # numba cache load now, not in the first period
        except _CONFIG_ERRORS as exc:
            self.refusal = str(exc)
            self.get_logger().error(f'configure refused: {exc}')
            self._release()
            self.status_changed()
            return FAILURE
        self.model, self.plant = model, Plant(model, cfg)
        self.streams.plant, self.streams.model = self.plant, model
        self.loop = SimLoop(self.plant, cfg, self.streams)  # the port: streams and node
        self._keep(self.destroy_subscription, self.create_subscription(
            JointState, names.ACTUATORS_COMMAND_TOPIC, self._on_command, QOS_STREAM))
        known = list(self.services)
        self.faults = FaultServices(self, list(cfg.actuator_names),
                                    names.sim_fault_inject_service, 'failed',
                                    on_change=self._locked(self.loop.set_failed))
        for service in [s for s in self.services if s not in known]:
            self._keep(self.destroy_service, service)
        self._report_clients = {a: self._keep(self.destroy_client, self.create_client(
            SetBool, names.allocator_fault_report_service(a))) for a in cfg.actuator_names}
        for name, call in (('~/reset', self.loop.reset), ('~/resume', self.loop.resume)):
            self._keep(self.destroy_service, self.create_service(Trigger, name,
                                                                 self._trigger(call)))
        self.refusal = ''
        return SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Start stepping and publishing (the first time: the state of t = 0 goes out)."""
        assert self.loop is not None
        self.streams.enabled = True
        with self._lock:
            self.loop.activate()
        self._timer = self.create_timer(self.loop.timer_period_s,
                                        self._locked(self.loop.on_timer),
                                        clock=RclpyClock(clock_type=ClockType.STEADY_TIME))
        return SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Pause the simulator: no stepping, no publishing, commands ignored."""
        if self._timer is not None:
            self.destroy_timer(self._timer)
            self._timer = None
        if self.streams is not None:
            self.streams.enabled = False
        self.status_changed()
        return SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Release the plant, the streams and the services (back to unconfigured)."""
        self.on_deactivate(state)
        self._release()
        return SUCCESS

    on_shutdown = on_cleanup  # release everything, from any state

    def _release(self) -> None:
        for destroy, entity in reversed(self._entities):
            destroy(entity)
        self._entities = []
        if self.streams is not None:
            self.streams.destroy()
        self.streams, self.loop = None, None

    # ------------------------------------------------------------------ the loop's port
    def send_report(self, actuator: str, faulty: bool,
                    on_answer: Callable[[bool], None] | None) -> bool:
        """Call the allocator's report service of ``actuator``; False: no server."""
        client = self._report_clients[actuator]
        if not client.service_is_ready():
            return False
        future = client.call_async(SetBool.Request(data=faulty))
        if on_answer is not None:
            answer = self._locked(on_answer)
            future.add_done_callback(lambda f: answer(_succeeded(f)))
        return True

    def log(self, level: str, message: str) -> None:
        """Log through the node's logger (the loop throttles its repeated warnings)."""
        if level == 'info':  # one call site per severity: rclpy refuses a change
            self.get_logger().info(message)
        else:
            self.get_logger().warning(message)

    def status_changed(self) -> None:
        """Publish ``/diagnostics`` now (also the 1 Hz timer)."""
        if self._stopping or not self.context.ok():
            return
        with self._lock:
            if self.loop is None or self.streams is None:  # unconfigured: why, if refused
                self.status.set(diagnostics.ERROR if self.refusal else diagnostics.OK,
                                f'unconfigured: {self.refusal}'.rstrip(': '), {})
                return
            warn, message, values = self.loop.status()
            values.update({f'published.{t}': n for t, n in self.streams.published.items()})
            message = message if self.streams.enabled else f'inactive ({message})'
        self.status.set(diagnostics.WARN if warn else diagnostics.OK, message, values)

    # ------------------------------------------------------------------ callbacks
    def _trigger(self, call: Callable[[], tuple[bool, str]]) -> Callable[..., Any]:
        def handle(_request: Trigger.Request, response: Trigger.Response) -> Any:
            with self._lock:
                response.success, response.message = call()
            self.get_logger().info(response.message)
            return response
        return handle

    def _on_command(self, msg: JointState) -> None:
        stamp_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        with self._lock:
            if self.loop is not None and self.streams is not None and self.streams.enabled:
                self.loop.on_command(list(msg.name), list(msg.effort), stamp_ns)

    def _on_set_parameters(self, params: list[Parameter]) -> rcl.SetParametersResult:
        for p in params:
            if p.name != 'actuator_efficiency' or self.loop is None:
                continue
            value = list(p.value) if p.type_ == Parameter.Type.DOUBLE_ARRAY \
                and p.value is not None else None
            with self._lock:
                reason = self.loop.set_base_efficiency(value)
            if reason is not None:
                return rcl.SetParametersResult(successful=False, reason=reason)
        return rcl.SetParametersResult(successful=True)


def main(args: list[str] | None = None) -> None:
    """Run the node until SIGINT or SIGTERM; exit status 0 after a clean stop."""
    def release(node: SimNode) -> None:
        node._stopping = True  # no publish from here on
        if node.streams is not None:
            node.streams.enabled = False

    spin_managed('sim_node', lambda _stop: SimNode(), release, invalid_exit=2, args=args)


if __name__ == '__main__':
    main()
