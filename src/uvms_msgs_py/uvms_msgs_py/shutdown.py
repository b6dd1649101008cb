"""Clean stops for every node: SIGINT (Ctrl-C, also to the process group) and SIGTERM.

rclpy's own signal handlers shut the context down from inside the signal, while a timer
or the executor's wait set may still use it ("publisher's context is invalid",
"failed to initialize wait set"), about once in a few stops under load. Here the handlers
only set an event; the spin loop ends, the node is destroyed, and only then the context
is shut down. Used by every node's ``main``.
"""

from __future__ import annotations

import signal
import threading
from typing import Any

import rclpy
from rclpy.signals import SignalHandlerOptions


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
        """Spin ``executor`` until a stop is requested or the context ends."""
        while not self.event.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.05)

    @staticmethod
    def ignore() -> None:
        """Ignore further signals (while a bag or a node is being closed)."""
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
