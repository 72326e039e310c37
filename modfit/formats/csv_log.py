"""The canonical CSV file: two ``#`` header lines, then one row per step.

::

    # modfit-log 1
    # {"task": "bandit", "modules": [{"name": "arm", ...}], ...}
    subject,episode,step,active,action,state_arm,reward
    s01,0,0,arm,1,0,1.0
"""

from __future__ import annotations

import io
import json
import os
from typing import TYPE_CHECKING

import numpy as np

from modfit.errors import LogFormatError
from modfit.formats.atomic import atomic_write
from modfit.formats.csv_bulk import plain_table
from modfit.formats.csv_table import parse_table, read_text
from modfit.formats.csv_typed import typed_columns
from modfit.formats.info_columns import infer_text
from modfit.formats.log import BehaviourLog, LogMeta
from modfit.formats.validate import canonical_columns, is_info

if TYPE_CHECKING:
    import pandas as pd

MAGIC = "# modfit-log"
TYPED_MIN_CHARS = 2_000_000
"""A table at least this long (about 13,000 steps of a 17-column log) is read by pandas' C
parser where it can be (:mod:`modfit.formats.csv_typed`); a shorter one needs no pandas."""
VERSION = 1


def infer_text_column(s: pd.Series) -> pd.Series:
    """Type a column of text cells: integers, else numbers, else text.

    Parameters
    ----------
    s : pandas.Series
        Strings, NaN where the cell was empty.

    Returns
    -------
    pandas.Series
        int64 (Int64 if some cells are empty) when every value is an integer
        literal, float64 when every value is a number, strings otherwise
        (:func:`modfit.formats.info_columns.infer_text`).
    """
    from modfit.formats.frames import normalise_info

    typed = normalise_info(infer_text(s.to_numpy(dtype=object, na_value=None)))
    return typed.set_axis(s.index)


def _read_header(f, path: str) -> LogMeta:
    first = f.readline()
    if not first.strip():
        raise LogFormatError(path, "an empty file; expected a modfit log", row=1)
    if not first.startswith(MAGIC):
        raise LogFormatError(
            path,
            f"not a modfit log: expected the first line {MAGIC} {VERSION!s}, "
            f"found {first.rstrip()[:60]!r}",
            row=1,
        )
    version = first[len(MAGIC) :].strip()
    if version != str(VERSION):
        raise LogFormatError(
            path,
            f"modfit-log version {version!r}: this modfit reads version {VERSION}",
            row=1,
        )
    second = f.readline()
    if not second.startswith("# "):
        raise LogFormatError(path, "expected '# ' and the log metadata as one line of JSON", row=2)
    try:
        data = json.loads(second[2:])
    except json.JSONDecodeError as exc:
        raise LogFormatError(path, f"log metadata is not valid JSON: {exc}", row=2) from None
    return LogMeta.from_json_dict(data, path=path, row=2)


def read_csv_log(path: str | os.PathLike) -> BehaviourLog:
    """Read a canonical CSV behaviour log.

    Parameters
    ----------
    path : str or os.PathLike
        The file: UTF-8, with or without a byte-order mark, ``\\n`` or
        ``\\r\\n`` line endings.

    Returns
    -------
    BehaviourLog

    Raises
    ------
    modfit.errors.LogFormatError
        If the file does not follow ``docs/log-format.md`` (the message
        names the file's own line and the column).
    """
    path = os.fspath(path)
    f = io.StringIO(read_text(path), newline="")
    meta = _read_header(f, path)
    rest = f.read()
    if not rest or rest.isspace():
        raise LogFormatError(path, "expected a CSV header line after the metadata", row=3)
    if len(rest) >= TYPED_MIN_CHARS:
        typed = typed_columns(rest, {c.name: c for c in canonical_columns(meta)})
        if typed is not None:
            lines = np.arange(4, 4 + len(next(iter(typed[1].values()))), dtype=np.int64)
            try:
                return BehaviourLog(typed[1], meta, path=path, _row_lines=lines, _unit="line",
                                    _header_row=3)
            except LogFormatError:
                pass  # the readers below name the line and the field, as always
    table = plain_table(rest, path, first_line=3)
    if table is None:  # quotes, blank lines, ragged rows: the checked parser, row by row
        table = parse_table(rest, path, first_line=3, what="table of steps")
    columns = {name: infer_text(cells) if is_info(name) else cells
               for name, cells in table.cells.items()}
    return BehaviourLog(
        columns, meta, path=path, _row_lines=table.lines, _unit="line",
        _header_row=table.header_line,
    )


def _format_column(s: pd.Series) -> pd.Series:
    """Text of a column as it goes into the file (floats in shortest round-trip form)."""
    import pandas as pd

    if pd.api.types.is_float_dtype(s.dtype):
        vals = s.to_numpy(dtype=np.float64, na_value=np.nan)
        text = np.array([repr(v) for v in vals.tolist()], dtype=object)
        text[np.isnan(vals)] = None
        return pd.Series(text, index=s.index, dtype=object)
    return s


def log_to_csv_text(log: BehaviourLog) -> str:
    """The canonical CSV text of a log (what :func:`write_csv_log` writes)."""
    buf = io.StringIO()
    buf.write(f"{MAGIC} {VERSION}\n")
    buf.write("# " + json.dumps(log.meta.to_json_dict(), ensure_ascii=False, allow_nan=True))
    buf.write("\n")
    import pandas as pd

    frame = pd.DataFrame({c: _format_column(log.steps[c]) for c in log.steps.columns})
    frame.to_csv(buf, index=False, na_rep="", lineterminator="\n")
    return buf.getvalue()


def write_csv_log(log: BehaviourLog, path: str | os.PathLike) -> None:
    """Write a log as canonical CSV, atomically.

    Parameters
    ----------
    log : BehaviourLog
        The log.
    path : str or os.PathLike
        Destination; replaced only once the whole file is written.
    """
    text = log_to_csv_text(log)
    with atomic_write(path, "w") as f:
        f.write(text)
