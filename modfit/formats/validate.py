"""Checks of a behaviour log against the canonical schema (``docs/log-format.md``).

Every check is vectorised (a 1e5-step log is checked in a fraction of a
second) and the first problem found raises one
:class:`modfit.errors.LogFormatError` naming the file, the row (CSV line or
MCAP message index), the column, what was expected and what was found.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from modfit.common import did_you_mean
from modfit.errors import LogFormatError
from modfit.formats.meta import STR_DTYPE, LogMeta

__all__ = ["STR_DTYPE", "Column", "canonical_columns", "is_info", "validate_steps"]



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


def _missing(s: pd.Series) -> np.ndarray:
    miss = s.isna().to_numpy(dtype=bool, copy=True)
    if s.dtype == object or isinstance(s.dtype, pd.StringDtype):
        miss |= (s.astype(object) == "").to_numpy(dtype=bool)
    return miss


def _to_int(s: pd.Series, col: Column, ck: _Checker) -> pd.Series:
    name = col.name
    miss = _missing(s)
    if pd.api.types.is_bool_dtype(s.dtype):
        ck.fail(f"expected an integer, found {s.iloc[0]!r}", 0, name)
    if pd.api.types.is_integer_dtype(s.dtype):
        num = s
    else:
        if pd.api.types.is_float_dtype(s.dtype):
            num = s.astype("float64")
        else:
            obj = s.astype(object).where(~miss, None)
            num = pd.to_numeric(obj, errors="coerce")
            bad = ck.first(num.isna().to_numpy() & ~miss)
            if bad is not None:
                ck.fail(f"expected an integer, found {s.iloc[bad]!r}", bad, name)
        vals = num.to_numpy(dtype=np.float64, na_value=np.nan)
        with np.errstate(invalid="ignore"):
            frac = ~miss & ~(np.isfinite(vals) & (vals == np.floor(vals)))
        bad = ck.first(frac)
        if bad is not None:
            ck.fail(f"expected an integer, found {s.iloc[bad]!r}", bad, name)
        with np.errstate(invalid="ignore"):
            huge = ~miss & (np.abs(vals) >= 2.0**62)
        bad = ck.first(huge)
        if bad is not None:
            ck.fail(_range_msg(col, s.iloc[bad]), bad, name)
    if col.nonempty:
        bad = ck.first(miss)
        if bad is not None:
            ck.fail("expected an integer, found an empty value", bad, name)
    out = num.astype("int64") if col.nonempty else num.astype("Int64")
    vals = out.to_numpy(dtype=np.int64, na_value=0)
    lo_bad = ck.first(~miss & (vals < 0))
    if lo_bad is not None:
        ck.fail(_range_msg(col, vals[lo_bad]), lo_bad, name)
    if col.upper is not None:
        hi_bad = ck.first(~miss & (vals >= col.upper))
        if hi_bad is not None:
            ck.fail(_range_msg(col, vals[hi_bad]), hi_bad, name)
    return out


def _range_msg(col: Column, value: int) -> str:
    if col.upper is None:
        return f"expected an integer >= 0, found {value}"
    what = "states" if col.name.startswith("state_") else "actions"
    whose = f"module {col.module!r} has" if col.module else "the log has"
    return f"expected an integer in 0..{col.upper - 1} ({whose} {col.upper} {what}), found {value}"


def _to_float(s: pd.Series, col: Column, ck: _Checker) -> pd.Series:
    name = col.name
    miss = _missing(s)
    if pd.api.types.is_bool_dtype(s.dtype):
        ck.fail(f"expected a number, found {s.iloc[0]!r}", 0, name)
    if pd.api.types.is_numeric_dtype(s.dtype):
        num = s.astype("float64")
    else:
        obj = s.astype(object).where(~miss, None)
        num = pd.to_numeric(obj, errors="coerce").astype("float64")
        bad = ck.first(num.isna().to_numpy() & ~miss)
        if bad is not None:
            ck.fail(f"expected a finite number, found {s.iloc[bad]!r}", bad, name)
    vals = num.to_numpy(dtype=np.float64, na_value=np.nan)
    if col.nonempty:
        bad = ck.first(miss)
        if bad is not None:
            ck.fail("expected a number, found an empty value", bad, name)
    bad = ck.first(~miss & ~np.isfinite(vals))
    if bad is not None:
        ck.fail(f"expected a finite number, found {vals[bad]!r}", bad, name)
    return num


def _to_str(s: pd.Series, col: Column, ck: _Checker) -> pd.Series:
    miss = _missing(s)
    if col.nonempty:
        bad = ck.first(miss)
        if bad is not None:
            ck.fail("expected a non-empty value, found an empty one", bad, col.name)
    return s.astype(object).where(~miss, None).astype(STR_DTYPE)


def _normalise_info(s: pd.Series) -> pd.Series:
    if isinstance(s.dtype, pd.StringDtype):
        return s.astype(object).where(~_missing(s), None).astype(STR_DTYPE)
    if s.dtype == object:
        miss = _missing(s)
        present = s[~miss]
        if len(present) and all(isinstance(v, str) for v in present):
            return s.where(~miss, None).astype(STR_DTYPE)
    return s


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


def validate_steps(
    steps: pd.DataFrame,
    meta: LogMeta,
    *,
    path: str = "<memory>",
    row_offset: int = 0,
    unit: str = "row",
    header_row: int | None = None,
    row_lines: np.ndarray | None = None,
) -> pd.DataFrame:
    """Check a step table and return it with canonical column order and dtypes.

    Parameters
    ----------
    steps : pandas.DataFrame
        One row per step.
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
    pandas.DataFrame
        A new frame: ``subject``, ``active``, ``condition`` as strings;
        ``episode``, ``step``, ``action`` as int64; per-module states and
        actions as nullable Int64; rewards as float64; ``info_`` columns as
        given (text as strings). Index 0..T-1.

    Raises
    ------
    modfit.errors.LogFormatError
        At the first problem.
    """
    ck = _Checker(path, row_offset, unit, header_row, row_lines)
    if not isinstance(steps, pd.DataFrame):
        raise TypeError(f"steps must be a pandas DataFrame, got {type(steps).__name__}")
    cols = {c.name: c for c in canonical_columns(meta)}
    names = [str(c) for c in steps.columns]
    dup = sorted({c for c in names if names.count(c) > 1})
    if dup:
        ck.fail(f"column {dup[0]!r} appears more than once", None, dup[0])
    for name in names:
        if name not in cols and not is_info(name):
            _column_error(name, cols, meta, ck)
    for c in cols.values():
        if c.required and c.name not in names:
            ck.fail(f"required column {c.name!r} is missing", None, c.name)

    df = steps.reset_index(drop=True)
    df.columns = names
    out: dict[str, pd.Series] = {}
    for c in cols.values():
        if c.name not in df.columns:
            continue
        s = df[c.name]
        if c.kind == "int":
            out[c.name] = _to_int(s, c, ck)
        elif c.kind == "float":
            out[c.name] = _to_float(s, c, ck)
        else:
            out[c.name] = _to_str(s, c, ck)
    for name in names:
        if is_info(name):
            out[name] = _normalise_info(df[name])
    result = pd.DataFrame(out, index=pd.RangeIndex(len(df)))
    n = len(result)
    if n == 0:
        return result

    # ---- order: subjects contiguous, episodes non-decreasing, steps 0, 1, 2, ...
    subj_codes, subj_uniques = pd.factorize(result["subject"])
    new_subj = np.r_[True, subj_codes[1:] != subj_codes[:-1]]
    bad = ck.first(np.r_[False, subj_codes[1:] < subj_codes[:-1]])
    if bad is not None:
        ck.fail(
            f"subject {subj_uniques[subj_codes[bad]]!r} appears again after other subjects; "
            "the rows of each subject must be contiguous",
            bad,
            "subject",
        )
    ep = result["episode"].to_numpy()
    bad = ck.first(np.r_[False, (ep[1:] < ep[:-1]) & ~new_subj[1:]])
    if bad is not None:
        ck.fail(
            f"expected episode >= {ep[bad - 1]} (episodes of a subject are non-decreasing), "
            f"found {ep[bad]}",
            bad,
            "episode",
        )
    new_ep = new_subj | np.r_[True, ep[1:] != ep[:-1]]
    st = result["step"].to_numpy()
    expected = np.empty(n, dtype=np.int64)
    expected[0] = 0
    expected[1:] = st[:-1] + 1
    expected[new_ep] = 0
    bad = ck.first(st != expected)
    if bad is not None:
        where = f"episode {ep[bad]} of subject {str(result['subject'].iloc[bad])!r}"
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
    act_codes, act_uniques = pd.factorize(result["active"])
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
    if "condition" in result.columns:
        cond_codes, cond_uniques = pd.factorize(result["condition"], use_na_sentinel=True)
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
            given = result[name].notna().to_numpy()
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
