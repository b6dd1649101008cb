"""Helpers of the UVMS test suite: install-tree environment, ROS domains, node processes.

Multi-node tests follow ament_cmake_ros' ``run_test_isolated`` idea: every test gets a
``ROS_DOMAIN_ID`` of its own (held by a lock file in the system temp dir, so concurrent
test runs on one machine never share one), discovery is localhost-only, node processes
run in their own session (process group) and are always killed, and tests wait on the
graph (matching, first message), never on fixed sleeps.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
import contextlib
from dataclasses import dataclass
import os
from pathlib import Path
import signal
import subprocess
import threading
import time
from typing import Any, TypeVar

REPO = Path(__file__).resolve().parents[2]
PACKAGES = (
    'uvms_model',
    'uvms_planner',
    'uvms_allocator',
    'uvms_sim',
    'uvms_msgs_py',
    'uvms_bringup',
)
GRAPH_TIMEOUT_S = 20.0  # discovery is usually 0.1 s, sometimes 2.3 s; CI is slower

T = TypeVar('T')


# --- install tree ---
def install_base() -> Path:
    """Return the install tree under test (``UVMS_INSTALL_BASE`` or ``<repo>/install``)."""
    return Path(os.environ.get('UVMS_INSTALL_BASE', REPO / 'install')).resolve()


def setup_bash_env(install: Path, base_env: dict[str, str] | None = None) -> dict[str, str]:
    """Return the environment after ``source <install>/setup.bash`` (as a user gets it).

    ``base_env`` defaults to the current environment minus the variables a sourced
    workspace sets, so the result points at ``install`` only.
    """
    env = dict(os.environ if base_env is None else base_env)
    if base_env is None:
        for var in ('AMENT_PREFIX_PATH', 'COLCON_PREFIX_PATH', 'PYTHONPATH', 'CMAKE_PREFIX_PATH'):
            env.pop(var, None)
    setup = install / 'setup.bash'
    if not setup.is_file():
        raise FileNotFoundError(f'{setup} does not exist: run `make setup` first')
    out = subprocess.run(
        ['bash', '-c', f'set +u; source "{setup}" >/dev/null && env -0'],
        env=env,
        check=True,
        capture_output=True,
        timeout=60,
    ).stdout
    result = {}
    for item in out.split(b'\0'):
        if b'=' in item:
            key, _, value = item.partition(b'=')
            result[key.decode()] = value.decode()
    return result


def ros2_run_resolve(package: str, executable: str) -> Path:
    """Resolve ``ros2 run <package> <executable>`` exactly as ros2cli does.

    ``ament_index_python.get_package_prefix`` (marker
    ``share/ament_index/resource_index/packages/<package>`` on ``AMENT_PREFIX_PATH``),
    then every user-executable file below ``<prefix>/lib/<package>`` (hidden folders
    skipped, as ``ros2pkg.api.get_executable_paths``) whose name is ``executable``;
    exactly one must match (``ros2 run`` refuses several).
    """
    from ament_index_python.packages import get_package_prefix

    prefix = Path(get_package_prefix(package))
    marker = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / package
    assert marker.is_file(), f'no ament index marker {marker}'
    matches = []
    for dirpath, dirnames, filenames in os.walk(prefix / 'lib' / package):
        dirnames[:] = sorted(d for d in dirnames if not d.startswith('.'))
        for filename in sorted(filenames):
            path = Path(dirpath) / filename
            if os.access(path, os.X_OK) and filename == executable:
                matches.append(path)
    if len(matches) != 1:
        raise LookupError(f'ros2 run {package} {executable}: {len(matches)} matches {matches}')
    return matches[0]


# --- ROS domains ---
# One implementation for the harness and the tests: uvms_bringup.domain (flock leases).
def lease_domain() -> Any:
    """Take a free ``ROS_DOMAIN_ID`` in 1..101 (see :func:`uvms_bringup.domain.lease_domain`)."""
    from uvms_bringup.domain import lease_domain as _lease

    return _lease()


# --- processes ---
@dataclass
class NodeProcess:
    """A node process started in its own session; output goes to ``log_path``."""

    args: list[str]
    log_path: Path
    proc: subprocess.Popen[bytes]

    def output(self) -> str:
        """Return what the process wrote so far (stdout and stderr)."""
        return self.log_path.read_text(errors='replace') if self.log_path.exists() else ''

    def alive(self) -> bool:
        """Return whether the process still runs."""
        return self.proc.poll() is None

    def stop(self, timeout_s: float = 10.0, sig: int = signal.SIGINT) -> int:
        """Signal the process group (SIGINT, as a terminal's Ctrl-C), then SIGKILL it if it
        is still there; return rc (0 is the only clean exit; -9 means it had to be killed)."""
        if self.proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.proc.pid, sig)
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                pass
        # Reap the whole group, also children that outlived the leader.
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(self.proc.pid, signal.SIGKILL)
        return self.proc.wait(timeout_s)


class ProcessGroup:
    """Starts node processes for one test and kills all of them on :meth:`close`."""

    def __init__(self, env: dict[str, str], log_dir: Path) -> None:
        self.env = env
        self.log_dir = log_dir
        self.procs: list[NodeProcess] = []

    def start(self, args: list[str], env: dict[str, str] | None = None) -> NodeProcess:
        """Start ``args`` with the full environment, in a new session."""
        log = self.log_dir / f'proc{len(self.procs)}-{Path(args[0]).name}.log'
        with open(log, 'wb') as out:
            proc = subprocess.Popen(
                args,
                env=self.env if env is None else env,
                stdin=subprocess.DEVNULL,
                stdout=out,
                stderr=subprocess.STDOUT,
                start_new_session=True,
            )
        node = NodeProcess(list(args), log, proc)
        self.procs.append(node)
        return node

    def close(self) -> None:
        """Stop every process started here (SIGINT, then SIGKILL)."""
        for node in reversed(self.procs):
            node.stop()

    def report(self) -> str:
        """Return the output of every process, for failure messages."""
        return '\n'.join(f'--- {p.args} rc={p.proc.poll()}\n{p.output()}' for p in self.procs)


# --- waiting ---
def wait_for(
    predicate: Callable[[], T | None],
    timeout_s: float = GRAPH_TIMEOUT_S,
    what: str = 'condition',
    poll_s: float = 0.02,
    on_timeout: Callable[[], str] | None = None,
) -> T:
    """Poll ``predicate`` until it returns a truthy value; fail after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            extra = f'\n{on_timeout()}' if on_timeout else ''
            raise AssertionError(f'timed out after {timeout_s} s waiting for {what}{extra}')
        time.sleep(poll_s)


# --- an in-process probe node ---
class GraphProbe:
    """A test-side rclpy node in a private ``Context``, spun in a background thread.

    Usage: ``with GraphProbe(domain_id) as probe: ...``. Messages of subscriptions made
    with :meth:`collect` are appended to a list (thread-safe for append/read).
    """

    def __init__(self, domain_id: int, name: str = 'uvms_test_probe') -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set() and self.context.ok():
            self.executor.spin_once(timeout_sec=0.05)

    def __enter__(self) -> GraphProbe:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Stop spinning, destroy the node and shut the private context down."""
        self._stop.set()
        self._thread.join(5.0)
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()

    def collect(self, msg_type: Any, topic: str, qos: Any) -> list[Any]:
        """Subscribe and return the list the received messages are appended to."""
        received: list[Any] = []
        self.node.create_subscription(msg_type, topic, received.append, qos)
        return received

    def node_names(self) -> set[str]:
        """Return the fully qualified names of the nodes on the graph."""
        return {
            (ns.rstrip('/') + '/' + n) for n, ns in self.node.get_node_names_and_namespaces()
        }

    def wait_for_node(self, name: str, timeout_s: float = GRAPH_TIMEOUT_S) -> None:
        """Wait until node ``/name`` is on the graph."""
        wait_for(lambda: f'/{name}' in self.node_names(), timeout_s, f'node /{name}')

    def call(self, srv_type: Any, name: str, request: Any, timeout_s: float = 10.0,
             resend_s: float | None = None) -> Any:
        """Call a service (waiting for it first) and return the response.

        ``resend_s``: for a request that may be repeated (``GetState``), send it again
        after that long without an answer: a server that has not yet matched a new
        client's response reader drops the answer (a known DDS race, seen in CI), as
        the harness's own lifecycle calls do.
        """
        client = self.node.create_client(srv_type, name)
        try:
            assert client.wait_for_service(timeout_sec=GRAPH_TIMEOUT_S), f'no service {name}'
            deadline = time.monotonic() + timeout_s
            while True:
                future = client.call_async(request)
                window = deadline - time.monotonic()
                if resend_s is not None and window > resend_s:
                    resend_at = time.monotonic() + resend_s
                    while not future.done() and time.monotonic() < resend_at:
                        time.sleep(0.02)
                    if future.done():
                        return future.result()
                    client.remove_pending_request(future)
                    continue
                wait_for(future.done, max(window, 0.0), f'response of {name}')
                return future.result()
        finally:
            self.node.destroy_client(client)


def concurrent_set_bool_calls(probe: GraphProbe, service_of: Callable[[str], str],
                              requests: list[tuple[str, bool]], clients: int = 4) -> list[Any]:
    """Call ``SetBool`` services ``service_of(actuator)`` from ``clients`` threads at once.

    Returns the answers in the order of ``requests`` (``(actuator, data)`` pairs).
    """
    from concurrent.futures import ThreadPoolExecutor

    from std_srvs.srv import SetBool

    def call(item: tuple[str, bool]) -> Any:
        actuator, data = item
        return probe.call(SetBool, service_of(actuator), SetBool.Request(data=data))

    with ThreadPoolExecutor(max_workers=clients) as pool:
        return list(pool.map(call, requests))


@contextlib.contextmanager
def isolated_domain() -> Iterator[Any]:
    """Lease a ROS domain for the duration of a ``with`` block."""
    lease = lease_domain()
    try:
        yield lease
    finally:
        lease.release()


def highs_minmax(E, e, lo, hi, tau):
    """Test oracle: per sample ``min t`` s.t. ``E diag(e) F = tau``, ``-t|lo| <= F <= t hi``.

    Failed actuators (``e = 0``) fixed at 0; scipy's HiGHS, one LP per row of ``tau``
    (inf where infeasible). Shared by the planner's bound and re-plan tests.
    """
    import numpy as np
    from scipy.optimize import linprog

    ee = E * e
    dof, p = ee.shape
    a_eq = np.hstack([ee, np.zeros((dof, 1))])
    a_ub = np.vstack([np.hstack([np.eye(p), -hi[:, None]]),
                      np.hstack([-np.eye(p), -np.abs(lo)[:, None]])])
    c = np.zeros(p + 1)
    c[-1] = 1.0
    bounds = [(None, None) if e[i] > 0 else (0.0, 0.0) for i in range(p)] + [(0.0, None)]
    out = np.full(tau.shape[0], np.inf)
    for k in range(tau.shape[0]):
        r = linprog(c, A_ub=a_ub, b_ub=np.zeros(2 * p), A_eq=a_eq, b_eq=tau[k],
                    bounds=bounds, method='highs')
        if r.status == 0:
            out[k] = r.x[-1]
    return out
