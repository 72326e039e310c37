"""Errors a user can fix: raised at the boundary, printed without a traceback."""

from __future__ import annotations


class UserError(Exception):
    """Something the user gave (a file, an argument, a parameter) is wrong.

    The message says what was wrong, where, and what was expected.
    """


class LogFormatError(UserError, ValueError):
    """A behaviour log that does not follow its format.

    Parameters
    ----------
    path : str
        The file (or folder) read.
    message : str
        What was wrong and what was expected.
    row : int, optional
        Line number in a CSV file (1-based, counting header lines) or message
        index in an MCAP file.
    field : str, optional
        The column or message field.
    """

    def __init__(self, path, message, *, row=None, field=None, unit="line"):
        self.path = str(path)
        self.row = row
        self.field = field
        where = [self.path]
        if row is not None:
            where.append(f"{unit} {row}")
        if field is not None:
            where.append(f"field {field!r}")
        super().__init__(f"{', '.join(where)}: {message}")


class ModelSpecError(UserError, ValueError):
    """A model, parameter, bound or prior that does not exist or does not parse."""
