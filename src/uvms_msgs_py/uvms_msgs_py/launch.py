"""Entry points of the node executables: a signal during start-up ends the node cleanly.

A node's module imports rclpy, numba and the compiled kernels before its ``main`` can
install the handlers of :mod:`uvms_msgs_py.shutdown` (one to three seconds). A SIGTERM
in that window would end the process with the default action (status 143), a SIGINT
(Ctrl-C) with a ``KeyboardInterrupt`` traceback. The console scripts therefore start
here, in a module that imports nothing heavy: the handlers below end the process with
status 0 until the node's ``main`` installs its own.

No ROS import here; the node modules are named by string (``names.NODE_EXECUTABLES``), so
this module does not depend on the packages that use it.
"""

from __future__ import annotations

import importlib
import os
import signal
import sys
from types import FrameType

from uvms_msgs_py.names import NODE_EXECUTABLES

# executable -> module whose main() runs it: <package>.<executable>
NODE_MODULES: dict[str, str] = {exe: f'{pkg}.{exe}' for pkg, exe in NODE_EXECUTABLES}


def _exit_quietly(_signum: int, _frame: FrameType | None) -> None:
    # os._exit, not SystemExit: an exception raised at an arbitrary point of an import can be
    # converted on its way out (a dataclass field's __set_name__ made it a RuntimeError with
    # a traceback). Nothing needs cleaning up yet: no context, no node, no file.
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)


def run(executable: str) -> None:
    """Install start-up signal handlers, import the node's module and call its ``main``."""
    signal.signal(signal.SIGINT, _exit_quietly)
    signal.signal(signal.SIGTERM, _exit_quietly)
    module = importlib.import_module(NODE_MODULES[executable])
    sys.exit(module.main())


def planner_node() -> None:
    """``ros2 run uvms_planner planner_node``."""
    run('planner_node')


def allocator_node() -> None:
    """``ros2 run uvms_allocator allocator_node``."""
    run('allocator_node')


def sim_node() -> None:
    """``ros2 run uvms_sim sim_node``."""
    run('sim_node')


def recorder_node() -> None:
    """``ros2 run uvms_bringup recorder_node``."""
    run('recorder_node')
