"""One BLAS thread for the feasibility check's small matrix products (issue 23, item 4).

numpy's OpenBLAS splits even a ``(5000 x 9) @ (9 x 11)`` product (the allocator's rule on
a plan's samples, :func:`uvms_planner.feasibility.allocate_min_norm`) over every core.
For products this small the threads cost more than they share, and on a busy host
(the project's 2-core machines, or a graph whose other processes hold the cores) they
wait for each other: measured on the loaded 2-core host, Case I's ``auto`` spent about
a fifth of its wall time there (docs/planner.md, "Planning speed").
:func:`single_threaded` runs a block with one OpenBLAS thread and puts the count back
after it. OpenBLAS splits a product over rows and columns, never along the summed
index, so a product's bits do not depend on the count for these shapes (the test of
the feasibility report compares both, bit for bit). Where no OpenBLAS with a
thread-count entry is loaded (another BLAS), the block runs as it is.

The count is set through threadpoolctl (the BLAS libraries loaded into the process,
numpy's bundled OpenBLAS among them). It is process-wide (OpenBLAS's pthreads build has
no per-thread count): nested or concurrent blocks share one setting, taken at the first
entry and restored at the last exit.
"""

from __future__ import annotations

from collections.abc import Iterator
import contextlib
import threading
from typing import Any


class _Count:
    """The shared setting: the controller, blocks inside, the limiter to restore."""

    lock = threading.Lock()
    controller: Any = None
    depth = 0
    limiter: Any = None


def _controller() -> Any:
    """Return threadpoolctl's view of the BLAS libraries loaded (made once)."""
    if _Count.controller is None:
        import numpy  # noqa: F401 - loads numpy's OpenBLAS before the libraries are listed
        from threadpoolctl import ThreadpoolController

        _Count.controller = ThreadpoolController()
    return _Count.controller


@contextlib.contextmanager
def single_threaded() -> Iterator[None]:
    """Run the block with one BLAS thread (the previous counts restored after it)."""
    with _Count.lock:
        if _Count.depth == 0:
            _Count.limiter = _controller().limit(limits=1, user_api='blas')
        _Count.depth += 1
    try:
        yield
    finally:
        with _Count.lock:
            _Count.depth -= 1
            if _Count.depth == 0:
                _Count.limiter.restore_original_limits()
                _Count.limiter = None


def thread_counts() -> list[int]:
    """Return the thread count of every BLAS library loaded (for tests and tools)."""
    with _Count.lock:
        return [int(info['num_threads'])
                for info in _controller().select(user_api='blas').info()]
