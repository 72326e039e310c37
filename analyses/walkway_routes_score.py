"""Route prediction scores of :mod:`analyses.walkway_routes`: origins, baselines, errors, tests.

Definitions (as :func:`analyses.walkway_rollout.origin_scores`):

- reference direction at sample ``t``: the direction of the last displacement
  before ``t`` that is not zero (the recorded heading before the first one),
  as the reader's ``info_ref_dir``;
- recent speed ``v``: mean step length over the last ``recent_steps`` samples;
  origins are samples ``t >= recent_steps`` with ``v >= min_speed``; horizon
  ``H`` is ``n = max(1, round(H / v))`` samples, and an origin needs
  ``t + n <= N - 1`` at the longest horizon (every horizon uses the same origins);
- keep going: straight on along the reference direction; path following: the
  centre-line point that distance further along the path than the walker's
  nearest (clipped at the path's end);
- error: distance to the person's position at sample ``t + n``.

Two ways of walking each predictor forward (``mode``):

- ``recent`` (``err_<method>``): ``n v`` metres, the recent speed;
- ``true`` (``errtd_<method>``): the person's own distance, the summed step
  lengths from ``t`` to ``t + n``.

``err_walker_own`` is the walker's prediction as ``modfit predict --queries``
makes it: its position after ``n`` of its own steps (its own expected speed).
This is the walker's score. To show steering and speed apart, a route-predicting
model (a polyline from the origin) is also read at the arc length of the mode
(``err_walker``: the walker's route at the recent speed or the person's distance).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from modfit.walkway_rollout import point_along_path

SETTINGS = {
    "horizons_m": [0.5, 1.0, 2.0, 3.0],
    "recent_steps": 5,
    "min_speed_m_per_sample": 0.05,
    "origin_every": 1,
    "n_heldout": 2,
    "n_walks": 20,
}
MODELS = ("walker", "walker_own")
"""The walker read at the mode's arc length, and after ``n`` of its own steps (recent mode)."""
BASELINES = ("keep_going", "path_following", "zhang")
"""What the walker is compared with (``zhang``: the greedy walk of ``walkway-expert-zhang``)."""
MODES = {"recent": "err_", "true": "errtd_"}


def reference_directions(xy: np.ndarray, heading0: float) -> np.ndarray:
    """``ref[t]`` (degrees) per sample: the last non-zero displacement direction before ``t``."""
    xy = np.asarray(xy, dtype=float)
    d = np.diff(xy, axis=0)
    move = np.degrees(np.arctan2(d[:, 1], d[:, 0]))
    still = np.hypot(d[:, 0], d[:, 1]) < 1e-9
    ref = np.empty(len(xy))
    cur = float(heading0)
    for t in range(len(xy)):
        ref[t] = cur
        if t < len(d) and not still[t]:
            cur = float(move[t])
    return ref


def keep_going(start, heading_deg: float, distance: float) -> np.ndarray:
    """``distance`` metres straight on from ``start`` along ``heading_deg``."""
    a = math.radians(heading_deg)
    return np.asarray(start, dtype=float) + distance * np.array([math.cos(a), math.sin(a)])


def path_following(waypoints, start, distance: float) -> np.ndarray:
    """The centre-line point ``distance`` further along the path than ``start``'s nearest."""
    return point_along_path(waypoints, np.asarray(start, dtype=float), float(distance))


def arc_lengths(route: np.ndarray) -> np.ndarray:
    """Cumulative arc length at each vertex of the polyline ``route[K, 2]``."""
    seg = np.hypot(*np.diff(np.asarray(route, dtype=float), axis=0).T)
    return np.concatenate([[0.0], np.cumsum(seg)])


def point_at_arc(route: np.ndarray, s: float, cum: np.ndarray | None = None) -> np.ndarray:
    """The point at arc length ``s`` along ``route`` (its last point beyond its end)."""
    route = np.asarray(route, dtype=float)
    cum = arc_lengths(route) if cum is None else cum
    s = min(max(float(s), 0.0), float(cum[-1]))
    if cum[-1] <= 0.0:
        return route[0].copy()
    return np.array([np.interp(s, cum, route[:, 0]), np.interp(s, cum, route[:, 1])])


