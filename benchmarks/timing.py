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
    least ``min_time`` has passed. The clock is read once per batch of calls
    (a batch lasts about a millisecond), since reading the process's CPU time
    itself takes about a microsecond. The default clock is the process's CPU
    time, and the best block is reported: other work on the machine inflates
    both least.
    """
    fn()
    batch = _batch_size(fn, clock)
    best = float("inf")
    for _ in range(repeats):
        n, t0 = 0, clock()
        while True:
            for _ in range(batch):
                fn()
            n += batch
            elapsed = clock() - t0
            if elapsed >= min_time:
                break
        best = min(best, elapsed / n)
    return best


def _batch_size(fn: Callable[[], object], clock: Callable[[], float],
                target: float = 1e-3) -> int:
    """Calls of ``fn`` that take about ``target`` seconds (at least one)."""
    batch = 1
    while True:
        t0 = clock()
        for _ in range(batch):
            fn()
        if clock() - t0 >= target or batch >= 1 << 20:
            return batch
        batch *= 2


def best_of(fn: Callable[[], object], repeats: int = 3) -> float:
    """The shortest wall time of ``repeats`` calls of ``fn``."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)
