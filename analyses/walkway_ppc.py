"""Posterior predictive check: the fitted walker walks each whole trial; is it like the person?

For each held-out trial the model with the parameters fitted on the other
trials of that subject and condition (:mod:`analyses.walkway_cv`) starts where
the person started, in the person's first walking direction, and walks through
the trial's scene at the person's mean speed (path length / samples) until it
is within ``end_radius_m`` of the path's last waypoint or has taken
``max_steps_factor`` times the person's number of steps. Per trial, person and
model (mean over ``n_walks`` walks):

- targets collected and obstacles touched: for the model, discs its steps
  touch (target radius includes the trigger distance); for the person, the
  objects that disappear from the recording (``recorded``) and, by the same
  geometric rule as the model, the discs the person's steps touch (``geometric``);
- distance from the path: mean distance of the positions to the centre line;
- path length (m), and for the model the share of walks that reached the end.

The model is "within the people's spread" for a measure and condition when its
mean over trials lies within one SD (over trials) of the people's mean. All
settings (:data:`SETTINGS`) are modfit's own.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pandas as pd

from modfit.walkway_rollout import Scene, as_points, centre_line_distance, rollouts

SETTINGS = {"n_walks": 20, "end_radius_m": 0.5, "max_steps_factor": 2.0}
PPC_VARIANTS = ("keep_going_vm", "expert", "expert_vm")
MEASURES = ("targets", "obstacles", "path_distance", "path_length")


def touched(xy: np.ndarray, objects: np.ndarray, radius: float) -> int:
    """Objects whose disc of ``radius`` the polyline ``xy`` passes through."""
    obj = as_points(objects)
    if len(obj) == 0 or len(xy) < 2:
        return 0
    return int((centre_line_distance(obj, xy) <= radius).sum())


def person_measures(rec, radii: dict) -> dict:
    """The person's measures of one trial (:class:`analyses.walkway_data.TrialRecord`)."""
    return {
        "targets": float(len(rec.targets[0]) - len(rec.targets[-1])),
        "obstacles": float(len(rec.obstacles[0]) - len(rec.obstacles[-1])),
        "targets_geometric": float(touched(rec.xy, rec.targets[0], radii["target"])),
        "obstacles_geometric": float(touched(rec.xy, rec.obstacles[0], radii["obstacle"])),
        "path_distance": float(centre_line_distance(rec.xy, rec.waypoints).mean()),
        "path_length": rec.path_length,
    }


def trial_walks(log, records: dict, walkers: dict, *, settings: dict = SETTINGS,
                seed: int = 0) -> tuple[pd.DataFrame, dict]:
    """Person and model measures per trial; and a few walks per trial for the plots.

    Returns
    -------
    table : DataFrame
        One row per trial and ``who`` (``person`` or a variant name) with
        :data:`MEASURES` (model: means over walks) and ``reached_end``.
    walks : dict
        ``{(variant, subject, trial): [xy, ...]}`` of up to 5 walks.
    """
    from modfit.models.expert import geometry_settings

    radii = geometry_settings(log.meta)["radii"]
    K = int(settings["n_walks"])
    variants = [v for v in PPC_VARIANTS if any(k[0] == v for k in walkers)]
    f = log.steps
    rows, keep = [], {}
    for (subj, trial), idx in f.groupby(["subject", "info_trial"], sort=False).groups.items():
        key = (str(subj), int(trial))
        have = [v for v in variants if (v, *key) in walkers]
        if not have:
            continue
        rec = records[key]
        rows.append({"subject": key[0], "condition": rec.condition, "trial": key[1],
                     "who": "person", "reached_end": 1.0, **person_measures(rec, radii)})
        n_person = len(rec.xy) - 1
        speed = rec.path_length / n_person
        nmax = int(math.ceil(settings["max_steps_factor"] * n_person))
        scene = Scene(as_points(rec.targets[0]), as_points(rec.obstacles[0]),
                      as_points(rec.waypoints))
        heading = float(f.loc[idx[0], "info_ref_dir"])
        rng = np.random.default_rng(np.random.SeedSequence([seed, int(subj), int(trial), 1]))
        for var in have:
            walker = walkers[(var, *key)]
            m = {k: [] for k in ("targets", "obstacles", "path_distance", "path_length",
                                 "reached_end")}
            all_xy, counts = rollouts(walker, scene, rec.xy[0], heading, speed, nmax,
                                      rng.uniform(0, 1, (K, nmax)), stop=rec.waypoints[-1],
                                      stop_radius=settings["end_radius_m"])
            for k in range(K):
                taken, n_t, n_o = (int(c) for c in counts[k])
                xy = all_xy[k, :taken + 1]
                m["targets"].append(n_t)
                m["obstacles"].append(n_o)
                m["path_distance"].append(centre_line_distance(xy, rec.waypoints).mean())
                m["path_length"].append(taken * speed)
                m["reached_end"].append(
                    float(np.hypot(*(xy[-1] - rec.waypoints[-1])) <= settings["end_radius_m"]))
                if k < 5:
                    keep.setdefault((var, *key), []).append(xy)
            rows.append({"subject": key[0], "condition": rec.condition, "trial": key[1],
                         "who": var, **{k: float(np.mean(v)) for k, v in m.items()}})
    return pd.DataFrame(rows), keep


