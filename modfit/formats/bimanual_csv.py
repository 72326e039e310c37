"""Reader of human bimanual choice data (one CSV row per trial).

Each trial, the left hand and the right hand each choose one of two
options. Feedback is either separate per hand (``reward_left``,
``reward_right``: condition ``"separate"``) or one summed number
(``reward``: condition ``"summed"``). The canonical log has two modules,
``left`` and ``right``, each with one state and two actions.
"""

from __future__ import annotations

import os

import numpy as np
import pandas as pd

from modfit.agent.spec import ModuleSpec, index_within_runs
from modfit.errors import LogFormatError
from modfit.formats.csv_log import infer_text_column
from modfit.formats.csv_table import read_table
from modfit.formats.log import BehaviourLog, LogMeta

REQUIRED = ("subject", "trial", "choice_left", "choice_right")
KNOWN = (*REQUIRED, "reward", "reward_left", "reward_right", "block", "session")


def _choice_codes(
    s: pd.Series, name: str, path: str, notes: list[str], lines: np.ndarray, header: int
) -> np.ndarray:
    miss = s.isna().to_numpy()
    bad = np.flatnonzero(miss)
    if bad.size:
        raise LogFormatError(
            path, "expected a choice, found an empty cell", row=int(lines[bad[0]]), field=name
        )
    labels = pd.unique(s.to_numpy(dtype=object))
    numeric = pd.to_numeric(pd.Series(labels, dtype=object), errors="coerce")
    if not numeric.isna().any():
        order = sorted(labels, key=lambda x: float(x))
        as_numbers = {float(x) for x in labels}
    else:
        order = sorted(labels)
        as_numbers = set()
    if len(order) > 2:
        raise LogFormatError(
            path,
            f"expected two choice labels (0/1, or two others such as A/B), found {len(order)}: "
            + ", ".join(repr(x) for x in order[:10]),
            field=name,
            row=int(lines[np.flatnonzero(s.to_numpy(dtype=object) == order[2])[0]]),
        )
    if as_numbers <= {0.0, 1.0} and as_numbers:
        mapping = {x: int(float(x)) for x in order}
    elif len(order) == 2:
        mapping = {x: i for i, x in enumerate(order)}
        notes.append(f"{name}: labels mapped in sorted order, {order[0]!r} -> 0, {order[1]!r} -> 1")
    else:
        raise LogFormatError(
            path,
            f"only one choice label, {order[0]!r}: cannot tell which option it is; "
            "code the choices as 0/1",
            field=name,
            row=header,
        )
    return s.map(mapping).to_numpy(dtype=np.int64)


def _numbers(s: pd.Series, name: str, path: str, lines: np.ndarray) -> np.ndarray:
    num = pd.to_numeric(s, errors="coerce").to_numpy(dtype=np.float64, na_value=np.nan)
    bad = np.flatnonzero(~np.isfinite(num))
    if bad.size:
        i = int(bad[0])
        found = "an empty cell" if pd.isna(s.iloc[i]) else repr(s.iloc[i])
        raise LogFormatError(
            path, f"expected a finite number, found {found}", row=int(lines[i]), field=name
        )
    return num


