"""Clean stops for every node: SIGINT (Ctrl-C, also to the process group) and SIGTERM.

rclpy's own signal handlers shut the context down from inside the signal, while a timer
or the executor's wait set may still use it ("publisher's context is invalid",
"failed to initialize wait set"), about once in a few stops under load. Here the handlers
only set an event; the spin loop ends, the node is destroyed, and only then the context
is shut down. Used by every node's ``main`` (:mod:`uvms_msgs_py.managed`).

:func:`make_executor` gives every node the same executor: rclpy's ``EventsExecutor``
(callbacks dispatched from the middleware's events in C++, no wait set rebuilt per
callback; a message round trip between two processes about 365 us against 567 us with
``SingleThreadedExecutor.spin_once``, issue 17), or the ``SingleThreadedExecutor`` where
``UVMS_EXECUTOR=single`` asks for it (the fallback, ``docs/architecture.md``).
"""

from __future__ import annotations

import gc
import os
from typing import Any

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
    so :func:`uvms_msgs_py.managed.spin_managed` stops it as it stops the others (``test/graph/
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