def origins(xy: np.ndarray, settings: dict = SETTINGS) -> list[tuple[int, float, list[int]]]:
    """``[(t, v, [n per horizon]), ...]``: the scored origins of one trial."""
    xy = np.asarray(xy, dtype=float)
    R, vmin = int(settings["recent_steps"]), float(settings["min_speed_m_per_sample"])
    every = int(settings.get("origin_every", 1))
    horizons = [float(h) for h in settings["horizons_m"]]
    N = len(xy)
    steplen = np.hypot(*np.diff(xy, axis=0).T)
    out = []
    for t in range(R, N - 1, every):
        v = float(steplen[t - R:t].mean())
        if v < vmin:
            continue
        ns = [max(1, int(round(h / v))) for h in horizons]
        if t + max(ns) > N - 1:
            continue
        out.append((t, v, ns))
    return out


def score_trial(trial, routes: dict, settings: dict = SETTINGS, *, keep: list | None = None
                ) -> tuple[list[dict], int]:
    """Errors at every origin and horizon of one trial, for the baselines and each route model.

    Parameters
    ----------
    trial : WalkwayTrial
    routes : dict
        ``{name: f(t, v, need_m, n_max) -> (route [K+1, 2], own)}``: a model's
        predicted route from origin ``t`` (recent speed ``v``) at least
        ``need_m`` metres long where it can be, and whether ``route[k]`` is
        the model's position after ``k`` of its own steps (then
        ``err_<name>_own`` is scored too).
    keep : list, optional
        Receives ``(t, v, ns, {name: route})`` per origin (for the figures).

    Returns
    -------
    rows : list of dict
        One per origin and horizon: ``subject, condition, trial, step,
        horizon_m, n_samples, speed, true_m, path_left_m`` (centre line ahead of
        the walker's nearest point) and ``err_<m>``, ``errtd_<m>``.
    clipped : dict
        ``{name: {"n", "path_ends_first"}}``: readings of a model's route that
        needed more route than it walked (read at the route's end), and of
        those the ones where the path ends within the distance read.
    """
    xy = np.asarray(trial.xy, dtype=float)
    wp = np.asarray(trial.waypoints, dtype=float)
    ref = reference_directions(xy, float(trial.heading[0]))
    steplen = np.hypot(*np.diff(xy, axis=0).T)
    cums = np.concatenate([[0.0], np.cumsum(steplen)])
    from modfit.tasks.walkway_geometry import nearest_path_point

    path_len = float(arc_lengths(wp)[-1])
    rows = []
    clipped = {name: {"n": 0, "path_ends_first": 0} for name in routes}
    for t, v, ns in origins(xy, settings):
        start = xy[t]
        left = path_len - float(nearest_path_point(start, 0.0, wp)[1])
        true_d = [float(cums[t + n] - cums[t]) for n in ns]
        need = max(max(true_d), max(ns) * v)
        got = {name: f(t, v, need, max(ns)) for name, f in routes.items()}
        if keep is not None:
            keep.append((t, v, ns, {k: r for k, (r, _) in got.items()}))
        cum_of = {name: arc_lengths(r) for name, (r, _) in got.items()}
        for h, n, D in zip(settings["horizons_m"], ns, true_d, strict=True):
            truth = xy[t + n]
            row = {"subject": str(trial.subject), "condition": trial.condition,
                   "trial": int(trial.trial), "step": int(t), "horizon_m": float(h),
                   "n_samples": int(n), "speed": v, "true_m": D, "path_left_m": left}
            for mode, dist in (("err_", n * v), ("errtd_", D)):
                row[f"{mode}keep_going"] = float(np.hypot(*(keep_going(start, ref[t], dist)
                                                            - truth)))
                row[f"{mode}path_following"] = float(np.hypot(*(path_following(wp, start, dist)
                                                                - truth)))
                for name, (r, _) in got.items():
                    if cum_of[name][-1] < dist - 1e-9:
                        clipped[name]["n"] += 1
                        clipped[name]["path_ends_first"] += int(left < dist)
                    p = point_at_arc(r, dist, cum_of[name])
                    row[f"{mode}{name}"] = float(np.hypot(*(p - truth)))
            for name, (r, own) in got.items():
                if own:
                    row[f"err_{name}_own"] = float(np.hypot(*(r[min(n, len(r) - 1)] - truth)))
            rows.append(row)
    return rows, clipped


