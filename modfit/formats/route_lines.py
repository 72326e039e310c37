"""Route predictions (``modfit predict --queries`` output) as lines from each origin.

An ``R.csv`` of ``modfit predict FOLDER --fits FITS.csv --queries Q.csv
--out R.csv`` has one row per query: ``trial`` (``SUBJECT_TRIAL_TASK``, the
``.data`` file's stem), ``origin`` and ``target`` (0-based lines of that
file), ``x, z`` (where the model puts the walker at ``target``, metres, the
file's coordinates), then ``subject, condition, n_steps, fit`` and whatever
columns the queries had. :func:`read_route_lines` checks each row against the
trials it is drawn on and gives a :class:`RouteLine`: from the walker's
position at ``origin`` to the predicted point.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from modfit.common import did_you_mean
from modfit.errors import LogFormatError, UserError
from modfit.formats.log_trials import trial_name
from modfit.formats.walkway_trials import WalkwayTrial

__all__ = ["ROUTE_LINE_COLUMNS", "RouteLine", "read_route_lines"]

#: The columns an R.csv must have (others are kept as the line's metadata).
ROUTE_LINE_COLUMNS = ("trial", "origin", "target", "x", "z")


@dataclass(frozen=True)
class RouteLine:
    """One predicted route: from the walker at ``origin`` to the predicted point.

    Attributes
    ----------
    trial : str
        ``SUBJECT_TRIAL_TASK``.
    line : int
        The row's line in the CSV file (1-based, as an editor numbers it).
    origin, target : int
        Sample indices in the trial (of the file lines the row names).
    start : ndarray [2]
        The walker's position at ``origin``.
    end : ndarray [2]
        The predicted position at ``target``.
    extras : dict of str to str
        Every other column of the row, as text (``subject``, ``fit``, ...).
    """

    trial: str
    line: int
    origin: int
    target: int
    start: np.ndarray
    end: np.ndarray
    extras: dict


def _whole(path: str, line: int, name: str, text: str) -> int:
    t = text.strip()
    if not t.isdigit():
        raise LogFormatError(path, f"{text!r}: expected a 0-based line number (a whole number "
                             ">= 0)", row=line, field=name)
    return int(t)


def _finite(path: str, line: int, name: str, text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise LogFormatError(path, f"{text!r}: expected a number (metres)", row=line,
                             field=name) from None
    if not math.isfinite(v):
        raise LogFormatError(path, f"{text!r}: expected a finite number (metres)", row=line,
                             field=name)
    return v


def _sample(path: str, line: int, name: str, value: int, trial: WalkwayTrial) -> int:
    k = trial.sample_of_line(value)
    if k < 0:
        last = int(trial.lines[-1])
        why = (f"beyond its last sample (line {last})" if value > last
               else "a line without a sample")
        raise LogFormatError(path, f"line {value} of trial {trial_name(trial)} is {why}; lines "
                             "are 0-based", row=line, field=name)
    return k


def read_route_lines(path: str | Path, trials: list[WalkwayTrial]) -> list[RouteLine]:
    """The rows of an R.csv as lines on ``trials``, in file order.

    Parameters
    ----------
    path : str or Path
        The route predictions (``modfit predict ... --queries Q.csv --out R.csv``).
    trials : list of WalkwayTrial
        The trials drawn; every row must name one of them.

    Returns
    -------
    list of RouteLine

    Raises
    ------
    modfit.errors.UserError
        Naming the file, line and column: a missing file, an empty one, a
        missing column, a row with too many or too few cells, a trial not
        among ``trials``, a line number that is not a sample of it, a
        ``target`` not after ``origin``, or an ``x``/``z`` that is not a
        finite number.
    """
    source = str(path)
    p = Path(path)
    if not p.is_file():
        raise UserError(f"--routes {source}: no such file" + (" (a folder)" if p.is_dir() else ""))
    by_name = {trial_name(t): t for t in trials}
    try:
        with open(p, encoding="utf-8-sig", newline="") as f:
            reader = csv.reader(f)
            header: list[str] | None = None
            out: list[RouteLine] = []
            for record in reader:
                line = reader.line_num
                if not any(c.strip() for c in record):
                    continue
                if header is None:
                    header = [c.strip() for c in record]
                    missing = [c for c in ROUTE_LINE_COLUMNS if c not in header]
                    if missing:
                        named = ", ".join(f"{c!r}{did_you_mean(c, header)}" for c in missing)
                        raise LogFormatError(
                            source, f"no column(s) {named}; the file's columns: "
                            f"{', '.join(header)} (expected {', '.join(ROUTE_LINE_COLUMNS)}: "
                            "the output of modfit predict --queries)", row=line)
                    continue
                if len(record) != len(header):
                    raise LogFormatError(source, f"{len(record)} cells, expected {len(header)} "
                                         f"({', '.join(header)})", row=line)
                row = dict(zip(header, record, strict=True))
                out.append(_route(source, line, row, by_name))
    except UnicodeDecodeError:
        raise UserError(f"--routes {source}: not UTF-8 text; expected a CSV file") from None
    except csv.Error as exc:
        raise UserError(f"--routes {source}: not a readable CSV file ({exc})") from None
    if header is None:
        raise LogFormatError(source, "an empty file; expected a header "
                             f"{','.join(ROUTE_LINE_COLUMNS)},... and one row per prediction")
    if not out:
        raise LogFormatError(source, "no predictions (a header and no rows)")
    return out


def _route(source: str, line: int, row: dict, by_name: dict) -> RouteLine:
    name = row["trial"].strip().removesuffix(".data")
    trial = by_name.get(name)
    if trial is None:
        known = sorted(by_name)
        shown = ", ".join(known[:8]) + (", ..." if len(known) > 8 else "")
        raise LogFormatError(source, f"trial {name!r} is not among the trials drawn "
                             f"({shown}){did_you_mean(name, known)}", row=line, field="trial")
    origin = _sample(source, line, "origin", _whole(source, line, "origin", row["origin"]), trial)
    target = _sample(source, line, "target", _whole(source, line, "target", row["target"]), trial)
    if target <= origin:
        raise LogFormatError(source, f"target line {row['target'].strip()} is not after origin "
                             f"line {row['origin'].strip()}", row=line, field="target")
    end = np.array([_finite(source, line, "x", row["x"]), _finite(source, line, "z", row["z"])])
    extras = {k: v for k, v in row.items() if k not in ROUTE_LINE_COLUMNS}
    return RouteLine(trial=name, line=line, origin=origin, target=target,
                     start=trial.xy[origin].copy(), end=end, extras=extras)
