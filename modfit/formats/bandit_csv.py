"""Reader of a plain bandit CSV (one row per trial) with the user's own column names.

``read_bandit_csv(path, columns={"subject": "id", "choice": "arm", "reward": "win"})``
maps the user's columns onto the canonical log of one module, ``choice``, with
one state and as many actions as there are choice labels. ``episode`` (a block
or session column) is optional; without it each subject is one episode.
``trial`` (or ``time``) is optional too: with it the rows are put in that order
within each subject and episode (subjects and episodes in the order they first
appear), and the log's notes say how many rows moved.

The arms can be declared (``arms=``: their number, or their labels in code
order). Labels outside the declaration are refused, naming the rows; without
one, labels that differ only in case or spaces (``L`` and ``l``) are refused
as two readings of one file. How the labels were coded is in the log's notes.
"""

from __future__ import annotations

import math
import os

import numpy as np

from modfit.agent.spec import ModuleSpec, index_within_runs
from modfit.errors import LogFormatError
from modfit.formats.csv_table import read_table
from modfit.formats.log import BehaviourLog, LogMeta
from modfit.formats.validate import factorize, text_number

ROLES = ("subject", "episode", "choice", "reward", "trial", "time")
REQUIRED_ROLES = ("subject", "choice", "reward")
ORDER_ROLES = ("trial", "time")
"""Roles that order the rows within a subject and episode (at most one of them)."""


def parse_columns(text: str | dict | None) -> dict[str, str]:
    """``"subject=id,choice=arm,reward=win"`` -> ``{"subject": "id", ...}``."""
    if text is None:
        return {r: r for r in REQUIRED_ROLES}
    if isinstance(text, dict):
        mapping = dict(text)
    else:
        mapping = {}
        for part in str(text).split(","):
            role, sep, col = part.partition("=")
            if not sep or not role.strip() or not col.strip():
                raise LogFormatError("--columns", f"{part!r}: expected ROLE=COLUMN")
            mapping[role.strip()] = col.strip()
    unknown = sorted(set(mapping) - set(ROLES))
    if unknown:
        raise LogFormatError(
            "--columns", f"unknown role(s) {unknown}; roles: {', '.join(ROLES)}"
        )
    for role in REQUIRED_ROLES:
        mapping.setdefault(role, role)
    return mapping


def parse_arms(text: str | int | list | tuple | None) -> int | tuple[str, ...] | None:
    """``"3"`` -> 3; ``"L,R"`` -> ``("L", "R")`` (the arms' labels, in code order)."""
    if text is None or isinstance(text, int) and not isinstance(text, bool):
        if text is not None and text < 2:
            raise LogFormatError("--arms", f"{text}: a bandit needs at least two arms")
        return text
    if isinstance(text, (list, tuple)):
        labels = tuple(str(x).strip() for x in text)
    else:
        t = str(text).strip()
        if t.isdigit():
            return parse_arms(int(t))
        labels = tuple(x.strip() for x in t.split(","))
    if len(labels) < 2 or any(not x for x in labels) or len(set(labels)) < len(labels):
        raise LogFormatError("--arms", f"{text!r}: expected a number of arms, or two or more "
                             "distinct labels separated by commas (e.g. L,R)")
    return labels


