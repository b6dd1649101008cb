"""``uvms run``: the scripted multi-node harness.

Starts the recorder, simulator, planner and allocator as separate processes (the
executables ``ros2 run`` starts, with params files written from the scenario) in a
``ROS_DOMAIN_ID`` of their own, takes the managed nodes (``uvms_bringup.lifecycle``)
through ``configure`` and ``activate`` with the standard lifecycle services (simulator,
planner, allocator, recorder; a refused configure fails the run naming the node and
why), waits until the graph is complete (discovered endpoints, the plan; never sleeps),
plays the scenario's timeline through the real services at sim time, stops at the
scenario's end and shuts every process down (SIGINT, then SIGKILL for any that hang).
A node that dies or never comes up fails the run with its name; the recorder is still
closed cleanly, so the bag up to that point stays readable.

Supervision (:class:`Supervisor`, ``docs/robustness.md`` "Supervision"): from the start of
the loop the harness also watches that every node still answers (its ``/diagnostics``
heartbeat, 1 Hz on the steady clock), that sim time advances and that the simulator gets
commands. A node that stops answering (SIGSTOP, a deadlock) fails the run within
:func:`supervision_bound_s` naming it; it is killed at once (the recorder is continued and
stopped cleanly, so its MCAP is closed) and every other process is stopped as usual.

Lockstep determinism: the simulator pauses at every event time (``lockstep`` pause times
written into its parameters) before it publishes the state of that instant; the harness
calls the fault services while it waits, then ``/sim_node/resume``. The events thus take
effect at exactly that control instant, as in the in-process run.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
import contextlib
from dataclasses import dataclass, field
import json
import os
from pathlib import Path
import shutil
import signal
import subprocess
import threading
import time
from typing import Any

import yaml

from uvms_bringup import lifecycle
from uvms_bringup.domain import lease_domain
from uvms_msgs_py import names
from uvms_msgs_py.env import DISCOVERY_RANGE_DEFAULT, DISCOVERY_RANGE_VAR

GRAPH_TIMEOUT_S = 60.0  # discovery is usually 0.1 s, sometimes 2.3 s; plans take seconds
PLAN_TIMEOUT_S = 600.0  # a plan takes seconds, over 60 s on a 2-core host shared by five
STOP_TIMEOUT_S = 15.0  # SIGINT -> exit; then SIGKILL
DRAIN_TIMEOUT_S = 10.0  # wall: the recorder catches up with the paused graph (about 1-2 s)
HEARTBEAT_PERIOD_S = 1.0  # every node's /diagnostics period (steady clock, docs/interfaces.md)
DELIVERY_MARGIN_S = 2.0  # a heartbeat late on a loaded host (largest gap seen 1.01 s; docs)
CONFIRM_S = 0.5  # a suspected silence must last this long more, other nodes heard meanwhile
SILENT_GRAPH_S = 30.0  # no node at all heard for this long: the graph (or host) is stuck

# Start order: the recorder first, so it matches every publisher before data flows.
NODES: tuple[tuple[str, str], ...] = (
    ('uvms_bringup', names.RECORDER_NODE),
    ('uvms_sim', names.SIM_NODE),
    ('uvms_planner', names.PLANNER_NODE),
    ('uvms_allocator', names.ALLOCATOR_NODE),
)

# Subscriptions the loop needs besides the recorder's (topic -> subscriber nodes).
REQUIRED_SUBSCRIBERS: dict[str, tuple[str, ...]] = {
    names.STATE_ODOMETRY_TOPIC: (names.ALLOCATOR_NODE,),
    names.STATE_JOINTS_TOPIC: (names.ALLOCATOR_NODE,),
    names.ACTUATORS_COMMAND_TOPIC: (names.SIM_NODE,),
    names.REFERENCE_TRAJECTORY_TOPIC: (names.ALLOCATOR_NODE,),
}


class RunError(RuntimeError):
    """The run failed; the message names the node or step."""


class _NoAnswerError(RunError, lifecycle.NoAnswerError):
    """A service was available but did not answer in time."""


@dataclass
class NodeProc:
    """One node process (own session) with its log file."""

    name: str
    args: list[str]
    log_path: Path
    proc: subprocess.Popen[bytes]
    interrupted: bool = False

    def alive(self) -> bool:
        return self.proc.poll() is None

    def tail(self, lines: int = 25) -> str:
        try:
            text = self.log_path.read_text(errors='replace')
        except OSError:
            return ''
        return '\n'.join(text.splitlines()[-lines:])

    def signal(self, sig: int) -> None:
        self.interrupted = self.interrupted or sig == signal.SIGINT
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(self.proc.pid, sig)

    def stop(self, timeout_s: float = STOP_TIMEOUT_S) -> tuple[int, bool]:
        """SIGINT the process group (once), SIGKILL it after ``timeout_s``; (rc, killed)."""
        killed = False
        if self.proc.poll() is None:
            if not self.interrupted:
                self.signal(signal.SIGINT)
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                killed = True
        self.signal(signal.SIGKILL)  # also children that outlived the leader
        return self.proc.wait(timeout_s), killed


def cpu_seconds(pid: int) -> float | None:
    """CPU time (user + system, s) the process ``pid`` has used so far; None if gone.

    From ``/proc/<pid>/stat`` (Linux); the loop's per-node CPU split in ``run.json``.
    """
    try:
        text = Path(f'/proc/{pid}/stat').read_text()
    except OSError:
        return None
    fields = text[text.rindex(')') + 2:].split()  # after the command name
    ticks = os.sysconf('SC_CLK_TCK')
    return (int(fields[11]) + int(fields[12])) / ticks  # utime, stime (fields 14, 15)


def _cpu_snapshot(procs: Mapping[str, NodeProc]) -> dict[str, float | None]:
    out = {name: cpu_seconds(p.proc.pid) for name, p in procs.items()}
    out['harness'] = time.process_time()
    return out


def resolve_executable(package: str, executable: str) -> Path:
    """Resolve ``ros2 run <package> <executable>`` as ros2cli does (ament index)."""
    from ament_index_python.packages import get_package_prefix, PackageNotFoundError

    try:
        prefix = Path(get_package_prefix(package))
    except PackageNotFoundError as exc:
        raise RunError(f'package {package} not found: source install/setup.bash') from exc
    path = prefix / 'lib' / package / executable
    if not os.access(path, os.X_OK):
        raise RunError(f'{package} {executable}: no executable {path}')
    return path


def write_params(path: Path, node: str, params: Mapping[str, Any]) -> None:
    """Write a ROS 2 params file ``{node: {ros__parameters: params}}``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump({node: {'ros__parameters': dict(params)}}, sort_keys=False))


