"""The bulk reader of a plain CSV table: its cells split at once, no pandas.

The checked parser (:func:`modfit.formats.csv_table.parse_table`) reads a
table row by row with the standard ``csv`` module, so that each refusal names
the file's own line. Most tables are plain: no quote character, no blank line,
the same number of cells on every line, ``\\n`` (or ``\\r\\n``) line ends. On
such a table ``csv`` splits each line at its commas and nothing else, so
:func:`plain_table` splits the whole text at once (``str.split``, in C) and
returns the :class:`~modfit.formats.csv_table.CsvTable` the checked parser
would give, cell for cell, with each row on the line after the one before.
Any other table gets None, and the caller reads it with the checked parser,
which names the line of any problem. Reading a log needs no pandas
(``docs/speed.md``); this module imports none.
"""

from __future__ import annotations

import numpy as np

from modfit.formats.csv_table import BOM, CsvTable, _check_header, _text_column


def _lines_of_equal_width(raw: bytes, n_cells: int) -> int | None:
    """The number of lines of ``raw`` if every one holds ``n_cells - 1`` commas (so none is
    blank), else None."""
    data = np.frombuffer(raw, dtype=np.uint8)
    ends = np.flatnonzero(data == 10)
    if data.size and data[-1] != 10:
        ends = np.r_[ends, data.size]
    commas = np.flatnonzero(data == 44)
    per_line = np.diff(np.r_[0, np.searchsorted(commas, ends)])
    if per_line.size == 0 or (per_line != n_cells - 1).any():
        return None
    return int(per_line.size)


def plain_table(text: str, path: str, *, first_line: int = 1) -> CsvTable | None:
    """The table of ``text`` (a header line, then one row per line) if it is plain, else None.

    Parameters
    ----------
    text : str
        The table as read from the file (a leading byte-order mark already dropped).
    path : str
        File named in errors (a header with an empty or repeated name is refused as the
        checked parser refuses it).
    first_line : int
        File line of the first line of ``text``.
    """
    if text.startswith(BOM):
        text = text[1:]
    if '"' in text:
        return None
    if "\r" in text:
        if text.count("\r") != text.count("\r\n"):
            return None
        text = text.replace("\r\n", "\n")
    header_text, sep, body = text.partition("\n")
    header = header_text.split(",")
    if not sep or len(header) < 2:
        return None
    n_lines = _lines_of_equal_width(text.encode("utf-8"), len(header))
    if n_lines is None or n_lines < 2:
        return None
    _check_header(header, path, first_line)
    n = len(header)
    cells = (body[:-1] if body.endswith("\n") else body).replace("\n", ",").split(",")
    if len(cells) != n * (n_lines - 1):  # cannot be, after the count of commas: refuse safely
        return None
    columns = {name: _text_column(cells[j::n]) for j, name in enumerate(header)}
    lines = np.arange(first_line + 1, first_line + n_lines, dtype=np.int64)
    return CsvTable(columns, lines, first_line)
