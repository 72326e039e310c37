"""The pandas side of a behaviour log: its step table as a DataFrame, and back.

A :class:`~modfit.formats.log.BehaviourLog` keeps its checked steps as numpy
columns (``modfit.formats.validate``), so that reading a log and fitting it
never needs pandas. This module converts between those columns and the
DataFrame a user sees as ``log.steps``, with the canonical dtypes of
``docs/log-format.md``. Only code that already holds or wants a DataFrame
imports it.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pandas as pd

from modfit.formats.validate import Column, is_info, missing_cells

try:  # pandas >= 2.3: the string dtype with NaN as its missing value (pandas 3's "str")
    STR_DTYPE = pd.StringDtype(na_value=np.nan)
except TypeError:  # pragma: no cover - older pandas
    STR_DTYPE = pd.StringDtype()

__all__ = ["STR_DTYPE", "columns_from_frame", "frame_from_columns", "normalise_info"]


def _missing(s: pd.Series) -> np.ndarray:
    return missing_cells(s.to_numpy(dtype=object, na_value=None))


def _series_values(s: pd.Series) -> np.ndarray:
    """A column's cells as numpy: numbers and booleans typed, anything else as objects.

    Missing cells become NaN (numbers) or None (objects), which is what
    :func:`modfit.formats.validate.validate_columns` reads as empty.
    """
    if pd.api.types.is_bool_dtype(s.dtype) or pd.api.types.is_integer_dtype(s.dtype):
        if not s.hasnans:
            return s.to_numpy(dtype=bool if pd.api.types.is_bool_dtype(s.dtype) else np.int64)
        if pd.api.types.is_integer_dtype(s.dtype):
            return s.to_numpy(dtype=np.float64, na_value=np.nan)
    elif pd.api.types.is_float_dtype(s.dtype):
        return s.to_numpy(dtype=np.float64, na_value=np.nan)
    return s.to_numpy(dtype=object, na_value=None)


def columns_from_frame(steps: pd.DataFrame) -> dict[str, np.ndarray | pd.Series]:
    """A step table as the columns :func:`~modfit.formats.validate.validate_columns` checks.

    Column names become strings; ``info_`` columns stay pandas Series (they
    are kept as given), every other column becomes a numpy array. A name
    that appears twice keeps its last column: check the names first
    (:func:`modfit.formats.validate.check_names`).
    """
    df = steps.reset_index(drop=True)
    out: dict[str, np.ndarray | pd.Series] = {}
    for k, name in enumerate(str(c) for c in df.columns):
        s = df.iloc[:, k]
        out[name] = s if is_info(name) else _series_values(s)
    return out


def normalise_info(values: np.ndarray | pd.Series) -> pd.Series:
    """An ``info_`` column as kept in the table: text as strings, anything else as given.

    A masked integer array (``modfit.formats.info_columns``) becomes pandas'
    nullable Int64.
    """
    if isinstance(values, np.ma.MaskedArray) and values.dtype.kind in "iu":
        return pd.Series(pd.arrays.IntegerArray(values.data.astype(np.int64),
                                                np.ma.getmaskarray(values).copy()))
    s = values if isinstance(values, pd.Series) else pd.Series(values)
    s = s.reset_index(drop=True)
    if isinstance(s.dtype, pd.StringDtype):
        return s.astype(object).where(~_missing(s), None).astype(STR_DTYPE)
    if s.dtype == object:
        miss = _missing(s)
        present = s[~miss]
        if len(present) and all(isinstance(v, str) for v in present):
            return s.where(~miss, None).astype(STR_DTYPE)
    return s


def _canonical_series(values: np.ndarray, col: Column) -> pd.Series:
    if col.kind == "str":
        return pd.Series(values, dtype=object).astype(STR_DTYPE)
    if col.kind == "float":
        return pd.Series(values, dtype=np.float64)
    if col.nonempty:
        return pd.Series(values, dtype=np.int64)
    return pd.Series(pd.arrays.IntegerArray(values.astype(np.int64), values < 0))


def frame_from_columns(
    columns: Mapping[str, np.ndarray | pd.Series], canonical: Mapping[str, Column]
) -> pd.DataFrame:
    """Checked columns as the step table, with the canonical dtypes.

    Parameters
    ----------
    columns : mapping
        Output of :func:`~modfit.formats.validate.validate_columns`: strings
        as objects (None where empty), ints as int64 (-1 where an optional
        cell is empty), floats as float64 (NaN where empty), ``info_``
        columns as given.
    canonical : mapping
        Name -> :class:`~modfit.formats.validate.Column` of the log's
        canonical columns.

    Returns
    -------
    pandas.DataFrame
        ``subject``, ``active``, ``condition`` as strings; ``episode``,
        ``step``, ``action`` as int64; per-module states and actions as
        nullable Int64; rewards as float64; ``info_`` columns as given
        (text as strings). Index 0..T-1.
    """
    data = {
        name: normalise_info(v) if name not in canonical else _canonical_series(v, canonical[name])
        for name, v in columns.items()
    }
    n = len(next(iter(columns.values()))) if columns else 0
    return pd.DataFrame(data, index=pd.RangeIndex(n))


def columns_from_canonical_frame(
    steps: pd.DataFrame, canonical: Mapping[str, Column]
) -> dict[str, np.ndarray | pd.Series]:
    """The inverse of :func:`frame_from_columns`, for a table already in canonical dtypes."""
    out: dict[str, np.ndarray | pd.Series] = {}
    for name in steps.columns:
        s = steps[name]
        col = canonical.get(name)
        if col is None:
            out[name] = s.reset_index(drop=True)
        elif col.kind == "str":
            out[name] = s.astype(object).where(s.notna(), None).to_numpy(dtype=object)
        elif col.kind == "float":
            out[name] = s.to_numpy(dtype=np.float64, na_value=np.nan)
        else:
            out[name] = s.to_numpy(dtype=np.int64, na_value=-1)
    return out