@dataclass
class _Watch:
    """What the harness node has seen (written by callbacks, read by the main thread)."""

    clock: float = -1.0
    plan_end: float | None = None
    statuses: dict[str, tuple[str, dict[str, str]]] = field(default_factory=dict)
    lock: threading.Lock = field(default_factory=threading.Lock)
    supervisor: Supervisor | None = None


class _HarnessNode:
    """The harness's own rclpy node in a private context, spun in a background thread.

    ``clock``: subscribe to ``/clock`` (real time: the run ends and the events play on
    it). In lockstep the harness keeps off the per-period streams: it follows the
    simulator's ``/diagnostics`` (pauses, ``sim_time_s``), so the loop's messages go to
    the loop's nodes and the recorder only.
    """

    def __init__(self, domain_id: int, actuators: tuple[str, ...], clock: bool = True,
                 managed: tuple[str, ...] = ()) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        import rclpy
        from rclpy.context import Context
        from rclpy.qos import QoSProfile
        from rosgraph_msgs.msg import Clock
        from trajectory_msgs.msg import JointTrajectory

        from uvms_msgs_py import convert
        from uvms_msgs_py.qos import QOS_CLOCK, QOS_DIAGNOSTICS, QOS_LATCHED
        from uvms_msgs_py.shutdown import make_executor

        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node('uvms_harness', context=self.context)
        self.watch = _Watch()
        self._convert = convert

        def on_clock(msg: Clock) -> None:
            with self.watch.lock:
                self.watch.clock = convert.clock_from_msg(msg)
                if self.watch.supervisor is not None:
                    self.watch.supervisor.clock(self.watch.clock, time.monotonic())

        def on_plan(msg: JointTrajectory) -> None:
            if msg.points:
                end = convert.time_from_msg(msg.header.stamp) + convert.time_from_msg(
                    msg.points[-1].time_from_start)
                with self.watch.lock:
                    self.watch.plan_end = end

        def on_diag(msg: DiagnosticArray) -> None:
            now = time.monotonic()
            with self.watch.lock:
                for st in msg.status:
                    status = (st.message, {kv.key: kv.value for kv in st.values})
                    self.watch.statuses[st.name.lstrip('/')] = status
                    if self.watch.supervisor is not None:
                        self.watch.supervisor.heard(st.name.lstrip('/'), status, now)

        self._has_clock = clock
        if clock:
            self.node.create_subscription(Clock, names.CLOCK_TOPIC, on_clock, QOS_CLOCK)
        self.node.create_subscription(JointTrajectory, names.REFERENCE_TRAJECTORY_TOPIC,
                                      on_plan, QOS_LATCHED)
        # Deeper than the publishers' 10: a harness starved for seconds must still see
        # every node's heartbeat of that time (the allocator also reports on changes).
        diag_qos = QoSProfile(reliability=QOS_DIAGNOSTICS.reliability,
                              durability=QOS_DIAGNOSTICS.durability,
                              history=QOS_DIAGNOSTICS.history, depth=1000)
        self.node.create_subscription(DiagnosticArray, names.DIAGNOSTICS_TOPIC, on_diag,
                                      diag_qos)
        self._clients = self._make_clients(actuators, managed)
        self.executor = make_executor(context=self.context)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _make_clients(self, actuators: tuple[str, ...], managed: tuple[str, ...]
                      ) -> dict[str, Any]:
        """Return every client the run needs, by service name.

        Made before the executor thread starts: creating or destroying entities while
        another thread spins the node is not thread-safe in rclpy (a client destroyed
        during a call to a node that died crashed the process).
        """
        from lifecycle_msgs.srv import ChangeState, GetState
        from rcl_interfaces.srv import SetParameters
        from std_srvs.srv import SetBool, Trigger

        clients: dict[str, Any] = {}
        for actuator in actuators:
            for name in (names.sim_fault_inject_service(actuator),
                         names.allocator_fault_report_service(actuator)):
                clients[name] = self.node.create_client(SetBool, name)
        clients[names.SIM_RESUME_SERVICE] = self.node.create_client(
            Trigger, names.SIM_RESUME_SERVICE)
        for node in (names.SIM_NODE, names.ALLOCATOR_NODE):
            name = f'/{node}/set_parameters'
            clients[name] = self.node.create_client(SetParameters, name)
        for node in managed:  # the managed nodes' standard lifecycle services
            for srv, name in ((ChangeState, lifecycle.change_state_service(node)),
                              (GetState, lifecycle.get_state_service(node))):
                clients[name] = self.node.create_client(srv, name)
        return clients

    def _spin(self) -> None:
        while not self._stop.is_set() and self.context.ok():
            self.executor.spin_once(timeout_sec=0.02)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5.0)
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()

    # --- graph queries -------------------------------------------------------------
    def node_names(self) -> set[str]:
        return {n for n, _ns in self.node.get_node_names_and_namespaces()}

    def publishers(self, topic: str) -> set[str]:
        return {i.node_name for i in self.node.get_publishers_info_by_topic(topic)}

    def subscribers(self, topic: str) -> set[str]:
        return {i.node_name for i in self.node.get_subscriptions_info_by_topic(topic)}

    def status(self, node: str) -> tuple[str, dict[str, str]] | None:
        with self.watch.lock:
            return self.watch.statuses.get(node)

    def clock(self) -> float:
        """Sim time (s): ``/clock``, or in lockstep the simulator's last ``sim_time_s``."""
        with self.watch.lock:
            if self._has_clock:
                return self.watch.clock
            status = self.watch.statuses.get(names.SIM_NODE)
        if status is None:
            return -1.0
        try:
            return float(status[1].get('sim_time_s', '-1'))
        except ValueError:
            return -1.0

    # --- services --------------------------------------------------------------------
    def call(self, srv_type: Any, name: str, request: Any, timeout_s: float,
             check: Callable[[], None], resend_s: float | None = None) -> Any:
        """Call ``name`` and return the answer; ``resend_s``: send again while none came.

        A request sent right after the service was discovered can lose its answer (the
        server's reply writer not yet matched with this client's reader): for a request
        that may be repeated (``GetState``), ``resend_s`` sends it again.
        """
        del srv_type  # the client was made with its type at start-up
        client = self._clients[name]
        deadline = time.monotonic() + timeout_s
        while not client.service_is_ready():
            check()
            if time.monotonic() > deadline:
                raise RunError(f'service {name} not available after {timeout_s:.0f} s')
            time.sleep(0.01)
        futures, sent = [client.call_async(request)], time.monotonic()
        while not any(f.done() for f in futures):
            check()
            now = time.monotonic()
            if now > deadline:
                raise _NoAnswerError(f'no answer from {name} after {timeout_s:.0f} s')
            if resend_s is not None and now - sent > resend_s:
                futures.append(client.call_async(request))
                sent = now
            time.sleep(0.001)
        return next(f for f in futures if f.done()).result()

    def set_bool(self, name: str, value: bool, check: Callable[[], None]) -> str:
        from std_srvs.srv import SetBool

        res = self.call(SetBool, name, SetBool.Request(data=value), 20.0, check)
        if not res.success:
            raise RunError(f'{name} refused: {res.message}')
        return str(res.message)

    def trigger(self, name: str, check: Callable[[], None]) -> str:
        from std_srvs.srv import Trigger

        res = self.call(Trigger, name, Trigger.Request(), 20.0, check)
        if not res.success:
            raise RunError(f'{name} refused: {res.message}')
        return str(res.message)

    def set_double_array(self, node: str, param: str, values: list[float],
                         check: Callable[[], None]) -> None:
        from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
        from rcl_interfaces.srv import SetParameters

        value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY,
                               double_array_value=[float(v) for v in values])
        req = SetParameters.Request(parameters=[Parameter(name=param, value=value)])
        res = self.call(SetParameters, f'/{node}/set_parameters', req, 20.0, check)
        result = res.results[0]
        if not result.successful:
            raise RunError(f'/{node} refused {param}={values}: {result.reason}')


