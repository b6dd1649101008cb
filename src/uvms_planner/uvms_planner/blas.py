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

The count is process-wide (OpenBLAS's pthreads build has no per-thread count): nested
or concurrent blocks share one setting, taken at the first entry and restored at the
last exit.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
import contextlib
import ctypes
import threading

# entries of numpy's bundled OpenBLAS (scipy_openblas64_) and of a plain one: (get, set)
_ENTRIES = (("scipy_openblas_get_num_threads64_", "scipy_openblas_set_num_threads64_"),
            ("openblas_get_num_threads64_", "openblas_set_num_threads64_"),
            ("openblas_get_num_threads", "openblas_set_num_threads"))
_Entry = tuple[Callable[[], int], Callable[[int], None]]


def _openblas_libraries() -> list[_Entry]:
    """``(get, set)`` thread-count entries of every OpenBLAS mapped into this process."""
    import numpy  # noqa: F401 - maps numpy's OpenBLAS

    try:
        with open("/proc/self/maps", encoding="ascii", errors="replace") as f:
            paths = sorted({ln.split()[-1] for ln in f if "openblas" in ln.lower()
                            and ln.split()[-1].startswith("/")})
    except OSError:
        return []
    out: list[_Entry] = []
    for path in paths:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for get_name, set_name in _ENTRIES:
            get, put = getattr(lib, get_name, None), getattr(lib, set_name, None)
            if get is not None and put is not None:
                get.restype, get.argtypes = ctypes.c_int, []
                put.restype, put.argtypes = None, [ctypes.c_int]
                out.append((get, put))
                break
    return out


class _Count:
    """The shared setting: libraries found, blocks inside, counts to restore."""

    lock = threading.Lock()
    libs: list[_Entry] | None = None
    depth = 0
    saved: list[int] = []


@contextlib.contextmanager
def single_threaded() -> Iterator[None]:
    """Run the block with one OpenBLAS thread (the previous count restored after it)."""
    with _Count.lock:
        if _Count.libs is None:
            _Count.libs = _openblas_libraries()
        libs = _Count.libs
        if _Count.depth == 0:
            _Count.saved = [get() for get, _ in libs]
            for _, put in libs:
                put(1)
        _Count.depth += 1
    try:
        yield
    finally:
        with _Count.lock:
            _Count.depth -= 1
            if _Count.depth == 0:
                for (_, put), n in zip(libs, _Count.saved, strict=True):
                    put(n)


def thread_counts() -> list[int]:
    """Return the OpenBLAS thread count of every library found (for tests and tools)."""
    with _Count.lock:
        if _Count.libs is None:
            _Count.libs = _openblas_libraries()
        return [get() for get, _ in _Count.libs]
