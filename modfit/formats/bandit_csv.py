"""Reader of a plain bandit CSV (one row per trial) with the user's own column names.

``read_bandit_csv(path, columns={"subject": "id", "choice": "arm", "reward": "win"})``
maps the user's columns onto the canonical log of one module, ``choice``, with
one state and as many actions as there are choice labels. ``episode`` (a block
or session column) is optional; without it each subject is one episode.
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

ROLES = ("subject", "episode", "choice", "reward")
REQUIRED_ROLES = ("subject", "choice", "reward")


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


def read_bandit_csv(
    path: str | os.PathLike, *, columns: dict[str, str] | str | None = None
) -> BehaviourLog:
    """Read a plain bandit CSV as a one-module canonical log.

    Parameters
    ----------
    path : path
        A CSV file with a header row.
    columns : dict or str, optional
        Role -> column name for ``subject``, ``choice``, ``reward`` and the
        optional ``episode``; default: columns named after the roles.

    Returns
    -------
    BehaviourLog
        Task ``"bandit"``, one module ``choice`` (one state, one action per
        choice label), the other columns as ``info_<column>``.

    Raises
    ------
    modfit.errors.LogFormatError
        For an empty file, a header without rows, a missing column, an
        empty or non-numeric cell, ragged rows, or fewer than two choice
        labels (naming the file's line and column).
    """
    path = str(path)
    mapping = parse_columns(columns)
    table = read_table(path, what="bandit CSV")
    cells, lines = table.cells, table.lines
    missing = [f"{r}={c}" for r, c in mapping.items() if c not in cells]
    if missing:
        raise LogFormatError(
            path,
            f"columns not found: {', '.join(missing)}; the file has {', '.join(cells)}",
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
    notes: list[str] = []
    subject = np.array([str(v) for v in cells[mapping["subject"]]], dtype=object)
    codes, labels = _choice_codes(raw["choice"], path, mapping["choice"], notes,
                                  table.header_line)
    reward = np.array([_as_float(v) for v in cells[mapping["reward"]]], dtype=np.float64)
    bad = np.flatnonzero(~np.isfinite(reward))
    if bad.size:
        raise LogFormatError(
            path, f"expected a finite number, got {cells[mapping['reward']][bad[0]]!r}",
            row=int(lines[bad[0]]), field=mapping["reward"],
        )
    subj_rank, order = factorize(subject)
    if np.any(np.diff(subj_rank) < 0):
        row = int(lines[np.flatnonzero(np.diff(subj_rank) < 0)[0] + 1])
        raise LogFormatError(path, "a subject's rows must be contiguous", row=row,
                             field=mapping["subject"])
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
        settings={"columns": mapping, "choice_labels": [str(x) for x in labels]},
        source=f"bandit-csv:{path}",
        notes=tuple(notes),
    )
    return BehaviourLog(steps, meta, path=path)


def _strip(cell: str | None) -> str:
    return "" if cell is None else cell.strip()


def _as_float(cell: str | None) -> float:
    """A reward cell as a number, NaN if it is not one (:func:`text_number`)."""
    num = None if cell is None else text_number(cell)
    return math.nan if num is None else num


def _choice_codes(values: np.ndarray, path: str, name: str, notes: list[str], header: int):
    labels = sorted(factorize(values)[1], key=_label_key)
    if len(labels) < 2:
        raise LogFormatError(
            path, f"only one choice label ({labels[0]!r}): a bandit needs at least two arms",
            row=header, field=name,
        )
    as_int = [_as_int(x) for x in labels]
    code = {label: i for i, label in enumerate(labels)}
    if not (all(v is not None for v in as_int) and as_int == list(range(len(labels)))):
        notes.append(
            f"{name}: labels mapped in sorted order: "
            + ", ".join(f"{label!r} -> {i}" for label, i in code.items())
        )
    return np.array([code[v] for v in values], dtype=np.int64), labels


def _as_int(x: str):
    try:
        f = float(x)
    except ValueError:
        return None
    return int(f) if f.is_integer() else None


def _label_key(x: str):
    v = _as_int(x)
    return (0, v, "") if v is not None else (1, 0, x)