@dataclass
class GraphRunResult:
    """Outcome of one graph run."""

    run_dir: Path
    bag_dir: Path
    wall_time_s: float
    sim_time_s: float
    exit_codes: dict[str, int]
    missed_deadlines: int | None = None
    verdict: str = ''

    @property
    def real_time_factor(self) -> float:
        return self.sim_time_s / self.wall_time_s if self.wall_time_s > 0 else float('nan')


def paused_at(status: tuple[str, dict[str, str]] | None) -> float | None:
    """Return the sim time the simulator says it is paused at, or None.

    From the structured ``paused_at_s`` key of its ``/diagnostics`` status (``none`` while
    it runs; ``docs/sim.md``), never from the message text.
    """
    if status is None:
        return None
    value = status[1].get('paused_at_s', 'none')
    if value == 'none':
        return None
    try:
        return float(value)
    except ValueError:
        return None


class NodeHungError(RunError):
    """A node stopped answering (``node``: its name); the message says what was missed."""

    def __init__(self, node: str, message: str) -> None:
        super().__init__(message)
        self.node = node


def supervision_bound_s(control_period_s: float, watchdog_s: float,
                        heartbeat_period_s: float = HEARTBEAT_PERIOD_S,
                        margin_s: float = DELIVERY_MARGIN_S) -> float:
    """Return how long (s, wall) a node may stay silent before the run fails.

    The sum of what a live node may legitimately take before the harness hears from it:
    its heartbeat period (``/diagnostics`` at 1 Hz on the steady clock), the simulator's
    command watchdog (lockstep: ``lockstep.timeout_s`` of wall time before it runs a
    period on the held command; real time: ``command_timeout.realtime_s`` of sim time),
    one control period, and a delivery margin for a heartbeat late on a loaded host (a
    matched endpoint: no discovery, which took 0.1-2.3 s; the largest heartbeat gap seen
    in loaded runs was 1.01 s, ``run.json`` ``supervision.heartbeat_max_gap_s``).
    Defaults (lockstep, 100 Hz): 1 + 1 + 0.01 + 2 = 4.01 s.
    """
    for name, value in (('control_period_s', control_period_s), ('watchdog_s', watchdog_s),
                        ('heartbeat_period_s', heartbeat_period_s), ('margin_s', margin_s)):
        if not value >= 0.0:
            raise ValueError(f'supervision_bound_s: {name} must be >= 0 (got {value})')
    return heartbeat_period_s + watchdog_s + control_period_s + margin_s


