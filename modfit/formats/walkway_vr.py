"""Reader of the human walkway VR trajectories (Zhang et al. 2018).

The files (``subjSS/SS_TRIAL_TASK.data``, one line per sample,
``t # x,z,heading # targets # obstacles # waypoints # elevator``) are
described in the data folder's README. :func:`read_walkway_vr` turns them
into a :class:`modfit.formats.BehaviourLog` with one episode per trial and
one step per sample that has a next sample; ``docs/walkway.md`` lists the
columns.

Conventions
-----------
Positions stay the files' ``(x, z)``. The files' heading is clockwise from
``+z`` (Unity); it is converted to modfit's convention (counter-clockwise
from ``+x``, :mod:`modfit.tasks.walkway_geometry`): ``heading = 90 - vr``.
The movement direction of step ``t`` is the direction of the displacement
from sample ``t`` to ``t + 1``. Module angles and the action are relative to
the *previous* movement direction (``t - 1 -> t``), or to the heading at a
trial's first step, where there is none.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import pandas as pd

from modfit.agent.spec import ModuleSpec
from modfit.errors import LogFormatError
from modfit.formats.csv_table import read_text
from modfit.tasks.walkway import OBSTACLE_RADIUS, PATH_WIDTH, TARGET_RADIUS
from modfit.tasks.walkway_geometry import (
    FOV_HALF_DEG,
    N_STATES,
    PATH_ANGLE_HALF_DEG,
    nearest_object_kernel,
    nearest_path_kernel,
    state_index_scalar,
    wrap_deg,
)

__all__ = [
    "CANDIDATE_TURNS_DEG",
    "CONDITIONS",
    "MODULES",
    "PATH_LOOKAHEAD",
    "read_walkway_vr",
    "turn_to_action",
    "walkway_frame",
    "walkway_vr_frame",
]

MODULES = ("target", "obstacle", "path")
CANDIDATE_TURNS_DEG = np.arange(-7, 9) * 22.5
"""The 16 candidate turns, -157.5 .. 180 degrees at 22.5 degree steps (action 0..15)."""
CANDIDATE_TURNS_DEG.setflags(write=False)
CONDITIONS = {
    1: ("none", ("path",)),
    2: ("obst", ("path", "obstacle")),
    3: ("targ", ("path", "target")),
    4: ("both", ("path", "obstacle", "target")),
}
"""TASK code of a file name -> (condition name, instructed modules)."""
PATH_LOOKAHEAD = 0.5
"""The path angle is to the centre-line point this far past the nearest one (as the task)."""

_NAME = re.compile(r"^(\d+)_(\d+)_(\d+)\.data$")
_FIELDS = ("t", "x,z,heading", "targets", "obstacles", "waypoints", "elevator")


def turn_to_action(turn_deg):
    """Index (0..15) of the candidate turn nearest to each turn in degrees.

    Turns are wrapped to ``(-180, 180]`` first; -180 counts as 180 (action 15).
    """
    t = np.asarray(wrap_deg(turn_deg), dtype=float)
    k = np.rint(t / 22.5).astype(np.int64)
    k = np.where(k <= -8, 8, k)
    out = k + 7
    return out if out.ndim else int(out)


def _find_files(path: Path) -> list[Path]:
    if path.is_file():
        return [path]
    if not path.is_dir():
        raise LogFormatError(
            path,
            "no such file or folder; expected a walkway-vr folder, a "
            "subjSS folder or one SS_TRIAL_TASK.data file",
        )
    files = sorted(path.glob("*.data"))
    if not files:
        files = sorted(path.glob("*/*.data"))
    if not files:
        raise LogFormatError(
            path,
            f"no .data files found in {path} or its subfolders ({path}/*/*.data); "
            "expected subjSS/SS_TRIAL_TASK.data files",
        )
    return files


def _pairs(text: str, path: Path, line: int, fld: str) -> np.ndarray:
    body = text.strip()
    if body and not body.endswith(";"):
        raise LogFormatError(
            path,
            f"expected 'x,z' pairs each ending in ';', found {_short(body)!r} without the final "
            "';' (a cut line?)",
            row=line,
            field=fld,
        )
    parts = body.split(";")[:-1] if body else []
    out = np.empty((len(parts), 2))
    for k, p in enumerate(parts):
        out[k] = _point(p, path, line, fld)
    return out


def _point(text: str, path: Path, line: int, fld: str) -> tuple[float, float]:
    """One ``x,z`` point of finite numbers."""
    xy = text.split(",")
    try:
        if len(xy) != 2:
            raise ValueError
        x, z = float(xy[0]), float(xy[1])
    except ValueError:
        raise LogFormatError(
            path,
            f"expected a point 'x,z' of two numbers, found {_short(text)!r}",
            row=line,
            field=fld,
        ) from None
    if not (math.isfinite(x) and math.isfinite(z)):
        raise LogFormatError(
            path, f"coordinates must be finite numbers, found {text!r}", row=line, field=fld
        )
    return x, z


def _short(text: str, n: int = 40) -> str:
    return text if len(text) <= n else "..." + text[-n:]


def _read_lines(path: Path) -> list[tuple[int, str]]:
    """The non-blank lines of a .data file with their numbers; a cut last line is refused."""
    lines = read_text(str(path)).split("\n")
    last = lines.pop()  # what follows the last line break: empty unless the file was cut
    if last.strip():
        raise LogFormatError(
            path,
            "the last line does not end with a line break: the file looks cut off mid-line "
            "(every line of a recording ends with one)",
            row=len(lines) + 1,
        )
    return [(k, raw.rstrip("\r")) for k, raw in enumerate(lines, start=1) if raw.strip()]


def _read_trial(path: Path) -> dict:
    """Parse one .data file into arrays: every field of every line is checked.

    Errors name the line and field.
    """
    samples: list[tuple] = []
    for line_no, raw in _read_lines(path):
        fields = raw.split("#")
        if len(fields) != len(_FIELDS):
            raise LogFormatError(
                path,
                f"expected {len(_FIELDS)} fields separated by '#' "
                f"({' # '.join(_FIELDS)}), found {len(fields)}",
                row=line_no,
            )
        try:
            t = int(fields[0])
        except ValueError:
            raise LogFormatError(
                path,
                f"expected an integer step index, found {fields[0]!r}",
                row=line_no,
                field="t",
            ) from None
        expected_t = samples[-1][1] + 1 if samples else 0
        if t != expected_t:
            raise LogFormatError(
                path,
                f"expected step index {expected_t} (indices count 0, 1, 2, ... line by "
                f"line), found {t}",
                row=line_no,
                field="t",
            )
        pose = fields[1].split(",")
        try:
            if len(pose) != 3:
                raise ValueError
            x, z, h = (float(v) for v in pose)
            if not (math.isfinite(x) and math.isfinite(z) and math.isfinite(h)):
                raise ValueError
        except ValueError:
            raise LogFormatError(
                path,
                f"expected three numbers 'x,z,heading', found {fields[1]!r}",
                row=line_no,
                field="x,z,heading",
            ) from None
        targets = _pairs(fields[2], path, line_no, "targets")
        obstacles = _pairs(fields[3], path, line_no, "obstacles")
        waypoints = _pairs(fields[4], path, line_no, "waypoints")
        if waypoints.shape[0] < 2:
            raise LogFormatError(
                path, "expected at least 2 waypoints", row=line_no, field="waypoints"
            )
        _point(fields[5].strip(), path, line_no, "elevator")
        samples.append((line_no, t, x, z, h, targets, obstacles, waypoints))
    if len(samples) < 2:
        raise LogFormatError(path, f"a trial needs at least 2 samples, found {len(samples)}")
    return {"samples": samples}


def _trial_rows(
    samples: list[tuple],
    subject: str,
    episode: int,
    trial: int,
    task: int,
    path_width: float,
    lookahead: float,
) -> tuple[dict, int]:
    cond, active_mods = CONDITIONS[task]
    n = len(samples) - 1
    xs = np.array([s[2] for s in samples])
    zs = np.array([s[3] for s in samples])
    heading = 90.0 - np.array([s[4] for s in samples])
    heading = np.asarray(wrap_deg(heading))
    dx, dz = np.diff(xs), np.diff(zs)
    step_len = np.hypot(dx, dz)
    still = step_len < 1e-9
    move = np.degrees(np.arctan2(dz, dx))
    # reference direction of each step: the previous movement direction (the heading
    # at the first step); a step without displacement keeps the reference direction.
    ref = np.empty(n)
    prev = np.full(n, np.nan)
    cur = heading[0]
    for t in range(n):
        ref[t] = cur
        if t > 0:
            prev[t] = cur
        if still[t]:
            move[t] = cur
        cur = move[t]
    turn = np.asarray(wrap_deg(move - ref))
    cols: dict[str, list] = {
        k: []
        for k in (
            "d_target",
            "angle_target",
            "d_obstacle",
            "angle_obstacle",
            "d_path",
            "angle_path",
            "s_target",
            "s_obstacle",
            "s_path",
            "n_targets",
            "n_obstacles",
        )
    }
    half = path_width / 2.0
    # The files list the waypoints in one order, but every other trial is walked
    # the other way (from the elevator): orient the path the way this trial is
    # walked, so that the look-ahead point lies ahead of the walker.
    first_wp = samples[0][7]
    x0, z0 = samples[0][2], samples[0][3]
    reversed_path = bool(
        np.hypot(x0 - first_wp[-1, 0], z0 - first_wp[-1, 1])
        < np.hypot(x0 - first_wp[0, 0], z0 - first_wp[0, 1])
    )
    for t in range(n):
        _, _, x, z, _, targets, obstacles, waypoints = samples[t]
        if reversed_path:
            waypoints = np.ascontiguousarray(waypoints[::-1])
        r = ref[t]
        k, d, a = nearest_object_kernel(
            x, z, r, targets, np.ones(len(targets), np.bool_), TARGET_RADIUS
        )
        cols["d_target"].append(d)
        cols["angle_target"].append(a)
        cols["s_target"].append(state_index_scalar(d, a, FOV_HALF_DEG))
        k, d, a = nearest_object_kernel(
            x, z, r, obstacles, np.ones(len(obstacles), np.bool_), OBSTACLE_RADIUS
        )
        cols["d_obstacle"].append(d)
        cols["angle_obstacle"].append(a)
        cols["s_obstacle"].append(state_index_scalar(d, a, FOV_HALF_DEG))
        res = nearest_path_kernel(x, z, r, waypoints, half, lookahead)
        cols["d_path"].append(res[2])
        cols["angle_path"].append(res[3])
        cols["s_path"].append(state_index_scalar(res[2], res[3], PATH_ANGLE_HALF_DEG))
        cols["n_targets"].append(len(targets))
        cols["n_obstacles"].append(len(obstacles))
    out = {
        "subject": [subject] * n,
        "episode": [episode] * n,
        "step": list(range(n)),
        "condition": [cond] * n,
        "active": ["|".join(active_mods)] * n,
        "action": turn_to_action(turn).tolist(),
        "reward": [0.0] * n,
    }
    for m in MODULES:
        s = cols[f"s_{m}"]
        out[f"state_{m}"] = s if m in active_mods else [pd.NA] * n
    raw = {
        "info_x": xs[:-1],
        "info_z": zs[:-1],
        "info_heading": heading[:-1],
        "info_heading_vr": np.array([s[4] for s in samples[:-1]]),
        "info_move_dir": move,
        "info_prev_move_dir": prev,
        "info_ref_dir": ref,
        "info_step_len": step_len,
        "info_turn": turn,
        "info_still": still,
    }
    for m in MODULES:
        raw[f"info_d_{m}"] = np.array(cols[f"d_{m}"])
        raw[f"info_angle_{m}"] = np.array(cols[f"angle_{m}"])
    raw["info_n_targets"] = np.array(cols["n_targets"])
    raw["info_n_obstacles"] = np.array(cols["n_obstacles"])
    raw["info_trial"] = np.full(n, trial)
    raw["info_path_reversed"] = np.full(n, reversed_path)
    raw["info_line"] = np.array([s[0] for s in samples[:-1]])
    out.update(raw)
    return out, int(still.sum())


def walkway_vr_frame(
    path: str | Path,
    *,
    subjects: Iterable[str | int] | None = None,
    path_width: float = PATH_WIDTH,
    path_lookahead: float = PATH_LOOKAHEAD,
) -> tuple[pd.DataFrame, dict]:
    """The VR trajectories as a step table and the keyword arguments of its LogMeta.

    Parameters
    ----------
    path : str or Path
        The walkway-vr folder (``subjSS/`` subfolders), one subject folder, or
        one ``SS_TRIAL_TASK.data`` file.
    subjects : iterable of str or int, optional
        Keep only these subjects (e.g. ``["31", 32]``).
    path_width : float
        Walkway width used for the path module's edge distance (ours, as the task).
    path_lookahead : float
        Look-ahead of the path module's angle (ours, as the task).

    Returns
    -------
    steps : pandas.DataFrame
        Canonical columns and ``info_`` columns (``docs/walkway.md``).
    meta : dict
        ``task``, ``modules``, ``shared_actions``, ``settings``, ``source``,
        ``subjects``, ``notes``.

    Raises
    ------
    modfit.errors.LogFormatError
        For a missing folder, no .data files, a file name not of the form
        ``SS_TRIAL_TASK.data``, or a malformed line (named by line and field).
    """
    root = Path(path)
    files = _find_files(root)
    parsed = []
    for f in files:
        m = _NAME.match(f.name)
        if not m:
            raise LogFormatError(
                f,
                "file name does not match SS_TRIAL_TASK.data (subject, trial and task "
                "as integers, e.g. 31_5_1.data)",
            )
        subj, trial, task = m.group(1), int(m.group(2)), int(m.group(3))
        if task not in CONDITIONS:
            raise LogFormatError(f, f"TASK {task} in the file name: expected 1, 2, 3 or 4")
        parsed.append((subj, trial, task, f))
    if subjects is not None:
        wanted = [str(s).removeprefix("subj") for s in subjects]
        have = {p[0] for p in parsed}
        missing = [s for s in wanted if s not in have]
        if missing:
            raise LogFormatError(root, f"subjects {missing} not found; found {sorted(have)}")
        parsed = [p for p in parsed if p[0] in wanted]
    parsed.sort(key=lambda p: (int(p[0]), p[1]))
    seen: dict[tuple[str, int], Path] = {}
    for subj, trial, _, f in parsed:
        if (subj, trial) in seen:
            raise LogFormatError(f, f"trial {trial} of subject {subj} also in {seen[subj, trial]}")
        seen[subj, trial] = f
    return walkway_frame(
        [(subj, trial, task, _read_trial(f)["samples"]) for subj, trial, task, f in parsed],
        source=f"walkway-vr:{root}", path_width=path_width, path_lookahead=path_lookahead)


def walkway_frame(
    trials: list[tuple[str, int, int, list[tuple]]],
    *,
    source: str,
    path_width: float = PATH_WIDTH,
    path_lookahead: float = PATH_LOOKAHEAD,
    settings: dict | None = None,
    notes: tuple[str, ...] = (),
) -> tuple[pd.DataFrame, dict]:
    """The step table and LogMeta keyword arguments of trials given as samples.

    Parameters
    ----------
    trials : list of (subject, trial, task, samples)
        In subject and trial order; ``samples`` as :func:`read_trial_samples`
        gives them (a foreign recording's are built the same way,
        :mod:`modfit.formats.recording_log`).
    source : str
        The log's ``meta.source`` (``walkway-vr:FOLDER``, ``recording:FILE``).
    path_width, path_lookahead : float
        Path module geometry (see :func:`walkway_vr_frame`).
    settings : dict, optional
        More entries for ``meta.settings``.
    notes : tuple of str
        More notes, before the reader's own.
    """
    parts = []
    episode: dict[str, int] = {}
    n_still = 0
    subj_facts: dict[str, dict] = {}
    for subj, trial, task, samples in trials:
        ep = episode.get(subj, 0)
        episode[subj] = ep + 1
        rows, k = _trial_rows(samples, subj, ep, trial, task, path_width, path_lookahead)
        n_still += k
        parts.append(pd.DataFrame(rows))
        facts = subj_facts.setdefault(subj, {"trials": [], "conditions": []})
        facts["trials"].append(trial)
        facts["conditions"].append(CONDITIONS[task][0])
    steps = pd.concat(parts, ignore_index=True)
    for name in MODULES:
        steps[f"state_{name}"] = steps[f"state_{name}"].astype("Int64")
    sl = steps["info_step_len"].to_numpy()
    settings = {
        "rewards_observed": False,
        "candidate_turns_deg": CANDIDATE_TURNS_DEG.tolist(),
        "action": "index of the nearest candidate turn to (movement direction t->t+1) minus "
        "(movement direction t-1->t; the heading at a trial's first step)",
        "angle_reference": "previous movement direction (heading at a trial's first step)",
        "heading_convention": "degrees counter-clockwise from +x; heading = 90 - file heading",
        "step_len": {
            "mean": float(sl.mean()),
            "median": float(np.median(sl)),
            "sd": float(sl.std()),
            "min": float(sl.min()),
            "max": float(sl.max()),
        },
        "obstacle_radius": OBSTACLE_RADIUS,
        "target_radius": TARGET_RADIUS,
        "path_width": float(path_width),
        "path_lookahead": float(path_lookahead),
        "conditions": {str(k): {"name": v[0], "active": list(v[1])} for k, v in CONDITIONS.items()},
        "n_states": N_STATES,
        **(settings or {}),
    }
    all_notes = (
        *notes,
        "Human data has no reward: the reward column is 0.0.",
        "The last sample of each trial has no next displacement and is not an observation "
        "(its position is the end of the trial's last step).",
        f"{n_still} steps without displacement keep the previous movement direction "
        "(turn 0, info_still True).",
        "Module states are given for the instructed (active) modules only; objects are those "
        "present at the step's line (touched objects are gone from later lines).",
        "Source: Zhang, Zhang, Tong, Cui, Rothkopf, Ballard & Hayhoe (2018) PLoS Comput. Biol. "
        "14:e1006518, corgiTrax/Sparse-Reinforcement-Learning human/data.",
    )
    meta = {
        "task": "walkway-vr",
        "modules": tuple(ModuleSpec(m, N_STATES, len(CANDIDATE_TURNS_DEG)) for m in MODULES),
        "shared_actions": True,
        "settings": settings,
        "source": source,
        "subjects": subj_facts,
        "notes": all_notes,
    }
    return steps, meta


def read_walkway_vr(
    path: str | Path,
    *,
    subjects: Iterable[str | int] | None = None,
    path_width: float = PATH_WIDTH,
    path_lookahead: float = PATH_LOOKAHEAD,
):
    """Read the walkway VR trajectories as a BehaviourLog.

    Parameters
    ----------
    path : str or Path
        The walkway-vr folder (``subjSS/`` subfolders), one subject folder, or
        one ``SS_TRIAL_TASK.data`` file.
    subjects : iterable of str or int, optional
        Keep only these subjects.
    path_width, path_lookahead : float
        Path module geometry (see :func:`walkway_vr_frame`).

    Returns
    -------
    modfit.formats.BehaviourLog
        One episode per trial (numbered from 0 within each subject in trial
        order), modules ``target``, ``obstacle``, ``path`` (442 states, 16
        shared actions).
    """
    from modfit.formats.log import BehaviourLog, LogMeta

    steps, meta = walkway_vr_frame(
        path, subjects=subjects, path_width=path_width, path_lookahead=path_lookahead
    )
    return BehaviourLog(steps, LogMeta(**meta), path=str(path))


def read_trial_samples(path: str | Path) -> list[tuple]:
    """Every sample of one ``SS_TRIAL_TASK.data`` file, as the reader parses it.

    Returns
    -------
    list of tuple
        ``(line, t, x, z, heading_vr, targets[K, 2], obstacles[J, 2], waypoints[W, 2])``
        per sample, in file order (waypoints in the file's order; objects those
        present at that line).

    Raises
    ------
    modfit.errors.LogFormatError
        For a malformed line (named by line and field).
    """
    return _read_trial(Path(path))["samples"]