def trial_means(scores: pd.DataFrame) -> pd.DataFrame:
    """Per trial and horizon: each error column's mean over the trial's origins."""
    cols = [c for c in scores.columns if c.startswith(("err_", "errtd_"))]
    return scores.groupby(["subject", "condition", "trial", "horizon_m"], sort=False)[
        cols + ["speed", "true_m"]].mean().reset_index()


def _test(a: np.ndarray, b: np.ndarray) -> dict:
    from scipy.stats import wilcoxon

    d = a - b
    p = (float(wilcoxon(a, b, alternative="two-sided").pvalue)
         if len(d) >= 2 and not np.allclose(d, 0) else math.nan)
    return {"ratio": float(a.mean() / b.mean()) if b.mean() > 0 else math.nan,
            "diff": float(d.mean()), "better": float((d < 0).mean()), "p": p,
            "n": int(len(d))}


def summarise(scores: pd.DataFrame, conditions) -> dict:
    """Per horizon, mode and condition (and ``all``): mean errors and each model vs the baselines.

    Returns
    -------
    dict
        ``{horizon: {mode: {condition: {"n_trials", "n_origins", "err": {method: mean},
        "vs": {model: {baseline: {"ratio", "diff", "better", "p", "n"}}}}}}}`` for the
        :data:`MODELS` scored in the mode: ``ratio`` the
        model's mean error over the baseline's (means over trials of trial
        means), ``diff`` the mean per-trial difference, ``better`` the share of
        trials where the model's error is lower, ``p`` the two-sided Wilcoxon
        signed-rank p over trials.
    """
    if scores.empty:
        return {}
    tm = trial_means(scores)
    out: dict = {}
    for h, th in tm.groupby("horizon_m", sort=True):
        per: dict = {}
        for mode, pre in MODES.items():
            methods = [c[len(pre):] for c in th.columns if c.startswith(pre)]
            per[mode] = {}
            for c in [c for c in conditions if c in set(th["condition"])] + ["all"]:
                sub = th if c == "all" else th[th["condition"] == c]
                so = scores[scores["horizon_m"] == h]
                n_orig = int(len(so) if c == "all" else (so["condition"] == c).sum())
                e = {"n_trials": int(len(sub)), "n_origins": n_orig,
                     "err": {m: float(sub[pre + m].mean()) for m in methods}, "vs": {}}
                for model in [m for m in MODELS if m in methods]:
                    e["vs"][model] = {b: _test(sub[pre + model].to_numpy(float),
                                               sub[pre + b].to_numpy(float))
                                      for b in BASELINES if b in methods}
                per[mode][c] = e
        out[f"{h:g}"] = per
    return out


def goal(summary: dict, conditions, *, horizon: str = "2", ratio: float = 0.9,
         alpha: float = 0.05, mode: str = "recent", model: str = "walker_own") -> dict:
    """Is ``model``'s mean error at most ``ratio`` x keep going and path following, p < alpha?

    Met only if it holds in every one of ``conditions``.
    """
    per = summary.get(horizon, {}).get(mode, {})
    rows = {}
    for c in conditions:
        if c not in per or model not in per[c]["vs"]:
            continue
        r = {}
        for b in ("keep_going", "path_following"):
            vs = per[c]["vs"][model][b]
            r[b] = {"ratio": vs["ratio"], "p": vs["p"],
                    "met": bool(vs["ratio"] <= ratio and math.isfinite(vs["p"])
                                and vs["p"] < alpha)}
        r["met"] = all(x["met"] for x in r.values())
        rows[c] = r
    return {"model": model, "horizon_m": horizon, "mode": mode, "max_ratio": ratio, "alpha": alpha,
            "met": bool(rows) and len(rows) == len(list(conditions))
            and all(r["met"] for r in rows.values()), "by_condition": rows}


# the predictive check of whole trials
PPC_MEASURES = ("targets", "obstacles", "path_distance", "steps")
PPC_RECORDED = ("targets_recorded", "obstacles_recorded")
"""The people's counts by the VR trigger (the walks' own count stands for the model's)."""


def walk_start(trial, walks: dict) -> int:
    """The sample the walks start from (the recorded position nearest their first point)."""
    first = np.asarray(walks["xy"], dtype=float)[0, 0]
    return int(np.argmin(np.hypot(*(np.asarray(trial.xy, dtype=float) - first).T)))


