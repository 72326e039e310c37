"""How people collect targets on the walkway: which target they were heading for, and how close.

Run::

    python -m analyses.walkway_collections --data DIR --out OUT [--doc MD]

``DIR`` is any walkway VR folder (``subjSS/SS_TRIAL_TASK.data``); without
``--data``, ``$MODFIT_WALKWAY_DATA``. Read from the recordings alone (no model
is fitted):

1. **Which target.** For every target a person collected (gone from the
   recording at sample ``t``), at ``k`` samples before ``t``: its distance and
   bearing from the walker (relative to the walker's heading,
   :func:`modfit.models.walker.trial_states`), whether it was in the walker
   model's view (+-``TARGET_FOV_DEG``, ``VIEW_RANGE``) and whether it was the nearest
   target in view - the one ``walkway-walker``'s target module looks at.
2. **How close.** For every target and obstacle, the closest the recorded path
   (segments between samples) came to its centre before it was gone, for the
   collected or touched ones, and over the whole trial for the others: how far
   the VR trigger reaches, against the radii the walker's walks use.

Writes ``walkway_collections.json`` and ``walkway_collections.md`` in ``OUT``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

LAGS = (1, 3, 5, 8, 12)
"""Samples before the collection at which the target is looked at."""
KINDS = ("targets", "obstacles")


def _gone_at(per_sample) -> list[int | None]:
    """Per object of the first sample (its rows, in order): the first sample where it is no
    longer listed (None: never), objects matched by :func:`modfit.models.walker.object_ids`."""
    from modfit.models.walker import object_ids

    ids = object_ids(per_sample)
    out: list[int | None] = []
    for k in range(len(ids[0])):
        out.append(next((t for t, here in enumerate(ids) if k not in here), None))
    return out


def closest_approach(xy: np.ndarray, centre) -> float:
    """The smallest distance from the polyline ``xy`` to ``centre``."""
    from modfit.walkway_rollout import centre_line_distance

    return float(centre_line_distance([centre], xy)[0])


def which_target(trials) -> dict:
    """Per lag: how often the collected target was in view, and the nearest in view."""
    from modfit.kernels.walker import wrap
    from modfit.models.walker import TARGET_FOV_DEG as FOV_DEG
    from modfit.models.walker import VIEW_RANGE, trial_states

    rows = {k: [] for k in LAGS}
    for trial in trials:
        st = trial_states(trial)
        first = np.asarray(trial.targets[0], dtype=float).reshape(-1, 2)
        for g, t in zip(first, _gone_at(trial.targets), strict=True):
            if t is None:
                continue
            for k in LAGS:
                u = t - k
                if u < 1:
                    continue
                here = np.asarray(trial.targets[u], dtype=float).reshape(-1, 2)
                x, z = trial.xy[u]
                c = np.hypot(here[:, 0] - x, here[:, 1] - z)
                phi = np.degrees(np.abs([wrap(math.atan2(q[1] - z, q[0] - x) - st.heading[u])
                                         for q in here]))
                me = int(np.argmin(np.abs(here - g).max(axis=1)))
                seen = (c <= VIEW_RANGE) & (phi <= FOV_DEG)
                nearest = seen[me] and c[me] == c[seen].min()
                rows[k].append((c[me], phi[me], bool(seen[me]), bool(nearest)))
    out = {}
    for k, r in rows.items():
        if not r:
            continue
        a = np.array(r, dtype=float)
        out[str(k)] = {"n": len(r), "distance_median_m": float(np.median(a[:, 0])),
                       "bearing_median_deg": float(np.median(a[:, 1])),
                       "in_view": float(a[:, 2].mean()), "nearest_in_view": float(a[:, 3].mean())}
    return out


def how_close(trials) -> dict:
    """Per kind: closest approaches of the collected (touched) objects and of the others."""
    out = {}
    for kind in KINDS:
        got, left = [], []
        for trial in trials:
            per_sample = getattr(trial, kind)
            first = np.asarray(per_sample[0], dtype=float).reshape(-1, 2)
            for g, t in zip(first, _gone_at(per_sample), strict=True):
                if t is None:
                    left.append(closest_approach(trial.xy, g))
                else:
                    got.append(closest_approach(trial.xy[:t + 1], g))
        e: dict = {"n_gone": len(got), "n_left": len(left)}
        if got:
            e["gone_percentiles_m"] = dict(zip(("5", "50", "95", "100"),
                                               np.percentile(got, [5, 50, 95, 100]).tolist(),
                                               strict=True))
        if left:
            e["left_percentiles_m"] = dict(zip(("0", "1", "5", "50"),
                                               np.percentile(left, [0, 1, 5, 50]).tolist(),
                                               strict=True))
        out[kind] = e
    return out


def render(res: dict) -> str:
    from modfit.models.walker import OBSTACLE_RADIUS, TARGET_RADIUS, VIEW_RANGE
    from modfit.models.walker import TARGET_FOV_DEG as FOV_DEG

    L = ["# How people collect targets on the walkway\n",
         "Generated by `analyses/walkway_collections.py` (do not edit by hand). Command:\n",
         f"    {res['command']}\n",
         f"Data: `{res['data']}`; {res['n_trials']} trials; run time {res['seconds']:.0f} s.\n",
         "## Which target\n",
         f"For each collected target, k samples before it was collected: its median distance "
         f"and bearing from the walker, and how often it was in the walker model's view "
         f"(+-{FOV_DEG:g} degrees, {VIEW_RANGE:g} m) and the nearest target in view (the one "
         "`walkway-walker`'s target module looks at).\n",
         "| k | collections | distance (m) | bearing (deg) | in view | nearest in view |",
         "|---|---|---|---|---|---|"]
    for k, e in res["which_target"].items():
        L.append(f"| {k} | {e['n']} | {e['distance_median_m']:.2f} | "
                 f"{e['bearing_median_deg']:.0f} | {e['in_view']:.0%} | "
                 f"{e['nearest_in_view']:.0%} |")
    L += ["", "## How close\n",
          "The closest the recorded path (segments between samples) came to each object's "
          "centre: before it was gone for the collected targets and touched obstacles, over "
          f"the whole trial for the others. The walks' radii: target {TARGET_RADIUS} m, "
          f"obstacle {OBSTACLE_RADIUS} m.\n",
          "| objects | gone | closest before gone: 5% / 50% / 95% / max (m) | left | "
          "closest pass of the others: min / 1% / 5% / 50% (m) |", "|---|---|---|---|---|"]
    for kind, e in res["how_close"].items():
        g = " / ".join(f"{v:.3f}" for v in e.get("gone_percentiles_m", {}).values()) or "-"
        o = " / ".join(f"{v:.3f}" for v in e.get("left_percentiles_m", {}).values()) or "-"
        L.append(f"| {kind} | {e['n_gone']} | {g} | {e['n_left']} | {o} |")
    return "\n".join(L) + "\n"


def main(argv=None) -> int:
    from analyses.walkway_data import DataNotFound, resolve_data_dir

    ap = argparse.ArgumentParser(prog="python -m analyses.walkway_collections",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=None,
                    help="walkway VR folder (default: $MODFIT_WALKWAY_DATA)")
    ap.add_argument("--out", type=Path, required=True, help="output folder")
    ap.add_argument("--doc", type=Path, default=None, help="also write the report here")
    a = ap.parse_args(argv)
    try:
        data = resolve_data_dir(a.data)
    except DataNotFound as e:
        print(f"walkway_collections: {e}", file=sys.stderr)
        return 2
    from modfit.formats.atomic import atomic_write
    from modfit.formats.walkway_trials import read_walkway_trials

    t0 = time.perf_counter()
    trials = [tr for _, tr in sorted(read_walkway_trials(data).items())]
    res = {"command": "python -m analyses.walkway_collections " + " ".join(
        str(x) for x in (argv if argv is not None else sys.argv[1:])),
        "data": str(data), "n_trials": len(trials),
        "which_target": which_target(trials), "how_close": how_close(trials)}
    res["seconds"] = time.perf_counter() - t0
    a.out.mkdir(parents=True, exist_ok=True)
    with atomic_write(a.out / "walkway_collections.json") as f:
        f.write(json.dumps(res, indent=1) + "\n")
    text = render(res)
    for target in [a.out / "walkway_collections.md"] + ([a.doc] if a.doc else []):
        with atomic_write(target) as f:
            f.write(text)
    print(f"wrote {a.out / 'walkway_collections.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
