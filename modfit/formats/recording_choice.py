"""A choice task's recording read through a map: one message per choice -> a bandit log.

The map's ``[choices]`` names the topic and the field paths of the choice,
the reward and, optionally, the block and trial; ``[labels] subject`` where
the subject comes from (``docs/log-format.md``, "Foreign recordings"). The
messages become the cells of a table that
:func:`modfit.formats.bandit_csv.bandit_log` codes exactly as it codes a
plain bandit CSV (labels, arms, the trial order), each row named by its
message index.
"""

from __future__ import annotations

import numpy as np

from modfit.errors import LogFormatError
from modfit.formats.csv_table import CsvTable
from modfit.formats.foreign_mcap import PathError, as_number, get_path
from modfit.formats.recording_map import ChoiceMap
from modfit.formats.recording_source import (
    label_value,
    message_times,
    open_recording,
    recording_files,
)

__all__ = ["choice_log"]

_ROLE_OF = {"choice": "choice", "reward": "reward", "block": "episode", "trial": "trial"}


def _cell(value, what: str) -> str:
    if isinstance(value, bool) or not isinstance(value, str | int | float):
        raise PathError(f"{what}: expected a text or a number, found {type(value).__name__}")
    if isinstance(value, float):
        as_number(value, what)
        return str(int(value)) if value.is_integer() else repr(value)
    return str(value)


def _rows(path, m: ChoiceMap, allow_truncated: bool) -> tuple[dict[str, list[str]], list[str]]:
    rec = open_recording(path, m, allow_truncated)
    role = m.choices
    msgs = rec.topics[role.topic].messages
    if not msgs:
        raise LogFormatError(path, f"no messages on the choices topic {role.topic!r}",
                             field="choices.topic")
    times = message_times(rec, role)
    cells: dict[str, list[str]] = {"subject": [], **{k: [] for k in role.fields}}
    for k, msg in enumerate(msgs):
        for name, fpath in role.fields.items():
            try:
                v = get_path(msg, fpath)
                if name == "reward":
                    cells[name].append(repr(as_number(v, fpath)))
                else:
                    cells[name].append(_cell(v, fpath))
            except PathError as exc:
                raise LogFormatError(path, str(exc), row=k, field=fpath,
                                     unit=f"topic {role.topic!r} message") from None
        src = m.labels["subject"]
        cells["subject"].append(label_value(rec, src, int(times[k]) if src.topic else None,
                                       f"message {k}"))
    notes = [f"{path}: {rec.truncated}"] if rec.truncated else []
    return cells, notes


def choice_log(path, m: ChoiceMap, allow_truncated: bool, settings: dict):
    """The bandit log of a choice recording (or a folder of them) read through map ``m``."""
    from modfit.formats.bandit_csv import bandit_log
    all_cells: dict[str, list[str]] = {}
    lines: list[int] = []
    notes: list[str] = []
    for f in recording_files(path):
        cells, n = _rows(f, m, allow_truncated)
        notes.extend(n)
        for k, v in cells.items():
            all_cells.setdefault(k, []).extend(v)
        lines.extend(range(len(cells["subject"])))
    mapping = {"subject": "subject", **{_ROLE_OF[k]: k for k in m.choices.fields}}
    table = CsvTable({k: np.array(v, dtype=object) for k, v in all_cells.items()},
                     np.asarray(lines, dtype=np.int64), 0)
    return bandit_log(table, str(path), mapping, m.arms, source=f"recording:{path}",
                      settings=settings, notes=tuple(notes))
