"""The type of an ``info_`` column read from a file: integers, else numbers, else text.

A file's ``info_`` cells arrive as text (CSV) or as JSON values (MCAP). The
column they make is int64 when every value is an integer (a masked int64
array when some cells are empty, which ``log.steps`` shows as pandas'
nullable Int64), float64 when every value is a number, and text otherwise.
Numpy only: reading a log needs no pandas.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from typing import Any

import numpy as np

from modfit.formats.validate import text_number

_INT_RE = re.compile(r"^[+-]?[0-9]+$")
_INT64_MAX = 2**63 - 1


def _ints(values: Sequence[int | None]) -> np.ndarray | None:
    """int64 (masked where None), or None if a value does not fit in int64."""
    if any(v is not None and abs(v) > _INT64_MAX for v in values):
        return None
    missing = np.array([v is None for v in values], dtype=bool)
    data = np.array([0 if v is None else v for v in values], dtype=np.int64)
    return np.ma.MaskedArray(data, mask=missing) if missing.any() else data


def _floats(values: Sequence[float | int | None]) -> np.ndarray:
    return np.array([np.nan if v is None else float(v) for v in values], dtype=np.float64)


def infer_text(cells: Sequence[str | None] | np.ndarray) -> np.ndarray:
    """Type a column of text cells (None where a cell is empty).

    Returns
    -------
    numpy.ndarray
        int64 when every present cell is an integer literal (a
        ``numpy.ma.MaskedArray`` if some are empty), float64 when every one
        is a number (NaN where empty), else an object array of the cells.
        All cells empty: float64 NaN.
    """
    present = [c for c in cells if c is not None]
    if not present:
        return np.full(len(cells), np.nan)
    fast = _infer_at_once(cells, present)
    if fast is not None:
        return fast
    if all(_INT_RE.match(c) for c in present):
        ints = _ints([None if c is None else int(c) for c in cells])
        if ints is not None:
            return ints
    numbers = [None if c is None else text_number(c) for c in cells]
    if any(v is None for v, c in zip(numbers, cells, strict=True) if c is not None):
        return np.array(cells, dtype=object)
    return _floats(numbers)


_INTS_RE = re.compile(r"(?:[+-]?[0-9]+\n)*[+-]?[0-9]+")


def _infer_at_once(cells, present: list[str]) -> np.ndarray | None:
    """:func:`infer_text`'s answer from whole-column operations, or None where they cannot
    tell (a cell holding a line break, an integer past int64, a text ``nan``): the cell by
    cell reading then decides."""
    joined = "\n".join(present)
    if joined.count("\n") != len(present) - 1:
        return None
    miss = np.fromiter((c is None for c in cells), bool, len(cells))
    if _INTS_RE.fullmatch(joined):
        try:
            ints = np.array(present, dtype=object).astype(np.int64)
        except OverflowError:
            return None
        if not miss.any():
            return ints
        data = np.zeros(len(cells), dtype=np.int64)
        data[~miss] = ints
        return np.ma.MaskedArray(data, mask=miss)
    if "_" in joined or not joined.isascii():
        return None
    try:
        nums = np.array(present, dtype=object).astype(np.float64)
    except ValueError:
        return np.array(cells, dtype=object)  # a cell that is no number: the column is text
    if np.isnan(nums).any():
        return None
    out = np.full(len(cells), np.nan)
    out[~miss] = nums
    return out


def infer_json(values: Sequence[Any]) -> np.ndarray:
    """Type a column of JSON values (None = missing), as :func:`infer_text` does text."""
    present = [v for v in values if v is not None]
    if not present:
        return np.full(len(values), np.nan)
    if all(isinstance(v, str) for v in present):
        return np.array(values, dtype=object)
    if all(isinstance(v, int) and not isinstance(v, bool) for v in present):
        ints = _ints(values)
        if ints is not None:
            return ints
    if all(isinstance(v, int | float) and not isinstance(v, bool) for v in present):
        return _floats(values)
    return np.fromiter(values, object, len(values))