def read_bimanual_csv(
    path: str | os.PathLike, *, columns: dict[str, str] | None = None
) -> BehaviourLog:
    """Read human bimanual choices into a canonical log.

    Parameters
    ----------
    path : str or os.PathLike
        A CSV file with columns ``subject, trial, choice_left,
        choice_right`` and either ``reward_left, reward_right`` (separate
        feedback) or ``reward`` (summed feedback); optionally ``block`` or
        ``session`` (one episode per value; else one episode per subject).
        Other columns are kept as ``info_<column>``.
    columns : dict, optional
        The file's names for these columns, ``{canonical: in_file}``, e.g.
        ``{"subject": "participant", "choice_left": "L"}``.

    Returns
    -------
    BehaviourLog
        Task ``"bimanual"``, modules ``left`` and ``right`` (1 state, 2
        actions each), separate actions, condition ``"separate"`` or
        ``"summed"``, ``reward`` the total, ``reward_left``/``reward_right``
        when given, the trial number as ``info_trial``.

    Raises
    ------
    modfit.errors.LogFormatError
        For a missing column, an empty or non-numeric cell, trials that do
        not increase within a subject, or more than two choice labels.

    Notes
    -----
    Choices coded 0/1 are kept. Any other pair of labels (``A/B``, ``1/2``,
    ``L/R``) is mapped to 0/1 in sorted order (numbers numerically), and the
    mapping is written to ``meta.notes``.
    """
    path = os.fspath(path)
    table = read_table(path, what="bimanual CSV")
    df, lines, header = table.frame, table.lines, table.header_line
    df.columns = [str(c).strip() for c in df.columns]
    if columns:
        unknown = sorted(set(columns) - set(KNOWN))
        if unknown:
            raise LogFormatError(
                path, f"columns= names unknown fields {unknown}; known: {', '.join(KNOWN)}"
            )
        absent = [v for v in columns.values() if v not in df.columns]
        if absent:
            raise LogFormatError(
                path, f"columns= refers to {absent}, not in the file", row=header, field=absent[0]
            )
        df = df.rename(columns={v: k for k, v in columns.items()})
    for name in REQUIRED:
        if name not in df.columns:
            raise LogFormatError(
                path,
                f"required column {name!r} is missing (found: {', '.join(df.columns)})",
                row=header,
                field=name,
            )
    has_lr = [c in df.columns for c in ("reward_left", "reward_right")]
    if any(has_lr) and not all(has_lr):
        missing = "reward_right" if has_lr[0] else "reward_left"
        raise LogFormatError(
            path,
            f"separate feedback needs both reward_left and reward_right; {missing!r} is missing",
            row=header,
            field=missing,
        )
    separate = all(has_lr)
    if not separate and "reward" not in df.columns:
        raise LogFormatError(
            path,
            "expected reward_left and reward_right (separate feedback) or reward (summed feedback)",
            row=header,
            field="reward",
        )

    subj = df["subject"]
    bad = np.flatnonzero(subj.isna().to_numpy())
    if bad.size:
        raise LogFormatError(
            path,
            "expected a subject, found an empty cell",
            row=int(lines[bad[0]]),
            field="subject",
        )
    trial = _numbers(df["trial"], "trial", path, lines)
    codes, _ = pd.factorize(subj)
    # rows of one subject in file order; subjects in order of first appearance
    order = np.argsort(codes, kind="stable")
    sc, tr = codes[order], trial[order]
    same = np.r_[False, sc[1:] == sc[:-1]]
    bad = np.flatnonzero(same & np.r_[False, tr[1:] <= tr[:-1]])
    if bad.size:
        i = int(order[bad[0]])
        prev = int(order[bad[0] - 1])
        raise LogFormatError(
            path,
            f"trials of subject {subj.iloc[i]!r} must increase: trial {df['trial'].iloc[i]} "
            f"comes after trial {df['trial'].iloc[prev]} (line {lines[prev]})",
            row=int(lines[i]),
            field="trial",
        )

    notes: list[str] = []
    left = _choice_codes(df["choice_left"], "choice_left", path, notes, lines, header)
    right = _choice_codes(df["choice_right"], "choice_right", path, notes, lines, header)
    if separate:
        r_left = _numbers(df["reward_left"], "reward_left", path, lines)
        r_right = _numbers(df["reward_right"], "reward_right", path, lines)
        total = (
            _numbers(df["reward"], "reward", path, lines)
            if "reward" in df.columns
            else r_left + r_right
        )
    else:
        total = _numbers(df["reward"], "reward", path, lines)

    ep_col = "block" if "block" in df.columns else "session" if "session" in df.columns else None
    if ep_col is None:
        episode = np.zeros(len(df), dtype=np.int64)
    else:
        blocks = df[ep_col]
        bad = np.flatnonzero(blocks.isna().to_numpy())
        if bad.size:
            raise LogFormatError(
                path,
                f"expected a {ep_col}, found an empty cell",
                row=int(lines[bad[0]]),
                field=ep_col,
            )
        episode = np.zeros(len(df), dtype=np.int64)
        b_sorted = blocks.to_numpy(dtype=object)[order]
        change = np.r_[False, same[1:] & (b_sorted[1:] != b_sorted[:-1])]
        ep_sorted = np.cumsum(change) - np.maximum.accumulate(np.where(~same, np.cumsum(change), 0))
        episode[order] = ep_sorted
        # a block value seen again after another block: not contiguous
        seen = pd.DataFrame({"s": sc, "b": b_sorted, "e": ep_sorted}).drop_duplicates(
            ["s", "b", "e"]
        )
        dup = seen.duplicated(["s", "b"], keep="first").to_numpy()
        if dup.any():
            j = int(seen.index[np.flatnonzero(dup)[0]])
            i = int(order[j])
            raise LogFormatError(
                path,
                f"{ep_col} {blocks.iloc[i]!r} of subject {subj.iloc[i]!r} appears again after "
                f"another {ep_col}; the trials of a {ep_col} must be contiguous",
                row=int(lines[i]),
                field=ep_col,
            )
        notes.append(f"episodes: one per {ep_col}, numbered 0, 1, ... in order of appearance")

    starts = np.r_[True, (sc[1:] != sc[:-1]) | (episode[order][1:] != episode[order][:-1])]
    step_sorted = index_within_runs(starts)
    condition = "separate" if separate else "summed"
    out = {
        "subject": subj.to_numpy(dtype=object)[order],
        "episode": episode[order],
        "step": step_sorted,
        "condition": np.full(len(order), condition, dtype=object),
        "active": np.full(len(order), "left|right", dtype=object),
        "action_left": left[order],
        "action_right": right[order],
        "state_left": np.zeros(len(order), dtype=np.int64),
        "state_right": np.zeros(len(order), dtype=np.int64),
        "reward": total[order],
    }
    if separate:
        out["reward_left"] = r_left[order]
        out["reward_right"] = r_right[order]
    steps = pd.DataFrame(out)
    steps["info_trial"] = infer_text_column(df["trial"].iloc[order].reset_index(drop=True))
    used = {*KNOWN} - {"block", "session"} | {ep_col}
    for c in df.columns:
        if c in used:
            continue
        steps[f"info_{c}"] = infer_text_column(df[c].iloc[order].reset_index(drop=True))
    if ep_col is not None:
        steps[f"info_{ep_col}"] = infer_text_column(df[ep_col].iloc[order].reset_index(drop=True))
    meta = LogMeta(
        task="bimanual",
        modules=(ModuleSpec("left", 1, 2), ModuleSpec("right", 1, 2)),
        shared_actions=False,
        settings={"feedback": condition},
        source=f"bimanual-csv:{os.path.basename(path)}",
        notes=tuple(notes),
    )
    return BehaviourLog(steps, meta, path=path)
