"""The typed reader of a large plain CSV table of steps: pandas' C parser, typed columns.

The checked parser (:mod:`modfit.formats.csv_table`) reads every row in
Python, and a plain table's cells (:mod:`modfit.formats.csv_bulk`) are still
numbers as text that the checks parse one Python ``float`` at a time. For a
large log (``read_csv_log`` uses this past ``TYPED_MIN_CHARS`` characters,
where pandas' import, about 0.3 s, is a small part of the read) pandas' C
parser reads a table with no quoted cells, no blank lines, no spaces or tabs
and one cell per column on every line at columnar speed.
:func:`typed_columns` returns the columns of such a table typed as the
checked path would type them, or None when the table is not plain (the
caller then reads it the other ways, which name the line of any problem).

What the checks downstream receive is what the checked path would give them:

- canonical number columns: int64 or float64 where pandas read every cell as a
  number (its float parse is correctly rounded, as Python's ``float``); else the
  cells as text;
- ``subject``, ``active``, ``condition``: the cells as text (None where empty);
- ``info_`` columns: :func:`modfit.formats.info_columns.infer_text` of the cells,
  read as numbers by pandas where the reading cannot differ (a float column
  whose values are all whole could have been written ``1`` or ``1.0``, which
  :func:`infer_text` tells apart: such a column is read again as text).

A column pandas could not read as numbers is read again as text (its
inferred cells may mix numbers and text).

A table with a column pandas reads as booleans (``True``/``False`` cells) is
not bulk-read.
"""

from __future__ import annotations

import io

import numpy as np

from modfit.formats.csv_bulk import _lines_of_equal_width
from modfit.formats.info_columns import infer_text
from modfit.formats.validate import Column, is_info

_NOT_PLAIN = (b'"', b" ", b"\t")  # a blank line has no commas: _lines_of_equal_width refuses it
_EXACT = 2.0**53


def _text(series) -> np.ndarray:
    return series.to_numpy(dtype=object, na_value=None)


def typed_columns(text: str, kinds: dict[str, Column]) -> tuple[list[str], dict] | None:
    """The header and the typed columns of a plain table, or None (see the module's text).

    Parameters
    ----------
    text : str
        The table: a header line, then one line per row (``\\n`` or ``\\r\\n`` ends).
    kinds : dict
        The log's canonical columns by name (:func:`modfit.formats.validate.canonical_columns`);
        a header with another name that is not an ``info_`` column is not bulk-read
        (the checked path refuses it with its message).
    """
    import pandas as pd

    raw = text.encode("utf-8")
    if b"\r" in raw:
        if raw.count(b"\r") != raw.count(b"\r\n"):
            return None
        raw = raw.replace(b"\r\n", b"\n")
    if any(s in raw for s in _NOT_PLAIN):
        return None
    header = raw.split(b"\n", 1)[0].decode("utf-8").split(",")
    if len(set(header)) != len(header) or not all(h in kinds or is_info(h) for h in header):
        return None
    n_lines = _lines_of_equal_width(raw, len(header))
    if n_lines is None or n_lines < 2 or len(header) < 2:
        return None
    as_text = {h: object for h in header if h in kinds and kinds[h].kind == "str"}
    frame = pd.read_csv(io.BytesIO(raw), dtype=as_text, keep_default_na=False,
                        na_values=[""], low_memory=False, engine="c")
    if len(frame) != n_lines - 1:
        return None
    columns: dict = {}
    again = []
    for name in header:
        col = frame[name]
        kind = col.dtype.kind if isinstance(col.dtype, np.dtype) else "O"
        if kind not in "ifO":  # booleans, unsigned past int64, dates: the checked path
            return None
        if name in as_text:
            columns[name] = _text(col)
            continue
        if kind == "O":  # inferred, not asked for: it may hold numbers as well as text
            again.append(name)
            continue
        values = col.to_numpy()
        if kind == "f" and (np.abs(values[np.isfinite(values)]) >= _EXACT).any():
            return None  # past 2**53 the checked path parses integers exactly
        if is_info(name):
            whole = kind == "f" and bool(np.all(np.isnan(values) | (values == np.floor(values))))
            if whole:
                again.append(name)
                continue
            columns[name] = values
            continue
        columns[name] = values
    if again:
        texts = pd.read_csv(io.BytesIO(raw), usecols=again, dtype=object, keep_default_na=False,
                            na_values=[""], low_memory=False, engine="c")
        for name in again:
            cells = _text(texts[name])
            columns[name] = infer_text(cells) if is_info(name) else cells
    return header, {name: columns[name] for name in header}
