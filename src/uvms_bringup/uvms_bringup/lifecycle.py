"""The graph's managed (lifecycle) nodes and the order a harness brings them up in.

:data:`LIFECYCLE_NODES` names the nodes that are managed nodes (``rclpy.lifecycle``, the
standard ``/<node>/change_state`` and ``/<node>/get_state`` services). ``uvms run`` gives
each of them ``autostart: false`` (:func:`uvms_bringup.params.node_parameters`) and takes
them through ``configure`` and ``activate`` itself (:func:`bring_up`), in
:data:`BRING_UP_ORDER`, as nav2's lifecycle manager does: every node configured first
(a refused configure fails the run before anything is active), then every node
activated. The launch file (``launch/uvms.launch.py``) keeps its own copy of the list
(it imports only ``launch`` / ``launch_ros``); ``test_launch_file.py`` checks the two agree.

To make another node managed (after its node became a ``LifecycleNode`` with an
``autostart`` parameter): add it to :data:`LIFECYCLE_NODES` here and to ``MANAGED`` in the
launch file; nothing else changes.
"""

from __future__ import annotations

from collections.abc import Callable
import time
from typing import Any, Protocol

from uvms_msgs_py import names

#: The bring-up order: the simulator (its clock and state), the planner (the plan), the
#: allocator (holds the plan, commands), the recorder (subscribes at activate; the latched
#: plan still reaches it, and the simulator holds t = 0 until the harness resumes it).
BRING_UP_ORDER: tuple[str, ...] = (names.SIM_NODE, names.PLANNER_NODE, names.ALLOCATOR_NODE,
                                   names.RECORDER_NODE)
#: The nodes that are managed nodes now (the harness drives exactly these).
LIFECYCLE_NODES: frozenset[str] = frozenset(BRING_UP_ORDER)

CONFIGURE_TIMEOUT_S = 600.0  # configure loads (on a fresh install compiles) numba kernels
ACTIVATE_TIMEOUT_S = 60.0
STATE_TIMEOUT_S = 60.0  # the node's services discovered (0.1-2.3 s) and answered


ANSWER_S = 10.0  # no answer to a transition this long: ask the node's state (see transition)
RESEND_S = 2.0  # GetState sent again while unanswered (a reply lost right after discovery)
_GOAL = {'configure': ('unconfigured', 'inactive'), 'activate': ('inactive', 'active')}


class LifecycleError(RuntimeError):
    """A managed node refused or failed a transition; the message names it and why."""


class NoAnswerError(RuntimeError):
    """A service was available but did not answer in time (``ServiceCaller.call``)."""


class ServiceCaller(Protocol):
    """What :func:`bring_up` needs of the harness's node (``harness._HarnessNode``)."""

    def call(self, srv_type: Any, name: str, request: Any, timeout_s: float,
             check: Callable[[], None], resend_s: float | None = None) -> Any: ...

    def status(self, node: str) -> tuple[str, dict[str, str]] | None: ...


def managed(order: tuple[str, ...] = BRING_UP_ORDER,
            nodes: frozenset[str] = LIFECYCLE_NODES) -> tuple[str, ...]:
    """Return the managed nodes in bring-up order."""
    return tuple(n for n in order if n in nodes)


def change_state_service(node: str) -> str:
    """Return the standard ``ChangeState`` service of ``node``."""
    return f'/{node}/change_state'


def get_state_service(node: str) -> str:
    """Return the standard ``GetState`` service of ``node``."""
    return f'/{node}/get_state'


def get_state(h: ServiceCaller, node: str, check: Callable[[], None],
              timeout_s: float = STATE_TIMEOUT_S) -> str:
    """Return the label of ``node``'s present state (``unconfigured``, ``active``, ...)."""
    from lifecycle_msgs.srv import GetState

    res = h.call(GetState, get_state_service(node), GetState.Request(), timeout_s, check,
                 resend_s=RESEND_S)
    return str(res.current_state.label)


def _refusal(h: ServiceCaller, node: str, check: Callable[[], None]) -> str:
    """Why ``node`` refused: the message of its ``/diagnostics`` status (it says why)."""
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline:  # the refusal's status follows the answer
        check()
        status = h.status(node)
        if status is not None and status[0].startswith('unconfigured: '):
            return status[0].removeprefix('unconfigured: ')
        time.sleep(0.02)
    status = h.status(node)
    return status[0] if status is not None else 'no status on /diagnostics (see its log)'


def transition(h: ServiceCaller, node: str, label: str, check: Callable[[], None],
               timeout_s: float) -> None:
    """Ask ``node`` for the transition ``label`` (configure | activate | ...) and check it.

    Raises
    ------
    LifecycleError
        The node answered ``success: false`` (configure: with the reason from its
        ``/diagnostics``).
    """
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState

    tid = getattr(Transition, f'TRANSITION_{label.upper()}')
    req = ChangeState.Request(transition=Transition(id=tid, label=label))
    start, goal = _GOAL[label]
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            res = h.call(ChangeState, change_state_service(node), req, ANSWER_S, check)
            break
        except NoAnswerError:
            # The transition still runs (configure may load kernels for minutes) or its
            # answer was lost: the node's state tells, once its callback has returned.
            left = deadline - time.monotonic()
            if left <= 0:
                raise LifecycleError(f'node {node}: no answer to {label} after '
                                     f'{timeout_s:.0f} s') from None
            state = get_state(h, node, check, timeout_s=left)
            if state == goal:
                return
            if state != start:
                raise LifecycleError(f'node {node} is {state} after {label}') from None
    if not res.success:
        why = _refusal(h, node, check) if label == 'configure' else \
            f'now {get_state(h, node, check)}'
        raise LifecycleError(f'node {node} refused {label}: {why}')


def bring_up(h: ServiceCaller, nodes: tuple[str, ...], check: Callable[[], None],
             log: Callable[[str], None] = print) -> None:
    """Configure every node of ``nodes`` in order, then activate them in order.

    Each must be ``unconfigured`` first (started with ``autostart: false``).
    """
    for node in nodes:
        state = get_state(h, node, check)
        if state != 'unconfigured':
            raise LifecycleError(f'node {node} is {state}, not unconfigured (autostart: '
                                 'false expected)')
        transition(h, node, 'configure', check, CONFIGURE_TIMEOUT_S)
    for node in nodes:
        transition(h, node, 'activate', check, ACTIVATE_TIMEOUT_S)
    if nodes:
        log(f'lifecycle: {", ".join(nodes)} configured and active')
