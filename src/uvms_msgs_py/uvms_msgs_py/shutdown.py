"""Clean stops for every node: SIGINT (Ctrl-C, also to the process group) and SIGTERM.

rclpy's own signal handlers shut the context down from inside the signal, while a timer
or the executor's wait set may still use it ("publisher's context is invalid",
"failed to initialize wait set"), about once in a few stops under load. Here the handlers
only set an event; the spin loop ends, the node is destroyed, and only then the context
is shut down. Used by every node's ``main``.

:func:`make_executor` gives every node the same executor: rclpy's ``EventsExecutor``
(callbacks dispatched from the middleware's events in C++, no wait set rebuilt per
callback; a message round trip between two processes about 365 us against 567 us with
``SingleThreadedExecutor.spin_once``, issue 17), or the ``SingleThreadedExecutor`` where
``UVMS_EXECUTOR=single`` asks for it (the fallback, ``docs/architecture.md``).
"""

from __future__ import annotations

import gc
import os
import signal
import threading
from typing import Any

import rclpy
from rclpy.signals import SignalHandlerOptions

EXECUTOR_VAR = 'UVMS_EXECUTOR'
EXECUTORS = ('events', 'single')


def executor_kind() -> str:
    """Return the executor every node spins: ``UVMS_EXECUTOR`` (events | single), default events.

    Raises
    ------
    ValueError
        ``UVMS_EXECUTOR`` names no known executor.
    """
    kind = os.environ.get(EXECUTOR_VAR, '').strip().lower() or 'events'
    if kind not in EXECUTORS:
        raise ValueError(f'{EXECUTOR_VAR}={kind!r}: use one of {", ".join(EXECUTORS)}')
    return kind


def make_executor(context: Any = None) -> Any:
    """Return a single-threaded executor of the kind :func:`executor_kind` names.

    The ``EventsExecutor`` (rclpy >= 7.1.4, ``rclpy.experimental``) runs timers on any
    clock (steady and sim time), services, clients with done callbacks, parameter
    services and raw subscriptions, and its ``spin_once(timeout_sec)`` returns on time,
    so :meth:`StopSignal.spin` stops it as it stops the others (``test/graph/
    test_executor.py``). Where rclpy has no ``EventsExecutor`` the
    ``SingleThreadedExecutor`` is used.
    """
    from rclpy.executors import SingleThreadedExecutor

    if executor_kind() == 'events':
        try:
            from rclpy.experimental import EventsExecutor
        except ImportError:  # rclpy older than 7.1.4
            pass
        else:
            return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)


def freeze_startup_heap() -> None:
    """Collect once, then keep the start-up heap out of the cyclic collector's reach.

    A node process holds about 70 000 objects after its imports (rclpy, numpy, numba's
    dispatchers, the node): a full collection over them took 17-22 ms here, two control
    periods, at a moment the loop does not choose (a missed deadline in real time).
    ``gc.freeze`` moves them to a permanent generation, so a collection in the loop walks
    only what the loop allocated (0.002 ms measured right after the freeze). Called by
    every node's ``main`` once the node is built, before it spins.
    """
    gc.collect()
    gc.freeze()


class StopSignal:
    """``init`` rclpy without its signal handlers and catch SIGINT/SIGTERM into an event."""

    def __init__(self) -> None:
        self.event = threading.Event()

    def init(self, args: list[str] | None = None) -> None:
        """``rclpy.init`` without rclpy's handlers, then install ours."""
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._handle)

    def _handle(self, _signum: int, _frame: Any) -> None:
        self.event.set()

    @property
    def requested(self) -> bool:
        """Whether a stop was asked for."""
        return self.event.is_set()

    def spin(self, executor: Any) -> None:
        """Spin ``executor`` until a stop is requested or the context ends.

        The start-up heap is frozen first (:func:`freeze_startup_heap`).
        """
        freeze_startup_heap()
        while not self.event.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.05)

    @staticmethod
    def ignore() -> None:
        """Ignore further signals (while a bag or a node is being closed)."""
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
