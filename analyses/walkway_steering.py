"""Steering per step: does the walker turn toward targets and away from obstacles as people do?

Part of the route analysis (:mod:`analyses.walkway_routes`), on its held-out
trials and its fits. At each moving step of a held-out trial, in the person's
own state, the person's turn is set beside the walker's expected turn (the
circular mean of its turn distribution; the lapse, uniform, does not move it)
and beside the same walker with the module's term left out, which shows what
the module adds. Steps are chosen by rules fixed before the run:

- targets: the nearest target in view (the walker's +-``TARGET_FOV_DEG``) at a centre
  distance of 0.2-3 m and at least 5 degrees off the heading; a turn toward it
  counts positive;
- obstacles: the nearest obstacle in view at 0.2-2.5 m, within 40 degrees of
  the heading and on a collision course (the heading's line passes within
  ``COURSE_M`` of its centre); a turn away from it counts positive.

Turns are in degrees; rows are binned by the object's distance
(:data:`BINS_M`). A walker that matches people here, step by step in their
states, and still collects fewer targets or touches more obstacles over whole
walks, fails by where its own walks take it, not by how it steers in a given
state. Walkers with attention (``walkway-walker-attend``) are not scored here:
their target term depends on the attended target.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

BINS_M = (0.2, 0.7, 1.2, 1.8, 3.0)
"""Distance bins (m, the object's centre from the walker)."""
COURSE_M = 0.35
"""An obstacle is on a collision course when the heading's line passes this close (m)."""
OBSTACLE_MAX_M, OBSTACLE_MAX_BEARING_DEG = 2.5, 40.0
TARGET_MIN_BEARING_DEG = 5.0


def _mean_turn(p: np.ndarray, grid: np.ndarray) -> float:
    return math.atan2(float(p @ np.sin(grid)), float(p @ np.cos(grid)))


def step_rows(model, params: dict, trial) -> list[dict]:
    """One row per scored step of ``trial``: ``kind``, ``distance_m``, ``person_deg``,
    ``walker_deg``, ``without_deg`` (the walker without the module's term)."""
    from modfit.kernels import walker as kw
    from modfit.models import walker as W

    if getattr(model, "attention", False):
        return []
    d = W.walker_data([trial])
    theta = model.theta(params)
    radii = W._radii()
    U = np.empty(W.GRID.shape[0])
    rows = []
    for t in np.flatnonzero(d.moving):
        o0, o1 = int(d.obj_ptr[t]), int(d.obj_ptr[t + 1])
        kinds = d.obj_kind[o0:o1]
        phi_path, _ = kw.path_angle(d.px[t], d.pz[t], d.h[t], d.wx, d.wz, d.wcum, d.s[t],
                                    theta[1])
        beta, _ = kw.inverse_temperature(theta, d.ell[t])
        for kind, name in ((kw.TARGET, "target"), (kw.OBSTACLE, "obstacle")):
            at = np.flatnonzero(kinds == kind)
            if not at.size:
                continue
            k = o0 + int(at[0])
            c, ph = float(d.obj_c[k]), float(d.obj_phi[k])
            if not BINS_M[0] <= c < BINS_M[-1]:
                continue
            if name == "target":
                if abs(ph) < math.radians(TARGET_MIN_BEARING_DEG):
                    continue
                sign = 1.0 if ph > 0 else -1.0
            else:
                if (c >= OBSTACLE_MAX_M or abs(ph) >= math.radians(OBSTACLE_MAX_BEARING_DEG)
                        or c * abs(math.sin(ph)) >= COURSE_M):
                    continue
                sign = -1.0 if ph > 0 else 1.0
            turns = []
            others = np.array([q for q in range(o0, o1) if q != k], dtype=np.int64)
            for keep in (np.arange(o0, o1), others):
                kw.heading_utilities(theta, W.GRID, theta[15], d.r[t], phi_path,
                                     np.ascontiguousarray(d.obj_c[keep]),
                                     np.ascontiguousarray(d.obj_phi[keep]),
                                     np.ascontiguousarray(d.obj_kind[keep]), keep.size, radii, U)
                z = beta * U
                p = np.exp(z - z.max())
                turns.append(_mean_turn(p / p.sum(), W.GRID))
            rows.append({"kind": name, "distance_m": c,
                         "person_deg": sign * math.degrees(W.GRID[d.act[t]]),
                         "walker_deg": sign * math.degrees(turns[0]),
                         "without_deg": sign * math.degrees(turns[1])})
    return rows


def summarise(table: pd.DataFrame, conditions) -> dict:
    """``{condition: {kind: [bin rows]}}``: per distance bin the steps, the person's mean turn
    and its standard error, and the walker's mean expected turn with and without the module."""
    out: dict = {}
    if table.empty:
        return out
    edges = list(BINS_M)
    for cond in conditions:
        for kind in ("target", "obstacle"):
            sel = table[(table["condition"] == cond) & (table["kind"] == kind)]
            rows = []
            for lo, hi in zip(edges[:-1], edges[1:], strict=True):
                b = sel[(sel["distance_m"] >= lo) & (sel["distance_m"] < hi)]
                n = len(b)
                rows.append({
                    "bin_m": [lo, hi], "n": n,
                    "person_deg": float(b["person_deg"].mean()) if n else math.nan,
                    "person_se_deg": float(b["person_deg"].std(ddof=1) / math.sqrt(n))
                    if n > 1 else math.nan,
                    "walker_deg": float(b["walker_deg"].mean()) if n else math.nan,
                    "without_deg": float(b["without_deg"].mean()) if n else math.nan})
            out.setdefault(cond, {})[kind] = rows
    return out


def report(summary: dict) -> list[str]:
    """The report's section (Markdown lines)."""
    if not summary:
        return ["Not computed (the walker has attention, or no step qualified).", ""]
    lines = [
        "At each moving step of the held-out trials, in the person's own state, the person's "
        "turn beside the walker's expected turn (the circular mean of its turn distribution) "
        "and beside the same walker without the module's term (what the module adds). "
        "Targets: the nearest target in view at 0.2-3 m and at least "
        f"{TARGET_MIN_BEARING_DEG:g} degrees off the heading; a turn toward it counts "
        "positive. Obstacles: the nearest obstacle in view at 0.2-"
        f"{OBSTACLE_MAX_M:g} m, within {OBSTACLE_MAX_BEARING_DEG:g} degrees of the heading "
        f"and on a collision course (the heading's line passes within {COURSE_M:g} m of its "
        "centre); a turn away from it counts positive. Person: mean ± its standard error. "
        "A walker that steers as people do here and still collects fewer targets or touches "
        "more obstacles over whole walks fails by where its own walks take it.", "",
        "| condition | module | distance (m) | steps | person (deg) | walker (deg) | "
             "walker without the module (deg) |", "|---|---|---|---|---|---|---|"]
    for cond, kinds in summary.items():
        for kind, rows in kinds.items():
            for r in rows:
                if not r["n"]:
                    continue
                se = r["person_se_deg"]  # None or NaN for a single step (JSON has no NaN)
                se = "" if se is None or math.isnan(se) else f" ± {se:.1f}"
                lines.append(f"| {cond} | {kind} | {r['bin_m'][0]:g}-{r['bin_m'][1]:g} | "
                             f"{r['n']} | {r['person_deg']:.1f}{se} | {r['walker_deg']:.1f} | "
                             f"{r['without_deg']:.1f} |")
    return lines + [""]