def read_bandit_csv(
    path: str | os.PathLike, *, columns: dict[str, str] | str | None = None,
    arms: int | str | tuple | list | None = None,
) -> BehaviourLog:
    """Read a plain bandit CSV as a one-module canonical log.

    Parameters
    ----------
    path : path
        A CSV file with a header row.
    columns : dict or str, optional
        Role -> column name for ``subject``, ``choice``, ``reward`` and the
        optional ``episode`` and ``trial`` (or ``time``); default: columns
        named after the roles.
    arms : int, str or sequence of str, optional
        The number of arms, or their labels in code order (``"L,R"``).

    Returns
    -------
    BehaviourLog
        Task ``"bandit"``, one module ``choice`` (one state, one action per
        choice label), the other columns as ``info_<column>``.

    Raises
    ------
    modfit.errors.LogFormatError
        For an empty file, a header without rows, a missing column, an
        empty or non-numeric cell, ragged rows, fewer than two choice labels,
        a label outside ``arms`` (or, without ``arms``, labels that differ
        only in case or spaces), a repeated or non-numeric trial number, or
        a subject's rows apart without a ``trial`` column to order them
        (naming the file's line and column).
    """
    path = str(path)
    mapping = parse_columns(columns)
    arms = parse_arms(arms)
    order_roles = [r for r in ORDER_ROLES if r in mapping]
    if len(order_roles) > 1:
        raise LogFormatError("--columns", "trial= and time= both order the rows: give one")
    table = read_table(path, what="bandit CSV")
    return bandit_log(table, path, mapping, arms, source=f"bandit-csv:{path}")


def bandit_log(table, path: str, mapping: dict[str, str], arms, *, source: str,
               settings: dict | None = None, notes: tuple[str, ...] = ()) -> BehaviourLog:
    """The one-module bandit log of a table of cells (a CSV's, or a recording's messages).

    ``table`` is a :class:`~modfit.formats.csv_table.CsvTable` (cells as text,
    ``lines`` naming each row in errors); ``mapping`` and ``arms`` as
    :func:`parse_columns` and :func:`parse_arms` give them.
    """
    order_roles = [r for r in ORDER_ROLES if r in mapping]
    cells, lines = table.cells, table.lines
    missing = [f"{r}={c}" for r, c in mapping.items() if c not in cells]
    if missing:
        raise LogFormatError(
            path,
            f"columns not found: {', '.join(missing)}; the file has {', '.join(cells)} "
            "(name them with --columns ROLE=COLUMN,..., roles "
            f"{', '.join(ROLES)}; columns= in Python)",
            row=table.header_line,
        )
    raw = {role: np.array([_strip(v) for v in cells[col]], dtype=object)
           for role, col in mapping.items()}
    for role, col in mapping.items():
        empty = np.flatnonzero(raw[role] == "")
        if empty.size:
            raise LogFormatError(
                path, f"empty {role} value", row=int(lines[empty[0]]), field=col
            )
    notes_: list[str] = list(notes)
    if order_roles:
        perm = _row_order(cells, lines, mapping, order_roles[0], path, notes_)
        cells = {k: v[perm] for k, v in cells.items()}
        lines = lines[perm]
        raw = {role: v[perm] for role, v in raw.items()}
    subject = np.array([str(v) for v in cells[mapping["subject"]]], dtype=object)
    codes, labels = _choice_codes(raw["choice"], path, mapping["choice"], notes_,
                                  table.header_line, lines, arms)
    reward = np.array([_as_float(v) for v in cells[mapping["reward"]]], dtype=np.float64)
    bad = np.flatnonzero(~np.isfinite(reward))
    if bad.size:
        raise LogFormatError(
            path, f"expected a finite number, got {cells[mapping['reward']][bad[0]]!r}",
            row=int(lines[bad[0]]), field=mapping["reward"],
        )
    subj_rank, order = factorize(subject)
    if np.any(np.diff(subj_rank) < 0):
        i = int(np.flatnonzero(np.diff(subj_rank) < 0)[0] + 1)
        raise LogFormatError(
            path, f"a subject's rows must be contiguous: subject {subject[i]!r} comes back "
            "after other subjects' rows; sort the file by subject (and trial), or name its "
            "trial column in --columns (trial=COLUMN) to have the rows put in order",
            row=int(lines[i]), field=mapping["subject"])
    _check_unmapped_order(cells, lines, subject, mapping, path)
    n = len(subject)
    starts = np.ones(n, dtype=bool)
    starts[1:] = subject[1:] != subject[:-1]
    episode = np.zeros(n, dtype=np.int64)
    if "episode" in mapping:
        ep_raw = cells[mapping["episode"]]
        bounds = [*np.flatnonzero(starts), n]
        for a, b in zip(bounds[:-1], bounds[1:], strict=True):
            episode[a:b] = factorize(ep_raw[a:b])[0]
            back = np.flatnonzero(np.diff(episode[a:b]) < 0)
            if back.size:
                raise LogFormatError(path, "an episode's rows must be contiguous",
                                     row=int(lines[a + back[0] + 1]), field=mapping["episode"])
        starts[1:] |= episode[1:] != episode[:-1]
    steps = {
        "subject": subject,
        "episode": episode,
        "step": index_within_runs(starts),
        "active": np.full(n, "choice", dtype=object),
        "action": codes,
        "reward": reward,
        "state_choice": np.zeros(n, dtype=np.int64),
    }
    used = set(mapping.values())
    steps.update((f"info_{col}", values) for col, values in cells.items() if col not in used)
    meta = LogMeta(
        task="bandit",
        modules=(ModuleSpec("choice", 1, len(labels)),),
        shared_actions=True,
        settings={"columns": mapping, "choice_labels": [str(x) for x in labels],
                  **(settings or {})},
        source=source,
        notes=tuple(notes_),
    )
    return BehaviourLog(steps, meta, path=path)


