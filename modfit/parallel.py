"""Worker processes that do not fight over the cores.

Each worker of a process pool runs one fit at a time; BLAS libraries would
otherwise start a thread per core in every worker, and their busy-waiting
threads slow a 2-worker fit below a 1-worker one. ``worker_init`` limits them
to one thread in each worker (threadpoolctl works after numpy is loaded, as
in a forked worker).
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
from multiprocessing.context import BaseContext


def worker_init() -> None:
    """Initializer of modfit's worker processes: one BLAS/OpenMP thread each."""
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=1)


def process_pool(n_workers: int, mp_context: BaseContext | None = None) -> ProcessPoolExecutor:
    """A :class:`concurrent.futures.ProcessPoolExecutor` whose workers run :func:`worker_init`."""
    return ProcessPoolExecutor(
        max_workers=n_workers, mp_context=mp_context, initializer=worker_init
    )
