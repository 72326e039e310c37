"""Timing helpers shared by the benchmarks.

The benchmarks that use them run from the root of a checkout as
``python -m benchmarks.<name>``.
"""

from __future__ import annotations

import time
from collections.abc import Callable


def per_call(fn: Callable[[], object], min_time: float,
             clock: Callable[[], float] = time.process_time, repeats: int = 3) -> float:
    """Seconds per call of ``fn`` on ``clock``: the best of ``repeats`` blocks.

    After one warm-up (compiling) call, each block calls ``fn`` until at
    least ``min_time`` has passed. The default clock is the process's CPU
    time, and the best block is reported: other work on the machine inflates
    both least.
    """
    fn()
    best = float("inf")
    for _ in range(repeats):
        n, t0 = 0, clock()
        while True:
            fn()
            n += 1
            elapsed = clock() - t0
            if elapsed >= min_time:
                break
        best = min(best, elapsed / n)
    return best


def best_of(fn: Callable[[], object], repeats: int = 3) -> float:
    """The shortest wall time of ``repeats`` calls of ``fn``."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)