def summarise(table: pd.DataFrame, conditions: Sequence[str]) -> dict:
    """Per condition: people's mean, SD, min, max per measure; each model's mean and SD.

    ``within_spread[measure]`` says whether the model's mean is within one SD
    of the people's mean.
    """
    if table.empty:
        return {}
    out = {}
    for c in [c for c in conditions if c in set(table["condition"])]:
        sub = table[table["condition"] == c]
        per = sub[sub["who"] == "person"]
        entry = {"n_trials": int(len(per)), "person": {}, "models": {}}
        cols = list(MEASURES) + ["targets_geometric", "obstacles_geometric"]
        for col in cols:
            v = per[col].to_numpy(float)
            entry["person"][col] = {"mean": float(v.mean()),
                                    "sd": float(v.std(ddof=1)) if len(v) > 1 else math.nan,
                                    "min": float(v.min()), "max": float(v.max())}
        for who, ms in sub[sub["who"] != "person"].groupby("who", sort=False):
            e = {}
            for col in list(MEASURES) + ["reached_end"]:
                v = ms[col].to_numpy(float)
                e[col] = {"mean": float(v.mean()),
                          "sd": float(v.std(ddof=1)) if len(v) > 1 else math.nan}
            e["within_spread"] = {}
            for col in MEASURES:
                p = entry["person"][col]
                sd = p["sd"] if math.isfinite(p["sd"]) else 0.0
                e["within_spread"][col] = bool(abs(e[col]["mean"] - p["mean"]) <= sd)
            entry["models"][who] = e
        out[c] = entry
    return out


def plot(path, log, records: dict, walks: dict, variant: str, subject: str,
         conditions: Sequence[str]) -> None:
    """One trial per condition of ``subject``: the person beside the model's walks."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from modfit.models.expert import geometry_settings

    radii = geometry_settings(log.meta)["radii"]
    trials = {}
    for (v, s, t), _ in walks.items():
        if v == variant and s == subject:
            trials.setdefault(records[(s, t)].condition, t)
    conds = [c for c in conditions if c in trials]
    n = max(len(conds), 1)
    cols = min(n, 2)
    fig, axes = plt.subplots(math.ceil(n / cols), cols, figsize=(6.5 * cols, 5.5 * math.ceil(
        n / cols)), squeeze=False)
    for ax in axes.ravel()[len(conds):]:
        ax.set_visible(False)
    for ax, c in zip(axes.ravel(), conds, strict=False):
        rec = records[(subject, trials[c])]
        W = rec.waypoints
        ax.plot(W[:, 0], W[:, 1], "-", color="0.85", lw=18, solid_capstyle="round", zorder=0)
        for xy in rec.targets[0]:
            ax.add_patch(plt.Circle(xy, radii["target"], color="tab:blue", alpha=0.5))
        for xy in rec.obstacles[0]:
            ax.add_patch(plt.Circle(xy, radii["obstacle"], color="tab:red", alpha=0.6))
        for i, xy in enumerate(walks[(variant, subject, trials[c])]):
            ax.plot(xy[:, 0], xy[:, 1], "-", color="tab:green", lw=0.8, alpha=0.7,
                    label=f"{variant} (held out)" if i == 0 else None)
        ax.plot(rec.xy[:, 0], rec.xy[:, 1], "k-", lw=1.4, label="person")
        ax.plot(*rec.xy[0], "ko", ms=5)
        ax.set_aspect("equal")
        ax.set_title(f"subject {subject}, trial {rec.trial} ({c})")
    axes[0][0].legend(loc="lower left", fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