def _int_value(values: Mapping[str, str], key: str) -> int | None:
    try:
        return int(float(values[key]))
    except (KeyError, ValueError):
        return None


class Supervisor:
    """Liveness and progress of the graph's nodes, judged from what the harness hears.

    Fed from the harness's ``/diagnostics`` (and ``/clock``) callbacks; every judgement is
    made on the arrival of a message (receipt times, monotonic). A rule that holds makes
    its node a suspect; the run fails only if the rule still holds at an arrival
    ``confirm_s`` later: a harness that was itself starved of CPU reads its backlog within
    milliseconds, and the heartbeat of a live node further down that backlog clears it.
    Three rules, each with the same bound (:func:`supervision_bound_s`), from :meth:`arm`
    on:

    - **heartbeat**: a node not heard for longer than the bound while another node is
      heard has stopped answering (SIGSTOP, a deadlocked executor: every node's status
      timer runs on its executor, so a blocked node stops its heartbeat too);
    - **sim time**: the simulator reports the same ``sim_time_s`` (and ``/clock`` does not
      advance) for longer than the bound without being paused (``paused_at_s``): it no
      longer steps;
    - **commands**: lockstep: the simulator's ``missed_deadlines`` keeps rising for longer
      than the bound (every period waits ``lockstep.timeout_s`` for a command in vain);
      real time: ``controller_silent`` stays ``yes`` for longer than the bound. The
      allocator is named.

    A run in which no node at all is heard for ``silent_graph_s`` fails too (the main
    thread's :meth:`check`; it cannot tell which node).
    """

    def __init__(self, nodes: tuple[str, ...], bound_s: float, lockstep: bool,
                 silent_graph_s: float = SILENT_GRAPH_S, confirm_s: float = CONFIRM_S) -> None:
        self.nodes = nodes
        self.bound_s = bound_s
        self.confirm_s = confirm_s
        self._suspects: dict[str, tuple[float, str]] = {}
        self.lockstep = lockstep
        self.silent_graph_s = silent_graph_s
        self.armed_at: float | None = None
        self.last: dict[str, float] = {}
        self.max_gap: dict[str, float] = {}
        self.failure: NodeHungError | None = None
        self._heard_any: float | None = None
        self._sim_time: float | None = None
        self._clock: float | None = None
        self._sim_progress_at = 0.0
        self._missed: int | None = None
        self._command_progress_at = 0.0
        self.missed_deadlines: int | None = None

    def arm(self, now: float) -> None:
        """Start judging (the loop starts): silences count from ``now`` at the earliest."""
        self.armed_at = now
        self._heard_any = now
        self._sim_progress_at = self._command_progress_at = now

    def _since(self, node: str) -> float:
        assert self.armed_at is not None
        return max(self.last.get(node, self.armed_at), self.armed_at)

    def heard(self, node: str, status: tuple[str, dict[str, str]], now: float) -> None:
        """Take a ``/diagnostics`` status of ``node`` that arrived at ``now`` (monotonic s)."""
        if node not in self.nodes:
            return
        if self.armed_at is not None:
            gap = now - self._since(node)
            self.max_gap[node] = max(self.max_gap.get(node, 0.0), gap)
        self.last[node] = now
        if node == names.SIM_NODE:
            self._sim_status(status, now)
        if self.armed_at is None or self.failure is not None:
            return
        self._heard_any = now
        self._judge(now, node)

    def _judge(self, now: float, heard: str) -> None:
        """Apply the rules at an arrival; confirm or clear the suspects."""
        found: dict[str, str] = {}
        for other in self.nodes:
            silent = now - self._since(other)
            if other != heard and silent > self.bound_s:
                found[other] = (f'node {other} stopped answering: no /diagnostics heartbeat '
                                f'for {silent:.1f} s (bound {self.bound_s:.2f} s) while '
                                f'{heard} still answers')
        stuck = now - self._sim_progress_at
        if stuck > self.bound_s and names.SIM_NODE not in found:
            found[names.SIM_NODE] = (
                f'node {names.SIM_NODE} stopped advancing sim time: t = {self._sim_time} s '
                f'for {stuck:.1f} s (bound {self.bound_s:.2f} s), not paused')
        silent = now - self._command_progress_at
        if silent > self.bound_s and names.ALLOCATOR_NODE not in found:
            what = (f'{self._missed} missed deadlines, still rising' if self.lockstep
                    else 'controller_silent: yes')
            found[names.ALLOCATOR_NODE] = (
                f'node {names.ALLOCATOR_NODE} stopped commanding: the simulator got no '
                f'command for {silent:.1f} s (bound {self.bound_s:.2f} s; {what})')
        for node in list(self._suspects):
            if node not in found:
                del self._suspects[node]
        for node, message in found.items():
            since, _ = self._suspects.setdefault(node, (now, message))
            if now - since >= self.confirm_s:
                self.failure = NodeHungError(node, message)
                return

    def clock(self, value: float, now: float) -> None:
        """Take a ``/clock`` tick (real time): sim time advances if it changed."""
        if value != self._clock:
            self._clock = value
            self._sim_progress_at = now

    def _sim_status(self, status: tuple[str, dict[str, str]], now: float) -> None:
        values = status[1]
        paused = paused_at(status) is not None
        try:
            sim_time: float | None = float(values.get('sim_time_s', 'nan'))
        except ValueError:
            sim_time = None
        if paused or sim_time != self._sim_time:
            self._sim_progress_at = now
        self._sim_time = sim_time
        missed = _int_value(values, 'missed_deadlines')
        if missed is not None:
            self.missed_deadlines = missed
        if self.lockstep:
            commands_ok = paused or missed is None or missed == self._missed
        else:
            commands_ok = values.get('controller_silent', 'no') != 'yes'
        if commands_ok:
            self._command_progress_at = now
        self._missed = missed

    def check(self, now: float) -> None:
        """Raise the failure found so far (:class:`NodeHungError`), or if nothing is heard."""
        if self.failure is not None:
            raise self.failure
        if self.armed_at is not None and self._heard_any is not None \
                and now - self._heard_any > self.silent_graph_s:
            raise RunError(f'no node answered for {now - self._heard_any:.0f} s (every '
                           f'/diagnostics heartbeat stopped; nodes: {", ".join(self.nodes)})')

    def summary(self) -> dict[str, Any]:
        """Return what ``run.json`` keeps: the bound, the largest heartbeat gaps, who hung."""
        return {'bound_s': round(self.bound_s, 4),
                'heartbeat_max_gap_s': {n: round(g, 3)
                                        for n, g in sorted(self.max_gap.items())},
                'hung': None if self.failure is None else self.failure.node}


