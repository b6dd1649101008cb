"""The one ``main`` of every managed (lifecycle) node: start, autostart, spin, stop cleanly.

rclpy's signal handlers are off: SIGINT and SIGTERM only set an event, the spin loop
ends, the node releases what it holds and is destroyed, and only then is the context
shut down (:mod:`uvms_msgs_py.shutdown`), so every state ends with exit 0. A node built
with ``autostart`` true is taken through ``configure`` and ``activate`` here; a refused
``configure`` (or a parameter ROS refuses while declaring) ends the process with the
node's ``invalid_exit`` status and one line naming the field.
"""

from __future__ import annotations

from collections.abc import Callable
import signal
import sys
import threading
from typing import Any, Protocol, TextIO

import rclpy
from rclpy.exceptions import InvalidParameterValueException
from rclpy.executors import ExternalShutdownException
from rclpy.lifecycle import TransitionCallbackReturn
from rclpy.signals import SignalHandlerOptions

from uvms_msgs_py.env import apply_ros_env_defaults
from uvms_msgs_py.shutdown import freeze_startup_heap, make_executor


class ManagedNode(Protocol):
    """What :func:`spin_managed` needs of a node (an ``rclpy.lifecycle.LifecycleNode``)."""

    autostart: bool
    refusal: str  # why the last configure was refused

    def trigger_configure(self) -> Any: ...

    def trigger_activate(self) -> Any: ...

    def destroy_node(self) -> Any: ...


def _init(name: str, args: list[str] | None, out: TextIO, invalid_exit: int
          ) -> threading.Event:
    """``rclpy.init`` without rclpy's signal handlers; return the event ours set."""
    apply_ros_env_defaults()
    stop = threading.Event()
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:  # noqa: BLE001 - rcl's RCLError: unreadable arguments or file
        print(f'{name}: invalid arguments or parameter file: {exc}', file=out, flush=True)
        sys.exit(invalid_exit)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda _signum, _frame: stop.set())
    return stop


def spin_managed(name: str, make_node: Callable[[threading.Event], ManagedNode],
                 release: Callable[[Any], None], *, invalid_exit: int,
                 args: list[str] | None = None,
                 config_errors: tuple[type[BaseException], ...] = (),
                 out: TextIO | None = None) -> None:
    """Run one managed node until SIGINT or SIGTERM; exit 0 after a clean stop.

    Parameters
    ----------
    name : str
        The executable's name, the start of every message.
    make_node : callable
        Builds the node; gets the stop event (set by SIGINT/SIGTERM).
    release : callable
        Called with the node before it is destroyed (stop publishing, close files).
    invalid_exit : int
        Exit status of an invalid configuration or unreadable arguments.
    args : list of str, optional
        ROS arguments (default: the process's).
    config_errors : tuple of exception types
        Raised by ``make_node`` for an invalid configuration, besides ROS's
        ``InvalidParameterValueException``.
    out : file, optional
        Where the configuration error is written (default ``sys.stderr``).
    """
    out = out if out is not None else sys.stderr
    stop = _init(name, args, out, invalid_exit)
    node: ManagedNode | None = None
    executor = make_executor()  # the EventsExecutor (uvms_msgs_py.shutdown)
    code = 0
    try:
        node = make_node(stop)
        executor.add_node(node)
        if node.autostart and node.trigger_configure() != TransitionCallbackReturn.SUCCESS:
            print(f'{name}: invalid configuration: {node.refusal}', file=out, flush=True)
            code = invalid_exit
        elif node.autostart:
            node.trigger_activate()
        freeze_startup_heap()  # no full collection over the start-up heap in the loop
        while not code and not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.05)
    except (InvalidParameterValueException, *config_errors) as exc:
        print(f'{name}: invalid configuration: {exc}', file=out, flush=True)
        code = invalid_exit
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for sig in (signal.SIGINT, signal.SIGTERM):  # a second signal must not cut the stop
            signal.signal(sig, signal.SIG_IGN)
        if node is not None:
            release(node)
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown()
    if code:
        sys.exit(code)