def person_ppc(trial, start: int = 0) -> dict:
    """The person's measures of one trial from sample ``start`` on, as the model's walks.

    Targets and obstacles: those the recorded path touches by the walks' rule
    (:func:`modfit.models.walker.touched`, the model's object radii), and, as
    ``*_recorded``, the objects gone from the recording between ``start`` and
    the last line (the VR trigger's count); distance to the path's centre
    line: mean over the samples; steps: samples after ``start``.
    """
    from modfit.models.walker import OBSTACLE_RADIUS, TARGET_RADIUS, touched
    from modfit.walkway_rollout import centre_line_distance

    o = int(start)
    path = trial.xy[o:]
    return {"targets": float(touched(path, trial.targets[o], TARGET_RADIUS)),
            "obstacles": float(touched(path, trial.obstacles[o], OBSTACLE_RADIUS)),
            "targets_recorded": float(len(trial.targets[o]) - len(trial.targets[-1])),
            "obstacles_recorded": float(len(trial.obstacles[o]) - len(trial.obstacles[-1])),
            "path_distance": float(centre_line_distance(trial.xy[o:], trial.waypoints).mean()),
            "steps": float(trial.n_samples - 1 - o), "reached_end": 1.0}


def walks_ppc(walks: dict, waypoints) -> dict:
    """Per-walk measures of ``walk_trial``'s output (``xy``, ``n_steps``, ``targets``, ...)."""
    from modfit.walkway_rollout import centre_line_distance

    xy, ns = np.asarray(walks["xy"], dtype=float), np.asarray(walks["n_steps"], dtype=int)
    dist = [float(centre_line_distance(xy[k, :ns[k] + 1], waypoints).mean())
            for k in range(len(ns))]
    return {"targets": np.asarray(walks["targets"], dtype=float),
            "obstacles": np.asarray(walks["obstacles"], dtype=float),
            "targets_recorded": np.asarray(walks["targets"], dtype=float),
            "obstacles_recorded": np.asarray(walks["obstacles"], dtype=float),
            "path_distance": np.array(dist), "steps": ns.astype(float),
            "reached_end": np.asarray(walks["reached_end"], dtype=float)}


def summarise_ppc(table: pd.DataFrame, conditions) -> dict:
    """Per condition: people's mean and SD over trials; the model's mean over trials and within.

    ``table`` has one row per trial and ``who`` (``person`` or ``walker``:
    the mean over the trial's walks; ``walker_sd`` its SD over walks).
    """
    out = {}
    for c in [c for c in conditions if c in set(table["condition"])]:
        sub = table[table["condition"] == c]
        per, mod = sub[sub["who"] == "person"], sub[sub["who"] == "walker"]
        e = {"n_trials": int(len(per)), "measures": {}}
        for m in PPC_MEASURES + PPC_RECORDED + ("reached_end",):
            pv, mv = per[m].to_numpy(float), mod[m].to_numpy(float)
            psd = float(pv.std(ddof=1)) if len(pv) > 1 else 0.0
            pm, mm = float(pv.mean()), float(mv.mean()) if len(mv) else math.nan
            e["measures"][m] = {
                "person_mean": pm, "person_sd": psd, "model_mean": mm,
                "model_sd_over_trials": float(mv.std(ddof=1)) if len(mv) > 1 else math.nan,
                "within": bool(math.isfinite(mm) and abs(mm - pm) <= psd)}
        out[c] = e
    return out


def ppc_goal(ppc: dict, conditions, *, distance_ratio: float = 1.5) -> dict:
    """Issue 19's predictive-check goal per condition: the walks' mean distance to the centre
    line at most ``distance_ratio`` times the people's, and the walker's target and obstacle
    counts within the people's mean +- 1 SD (over held-out trials)."""
    out = {"distance_ratio": distance_ratio, "by_condition": {}}
    for c in [c for c in conditions if c in ppc]:
        m = ppc[c]["measures"]
        d = m["path_distance"]
        ratio = d["model_mean"] / d["person_mean"] if d["person_mean"] > 0 else math.inf
        e = {"path_distance_ratio": ratio, "path_distance": bool(ratio <= distance_ratio),
             "targets": m["targets"]["within"], "obstacles": m["obstacles"]["within"]}
        e["met"] = e["path_distance"] and e["targets"] and e["obstacles"]
        out["by_condition"][c] = e
    out["met"] = bool(out["by_condition"]) and all(
        e["met"] for e in out["by_condition"].values())
    return out