def _supervisor_for(params: Mapping[str, Mapping[str, Any]], lockstep: bool) -> Supervisor:
    sim = params.get(names.SIM_NODE, {})
    period = 1.0 / float(sim.get('control_rate_hz', 100.0))
    if lockstep:
        watchdog = float(sim.get('lockstep.timeout_s', 1.0))
    else:
        factor = float(sim.get('realtime_factor', 1.0))
        watchdog = float(sim.get('command_timeout.realtime_s', 0.2)) / max(factor, 1e-9)
    return Supervisor(tuple(n for _p, n in NODES), supervision_bound_s(period, watchdog),
                      lockstep)


def verdict(missed_deadlines: int | None, periods: int | None, lockstep: bool) -> str:
    """One line on the loop's timing: ``ok``, or how many periods ran on a stale command."""
    if not missed_deadlines:
        return 'ok: no missed deadline' if missed_deadlines == 0 else 'ok (deadlines unknown)'
    share = (f' of {periods} periods ({100.0 * missed_deadlines / periods:.2f} %)'
             if periods else '')
    what = ('the simulator waited lockstep.timeout_s in vain' if lockstep
            else 'periods ran on a stale command')
    return f'MISSED DEADLINES: {missed_deadlines}{share} ({what})'


@dataclass
class _GraphRun:
    """One graph run in progress: its processes, the harness's node, what it measured.

    The steps of :func:`run_graph` share it: :func:`_start_nodes`, :func:`_bring_up`,
    :func:`_run_lockstep` or :func:`_run_realtime`, :func:`_stop_nodes`,
    :func:`_write_summary`.
    """

    run_dir: Path
    params: Mapping[str, Mapping[str, Any]]
    lockstep: bool
    log: Callable[[str], None]
    progress: Callable[[float, float], None] | None
    sup: Supervisor
    lease: Any = None
    procs: dict[str, NodeProc] = field(default_factory=dict)
    harness: _HarnessNode | None = None
    wall0: float = field(default_factory=time.monotonic)
    wall: float = 0.0
    sim_end: float = 0.0
    cpu0: dict[str, float | None] = field(default_factory=dict)
    cpu1: dict[str, float | None] = field(default_factory=dict)
    final_status: dict[str, dict[str, str]] = field(default_factory=dict)
    exit_codes: dict[str, int] = field(default_factory=dict)
    hung: list[str] = field(default_factory=list)
    missed: int | None = None  # missed deadlines (run.json)

    @property
    def h(self) -> _HarnessNode:
        assert self.harness is not None
        return self.harness

    def check(self) -> None:
        """Raise :class:`RunError` if a node died, :class:`NodeHungError` if one hangs."""
        for p in self.procs.values():
            if not p.alive():
                raise RunError(f'node {p.name} exited with status {p.proc.returncode} '
                               f'during the run; last lines of {p.log_path}:\n{p.tail()}')
        with self.h.watch.lock:
            self.sup.check(time.monotonic())

    def wait(self, predicate: Callable[[], Any], what: str,
             timeout_s: float = GRAPH_TIMEOUT_S, poll_s: float = 0.01) -> Any:
        """Poll ``predicate`` until it is true (its value), checking the nodes meanwhile."""
        deadline = time.monotonic() + timeout_s
        while True:
            self.check()
            value = predicate()
            if value:
                return value
            if time.monotonic() > deadline:
                raise RunError(f'timed out after {timeout_s:.0f} s waiting for {what}')
            time.sleep(poll_s)


def _start_nodes(run: _GraphRun, efficiency_names: tuple[str, ...]) -> None:
    """Start every node process (own session, params file, log) and the harness's node."""
    run.lease = lease_domain()
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(run.lease.domain_id)
    env.setdefault(DISCOVERY_RANGE_VAR, DISCOVERY_RANGE_DEFAULT)
    env['PYTHONUNBUFFERED'] = '1'
    planned = run.params.get('_run', {}).get('planned')
    for package, node in NODES:
        exe = resolve_executable(package, node)
        params_file = run.run_dir / 'params' / f'{node}.yaml'
        node_params = run.params[node]
        if node == names.PLANNER_NODE and planned is not None:
            # one plan per run: planner_node reads the plan node_parameters computed
            from uvms_bringup import params as params_mod

            node_params = params_mod.store_plan(run.run_dir / 'plan', node_params, planned[0])
        write_params(params_file, node, node_params)
        args = [str(exe), '--ros-args', '--params-file', str(params_file)]
        log_path = run.run_dir / 'logs' / f'{node}.log'
        with open(log_path, 'wb') as out:
            proc = subprocess.Popen(args, env=env, stdin=subprocess.DEVNULL, stdout=out,
                                    stderr=subprocess.STDOUT, start_new_session=True)
        run.procs[node] = NodeProc(node, args, log_path, proc)
    run.harness = _HarnessNode(run.lease.domain_id, efficiency_names,
                               clock=not run.lockstep, managed=lifecycle.managed())
    with run.h.watch.lock:
        run.h.watch.supervisor = run.sup


