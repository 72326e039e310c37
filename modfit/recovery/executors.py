"""Executors: run independent work items serially, on local processes or on Dask.

Every executor has one method that matters, :meth:`Executor.map`, which calls
``fn(item)`` for each item and yields ``(index, result)`` pairs **as the items
finish** (not in order), so a study can save each result the moment it exists.
:meth:`Executor.map_ordered` gives results in input order, the shape that
``modfit.fit(..., map_fn=...)`` expects.

Work items and ``fn`` must pickle for :class:`ProcessExecutor` and
:class:`DaskExecutor`: send names and numbers (task, model name, parameters,
seed entropy) and build models inside the worker; model declarations hold
closures that do not pickle.

Examples
--------
>>> with make_executor("serial") as ex:
...     sorted(ex.map(abs, [-1, -2]))
[(0, 1), (1, 2)]
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Iterator, Sequence
from typing import Any

from modfit.errors import UserError

__all__ = [
    "Executor",
    "SerialExecutor",
    "ProcessExecutor",
    "DaskExecutor",
    "make_executor",
    "EXECUTORS",
]

#: Names :func:`make_executor` knows.
EXECUTORS = ("serial", "local", "dask")


class Executor:
    """Run ``fn`` over items; yield ``(index, result)`` as each one finishes.

    Subclasses implement :meth:`map`. Executors are context managers; leaving
    the ``with`` block (or :meth:`close`) releases workers.

    Attributes
    ----------
    name : str
        ``"serial"``, ``"local"`` or ``"dask"``.
    n_workers : int
        Workers that run items at the same time.
    """

    name = "executor"
    n_workers = 1

    def map(self, fn: Callable[[Any], Any], items: Iterable[Any]) -> Iterator[tuple[int, Any]]:
        """Yield ``(index, fn(item))`` for every item, in order of completion.

        Parameters
        ----------
        fn : callable
            A picklable function of one item (module-level, or a
            ``functools.partial`` of one).
        items : iterable
            The work items (picklable).

        Yields
        ------
        (int, object)
            The item's position in ``items`` and ``fn``'s result. An exception
            raised by ``fn`` is raised here.
        """
        raise NotImplementedError

    def map_ordered(self, fn: Callable[[Any], Any], items: Iterable[Any]) -> Iterator[Any]:
        """``fn(item)`` for every item, in input order (a drop-in for ``map``).

        Results that finish early are held until their turn.
        """
        pending: dict[int, Any] = {}
        nxt = 0
        for i, result in self.map(fn, items):
            pending[i] = result
            while nxt in pending:
                yield pending.pop(nxt)
                nxt += 1

    def describe(self) -> dict:
        """The executor's settings, for a study's record."""
        return {"executor": self.name, "workers": self.n_workers}

    def close(self) -> None:
        """Release the workers (nothing for the serial executor)."""

    def __enter__(self) -> Executor:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"{type(self).__name__}(n_workers={self.n_workers})"


class SerialExecutor(Executor):
    """Run items one after another in this process (the reference executor)."""

    name = "serial"

    def map(self, fn: Callable[[Any], Any], items: Iterable[Any]) -> Iterator[tuple[int, Any]]:
        for i, item in enumerate(items):
            yield i, fn(item)


class ProcessExecutor(Executor):
    """Run items on local worker processes (:class:`concurrent.futures.ProcessPoolExecutor`).

    Parameters
    ----------
    n_workers : int, optional
        Worker processes (default ``os.cpu_count()``).
    mp_context : str, optional
        Multiprocessing start method (``"fork"``, ``"spawn"``,
        ``"forkserver"``); default: the platform's.

    Notes
    -----
    The pool starts on the first :meth:`map` and is reused until
    :meth:`close`. If the caller stops iterating (an interrupt), queued items
    are cancelled.
    """

    name = "local"

    def __init__(self, n_workers: int | None = None, mp_context: str | None = None) -> None:
        n = int(n_workers) if n_workers is not None else (os.cpu_count() or 1)
        if n < 1:
            raise UserError(f"--workers {n_workers}: expected at least 1")
        self.n_workers = n
        self.mp_context = mp_context
        self._pool = None

    def _get_pool(self):
        if self._pool is None:
            import multiprocessing

            from modfit.parallel import process_pool

            ctx = multiprocessing.get_context(self.mp_context) if self.mp_context else None
            self._pool = process_pool(self.n_workers, ctx)
        return self._pool

    def map(self, fn: Callable[[Any], Any], items: Iterable[Any]) -> Iterator[tuple[int, Any]]:
        from concurrent.futures import as_completed

        pool = self._get_pool()
        futures = {pool.submit(fn, item): i for i, item in enumerate(items)}
        try:
            for fut in as_completed(futures):
                yield futures[fut], fut.result()
        finally:
            for fut in futures:
                fut.cancel()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


class DaskExecutor(Executor):
    """Run items on a Dask cluster: a new local one, or an existing scheduler.

    Parameters
    ----------
    address : str, optional
        A running scheduler (``"tcp://host:8786"``). ``None`` starts a
        :class:`distributed.LocalCluster` with ``n_workers`` single-threaded
        worker processes.
    n_workers : int, optional
        Workers of the local cluster (default ``os.cpu_count()``); with an
        ``address`` it is read from the scheduler.
    timeout : float
        Seconds to wait for the scheduler at ``address`` before giving up.

    Raises
    ------
    modfit.errors.UserError
        When ``distributed`` is not installed, or the scheduler does not
        answer within ``timeout`` seconds.

    Notes
    -----
    Items are submitted with ``pure=False``: Dask's default ``pure=True``
    would hash equal arguments to one key and reuse one result.
    """

    name = "dask"

    def __init__(
        self, address: str | None = None, n_workers: int | None = None, timeout: float = 5.0
    ) -> None:
        try:
            from distributed import Client, LocalCluster
        except ImportError as exc:  # pragma: no cover - installed in the venv
            raise UserError(
                "--executor dask needs the 'distributed' package: pip install 'dask[distributed]'"
            ) from exc
        self.address = address
        self._cluster: Any = None
        self._client: Any = None
        if address is None:
            n = int(n_workers) if n_workers is not None else (os.cpu_count() or 1)
            if n < 1:
                raise UserError(f"--workers {n_workers}: expected at least 1")
            import gc

            import dask

            # a Client that failed to connect earlier is finalised by the garbage
            # collector; if that happens while the new cluster's loop runner
            # starts, its close() waits on the runner's lock forever (seen in
            # the tests): finalise such Clients now
            gc.collect()
            # a cold start (fresh venv, loaded machine) can take longer than the
            # default connect timeout; try once more before giving up
            with dask.config.set({"distributed.comm.timeouts.connect": "60s"}):
                for attempt in (1, 2):
                    try:
                        self._cluster = LocalCluster(
                            n_workers=n, threads_per_worker=1, processes=True,
                            dashboard_address=None,
                        )
                        break
                    except Exception:  # startup races surface as several error types
                        if attempt == 2:
                            raise
            self._client = Client(self._cluster)
            self.n_workers = n
        else:
            try:
                self._client = Client(address, timeout=timeout)
            except (OSError, TimeoutError) as exc:
                raise UserError(
                    f"--scheduler {address}: no Dask scheduler answered within {timeout:g} s "
                    f"({type(exc).__name__}: {exc}); start one with 'dask scheduler' or "
                    "leave --scheduler out for a local cluster"
                ) from exc
            except Exception as exc:  # a bad address, or something else answering there
                raise UserError(
                    f"--scheduler {address}: could not connect to a Dask scheduler "
                    f"({type(exc).__name__}: {str(exc)[:200]}); expected an address such as "
                    "tcp://host:8786 of a running 'dask scheduler'"
                ) from exc
            info = self._client.scheduler_info()
            self.n_workers = max(1, len(info.get("workers", {})))

    def map(self, fn: Callable[[Any], Any], items: Iterable[Any]) -> Iterator[tuple[int, Any]]:
        from distributed import as_completed

        items = list(items)
        futures = self._client.map(fn, items, pure=False)
        index = {f.key: i for i, f in enumerate(futures)}
        try:
            for fut in as_completed(futures):
                yield index[fut.key], fut.result()
        finally:
            self._client.cancel(futures)

    def describe(self) -> dict:
        return {"executor": self.name, "workers": self.n_workers, "scheduler": self.address}

    def close(self) -> None:
        client, cluster = getattr(self, "_client", None), self._cluster
        if client is not None:
            client.close()
            self._client = None
        if cluster is not None:
            cluster.close()
            self._cluster = None


def make_executor(
    kind: str = "local",
    workers: int | None = None,
    scheduler: str | None = None,
    *,
    timeout: float = 5.0,
) -> Executor:
    """An executor by name.

    Parameters
    ----------
    kind : {"local", "serial", "dask"}
        ``"local"``: worker processes on this machine (``workers`` of them,
        default ``os.cpu_count()``; ``workers=1`` gives the serial executor);
        ``"serial"``: this process; ``"dask"``: a Dask cluster (``scheduler``
        address, or a new local cluster of ``workers`` workers).
    workers : int, optional
        Worker count.
    scheduler : str, optional
        Dask scheduler address (``--executor dask`` only).
    timeout : float
        Seconds to wait for the Dask scheduler.

    Returns
    -------
    Executor
    """
    if kind not in EXECUTORS:
        raise UserError(f"--executor {kind!r}: expected one of {', '.join(EXECUTORS)}")
    if scheduler is not None and kind != "dask":
        raise UserError("--scheduler is an address of a Dask scheduler: add --executor dask")
    if workers is not None and int(workers) < 1:
        raise UserError(f"--workers {workers}: expected at least 1")
    if kind == "serial" or (kind == "local" and workers is not None and int(workers) == 1):
        return SerialExecutor()
    if kind == "local":
        return ProcessExecutor(workers)
    return DaskExecutor(scheduler, workers, timeout=timeout)


def run_all(executor: Executor, fn: Callable, items: Sequence) -> list:
    """Every result of ``executor.map(fn, items)``, in input order."""
    return list(executor.map_ordered(fn, items))
