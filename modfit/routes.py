"""Route prediction: where a fitted walker model puts a walker some samples on.

A query names a walkway VR trial file and two of its lines: ``origin`` and
``target`` (0-based line numbers). The model is given the trial as it was up
to and including ``origin`` - the samples after it are cut off before the
model sees the trial, so no prediction can use them - and rolls the walker
forward ``n_steps = sample(target) - sample(origin)`` samples from there
(:meth:`predict_route`, the model's own rollout); the prediction is the
position it reaches, in the file's coordinates.

Each trial is predicted with the fit of its subject in its condition; when
the subject has no usable fit of that condition, with the median (parameter
by parameter) of that condition's fits over the subjects that have one
(``group@<condition>``, announced by a :class:`RouteFallback` warning).

``modfit predict FOLDER --fits FITS.csv --queries Q.csv --out R.csv`` is the
command (:mod:`modfit.cli.predict`); :func:`predict_routes` the same from Python.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import re
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from modfit.common import did_you_mean
from modfit.errors import UserError
from modfit.formats.walkway_trials import (  # noqa: F401 (the cut is part of this API)
    PER_SAMPLE_FIELDS,
    PER_TRIAL_FIELDS,
    WalkwayTrial,
    read_walkway_trials,
    trial_up_to,
)
from modfit.models.registry import get_model, model_names

__all__ = ["QUERY_COLUMNS", "ROUTE_COLUMNS", "RouteFallback", "predict_routes", "trial_up_to"]

#: The columns a queries table must have.
QUERY_COLUMNS = ("trial", "origin", "target")
#: The columns :func:`predict_routes` adds, after the queries' own.
ROUTE_COLUMNS = ("x", "z", "subject", "condition", "n_steps", "fit")

_TRIAL_NAME = re.compile(r"(\d+)_\d+_\d+")
_WHOLE = re.compile(r"\s*\+?[0-9]+\s*")
_NEGATIVE = re.compile(r"\s*-\s*[0-9]+(\.0*)?\s*")


class RouteFallback(UserWarning):
    """Some trials were predicted with their condition's median fit, not their subject's."""


# --------------------------------------------------------------------------- queries


@dataclasses.dataclass
class _Queries:
    """The queries as read: column names, the values by column, and where each row is."""

    source: str
    columns: list[str]
    values: dict[str, list]
    lines: list[int] | None  # the file line of each data row (None: not from a file)
    frame: Any = None  # the DataFrame given, if one was

    def __len__(self) -> int:
        return len(self.values[self.columns[0]])

    def where(self, i: int) -> str:
        if self.lines is None:
            return f"{self.source}, row {i + 1}"
        return f"{self.source}, data row {i + 1} (line {self.lines[i]})"


def _check_columns(source: str, columns: list[str], where: str = "") -> None:
    seen: dict[str, int] = {}
    for k, name in enumerate(columns, start=1):
        if name == "":
            raise UserError(f"{source}{where}: column {k} has no name")
        if name in seen:
            raise UserError(
                f"{source}{where}: column {name!r} appears twice (columns {seen[name]} and {k}); "
                "column names must be unique")
        seen[name] = k
    missing = [c for c in QUERY_COLUMNS if c not in seen]
    if missing:
        named = ", ".join(f"{c!r}{did_you_mean(c, columns)}" for c in missing)
        raise UserError(
            f"{source}: no column(s) {named}; the file's columns: "
            f"{', '.join(columns)} (expected {', '.join(QUERY_COLUMNS)}, other columns are kept)")
    clash = [c for c in ROUTE_COLUMNS if c in seen]
    if clash:
        raise UserError(
            f"{source}: column(s) {', '.join(map(repr, clash))} would be overwritten by the "
            f"predictions ({', '.join(ROUTE_COLUMNS)}); rename them")


def _read_query_file(path: str | Path) -> _Queries:
    p = Path(path)
    source = str(path)
    if not p.is_file():
        raise UserError(f"{source}: no such file" + (" (a folder)" if p.is_dir() else ""))
    try:
        with open(p, encoding="utf-8-sig", newline="") as f:
            reader = csv.reader(f)
            header = None
            rows: list[list[str]] = []
            lines: list[int] = []
            for record in reader:
                if not any(cell.strip() for cell in record):
                    continue  # a blank line
                if header is None:
                    header = [c.strip() for c in record]
                    _check_columns(source, header, where=f", line {reader.line_num}")
                    continue
                if len(record) != len(header):
                    raise UserError(
                        f"{source}, data row {len(rows) + 1} (line {reader.line_num}): "
                        f"{len(record)} fields, expected {len(header)} ({', '.join(header)})")
                rows.append(record)
                lines.append(reader.line_num)
    except UnicodeDecodeError:
        raise UserError(f"{source}: not UTF-8 text; expected a CSV file of queries") from None
    except csv.Error as exc:
        raise UserError(f"{source}: not a readable CSV file ({exc})") from None
    if header is None:
        raise UserError(
            f"{source}: an empty file; expected a header {','.join(QUERY_COLUMNS)} and one row "
            "per query")
    if not rows:
        raise UserError(f"{source}: no queries (a header and no rows)")
    values = {c: [r[k] for r in rows] for k, c in enumerate(header)}
    return _Queries(source, header, values, lines)


def _queries_from_frame(frame, source: str = "queries") -> _Queries:
    columns = [str(c) for c in frame.columns]
    _check_columns(source, columns)
    if len(frame) == 0:
        raise UserError(f"{source}: no queries (no rows)")
    values = {c: frame[c].tolist() for c in QUERY_COLUMNS}
    return _Queries(source, columns, values, None, frame)


def _line_number(value: Any, name: str, where: str) -> int:
    """A 0-based line number from a cell (a text of digits, or an integral number)."""
    if isinstance(value, str):
        if _WHOLE.fullmatch(value):
            return int(value)
        if not value.strip():
            raise UserError(f"{where}: {name} is empty; expected a 0-based line number")
        if _NEGATIVE.fullmatch(value):
            raise UserError(f"{where}: {name} {value.strip()}: a line number is >= 0 "
                            "(0-based lines of the trial's file)")
        raise UserError(f"{where}: {name} {value!r}: expected a whole number >= 0 "
                        "(a 0-based line of the trial's file)")
    if isinstance(value, bool | np.bool_) or value is None:
        raise UserError(f"{where}: {name} {value!r}: expected a whole number >= 0")
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise UserError(f"{where}: {name} {value!r}: expected a whole number >= 0") from None
    if math.isnan(number):
        raise UserError(f"{where}: {name} is empty; expected a 0-based line number")
    if not number.is_integer():
        raise UserError(f"{where}: {name} {value!r}: expected a whole number >= 0")
    if number < 0:
        raise UserError(f"{where}: {name} {int(number)}: a line number is >= 0 "
                        "(0-based lines of the trial's file)")
    return int(number)


def _sample(trial: WalkwayTrial, line: int, name: str, where: str) -> int:
    k = trial.sample_of_line(line)
    if k >= 0:
        return k
    last = int(trial.lines[-1])
    if line > last:
        raise UserError(
            f"{where}: {name} {line} is beyond the samples of {trial.file.name} (its last "
            f"sample is on line {last}; lines are 0-based)")
    raise UserError(f"{where}: {name} {line}: line {line} of {trial.file.name} holds no sample "
                    "(a blank line)")


# --------------------------------------------------------------------------- fits


def _blank(value: Any) -> bool:
    """An empty cell: None, NaN, NaT, ``pandas.NA`` or a text of spaces."""
    if isinstance(value, str):
        return not value.strip()
    if value is None:
        return True
    try:
        return bool(value != value)  # NaN, NaT
    except TypeError:  # pandas.NA
        return True


def _subject_key(value: Any) -> str:
    """A subject as written in a fits table or a file name: ``31``, ``"31"``, ``subj31``."""
    if isinstance(value, float) and value.is_integer():
        value = int(value)
    text = str(value).strip().removeprefix("subj")
    return str(int(text)) if text.isdigit() else text


def _route_model_names() -> list[str]:
    names = []
    for name in model_names():
        try:
            if hasattr(get_model(name), "predict_route"):
                names.append(name)
        except Exception:  # noqa: BLE001 - a model that does not load cannot predict either
            continue
    return names


def _parameter_names(model) -> list[str]:
    meta = getattr(model, "walkway_meta", None)
    if callable(meta):
        return [p.name for p in model.parameters_for(meta())]
    return list(model.parameter_names)


@dataclasses.dataclass
class _Fits:
    """The usable fits of one model: ``{(subject, condition): (label, params)}``."""

    model: Any
    name: str
    source: str
    by_condition: bool
    fits: dict[tuple[str, str | None], tuple[str, dict[str, float]]]

    def conditions(self) -> list[str]:
        return sorted({c for _, c in self.fits if c is not None})

    def group(self, condition: str | None) -> tuple[str, dict[str, float], int] | None:
        """The median fit over subjects of ``condition`` (None: over every fit)."""
        rows = [p for (_, c), (_, p) in self.fits.items() if c == condition]
        if not rows:
            return None
        params = {n: float(np.median([r[n] for r in rows])) for n in rows[0]}
        label = "group" if condition is None else f"group@{condition}"
        return label, params, len(rows)


def _read_fits(fits, model, source: str | None) -> _Fits:
    from modfit.fitting.fits_csv import read_fits_csv

    fits = getattr(fits, "subjects_", fits)  # a FitResult
    if isinstance(fits, str | Path):
        source = source or str(fits)
        fits = read_fits_csv(fits, source)
    source = source or "the fits"
    missing = [c for c in ("subject", "model") if c not in fits.columns]
    if missing:
        shown = ", ".join(str(c) for c in list(fits.columns)[:8])
        raise UserError(
            f"{source}: not a fits table (from 'modfit fit'): no column(s) "
            f"{', '.join(map(repr, missing))}; found {shown or 'no columns'}")
    if fits.empty:
        raise UserError(f"{source}: a fits table without rows")
    names = sorted({str(m) for m in fits["model"] if not _blank(m)})
    model_object = None
    if model is not None and not isinstance(model, str):  # a model object
        model_object, model = model, str(model.name)
    if model is None:
        if len(names) != 1:
            raise UserError(f"{source}: the fits hold several models {names}; choose one with "
                            "--model" if names else f"{source}: no row names its model")
        model = names[0]
    elif model not in names:
        raise UserError(f"{source}: no fits of model {model!r}{did_you_mean(model, names)}; "
                        f"the fits hold {names}")
    m = get_model(model) if model_object is None else model_object
    if not hasattr(m, "predict_route"):
        able = _route_model_names()
        raise UserError(
            f"{source}: model {model!r} cannot predict routes (it has no route rollout); "
            + (f"models that can: {', '.join(able)}" if able
               else "none of the registered models can"))
    params = _parameter_names(m)
    absent = [n for n in params if n not in fits.columns]
    if absent:
        raise UserError(f"{source}: no column for parameter(s) {absent} of model {model!r}; "
                        "expected a FITS.csv written by 'modfit fit'")
    columns = {c: fits[c].tolist() for c in ("subject", "model", *params)}
    for c in ("condition", "error"):
        columns[c] = fits[c].tolist() if c in fits.columns else [None] * len(fits)
    usable = [i for i in range(len(fits))
              if str(columns["model"][i]) == model and _blank(columns["error"][i])]
    by_condition = any(not _blank(columns["condition"][i]) for i in usable)
    table: dict[tuple[str, str | None], tuple[str, dict[str, float]]] = {}
    first: dict[tuple[str, str | None], int] = {}
    for i in usable:
        subject = _subject_key(columns["subject"][i])
        where = f"{source}, data row {i + 1} (subject {subject})"
        cond = columns["condition"][i]
        if by_condition:
            if _blank(cond):
                raise UserError(f"{where}: no condition, where the other fits of {model!r} "
                                "are per condition")
            cond = str(cond).strip()
        else:
            cond = None
        values = {}
        for n in params:
            v = columns[n][i]
            try:
                values[n] = float(v)
            except (TypeError, ValueError):
                raise UserError(f"{where}: parameter {n!r} is {v!r}, not a number") from None
            if not math.isfinite(values[n]):
                raise UserError(f"{where}: parameter {n!r} is {v!r}; expected a finite number "
                                "(a usable fit has an empty 'error')")
        key = (subject, cond)
        if key in table:
            raise UserError(
                f"{where}: a second fit of subject {subject}"
                + (f" in condition {cond}" if cond else "")
                + f" (the first is data row {first[key] + 1}); expected one per subject"
                + (" and condition" if cond else ""))
        first[key] = i
        table[key] = (subject if cond is None else f"{subject}@{cond}", values)
    if not table:
        raise UserError(f"{source}: no usable fit of model {model!r} (every row has an error)")
    return _Fits(m, model, source, by_condition, table)


# --------------------------------------------------------------------------- prediction


def _trials(folder_or_trials, subjects=None) -> tuple[str, dict[str, WalkwayTrial]]:
    """``{file stem: trial}``; from a folder, of ``subjects`` only (None: all)."""
    trials: list
    named = None
    if isinstance(folder_or_trials, str | Path):
        where = str(folder_or_trials)
        trials = list(read_walkway_trials(folder_or_trials, subjects=subjects).values())
    elif isinstance(folder_or_trials, Mapping):
        where, trials = "the trials given", list(folder_or_trials.values())
        if all(isinstance(k, str) for k in folder_or_trials):
            named = list(folder_or_trials)
    else:
        where, trials = "the trials given", list(folder_or_trials)
    by_name: dict[str, WalkwayTrial] = {}
    for k, t in enumerate(trials):
        if not isinstance(t, WalkwayTrial):
            raise TypeError(f"expected WalkwayTrial objects, got {type(t).__name__}")
        name = named[k] if named is not None else t.file.stem
        if name in by_name:  # two trials under one name: a query could not say which
            raise UserError(f"{where}: two trials are named {name!r} ({by_name[name].file} "
                            f"and {t.file}); name them apart (a dict of name -> trial)")
        by_name[name] = t
    return where, by_name


def recording_trial_names(trials: Mapping) -> dict[str, WalkwayTrial]:
    """``{SUBJECT_TRIAL_TASK: trial}`` of trials read from recordings
    (:func:`~modfit.formats.recording_log.read_recording_trials`): the names the
    ``.data`` files have, since several trials can share one recording file."""
    from modfit.formats.log_trials import trial_name

    return {trial_name(t): t for t in trials.values()}


def predict_routes(
    folder_or_trials, fits, queries, *, model=None, source: str | None = None,
):
    """Predict where each query's walker is at its ``target`` line.

    Parameters
    ----------
    folder_or_trials : str, Path, dict or iterable of WalkwayTrial
        A walkway VR folder (``subjSS/SS_TRIAL_TASK.data``), one subject's
        folder, or trials read by
        :func:`~modfit.formats.walkway_trials.read_walkway_trials` (each named
        by its file's name) or given as a dict ``{name: trial}`` (e.g.
        :func:`recording_trial_names` of a recording's trials).
    fits : DataFrame, FitResult, str or Path
        The fits (``modfit fit FOLDER --by-condition``; a FITS.csv read back,
        or its path). Rows with a non-empty ``error`` are not used.
    queries : DataFrame, str or Path
        A table (or CSV file) with the columns ``trial`` (the file name
        without ``.data``, e.g. ``31_10_3``), ``origin`` and ``target``
        (0-based lines of that file, ``target > origin``). Other columns
        are kept.
    model : str or model object, optional
        The model of ``fits`` to use (needed when they hold several): a
        registered name, or an object with ``name``, ``parameter_names`` and
        ``predict_route(params, trial, origin_sample, n_steps)``.
    source : str, optional
        What to call the fits in errors (default: their path, or "the fits").

    Returns
    -------
    DataFrame
        The queries' rows in their order, every column of theirs (read from a
        file: as text, ``origin`` and ``target`` as integers), then ``x, z``
        (the predicted position at ``target``, m, the file's coordinates),
        ``subject``, ``condition``, ``n_steps`` (samples from ``origin`` to
        ``target``) and ``fit`` (``31@targ``: that subject's fit in that
        condition; ``group@targ``: the condition's median fit).

    Raises
    ------
    modfit.errors.UserError
        For a query that is not one (naming its row: the data row of a file
        and its line, or the row of a table): an unknown trial, a line number
        that is not a whole number >= 0, a line past the trial's samples or
        a blank one, ``target <= origin``; a queries file that is empty,
        lacks a column or names one twice; fits that are not usable (see
        :mod:`modfit.routes`), or no fit at all of a queried condition.

    Warns
    -----
    RouteFallback
        Once, naming the subjects and conditions predicted with the
        condition's median fit.
    """
    import pandas as pd

    if isinstance(queries, str | Path):
        q = _read_query_file(queries)
    else:
        q = _queries_from_frame(queries)
    fitted = _read_fits(fits, model, source)
    # a folder: only the queried subjects' files are read
    names = {str(v).strip() for v in q.values["trial"] if not _blank(v)}
    subjects = {m.group(1) for m in map(_TRIAL_NAME.fullmatch, names) if m}
    where_trials, trials = _trials(folder_or_trials, subjects)

    n = len(q)
    trial_of: list[WalkwayTrial] = []
    origin = np.empty(n, dtype=np.int64)
    target = np.empty(n, dtype=np.int64)
    start = np.empty(n, dtype=np.int64)
    steps = np.empty(n, dtype=np.int64)
    for i, (name, o_cell, t_cell) in enumerate(
            zip(*(q.values[c] for c in QUERY_COLUMNS), strict=True)):
        where = q.where(i)
        text = "" if _blank(name) else str(name).strip()
        if not text:
            raise UserError(f"{where}: trial is empty; expected a file name without .data, "
                            "e.g. 31_10_3")
        trial = trials.get(text)
        if trial is None and isinstance(folder_or_trials, str | Path):
            trials = _trials(folder_or_trials)[1]  # every subject's, for the hint
        if trial is None:
            some = sorted(trials, key=lambda s: tuple(int(p) for p in s.split("_")))
            shown = ", ".join(some[:6]) + (f", ... ({len(some)} in all)" if len(some) > 6 else "")
            raise UserError(f"{where}: trial {text!r} is not in {where_trials}"
                            f"{did_you_mean(text, trials)}; its trials: {shown}")
        o = _line_number(o_cell, "origin", where)
        t = _line_number(t_cell, "target", where)
        if t <= o:
            raise UserError(f"{where}: target {t} is not after origin {o} (a route goes "
                            "forward: target > origin)")
        so = _sample(trial, o, "origin", where)
        st = _sample(trial, t, "target", where)
        trial_of.append(trial)
        origin[i], target[i], start[i], steps[i] = o, t, so, st - so

    # one fit per (subject, condition) queried
    chosen: dict[tuple[str, str], tuple[str, dict[str, float]]] = {}
    fallbacks: dict[tuple[str, str], list] = {}
    for i, trial in enumerate(trial_of):
        key = (_subject_key(trial.subject), trial.condition)
        if key in chosen:
            if key in fallbacks:
                fallbacks[key][1] += 1
            continue
        own = fitted.fits.get(key if fitted.by_condition else (key[0], None))
        if own is not None:
            chosen[key] = own
            continue
        group = fitted.group(trial.condition if fitted.by_condition else None)
        if group is None:
            have = fitted.conditions()
            raise UserError(
                f"{q.where(i)}: trial {trial.file.stem} is in condition {trial.condition!r}, "
                f"and no subject has a usable fit of {fitted.name!r} in that condition in "
                f"{fitted.source} (conditions fitted: {', '.join(have) or 'none'})")
        chosen[key] = group[:2]
        fallbacks[key] = [group, 1]
    if fallbacks:
        parts = [f"{s}@{c} -> {g[0]} (the median over {g[2]} subject(s); {k} queries)"
                 for (s, c), (g, k) in fallbacks.items()]
        shown = "; ".join(parts[:5]) + (f"; ... ({len(parts)} in all)" if len(parts) > 5 else "")
        warnings.warn(RouteFallback(
            f"no usable fit in {fitted.source} for {len(parts)} subject/condition pair(s), "
            f"predicted with the median of the subjects' fits (of the trial's condition): "
            f"{shown}"), stacklevel=2)

    # the rollouts: by trial and origin, each history cut once
    xz = np.empty((n, 2))
    labels = [""] * n
    order = sorted(range(n), key=lambda i: (id(trial_of[i]), start[i]))
    fit_of = {id(t): chosen[(_subject_key(t.subject), t.condition)] for t in trial_of}
    cut_key: tuple | None = None
    cut = None
    done: dict[tuple, np.ndarray] = {}
    for i in order:
        trial = trial_of[i]
        label, params = fit_of[id(trial)]
        labels[i] = label
        rkey = (id(trial), int(start[i]), int(steps[i]), label)
        if rkey not in done:
            if cut_key != rkey[:2]:
                cut_key, cut = rkey[:2], trial_up_to(trial, int(start[i]))
            try:
                route = np.asarray(fitted.model.predict_route(params, cut, int(start[i]),
                                                              int(steps[i])))
            except UserError as exc:  # e.g. a parameter outside its bounds
                raise UserError(f"{fitted.source}: fit {label} of {fitted.name!r}: {exc}")\
                    from None
            if route.shape != (steps[i] + 1, 2):
                raise ValueError(
                    f"model {fitted.name!r}: predict_route returned an array of shape "
                    f"{route.shape} for {steps[i]} steps; expected ({steps[i] + 1}, 2)")
            done[rkey] = route[-1]
        xz[i] = done[rkey]

    if q.frame is not None:
        table = q.frame.reset_index(drop=True).copy()
    else:
        table = pd.DataFrame({c: q.values[c] for c in q.columns})
    table["origin"] = origin
    table["target"] = target
    table["x"] = xz[:, 0]
    table["z"] = xz[:, 1]
    table["subject"] = [t.subject for t in trial_of]
    table["condition"] = [t.condition for t in trial_of]
    table["n_steps"] = steps
    table["fit"] = labels
    return table