def _bring_up(run: _GraphRun, end_time_s: float | None) -> float:
    """Bring the graph up: managed nodes through their lifecycle, the rest by waiting.

    A managed node (:data:`uvms_bringup.lifecycle.LIFECYCLE_NODES`) is up when it answers
    ``get_state`` and is active once ``activate`` succeeded; the others are waited for on
    the graph. Then what no lifecycle says: every endpoint discovered (the recorder
    subscribed to every topic), the plan on its topic, the allocator holding it. Returns
    the run's end (sim time, s).
    """
    h, managed = run.h, lifecycle.managed()
    for _pkg, node in NODES:
        if node not in managed:
            run.wait(lambda n=node: n in h.node_names(), f'node {node} to come up')
    try:
        lifecycle.bring_up(h, managed, run.check, run.log)
    except lifecycle.LifecycleError as exc:
        raise RunError(str(exc)) from None
    for topic in names.TOPICS:
        if topic.name == names.DIAGNOSTICS_TOPIC:
            continue
        run.wait(lambda t=topic: names.RECORDER_NODE in h.subscribers(t.name),
                 f'{names.RECORDER_NODE} to subscribe to {topic.name}')
        run.wait(lambda t=topic: t.publisher in h.publishers(t.name),
                 f'{topic.publisher} to publish {topic.name}')
    for topic_name, subs in REQUIRED_SUBSCRIBERS.items():
        for sub in subs:
            run.wait(lambda t=topic_name, s=sub: s in h.subscribers(t),
                     f'{sub} to subscribe to {topic_name}')
    plan_end = run.wait(lambda: h.watch.plan_end, 'the plan on '
                        f'{names.REFERENCE_TRAJECTORY_TOPIC}', timeout_s=PLAN_TIMEOUT_S)
    end = float(end_time_s if end_time_s is not None else plan_end)
    run.wait(lambda: _allocator_has_plan(h.status(names.ALLOCATOR_NODE)),
             f'{names.ALLOCATOR_NODE} to hold the plan')
    return end


def _event_player(run: _GraphRun, efficiency_names: tuple[str, ...]) -> Callable[[Any], None]:
    """Return a function that applies one scenario event through the real services."""
    efficiency = {'sim': [1.0] * len(efficiency_names),
                  'allocator': [1.0] * len(efficiency_names)}

    def apply(event: Any) -> None:
        msg = _apply_event(run.h, event, efficiency, efficiency_names, run.check)
        run.log(f'  {event.describe()}: {msg}')
    return apply


def _arm(run: _GraphRun, end: float) -> None:
    """Start the loop's accounting now: supervision armed, the CPU counters read."""
    run.log(f'graph complete in {time.monotonic() - run.wall0:.1f} s (domain '
            f'{run.lease.domain_id}); running to t = {end:.3f} s')
    run.wall0 = time.monotonic()
    with run.h.watch.lock:  # supervision from here on (docs/robustness.md)
        run.sup.arm(run.wall0)
    run.cpu0 = _cpu_snapshot(run.procs)


def _run_lockstep(run: _GraphRun, events: list[Any], end: float,
                  apply: Callable[[Any], None]) -> None:
    """Lockstep: the simulator pauses at each event time; the events play while it waits.

    The first stop is t = 0 (the simulator pauses there before it publishes the first
    state), the last the end; between stops the harness resumes it (``~/resume``). At
    the end the recorder is waited for (:func:`_drain_recorder`) while the graph holds.
    """
    h, pending = run.h, sorted(events, key=lambda e: e.at)
    stops = sorted({0.0, *[e.at for e in pending], end})
    _arm(run, end)
    for stop in stops:
        run.wait(lambda s=stop: _at(paused_at(h.status(names.SIM_NODE)), s),
                 f'{names.SIM_NODE} to pause at t = {stop:.3f} s', timeout_s=600.0,
                 poll_s=0.002)
        if run.progress:
            run.progress(stop, end)
        for event in [e for e in pending if _at(e.at, stop)]:
            apply(event)
        if stop >= end - 1e-9:
            break
        h.trigger(names.SIM_RESUME_SERVICE, run.check)
        # Progress between stops comes from /clock.
        nxt = _next(stops, stop)
        while run.progress and not _at(paused_at(h.status(names.SIM_NODE)), nxt):
            run.check()
            run.progress(max(h.clock(), 0.0), end)
            time.sleep(0.05)
    run.sim_end = end
    run.wall = time.monotonic() - run.wall0  # the run itself: the drain below is not in it
    run.cpu1 = _cpu_snapshot(run.procs)
    _drain_recorder(h, run.check, run.log)