def _strip(cell: str | None) -> str:
    return "" if cell is None else cell.strip()


def _as_float(cell: str | None) -> float:
    """A reward cell as a number, NaN if it is not one (:func:`text_number`)."""
    num = None if cell is None else text_number(cell)
    return math.nan if num is None else num


def _choice_codes(values: np.ndarray, path: str, name: str, notes: list[str], header: int,
                  lines: np.ndarray, arms=None):
    found = factorize(values)[1]
    if isinstance(arms, tuple):
        labels = list(arms)
        extra = [x for x in found if x not in arms]
        if extra:
            raise LogFormatError(
                path, "choice labels outside the declared arms "
                f"({', '.join(map(repr, arms))}): " + _label_rows(values, extra, lines)
                + _case_hint(extra, arms), row=int(lines[np.flatnonzero(values == extra[0])[0]]),
                field=name)
    else:
        labels = sorted(found, key=_label_key)
        if arms is None:
            _refuse_near_duplicates(labels, values, lines, path, name)
        elif len(labels) != arms:
            raise LogFormatError(
                path, f"{len(labels)} choice labels where {arms} arms were declared: "
                + _label_rows(values, labels, lines)
                + "; declare the labels themselves with --arms (e.g. L,R)",
                row=header, field=name)
    if len(labels) < 2:
        raise LogFormatError(
            path, f"only one choice label ({labels[0]!r}): a bandit needs at least two arms",
            row=header, field=name,
        )
    as_int = [_as_int(x) for x in labels]
    code = {label: i for i, label in enumerate(labels)}
    if not (all(v is not None for v in as_int) and as_int == list(range(len(labels)))):
        how = "as declared" if isinstance(arms, tuple) else "in sorted order"
        notes.append(
            f"{name}: labels coded {how}: "
            + ", ".join(f"{label!r} -> {i}" for label, i in code.items())
        )
    return np.array([code[v] for v in values], dtype=np.int64), labels


def _label_rows(values: np.ndarray, labels, lines: np.ndarray) -> str:
    """``'l' (1 row: line 5), 'L' (747 rows: lines 2, 3, 4, ...)``."""
    out = []
    for x in labels:
        at = lines[np.flatnonzero(values == x)]
        shown = ", ".join(str(int(v)) for v in at[:3]) + (", ..." if len(at) > 3 else "")
        out.append(f"{x!r} ({len(at)} row{'s' if len(at) != 1 else ''}: "
                   f"line{'s' if len(at) != 1 else ''} {shown})")
    return ", ".join(out)


def _fold(x: str) -> str:
    return "".join(x.split()).casefold()


def _case_hint(extra, arms) -> str:
    near = {x: a for x in extra for a in arms if _fold(x) == _fold(a)}
    return "".join(f"; {x!r} differs from the arm {a!r} only in case or spaces"
                   for x, a in near.items())


