"""Checks of a behaviour log against the canonical schema (``docs/log-format.md``).

The checks read numpy columns and import no pandas, so that reading a log
and fitting it never pay for pandas (a DataFrame is turned into columns by
``modfit.formats.frames``). Every check is vectorised (a 1e5-step log is
checked in a fraction of a second) and the first problem found raises one
:class:`modfit.errors.LogFormatError` naming the file, the row (CSV line or
MCAP message index), the column, what was expected and what was found.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from modfit.common import did_you_mean
from modfit.errors import LogFormatError
from modfit.formats.meta import LogMeta

__all__ = ["Column", "canonical_columns", "check_names", "is_info", "validate_columns"]

@dataclass(frozen=True)
class Column:
    """One canonical column: its kind, whether it is required, and its range."""

    name: str
    kind: str  # "str", "int", "float"
    required: bool  # must the column exist
    nonempty: bool  # must every cell hold a value
    upper: int | None = None  # ints: exclusive upper bound
    module: str | None = None


def canonical_columns(meta: LogMeta) -> list[Column]:
    """The canonical (non-``info_``) columns of a log with this metadata, in order."""
    cols = [
        Column("subject", "str", True, True),
        Column("episode", "int", True, True),
        Column("step", "int", True, True),
        Column("condition", "str", False, False),
        Column("active", "str", True, True),
    ]
    if meta.shared_actions:
        cols.append(Column("action", "int", True, True, meta.modules[0].n_actions))
    else:
        cols += [
            Column(f"action_{m.name}", "int", True, False, m.n_actions, m.name)
            for m in meta.modules
        ]
    cols += [
        Column(f"state_{m.name}", "int", True, False, m.n_states, m.name) for m in meta.modules
    ]
    cols.append(Column("reward", "float", True, True))
    cols += [Column(f"reward_{m.name}", "float", False, False, None, m.name) for m in meta.modules]
    return cols


def is_info(name: str) -> bool:
    """True for an ``info_<key>`` column."""
    return isinstance(name, str) and name.startswith("info_") and len(name) > len("info_")


class _Checker:
    def __init__(
        self,
        path: str,
        row_offset: int,
        unit: str,
        header_row: int | None,
        row_lines: np.ndarray | None = None,
    ):
        self.path = path
        self.row_offset = row_offset
        self.unit = unit
        self.header_row = header_row
        self.row_lines = row_lines

    def fail(self, message: str, pos: int | None = None, field: str | None = None):
        if pos is None:
            raise LogFormatError(self.path, message, row=self.header_row, field=field, unit="line")
        if self.row_lines is not None:
            row = int(self.row_lines[int(pos)])
        else:
            row = int(pos) + self.row_offset
        raise LogFormatError(self.path, message, row=row, field=field, unit=self.unit)

    def first(self, mask: np.ndarray) -> int | None:
        hits = np.flatnonzero(mask)
        return int(hits[0]) if hits.size else None


#: Integers at or past this are refused: a step or episode number near int64's
#: limit would overflow the order checks' arithmetic.
INT_LIMIT = 2**62


def factorize(values: np.ndarray) -> tuple[np.ndarray, list]:
    """Codes by first appearance and the distinct values; None gets code -1.

    Only the first value of each run of equal values is looked up, so a
    column that changes once per episode costs one comparison per step.
    """
    n = len(values)
    if n == 0:
        return np.zeros(0, dtype=np.int64), []
    heads = np.flatnonzero(np.r_[True, values[1:] != values[:-1]])
    table: dict = {}
    head_codes = [-1 if v is None else table.setdefault(v, len(table)) for v in values[heads]]
    codes = np.repeat(np.array(head_codes, dtype=np.int64), np.diff(np.r_[heads, n]))
    return codes, list(table)


def missing_cells(values: np.ndarray) -> np.ndarray:
    """Which cells are empty: None, NaN or "" (text and objects), NaN (floats)."""
    if values.dtype.kind == "f":
        return np.isnan(values)
    if values.dtype.kind in "US":
        return values == values.dtype.type()
    if values.dtype.kind != "O":
        return np.zeros(len(values), dtype=bool)
    miss = (values == None) | (values == "")  # noqa: E711 - elementwise, not identity
    return miss | np.not_equal(values, values)  # NaN, the one value unequal to itself


def _show(value: Any) -> str:
    return repr(value.item() if isinstance(value, np.generic) else value)


def text_number(text: str) -> float | None:
    """A cell's text as a number, or None if it is not one, as pandas reads it.

    ASCII digits only and no underscores (``float`` would read ``"1_0"`` and
    Arabic-Indic digits), and ``"nan"`` is not a number.
    """
    if "_" in text or not text.isascii():
        return None
    try:
        num = float(text)
    except ValueError:
        return None
    return None if num != num else num


def _parse_number(value: Any, integer: bool) -> float | int | None:
    """A cell as a number, or None if it is not one (text: :func:`text_number`)."""
    if isinstance(value, bool | np.bool_):
        return None
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        return None if value != value else float(value)
    if not isinstance(value, str):
        return None
    if integer and value.isascii() and "_" not in value:
        try:
            return int(value)
        except ValueError:
            pass
    return text_number(value)


def _numbers_at_once(present: np.ndarray) -> np.ndarray | None:
    """Cells that are all Python ints, floats or number texts, as numbers in one numpy call.

    None if some cell needs :func:`_parse_number`: another type, a text
    :func:`text_number` refuses, or a magnitude past 2**53, where a float
    loses integers.
    """
    kinds = set(map(type, present))
    if kinds <= {int}:
        try:
            return present.astype(np.int64)
        except OverflowError:
            return None
    if kinds == {str}:
        text = "".join(present)
        if "_" in text or not text.isascii():
            return None
    elif not kinds <= {int, float}:
        return None
    try:
        nums = present.astype(np.float64)
    except ValueError:
        return None
    with np.errstate(invalid="ignore"):
        if np.isnan(nums).any() or (np.abs(nums) >= 2.0**53).any():
            return None
    return nums


def _numbers(values: np.ndarray, miss: np.ndarray, integer: bool, col: Column, ck: _Checker,
             what: str) -> np.ndarray:
    """Object cells as numbers: int64 where every one is a whole number in range, else float64."""
    fast = _numbers_at_once(values[~miss])
    if fast is not None:
        if fast.dtype.kind == "i" and not miss.any():
            return fast if integer else fast.astype(np.float64)
        out = np.full(len(values), np.nan)
        out[~miss] = fast
        return out
    parsed = [None if m else _parse_number(v, integer) for v, m in zip(values, miss, strict=True)]
    bad = ck.first(np.fromiter((p is None for p in parsed), bool, len(parsed)) & ~miss)
    if bad is not None:
        ck.fail(f"expected {what}, found {_show(values[bad])}", bad, col.name)
    whole = [p for p in parsed if isinstance(p, int)]
    if integer and len(whole) == len(parsed):
        big = ck.first(np.fromiter((abs(p) >= INT_LIMIT for p in whole), bool, len(whole)))
        if big is not None:
            ck.fail(_range_msg(col, whole[big]), big, col.name)
        return np.array(whole, dtype=np.int64)
    return np.array([np.nan if p is None else float(p) for p in parsed], dtype=np.float64)


def _to_int(values: np.ndarray, col: Column, ck: _Checker) -> np.ndarray:
    """int64; -1 where an optional cell is empty."""
    name = col.name
    miss = missing_cells(values)
    if values.dtype.kind == "b":
        ck.fail(f"expected an integer, found {_show(values[0])}", 0, name)
    ints: np.ndarray
    if values.dtype.kind == "u":
        past = ck.first(values >= INT_LIMIT)
        if past is not None:
            ck.fail(_range_msg(col, values[past]), past, name)
    if values.dtype.kind in "iu":
        ints = values.astype(np.int64)
    else:
        if values.dtype.kind == "f":
            num = values.astype(np.float64)
        else:
            num = _numbers(values, miss, True, col, ck, "an integer")
        if num.dtype.kind == "f":
            with np.errstate(invalid="ignore"):
                frac = ~miss & ~(np.isfinite(num) & (num == np.floor(num)))
            bad = ck.first(frac)
            if bad is not None:
                ck.fail(f"expected an integer, found {_show(values[bad])}", bad, name)
            with np.errstate(invalid="ignore"):
                huge = ~miss & (np.abs(num) >= float(INT_LIMIT))
            bad = ck.first(huge)
            if bad is not None:
                ck.fail(_range_msg(col, values[bad]), bad, name)
            ints = np.where(miss, 0, num).astype(np.int64)
        else:
            ints = num
    if col.nonempty:
        bad = ck.first(miss)
        if bad is not None:
            ck.fail("expected an integer, found an empty value", bad, name)
    lo_bad = ck.first(~miss & ((ints < 0) | (ints >= INT_LIMIT)))
    if lo_bad is not None:
        ck.fail(_range_msg(col, ints[lo_bad]), lo_bad, name)
    if col.upper is not None:
        hi_bad = ck.first(~miss & (ints >= col.upper))
        if hi_bad is not None:
            ck.fail(_range_msg(col, ints[hi_bad]), hi_bad, name)
    if miss.any():
        ints = np.where(miss, -1, ints)
    return ints


def _range_msg(col: Column, value: Any) -> str:
    if col.upper is None:
        bound = ">= 0" if float(value) < 0 else "below 2**62"
        return f"expected an integer {bound}, found {value}"
    what = "states" if col.name.startswith("state_") else "actions"
    whose = f"module {col.module!r} has" if col.module else "the log has"
    return f"expected an integer in 0..{col.upper - 1} ({whose} {col.upper} {what}), found {value}"


def _to_float(values: np.ndarray, col: Column, ck: _Checker) -> np.ndarray:
    """float64; NaN where an optional cell is empty."""
    name = col.name
    miss = missing_cells(values)
    if values.dtype.kind == "b":
        ck.fail(f"expected a number, found {_show(values[0])}", 0, name)
    if values.dtype.kind in "iuf":
        num = values.astype(np.float64)
    else:
        num = _numbers(values, miss, False, col, ck, "a finite number").astype(np.float64)
    if col.nonempty:
        bad = ck.first(miss)
        if bad is not None:
            ck.fail("expected a number, found an empty value", bad, name)
    bad = ck.first(~miss & ~np.isfinite(num))
    if bad is not None:
        ck.fail(f"expected a finite number, found {_show(num[bad])}", bad, name)
    return num


def _to_str(values: np.ndarray, col: Column, ck: _Checker) -> np.ndarray:
    """Objects: str, None where an optional cell is empty."""
    miss = missing_cells(values)
    if col.nonempty:
        bad = ck.first(miss)
        if bad is not None:
            ck.fail("expected a non-empty value, found an empty one", bad, col.name)
    if values.dtype.kind == "O" and set(map(type, values[~miss])) <= {str}:
        out = values.copy()
    else:
        out = np.array([str(v) for v in values], dtype=object)
    out[miss] = None
    return out


def _column_error(name: str, cols: dict[str, Column], meta: LogMeta, ck: _Checker) -> None:
    valid = [c for c in cols]
    hint = did_you_mean(name, valid, form="; did you mean {!r}?")
    extra = ""
    if name == "action" and not meta.shared_actions:
        extra = " (this log has separate action spaces: one action_<module> column per module)"
    elif name.startswith("action_") and meta.shared_actions:
        extra = " (this log has a shared action space: one 'action' column)"
    elif name.split("_", 1)[0] in ("state", "action", "reward") and "_" in name:
        extra = f" (modules: {', '.join(meta.module_names)})"
    ck.fail(
        f"unknown column {name!r}{extra}{hint}; raw task fields go in info_<key> columns",
        None,
        name,
    )


def check_names(
    names: Sequence[str], meta: LogMeta, *, path: str = "<memory>", header_row: int | None = None
) -> None:
    """Refuse a repeated, unknown or missing column name (naming the header line)."""
    ck = _Checker(path, 0, "row", header_row)
    cols = {c.name: c for c in canonical_columns(meta)}
    dup = sorted({c for c in names if names.count(c) > 1})
    if dup:
        ck.fail(f"column {dup[0]!r} appears more than once", None, dup[0])
    for name in names:
        if name not in cols and not is_info(name):
            _column_error(name, cols, meta, ck)
    for c in cols.values():
        if c.required and c.name not in names:
            ck.fail(f"required column {c.name!r} is missing", None, c.name)


def validate_columns(
    columns: Mapping[str, Any],
    meta: LogMeta,
    *,
    path: str = "<memory>",
    row_offset: int = 0,
    unit: str = "row",
    header_row: int | None = None,
    row_lines: np.ndarray | None = None,
) -> dict[str, Any]:
    """Check a step table, given as columns, and return its canonical columns.

    Parameters
    ----------
    columns : mapping
        Column name -> one value per step: a numpy array (numbers, booleans,
        or objects such as text; None, NaN and "" are empty cells) or, for
        ``info_`` columns, anything with a length (kept as given).
    meta : LogMeta
        The log's modules and action space.
    path : str
        File named in errors.
    row_offset : int
        Added to the 0-based row position to give the row named in errors
        (a CSV file's line number of its first data row, 0 for MCAP message
        indices).
    unit : str
        What a row is called in errors (``"line"``, ``"/steps message"``).
    header_row : int, optional
        Line of the CSV header, named in errors about whole columns.
    row_lines : numpy.ndarray, optional
        The file line of each row (a CSV file with blank lines or cells
        spanning lines); replaces ``row_offset`` when given.

    Returns
    -------
    dict
        Canonical columns first, in schema order, then the ``info_`` columns
        as given: ``subject``, ``active``, ``condition`` as object arrays of
        str (None where empty); ``episode``, ``step``, ``action`` and the
        per-module states and actions as int64 (-1 where empty); rewards as
        float64 (NaN where empty). ``modfit.formats.frames`` turns it into
        the DataFrame of ``docs/log-format.md``.

    Raises
    ------
    modfit.errors.LogFormatError
        At the first problem.
    """
    ck = _Checker(path, row_offset, unit, header_row, row_lines)
    names = [str(c) for c in columns]
    check_names(names, meta, path=path, header_row=header_row)
    data = dict(zip(names, columns.values(), strict=True))
    lengths = {len(v) for v in data.values()}
    if len(lengths) > 1:
        raise ValueError(f"{path}: columns of different lengths {sorted(lengths)}")
    result: dict[str, Any] = {}
    for c in canonical_columns(meta):
        if c.name not in data:
            continue
        values = np.asarray(data[c.name])
        if values.ndim != 1:
            raise ValueError(f"{path}: column {c.name!r} is not one-dimensional")
        if c.kind == "int":
            result[c.name] = _to_int(values, c, ck)
        elif c.kind == "float":
            result[c.name] = _to_float(values, c, ck)
        else:
            result[c.name] = _to_str(values, c, ck)
    result.update((name, data[name]) for name in names if is_info(name))
    n = len(result["subject"])
    if n == 0:
        return result

    # ---- order: subjects contiguous, episodes non-decreasing, steps 0, 1, 2, ...
    subj_codes, subj_uniques = factorize(result["subject"])
    new_subj = np.r_[True, subj_codes[1:] != subj_codes[:-1]]
    bad = ck.first(np.r_[False, subj_codes[1:] < subj_codes[:-1]])
    if bad is not None:
        ck.fail(
            f"subject {subj_uniques[subj_codes[bad]]!r} appears again after other subjects; "
            "the rows of each subject must be contiguous",
            bad,
            "subject",
        )
    ep = result["episode"]
    bad = ck.first(np.r_[False, (ep[1:] < ep[:-1]) & ~new_subj[1:]])
    if bad is not None:
        ck.fail(
            f"expected episode >= {ep[bad - 1]} (episodes of a subject are non-decreasing), "
            f"found {ep[bad]}",
            bad,
            "episode",
        )
    new_ep = new_subj | np.r_[True, ep[1:] != ep[:-1]]
    st = result["step"]
    expected = np.empty(n, dtype=np.int64)
    expected[0] = 0
    expected[1:] = st[:-1] + 1
    expected[new_ep] = 0
    bad = ck.first(st != expected)
    if bad is not None:
        where = f"episode {ep[bad]} of subject {result['subject'][bad]!r}"
        if new_ep[bad]:
            msg = f"expected step 0 at the start of {where}, found {st[bad]}"
        else:
            kind = "a duplicated step" if st[bad] <= st[bad - 1] else "a missing step"
            msg = (
                f"expected step {expected[bad]} after step {st[bad - 1]} in {where}, "
                f"found {st[bad]} ({kind}; rows must be sorted by subject, episode, step)"
            )
        ck.fail(msg, bad, "step")

    # ---- active sets
    act_codes, act_uniques = factorize(result["active"])
    index = {m: j for j, m in enumerate(meta.module_names)}
    table = np.zeros((len(act_uniques), len(index)), dtype=bool)
    for u, text in enumerate(act_uniques):
        parts = str(text).split("|")
        for part in parts:
            if part not in index:
                row = ck.first(act_codes == u)
                hint = did_you_mean(part, index, form="; did you mean {!r}?")
                what = "an empty module name" if part == "" else f"unknown module {part!r}"
                ck.fail(
                    f"{what} in active set {text!r}; expected names from "
                    f"{', '.join(index)} joined by '|'{hint}",
                    row,
                    "active",
                )
            if table[u, index[part]]:
                ck.fail(
                    f"module {part!r} listed twice in {text!r}", ck.first(act_codes == u), "active"
                )
            table[u, index[part]] = True
    bad = ck.first(np.r_[False, act_codes[1:] != act_codes[:-1]] & ~new_ep)
    if bad is not None:
        ck.fail(
            f"active set changes inside episode {ep[bad]}: expected "
            f"{act_uniques[act_codes[bad - 1]]!r} (as on the episode's first step), "
            f"found {act_uniques[act_codes[bad]]!r}",
            bad,
            "active",
        )
    if "condition" in result:
        cond_codes, cond_uniques = factorize(result["condition"])
        bad = ck.first(np.r_[False, cond_codes[1:] != cond_codes[:-1]] & ~new_ep)
        if bad is not None:

            def show(code: int) -> str:
                return "empty" if code < 0 else repr(cond_uniques[code])

            ck.fail(
                f"condition changes inside episode {ep[bad]}: expected "
                f"{show(cond_codes[bad - 1])}, found {show(cond_codes[bad])}",
                bad,
                "condition",
            )
    active = table[act_codes]

    # ---- per-module states and actions: present exactly where the module is active
    prefixes = ["state"] if meta.shared_actions else ["state", "action"]
    for j, m in enumerate(meta.module_names):
        for prefix in prefixes:
            name = f"{prefix}_{m}"
            given = result[name] >= 0
            bad = ck.first(given & ~active[:, j])
            if bad is not None:
                ck.fail(
                    f"a {prefix} is given for module {m!r}, which is not active "
                    f"(active = {act_uniques[act_codes[bad]]!r}); expected an empty value",
                    bad,
                    name,
                )
            bad = ck.first(~given & active[:, j])
            if bad is not None:
                ck.fail(
                    f"expected the {prefix} of active module {m!r}, found an empty value",
                    bad,
                    name,
                )
    return result
