"""Entry points of the node executables: a signal during start-up ends the node cleanly.

A node's module imports rclpy, numba and the compiled kernels before its ``main`` can
install the handlers of :mod:`uvms_msgs_py.shutdown` (one to three seconds). A SIGTERM
in that window would end the process with the default action (status 143), a SIGINT
(Ctrl-C) with a ``KeyboardInterrupt`` traceback. The console scripts therefore start
here, in a module that imports nothing heavy: the handlers below turn a signal into
``SystemExit(0)`` until the node's ``main`` installs its own.

No ROS import here; the node modules are named by string, so this module does not depend
on the packages that use it (``names.NODE_EXECUTABLES`` lists the same executables).
"""

from __future__ import annotations

import importlib
import signal
import sys
from types import FrameType

# executable -> module whose main() runs it
NODE_MODULES: dict[str, str] = {
    'planner_node': 'uvms_planner.planner_node',
    'allocator_node': 'uvms_allocator.allocator_node',
    'sim_node': 'uvms_sim.sim_node',
    'recorder_node': 'uvms_bringup.recorder_node',
}


def _exit_quietly(_signum: int, _frame: FrameType | None) -> None:
    raise SystemExit(0)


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