def _run_realtime(run: _GraphRun, events: list[Any], end: float,
                  apply: Callable[[Any], None]) -> None:
    """Real time: resume the simulator held at t = 0, play the events on ``/clock``.

    With ``realtime.start_paused`` the simulator holds t = 0 until the harness resumes
    it (the allocator holding the plan, so the plan's t = 0 is the run's). A managed
    simulator holds it once ``activate`` succeeded; a plain one is waited for.
    """
    h, pending = run.h, sorted(events, key=lambda e: e.at)
    _arm(run, end)
    if run.params[names.SIM_NODE].get('realtime.start_paused', False):
        if names.SIM_NODE not in lifecycle.managed():
            run.wait(lambda: _at(paused_at(h.status(names.SIM_NODE)), 0.0),
                     f'{names.SIM_NODE} to hold t = 0 (realtime.start_paused)')
        h.trigger(names.SIM_RESUME_SERVICE, run.check)
    run.log('real-time loop running from t = 0')
    while h.clock() < end:
        run.check()
        now = h.clock()
        while pending and pending[0].at <= now:
            apply(pending.pop(0))
        if run.progress:
            run.progress(max(now, 0.0), end)
        time.sleep(0.005)
    run.sim_end = h.clock()
    run.wall = time.monotonic() - run.wall0
    run.cpu1 = _cpu_snapshot(run.procs)


def _stop_nodes(run: _GraphRun, failure: BaseException | None) -> None:
    """Stop every process: producers first, the recorder last (all at once on a failure).

    A node that hangs (:class:`NodeHungError`) is killed at once, a hung recorder is
    continued so that it closes its bag; ``run.hung`` lists the nodes killed.
    """
    if run.harness is not None:
        with run.harness.watch.lock:  # every node's last /diagnostics, for the benchmark
            run.final_status = {n: {'message': m, **v}
                                for n, (m, v) in run.harness.watch.statuses.items()}
    procs = run.procs
    hung_node = failure.node if isinstance(failure, NodeHungError) else None
    if hung_node in procs:
        if hung_node == names.RECORDER_NODE:
            # continued (a SIGSTOP) and stopped last as usual: its MCAP gets closed
            procs[hung_node].signal(signal.SIGCONT)
        else:  # it does not answer: waiting for its SIGINT would only cost time
            procs[hung_node].signal(signal.SIGKILL)
    # Data producers first, the recorder last, so it writes everything and closes; a
    # failed run stops them all at once (the bag up to the failure is what counts).
    first = (names.SIM_NODE, names.ALLOCATOR_NODE, names.PLANNER_NODE) + (
        (names.RECORDER_NODE,) if failure is not None else ())
    for name in first:
        if name in procs:
            procs[name].signal(signal.SIGINT)
    if run.harness is not None:  # while the nodes shut down (it costs a second under load)
        run.harness.close()
    for name in (names.SIM_NODE, names.ALLOCATOR_NODE, names.PLANNER_NODE,
                 names.RECORDER_NODE):
        if name in procs:
            rc, killed = procs[name].stop()
            run.exit_codes[name] = rc
            if killed or (name == hung_node and name != names.RECORDER_NODE):
                run.hung.append(name)
    if run.lease is not None:
        run.lease.release()


def _write_summary(run: _GraphRun, failure: BaseException | None) -> str:
    """Write ``run.json`` (times, exit codes, CPU, statuses, supervision); return the verdict."""
    sim_final = run.final_status.get(names.SIM_NODE, {})
    missed = _int_value(sim_final, 'missed_deadlines')
    if missed is None:
        missed = run.sup.missed_deadlines
    periods = _int_value(sim_final, 'periods_after_first_command')
    run_verdict = verdict(missed, periods, run.lockstep)
    wall, cpu0, cpu1 = run.wall, run.cpu0, run.cpu1
    summary = {
        'wall_time_s': wall,
        'sim_time_s': run.sim_end,
        'real_time_factor': run.sim_end / wall if wall > 0 else None,
        'exit_codes': run.exit_codes,
        # CPU seconds each process used in the loop (wall0 to the end; `harness`: this
        # process, its spin thread included)
        'loop_cpu_s': {n: (None if cpu0.get(n) is None or cpu1.get(n) is None
                           else round(float(cpu1[n]) - float(cpu0[n]), 4))  # type: ignore[arg-type]
                       for n in cpu1},
        'final_status': run.final_status,
        'hung_and_killed': run.hung,
        'domain_id': None if run.lease is None else run.lease.domain_id,
        'error': None if failure is None else str(failure),
        'supervision': run.sup.summary(),
        'missed_deadlines': missed,
        'periods_after_first_command': periods,
        'verdict': (run_verdict if failure is None else f'FAILED: {failure}'),
    }
    (run.run_dir / 'run.json').write_text(json.dumps(summary, indent=2))
    run.missed = missed
    return run_verdict


