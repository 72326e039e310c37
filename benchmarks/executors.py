"""How fast a bad Dask scheduler address is refused, against the timeout asked for.

Run: ``python benchmarks/executors.py``. Prints the seconds ``make_executor("dask",
scheduler=...)`` takes to refuse an address nobody listens on, for timeouts of
1 and 2 s, and the ratio of each to its timeout (near 1: it waits for the
timeout and no longer; measured in this one run, on a possibly busy machine).

(Was a wall-clock assertion in ``tests/test_recovery_executors.py``: under 8 s.)
"""

from __future__ import annotations

import time

from modfit.errors import UserError
from modfit.recovery.executors import make_executor


def refuse_seconds(timeout: float) -> float:
    t0 = time.perf_counter()
    try:
        make_executor("dask", scheduler="tcp://127.0.0.1:1", timeout=timeout)
    except UserError:
        return time.perf_counter() - t0
    raise SystemExit("a scheduler answered on tcp://127.0.0.1:1; nothing to measure")


def main() -> None:
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise SystemExit("dask.distributed is not installed (pip install modfit[dask])") from None
    print("refusing tcp://127.0.0.1:1 (measured in this run)")
    for timeout in (1.0, 2.0):
        s = refuse_seconds(timeout)
        print(f"  timeout {timeout:.0f} s: refused after {s:.2f} s "
              f"({s / timeout:.2f}x the timeout)")


if __name__ == "__main__":
    main()
