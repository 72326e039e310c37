"""Timing helpers shared by the benchmarks.

The benchmarks that use them run from the root of a checkout as
``python -m benchmarks.<name>``.
"""

from __future__ import annotations

import time
from collections.abc import Callable


def per_call(fn: Callable[[], object], min_time: float,
             clock: Callable[[], float] = time.process_time) -> float:
    """Seconds per call of ``fn`` on ``clock``, after one warm-up (compiling) call.

    ``fn`` runs until at least ``min_time`` has passed. The default clock is the
    process's CPU time, which other work on the machine inflates least.
    """
    fn()
    n, t0 = 0, clock()
    while True:
        fn()
        n += 1
        elapsed = clock() - t0
        if elapsed >= min_time:
            return elapsed / n


def best_of(fn: Callable[[], object], repeats: int = 3) -> float:
    """The shortest wall time of ``repeats`` calls of ``fn``."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)