def _refuse_near_duplicates(labels, values, lines, path, name) -> None:
    """Labels equal but for case and spaces: one arm mistyped, or two arms? Refuse."""
    groups: dict[str, list[str]] = {}
    for x in labels:
        groups.setdefault(_fold(x), []).append(x)
    for same in groups.values():
        if len(same) > 1:
            raise LogFormatError(
                path, "choice labels that differ only in case or spaces: "
                + _label_rows(values, same, lines) + "; one arm mistyped, or different arms? "
                "Correct the file, or declare the arms with --arms (e.g. --arms "
                + ",".join(sorted({x for x in labels if x not in same[1:]}, key=_label_key))
                + "; arms= in Python)",
                row=int(lines[np.flatnonzero(values == same[-1])[0]]), field=name)


def _row_order(cells, lines, mapping, role, path, notes) -> np.ndarray:
    """The row order: subjects, then episodes, as they first appear; then the ``role`` column.

    Refuses a trial number that is not a number or repeats within a subject and episode.
    """
    col = mapping[role]
    t = np.array([_as_float(v) for v in cells[col]], dtype=np.float64)
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        raise LogFormatError(path, f"expected a {role} number, got {cells[col][bad[0]]!r}",
                             row=int(lines[bad[0]]), field=col)
    subj = np.array([str(v) for v in cells[mapping["subject"]]], dtype=object)
    s_rank = factorize(subj)[0]  # codes by first appearance
    e_rank = (factorize(np.array([f"{a}\x00{b}" for a, b in zip(
        subj, cells[mapping["episode"]], strict=True)], dtype=object))[0]
        if "episode" in mapping else np.zeros(len(t), dtype=np.int64))
    perm = np.lexsort((np.arange(len(t)), t, e_rank, s_rank))
    same = np.flatnonzero((np.diff(s_rank[perm]) == 0) & (np.diff(e_rank[perm]) == 0)
                          & (np.diff(t[perm]) == 0))
    if same.size:
        a, b = perm[same[0]], perm[same[0] + 1]
        raise LogFormatError(
            path, f"{role} {cells[col][b]!r} of subject {subj[b]!r} repeats (also on line "
            f"{int(lines[a])}): a {role} column must number each row of a subject"
            + (" and episode" if "episode" in mapping else "") + " once",
            row=int(lines[b]), field=col)
    moved = int((perm != np.arange(len(t))).sum())
    if moved:
        notes.append(f"rows put in {role} order ({col}) within each subject"
                     + (" and episode" if "episode" in mapping else "")
                     + f": {moved} of {len(t)} rows moved")
    return perm


def _check_unmapped_order(cells, lines, subject, mapping, path) -> None:
    """A column named like a trial counter but not mapped must not run backwards."""
    used = set(mapping.values())
    for col in cells:
        if col in used or col.strip().casefold() not in ("trial", "trials", "time", "t"):
            continue
        t = np.array([_as_float(v) for v in cells[col]], dtype=np.float64)
        if not np.all(np.isfinite(t)):
            continue
        back = np.flatnonzero((np.diff(t) < 0) & (subject[1:] == subject[:-1]))
        if "episode" in mapping and back.size:
            ep = cells[mapping["episode"]]
            back = back[ep[back + 1] == ep[back]]
        if back.size:
            i = int(back[0] + 1)
            raise LogFormatError(
                path, f"column {col!r} runs backwards within subject {subject[i]!r} "
                f"({cells[col][i - 1]} then {cells[col][i]}): the rows are out of order, or "
                "its numbers restart in each block. Name it in --columns (trial="
                f"{col}) to have the rows put in order, and the block column (episode=COLUMN) "
                "if there is one; or sort the file", row=int(lines[i]), field=col)


def _as_int(x: str):
    try:
        f = float(x)
    except ValueError:
        return None
    return int(f) if f.is_integer() else None


def _label_key(x: str):
    v = _as_int(x)
    return (0, v, "") if v is not None else (1, 0, x)
