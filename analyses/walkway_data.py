"""The walkway VR data of the human analysis: where it is, the log, and each trial's scene.

Everything is read with the reader :mod:`modfit.formats.walkway_vr`: the step
log with :func:`~modfit.formats.walkway_vr.read_walkway_vr` and, for the
rollouts, every sample's scene (objects present at that line) with
:func:`~modfit.formats.walkway_vr.read_trial_samples`.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from analyses.walkway_cv import MOVING_MIN_M

DATA_ENV = "MODFIT_WALKWAY_DATA"
"""Environment variable naming the data folder when ``--data`` is not given."""

_NAME = re.compile(r"^(\d+)_(\d+)_(\d+)\.data$")


class DataNotFound(Exception):
    """The walkway data folder is missing or holds no trial files (one-line message)."""


def resolve_data_dir(arg: str | os.PathLike | None) -> Path:
    """The data folder: ``arg``, else ``$MODFIT_WALKWAY_DATA``, else an error.

    Raises
    ------
    DataNotFound
        Neither is given, or the folder holds no ``SS_TRIAL_TASK.data`` files.
    """
    raw = arg if arg is not None else os.environ.get(DATA_ENV)
    if raw is None or str(raw) == "":
        raise DataNotFound(f"no walkway VR data folder: pass --data DIR or set {DATA_ENV}")
    data = Path(raw).expanduser().resolve()
    if not trial_files(data):
        raise DataNotFound(f"walkway VR data not found: looked in {data} (expected "
                           "subjSS/SS_TRIAL_TASK.data files); pass --data DIR")
    return data


def trial_files(data_dir: Path) -> dict[tuple[str, int], Path]:
    """``{(subject, trial): file}`` of the folder's ``SS_TRIAL_TASK.data`` files."""
    if not data_dir.is_dir():
        return {}
    files = sorted(data_dir.glob("*.data")) or sorted(data_dir.glob("*/*.data"))
    out = {}
    for f in files:
        m = _NAME.match(f.name)
        if m:
            out[(m.group(1), int(m.group(2)))] = f
    return out


def subjects_in(data_dir: Path) -> list[str]:
    """The folder's subjects, in numeric order."""
    return sorted({s for s, _ in trial_files(data_dir)}, key=int)


@dataclass(frozen=True)
class TrialRecord:
    """One walked trial: the person's positions and the scene at every sample."""

    subject: str
    trial: int
    condition: str
    xy: np.ndarray  # [N, 2], every sample (the last one is no step's start)
    targets: list  # [N] arrays [K_t, 2]: targets present at each sample
    obstacles: list  # [N] arrays [J_t, 2]
    waypoints: np.ndarray  # [W, 2], oriented the way the trial is walked
    file_waypoints: np.ndarray  # [W, 2], in the file's order

    @property
    def path_length(self) -> float:
        return float(np.hypot(*np.diff(self.xy, axis=0).T).sum())


def trial_records(log, data_dir: Path) -> dict[tuple[str, int], TrialRecord]:
    """Every trial of ``log`` with its samples' scenes, read from ``data_dir``."""
    from modfit.formats.walkway_vr import read_trial_samples

    files = trial_files(data_dir)
    f = log.steps
    out = {}
    for (subj, trial), idx in f.groupby(["subject", "info_trial"], sort=False).groups.items():
        key = (str(subj), int(trial))
        samples = read_trial_samples(files[key])
        wp = np.ascontiguousarray(samples[0][7])
        rev = bool(f.loc[idx[0], "info_path_reversed"])
        out[key] = TrialRecord(
            subject=key[0], trial=key[1], condition=str(f.loc[idx[0], "condition"]),
            xy=np.array([[s[2], s[3]] for s in samples]),
            targets=[s[5] for s in samples], obstacles=[s[6] for s in samples],
            waypoints=np.ascontiguousarray(wp[::-1]) if rev else wp, file_waypoints=wp)
    return out


def load_walkway(data_dir: Path, subjects=None):
    """The VR log (path oriented the way each trial is walked), the trials, the direction check.

    The reader orients the path per trial (``info_path_reversed``). For the
    comparison of the analysis, the angle the path would have with the files'
    own waypoint order is recomputed into ``info_angle_path_file_order``.

    Returns
    -------
    log : BehaviourLog
        As read, plus ``info_angle_path_file_order``.
    records : dict
        :func:`trial_records`.
    directions : DataFrame
        One row per trial: ``subject, trial, condition, reversed`` and the share
        of moving steps whose look-ahead point is in front (|angle| < 90 deg),
        with the file-order and the oriented angle.
    """
    from modfit.formats import BehaviourLog
    from modfit.formats.walkway_vr import read_walkway_vr
    from modfit.tasks.walkway_geometry import nearest_path_kernel

    log = read_walkway_vr(data_dir, subjects=subjects)
    records = trial_records(log, data_dir)
    f = log.steps.copy()
    s = log.meta.settings
    half, look = float(s["path_width"]) / 2, float(s["path_lookahead"])
    oriented = f["info_angle_path"].to_numpy(float)
    file_order = oriented.copy()
    rows = []
    for (subj, trial), idx in f.groupby(["subject", "info_trial"], sort=False).groups.items():
        e = f.loc[idx]
        rev = bool(e["info_path_reversed"].iloc[0])
        if rev:
            W = records[(str(subj), int(trial))].file_waypoints
            for i, x, z, r in zip(idx, e["info_x"], e["info_z"], e["info_ref_dir"], strict=True):
                file_order[i] = nearest_path_kernel(float(x), float(z), float(r), W, half, look)[3]
        mov = (e["info_step_len"] >= MOVING_MIN_M).to_numpy()
        pos = np.asarray(idx)
        rows.append({
            "subject": str(subj), "trial": int(trial), "condition": str(e["condition"].iloc[0]),
            "reversed": rev,
            "ahead_file_order": float((np.abs(file_order[pos][mov]) < 90).mean()),
            "ahead_fixed": float((np.abs(oriented[pos][mov]) < 90).mean()),
        })
    f["info_angle_path_file_order"] = file_order
    log = BehaviourLog(f, log.meta, path=log.path, validate=False)
    return log, records, pd.DataFrame(rows)


def near_path_ends(log, records: dict, radius: float) -> np.ndarray:
    """Boolean per log step: within ``radius`` m of the path's first or last waypoint."""
    f = log.steps
    out = np.zeros(len(f), dtype=bool)
    for (subj, trial), idx in f.groupby(["subject", "info_trial"], sort=False).groups.items():
        wp = records[(str(subj), int(trial))].waypoints
        xy = f.loc[idx, ["info_x", "info_z"]].to_numpy(float)
        d = np.minimum(np.hypot(*(xy - wp[0]).T), np.hypot(*(xy - wp[-1]).T))
        out[np.asarray(idx)] = d < radius
    return out