def run_graph(
    run_dir: Path,
    params: Mapping[str, Mapping[str, Any]],
    events: list[Any],
    end_time_s: float | None,
    efficiency_names: tuple[str, ...],
    lockstep: bool,
    progress: Callable[[float, float], None] | None = None,
    log: Callable[[str], None] = print,
) -> GraphRunResult:
    """Run the four-node graph once.

    The steps: :func:`_start_nodes`, :func:`_bring_up` (the lifecycle of the managed
    nodes, then the graph), :func:`_run_lockstep` or :func:`_run_realtime`,
    :func:`_stop_nodes`, :func:`_write_summary`.

    Parameters
    ----------
    run_dir : Path
        Output folder: ``params/``, ``logs/``, the bag (``bag/``), ``run.json``.
    params : mapping
        ``ros__parameters`` per node name.
    events : list of scenario.Event
        The timeline (sim time).
    end_time_s : float or None
        Sim time at which the run ends; None: the end of the plan (read from the latched
        trajectory).
    efficiency_names : tuple of str
        Actuator order of the ``actuator_efficiency`` / ``reported_efficiency`` arrays.
    lockstep : bool
        Whether the simulator runs in lockstep (pauses at event times) or real time.
    progress : callable, optional
        Called with ``(sim_time, end_time)``.
    """
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / 'logs').mkdir(exist_ok=True)
    run = _GraphRun(run_dir, params, lockstep, log, progress, _supervisor_for(params, lockstep))
    failure: BaseException | None = None
    try:
        _start_nodes(run, efficiency_names)
        end = _bring_up(run, end_time_s)
        step = _run_lockstep if lockstep else _run_realtime
        step(run, events, end, _event_player(run, efficiency_names))
    except BaseException as exc:  # noqa: B036 - record, shut down, re-raise
        failure = exc
        run.wall = time.monotonic() - run.wall0
        run.sim_end = run.harness.clock() if run.harness is not None else 0.0
    finally:
        _stop_nodes(run, failure)
    run_verdict = _write_summary(run, failure)
    shutil.rmtree(run_dir / 'plan', ignore_errors=True)  # the plan for planner_node (43 MB)
    if failure is not None:
        raise failure
    bad = {n: rc for n, rc in run.exit_codes.items() if rc != 0}
    if bad or run.hung:
        details = '; '.join(f'{n} exit {rc}: {run.procs[n].tail(8)}' for n, rc in bad.items())
        raise RunError(f'unclean shutdown (hung: {run.hung or "none"}): {details}')
    return GraphRunResult(run_dir, run_dir / 'bag', run.wall, run.sim_end, run.exit_codes,
                          run.missed, run_verdict)


def _recorded_counts(status: tuple[str, dict[str, str]] | None) -> dict[str, str]:
    """Return the recorder's counts of the loop's topics.

    Not ``/diagnostics``: every node publishes it on the steady clock, so its count
    never settles while the graph is paused (each run waited out the whole drain
    timeout for it).
    """
    skip = f'recorded.{names.DIAGNOSTICS_TOPIC}'
    return {} if status is None else {k: v for k, v in status[1].items()
                                      if k.startswith('recorded.') and k != skip}


def recorder_has_published(sim_status: tuple[str, dict[str, str]] | None,
                           recorder_status: tuple[str, dict[str, str]] | None) -> bool:
    """Whether the recorder wrote every message the simulator says it published.

    Both from ``/diagnostics``: the simulator's ``published.<topic>`` and the recorder's
    ``recorded.<topic>`` counts.
    """
    if sim_status is None or recorder_status is None:
        return False
    published = {k[len('published.'):]: v for k, v in sim_status[1].items()
                 if k.startswith('published.')}
    recorded = recorder_status[1]
    return bool(published) and all(
        int(float(recorded.get(f'recorded.{topic}', '0'))) >= int(float(count))
        for topic, count in published.items())


def _drain_recorder(h: Any, check: Callable[[], None], log: Callable[[str], None],
                    timeout_s: float = DRAIN_TIMEOUT_S) -> None:
    """Hold the graph (the simulator paused at the end) until the recorder has it all.

    The recorder lags the loop by a few periods under load; stopping the producers first
    lost their last messages (5 periods of 1000 in one run). Wait until the recorder has
    every message the simulator published, then for one more recorder report with the same
    counts (the allocator's replies follow the last state). On timeout the run goes on:
    the recorder's loss check still reports what is missing.
    """
    deadline = time.monotonic() + timeout_s
    settled = None
    while time.monotonic() < deadline:
        check()
        rec = h.status(names.RECORDER_NODE)
        if settled is None:
            if recorder_has_published(h.status(names.SIM_NODE), rec):
                settled = rec
        elif rec is not settled:
            if _recorded_counts(rec) == _recorded_counts(settled):
                return
            settled = rec
        time.sleep(0.02)
    log(f'  the recorder had not caught up after {timeout_s:.0f} s; stopping anyway '
        '(its loss check reports what is missing)')


def _at(value: float | None, target: float) -> bool:
    return value is not None and abs(value - target) < 1e-6


def _next(stops: list[float], stop: float) -> float:
    later = [s for s in stops if s > stop + 1e-9]
    return later[0] if later else stop


def _allocator_has_plan(status: tuple[str, dict[str, str]] | None) -> bool:
    if status is None:
        return False
    message, values = status
    points = values.get('plan_points') or values.get('trajectory_points')
    if points is not None:
        with contextlib.suppress(ValueError):
            return int(points) > 0
    return 'waiting for plan' not in message.lower() and 'starting' not in message.lower()


def _apply_event(h: _HarnessNode, event: Any, efficiency: dict[str, list[float]],
                 order: tuple[str, ...], check: Callable[[], None]) -> str:
    kind, actuator = event.kind, event.actuator
    if kind == 'inject_fault':
        return h.set_bool(names.sim_fault_inject_service(actuator), True, check)
    if kind == 'restore':
        return h.set_bool(names.sim_fault_inject_service(actuator), False, check)
    if kind == 'report_fault':
        return h.set_bool(names.allocator_fault_report_service(actuator), True, check)
    if kind == 'clear_report':
        return h.set_bool(names.allocator_fault_report_service(actuator), False, check)
    side, node, param = (('sim', names.SIM_NODE, 'actuator_efficiency') if kind == 'efficiency'
                         else ('allocator', names.ALLOCATOR_NODE, 'reported_efficiency'))
    efficiency[side][order.index(actuator)] = event.value
    h.set_double_array(node, param, efficiency[side], check)
    return f'/{node} {param}[{actuator}] = {event.value:g}'
