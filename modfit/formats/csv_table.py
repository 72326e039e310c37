"""A CSV table read as text, every row checked, with the file's own line numbers.

pandas reports a ragged row by its line within the table (not the file),
fills short rows with empty cells without a word, and renames duplicated
column names (``a``, ``a.1``). The readers here use the standard ``csv``
module instead, so that every refusal names the line of the file as an
editor shows it: blank lines, header lines above the table and quoted cells
spanning several lines are all counted.

Accepted: UTF-8 with or without a byte-order mark (Excel, Windows tools),
``\\n`` or ``\\r\\n`` line endings, blank lines (skipped).
"""

from __future__ import annotations

import csv
import io
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from modfit.errors import LogFormatError

if TYPE_CHECKING:
    import pandas as pd

BOM = "\ufeff"


@dataclass(frozen=True)
class CsvTable:
    """The cells of a CSV table as text.

    Attributes
    ----------
    cells : dict of numpy.ndarray
        Header name -> object array of the column's cells as str, None where
        a cell is empty.
    lines : numpy.ndarray
        int64 ``[n_rows]``: the file line on which each row starts (1-based).
    header_line : int
        The file line of the header.
    """

    cells: dict[str, np.ndarray]
    lines: np.ndarray
    header_line: int

    @property
    def frame(self) -> pd.DataFrame:
        """The cells as a DataFrame of string columns, NaN where a cell is empty."""
        import pandas as pd

        from modfit.formats.frames import STR_DTYPE

        return pd.DataFrame(
            {name: pd.Series(v, dtype=object).astype(STR_DTYPE) for name, v in self.cells.items()},
            index=pd.RangeIndex(len(self.lines)),
        )


def read_text(path: str) -> str:
    """A whole text file as UTF-8 (a leading byte-order mark dropped), line ends kept.

    Raises
    ------
    modfit.errors.LogFormatError
        For a missing or unreadable file, or bytes that are not UTF-8 (naming the line
        and byte offset).
    """
    try:
        with open(path, "rb") as f:
            data = f.read()
    except FileNotFoundError:
        raise LogFormatError(path, "no such file or folder") from None
    except IsADirectoryError:
        raise LogFormatError(path, "a folder; expected a CSV file") from None
    except PermissionError:
        raise LogFormatError(path, "not readable (permission denied)") from None
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise LogFormatError(
            path,
            f"not UTF-8 text: byte {data[exc.start]:#04x} at offset {exc.start} ({exc.reason}); "
            "save the file as UTF-8",
            row=line,
        ) from None


def parse_table(text: str, path: str, *, first_line: int = 1, what: str = "CSV table") -> CsvTable:
    """Parse CSV text whose first non-blank line is the header.

    Parameters
    ----------
    text : str
        The table (header and rows), as read from the file.
    path : str
        File named in errors.
    first_line : int
        File line of the first line of ``text``.
    what : str
        What the table is, for errors (``"bandit CSV"``).

    Raises
    ------
    modfit.errors.LogFormatError
        For a table without a header or without rows, a duplicated or empty
        column name, a row with more or fewer cells than the header, or a
        malformed quoted cell (each naming the file line).
    """
    if text.startswith(BOM):
        text = text[1:]
    reader = csv.reader(io.StringIO(text), strict=True)
    offset = first_line - 1
    header: list[str] | None = None
    header_line = first_line
    rows: list[list[str]] = []
    starts: list[int] = []
    start = offset + 1
    try:
        for row in reader:
            line = start
            start = offset + reader.line_num + 1
            if not row:
                continue
            if header is None:
                header, header_line = row, line
                _check_header(header, path, line)
                continue
            if len(row) != len(header):
                more = "more" if len(row) > len(header) else "fewer"
                raise LogFormatError(
                    path,
                    f"{len(row)} cells, {more} than the {len(header)} columns of the header "
                    f"(line {header_line}); expected one cell per column "
                    "(quote cells that hold commas)",
                    row=line,
                )
            rows.append(row)
            starts.append(line)
    except csv.Error as exc:
        raise LogFormatError(path, f"malformed CSV ({exc})", row=offset + reader.line_num) from None
    if header is None:
        raise LogFormatError(
            path,
            f"expected a {what}: a header line and one row per line, found no lines",
            row=first_line,
        )
    if not rows:
        raise LogFormatError(
            path,
            f"the header ({', '.join(header)}) is followed by no data rows; "
            "expected at least one row",
            row=header_line,
        )
    columns = list(zip(*rows, strict=True))
    cells = {name: _text_column(col) for name, col in zip(header, columns, strict=True)}
    return CsvTable(cells, np.asarray(starts, dtype=np.int64), header_line)


def read_table(path: str, *, what: str = "CSV table") -> CsvTable:
    """Read a whole CSV file (header on its first non-blank line), see :func:`parse_table`."""
    text = read_text(path)
    if not text.strip():
        raise LogFormatError(
            path,
            f"an empty file; expected a {what}: a header line and one row per line",
        )
    return parse_table(text, path, what=what)


def _check_header(header: list[str], path: str, line: int) -> None:
    names = [h.strip() for h in header]
    for k, name in enumerate(names):
        if not name:
            raise LogFormatError(
                path, f"column {k + 1} of the header has no name; expected a name", row=line
            )
        if name in names[:k]:
            raise LogFormatError(
                path,
                f"column {name!r} appears more than once in the header",
                row=line,
                field=name,
            )


def _text_column(cells: Sequence[str]) -> np.ndarray:
    out = np.array(cells, dtype=object)
    out[out == ""] = None
    return out
