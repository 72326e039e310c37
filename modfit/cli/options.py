"""Parsing helpers shared by the sub-commands: ``name=value`` lists and outputs."""

from __future__ import annotations

import ast
from pathlib import Path

from modfit.errors import UserError


def parse_assignments(items, what: str = "--param", numeric: bool = True) -> dict:
    """``["alpha=0.3", "beta=0.1"]`` -> ``{"alpha": 0.3, "beta": 0.1}``."""
    out = {}
    for item in items or []:
        for part in split_top_level(str(item)) if numeric else [item]:
            if not part.strip():
                continue
            name, sep, value = part.partition("=")
            name = name.strip()
            if not sep or not name or not value.strip():
                raise UserError(f"{what} {part!r}: expected NAME=VALUE")
            out[name] = parse_value(value.strip(), f"{what} {name}") if numeric else value.strip()
    return out


def split_top_level(text: str, sep: str = ",") -> list[str]:
    """Split on ``sep`` outside brackets: ``"a=1,b=[2,3]"`` -> ``["a=1", "b=[2,3]"]``."""
    parts, depth, start = [], 0, 0
    for i, ch in enumerate(text):
        if ch in "([{":
            depth += 1
        elif ch in ")]}":
            depth -= 1
        elif ch == sep and depth == 0:
            parts.append(text[start:i])
            start = i + 1
    parts.append(text[start:])
    return parts


def parse_value(text: str, where: str):
    """A number, a boolean, a list of numbers or a plain word."""
    lowered = text.lower()
    if lowered in ("true", "false"):
        return lowered == "true"
    try:
        value = ast.literal_eval(text)
    except (ValueError, SyntaxError):
        return text
    if isinstance(value, int | float | tuple | list):
        return value
    raise UserError(f"{where}: cannot use {text!r} as a value")


def output_path(path: str, force: bool = False, suffixes=(".csv", ".mcap")) -> Path:
    """Check an output path: known suffix, parent folder exists, no silent overwrite."""
    p = Path(path)
    if suffixes and p.suffix.lower() not in suffixes:
        raise UserError(f"--out {path}: expected a file ending in {' or '.join(suffixes)}")
    if not p.parent.exists():
        raise UserError(f"--out {path}: folder {p.parent} does not exist")
    if p.exists() and not force:
        raise UserError(f"--out {path} exists; pass --force to replace it")
    return p


COLUMNS_HELP = ("plain bandit CSV: subject=COL,episode=COL,choice=COL,reward=COL[,trial=COL] "
                "(trial, or time, puts the rows in order)")
ARMS_HELP = ("plain bandit CSV: the number of arms, or their labels in code order (L,R); "
             "other labels are refused")


def add_bandit_csv_options(p) -> None:
    """``--columns`` and ``--arms``: how to read a plain bandit CSV (for every command that
    reads a log)."""
    p.add_argument("--columns", default=None, help=COLUMNS_HELP)
    p.add_argument("--arms", default=None, help=ARMS_HELP)


MAP_HELP = ("read IN, a foreign MCAP recording (ROS 2, Foxglove protobuf, JSON) or a folder "
            "of them, through this map (TOML: which topics and field paths give what; "
            "docs/log-format.md, 'Foreign recordings'; ROS 2 and protobuf need "
            "modfit[recordings])")


def add_map_option(p, allow_truncated: bool = False) -> None:
    """``--map MAP.toml`` (and, where the command has none, ``--allow-truncated``)."""
    p.add_argument("--map", metavar="MAP.toml", default=None, help=MAP_HELP)
    if allow_truncated:
        p.add_argument("--allow-truncated", action="store_true",
                       help="with --map: a recording cut short (no MCAP footer) is read up to "
                       "the cut (with a note) instead of refused")


def read_input_log(path, *, fmt: str | None = None, columns=None, arms=None, map_path=None,
                   **options):
    """The log at ``path``: a foreign recording through ``map_path``, a plain bandit CSV with
    ``columns``/``arms`` (or ``fmt`` ``bandit-csv``), any other format as detected (or
    ``fmt``). How a bandit CSV's labels were coded and rows ordered is printed to stderr."""
    import sys

    from modfit.formats import read_log

    if map_path is not None:
        if columns is not None or arms is not None or fmt not in (None, "mcap"):
            raise UserError("--map reads a foreign MCAP recording: drop --columns, --arms and "
                            "--from/--format")
        from modfit.formats.recording_log import read_recording

        log = read_recording(path, map_path, allow_truncated=bool(options.get("allow_truncated")))
        for note in log.meta.notes:
            if "truncated" in note or "not steps" in note:
                print(f"{path}: {note}", file=sys.stderr)
        return log

    if columns is not None or arms is not None or fmt == "bandit-csv":
        if fmt not in (None, "bandit-csv"):
            raise UserError(f"--columns and --arms are for a plain bandit CSV, not {fmt!r}")
        from modfit.formats.bandit_csv import read_bandit_csv

        log = read_bandit_csv(path, columns=columns, arms=arms)
        for note in log.meta.notes:
            print(f"{path}: {note}", file=sys.stderr)
        return log
    return read_log(path, format=fmt, **options)
