"""Scored as Zhang et al. (2018) scored, and how ``walkway-expert-zhang`` differs from their model.

Zhang et al. excluded the samples within ``EXCLUDE_M`` of the path's first
and last waypoints (the start and the elevator) and reported the angular
error of the most probable heading on the fitted trials. :func:`table` scores
modfit's models that way (in sample and held out).

:data:`ORIGINAL` records their model's settings as published with the data
(the public repository of the data, ``human/config.py``, ``human/utils.py``
and ``human/world.py``); :func:`differences` sets them beside modfit's, read
from the log's settings, so the report's list comes from data, not prose.
"""

from __future__ import annotations

from collections.abc import Sequence

import pandas as pd

EXCLUDE_M = 0.6
"""Samples within this distance (m) of the first or last waypoint are not scored."""

ORIGINAL = {
    "source": "Zhang, Zhang, Hayhoe, Ballard & Stone (2018) PLoS Comput. Biol. 14:e1006518; "
              "code in corgiTrax/Sparse-Reinforcement-Learning (human/config.py, utils.py, "
              "world.py)",
    "step_len_m": 0.3,
    "distance_unit_m": 0.1,
    "distance": "centre distance after a step, rounded to whole units of 0.1 m, 0 inside the "
                "object's radius",
    "objects": "every object of a module inside the view cone (58 deg either side, up to "
               "10 m), each adding its own gamma^d term",
    "path": "the next 3 waypoints along the path, each a point attractor",
    "heading_grid": "16 absolute directions in the room's frame, 22.5 deg apart",
    "persistence": "none",
    "reported_err_deg": {"none": 17.0, "obst": 26.0, "targ": 25.0, "both": 27.0},
    "reported_err_note": "approximate, on the fitted trials; as quoted by the earlier version of "
                         "this analysis, not re-checked against the paper here",
}


def differences(settings: dict) -> list[dict]:
    """Rows ``{"aspect", "zhang", "modfit"}``: their model against ``walkway-expert-zhang``.

    Parameters
    ----------
    settings : dict
        The walkway log's settings (``LogMeta.settings``).
    """
    step = settings["step_len"]
    step = step["median"] if isinstance(step, dict) else float(step)
    turns = settings["candidate_turns_deg"]
    return [
        {"aspect": "step length of a candidate move",
         "zhang": f"{ORIGINAL['step_len_m']} m",
         "modfit": f"{step:.3f} m (median displacement per sample of this data)"},
        {"aspect": "distance",
         "zhang": ORIGINAL["distance"],
         "modfit": "edge distance after the step in metres, continuous, floored at 0"},
        {"aspect": "objects per module",
         "zhang": ORIGINAL["objects"],
         "modfit": "the nearest object of each module, wherever it is"},
        {"aspect": "path",
         "zhang": ORIGINAL["path"],
         "modfit": f"one look-ahead point {settings['path_lookahead']} m past the nearest "
                   f"centre-line point, distance measured from a path of width "
                   f"{settings['path_width']} m"},
        {"aspect": "heading grid",
         "zhang": ORIGINAL["heading_grid"],
         "modfit": f"{len(turns)} turns of {turns[1] - turns[0]:g} deg relative to the previous "
                   "displacement direction"},
        {"aspect": "discount units",
         "zhang": f"gamma per {ORIGINAL['distance_unit_m']} m",
         "modfit": "gamma per metre"},
    ]


def table(steps: pd.DataFrame, near_ends: pd.Series, summarise, conditions: Sequence[str]
          ) -> dict:
    """Scores of ``steps`` without the samples near the path's ends.

    Parameters
    ----------
    steps : DataFrame
        Step scores (:func:`analyses.walkway_cv.step_scores` columns and ``variant``).
    near_ends : Series of bool
        Indexed by ``(subject, trial, step)``: the sample is within :data:`EXCLUDE_M`
        of the first or last waypoint.
    summarise : callable
        :func:`analyses.walkway_cv.summarise`.
    conditions : sequence of str

    Returns
    -------
    dict
        ``{condition: {variant: summary row}}`` and ``n_excluded`` / ``n_scored``
        (steps of one variant).
    """
    key = pd.MultiIndex.from_arrays([steps["subject"].astype(str), steps["trial"].astype(int),
                                     steps["step"].astype(int)])
    drop = near_ends.reindex(key).fillna(False).to_numpy(bool)
    kept = steps[~drop]
    s = summarise(kept)
    out: dict = {"by_condition": {}}
    for c, sub in s.groupby("condition", sort=False):
        out["by_condition"][c] = {r["variant"]: {k: r[k] for k in r.index
                                                 if k not in ("variant", "condition")}
                                  for _, r in sub.iterrows()}
    one = steps["variant"] == steps["variant"].iloc[0]
    out["n_excluded"] = int(drop[one.to_numpy()].sum())
    out["n_scored"] = int((~drop[one.to_numpy()]).sum())
    out["conditions"] = [c for c in conditions if c in out["by_condition"]]
    return out
