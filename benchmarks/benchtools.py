"""Shared timing helper of the benchmark modules (``benchmarks/bench_*.py``)."""

from __future__ import annotations

from collections.abc import Callable
import time
from typing import Any


def per_call_us(func: Callable[[], Any], min_time_s: float = 0.25, repeats: int = 9) -> float:
    """Return the minimum over ``repeats`` of the mean time per call (us).

    The loop count is calibrated so that one repeat lasts at least ``min_time_s / 5``.
    The minimum, as ``timeit`` recommends: on these shared 2-core hosts other load only
    ever adds time, and the median of repeats drifts by tens of percent between runs.
    """
    n = 1
    while True:  # calibrate the loop count
        t0 = time.perf_counter()
        for _ in range(n):
            func()
        if time.perf_counter() - t0 > min_time_s / 5:
            break
        n *= 2
    best = float('inf')
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(n):
            func()
        best = min(best, (time.perf_counter() - t0) / n * 1e6)
    return best
