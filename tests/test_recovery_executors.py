"""Executors: results as they finish with their index, in-order mapping, Dask, bad schedulers."""

import time

import pytest

from modfit.errors import UserError
from modfit.recovery.executors import (
    ProcessExecutor,
    SerialExecutor,
    make_executor,
)


def slow_square(x):
    time.sleep(0.05 * (3 - x % 3))
    return x * x


def test_serial_yields_index_and_result():
    with SerialExecutor() as ex:
        assert list(ex.map(slow_square, [0, 1, 2])) == [(0, 0), (1, 1), (2, 4)]


def test_process_executor_yields_every_item_once_and_map_ordered_keeps_order():
    items = list(range(7))
    with ProcessExecutor(2) as ex:
        got = list(ex.map(slow_square, items))
        assert sorted(got) == [(i, i * i) for i in items]
        assert list(ex.map_ordered(slow_square, items)) == [i * i for i in items]


def test_process_executor_raises_the_workers_exception():
    with ProcessExecutor(2) as ex, pytest.raises(ZeroDivisionError):
        list(ex.map(divmod_zero, [1, 2]))


def divmod_zero(x):
    return x / 0


def test_make_executor_names_and_errors():
    assert isinstance(make_executor("serial"), SerialExecutor)
    assert isinstance(make_executor("local", workers=1), SerialExecutor)
    ex = make_executor("local", workers=2)
    assert isinstance(ex, ProcessExecutor) and ex.n_workers == 2
    ex.close()
    with pytest.raises(UserError, match="expected one of"):
        make_executor("cluster")
    with pytest.raises(UserError, match="--executor dask"):
        make_executor("local", scheduler="tcp://127.0.0.1:8786")
    with pytest.raises(UserError, match="at least 1"):
        make_executor("local", workers=0)


def test_bad_scheduler_address_is_refused():
    # how fast: benchmarks/executors.py (a timed assertion here fails on a busy machine)
    with pytest.raises(UserError, match="--scheduler"):
        make_executor("dask", scheduler="tcp://127.0.0.1:1", timeout=2)
    with pytest.raises(UserError, match="--scheduler"):
        make_executor("dask", scheduler="not-an-address", timeout=2)


def test_dask_local_cluster_runs_items_with_unique_keys():
    pytest.importorskip("distributed")
    ex = make_executor("dask", workers=1)  # a failure to start is a failure, not a skip
    with ex:
        # equal items must still run (and be reported) separately: pure=False
        got = sorted(ex.map(slow_square, [2, 2, 3]))
    assert got == [(0, 4), (1, 4), (2, 9)]
