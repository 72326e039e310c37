"""Where will a real walker be? The modular walker's routes against keep going and the path.

Run::

    python -m analyses.walkway_routes --data DIR --out OUT [--quick] [--jobs N] [--doc MD]

``DIR`` is any walkway VR folder (``subjSS/SS_TRIAL_TASK.data``); without
``--data``, ``$MODFIT_WALKWAY_DATA``. Per walker and condition the two
highest-numbered trials are held out (fewer where the walker has fewer than
three trials of the condition: at least one is kept for the fit); the rest are
the training trials, on which ``walkway-walker`` and ``walkway-expert-zhang``
are fitted per subject and condition. On the held-out trials:

1. position errors at horizons 0.5, 1, 2 and 3 m (:mod:`analyses.walkway_routes_score`)
   of the walker's predicted route (``predict_route``), keep going, path
   following and Zhang's model walked greedily, all at the recent speed;
2. the same with every predictor walked the person's true distance;
3. Wilcoxon signed-rank tests over trials, walker against each baseline;
4. a predictive check of whole trials (``walk_trial``) against the people;
5. figures; 6. ``walkway_routes.json``, ``route_origins.csv.gz``,
   ``ppc_trials.csv``, ``routes.png``, ``route_errors.png`` and
   ``walkway_routes.md`` in ``OUT``, each written atomically.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from analyses import walkway_routes_score as sc  # noqa: E402
from analyses import walkway_steering as steer  # noqa: E402
from analyses.walkway_data import DataNotFound, resolve_data_dir, subjects_in  # noqa: E402

WALKER = "walkway-walker"
ZHANG = "walkway-expert-zhang"
CONDITIONS = ("none", "obst", "targ", "both")
RESULT_FORMAT = "modfit.walkway_routes/2"  # 2: targets and obstacles counted by the walks' rule
QUICK = {"n_subjects": 1, "origin_every": 5, "n_walks": 4, "starts": 1}
FULL_STARTS = 5
ROUTE_TRIES = 3
"""A route is predicted again with twice the steps while shorter than needed, this many times."""


def split_trials(trials: dict, n_heldout: int = 2) -> dict:
    """``{(subject, condition): {"train": [trial, ...], "heldout": [...]}}`` by trial number.

    The ``n_heldout`` highest-numbered trials are held out, but at least one
    trial stays in training (a key with one trial has none held out).
    """
    keys: dict = {}
    for (s, t), tr in trials.items():
        keys.setdefault((str(s), tr.condition), []).append(int(t))
    out = {}
    for k, ts in keys.items():
        ts = sorted(ts)
        h = min(int(n_heldout), len(ts) - 1)
        out[k] = {"train": ts[:len(ts) - h], "heldout": ts[len(ts) - h:]}
    return out


def training_log(log, split: dict):
    """The steps of ``log`` from the training trials only."""
    from modfit.formats import BehaviourLog

    st = log.steps
    train = {(s, t) for (s, _), v in split.items() for t in v["train"]}
    mask = np.array([(str(s), int(t)) in train
                     for s, t in zip(st["subject"], st["info_trial"], strict=True)])
    return BehaviourLog(st[mask].reset_index(drop=True), log.meta, path=log.path)


def fit_by_condition(log, model: str, *, starts: int, seed: int, jobs: int) -> dict:
    """``{(subject, condition): params}`` of ``model`` fitted per subject and condition."""
    import modfit

    res = modfit.fit(log, model=model, by_condition=True, starts=starts, seed=seed,
                     progress=False, workers=max(1, int(jobs)))
    out = {}
    for f in res.fits:
        out[(str(f.subject), str(f.condition))] = {
            "params": {k: float(v) for k, v in f.params.items()},
            "loglik": float(f.loglik), "n_obs": int(f.n_obs), "converged": bool(f.converged)}
    return out


def _seed(seed: int, subject: str, trial: int, what: int) -> int:
    return int(np.random.SeedSequence([int(seed), int(subject), int(trial), what])
               .generate_state(1)[0])


def _trial_job(job: dict) -> dict:
    """Score one held-out trial (a process of its own with ``--jobs``)."""
    from modfit.models.registry import get_model
    from modfit.models.walker import trial_states
    from modfit.walkway_rollout import Scene, as_points, rollouts

    trial, settings = job["trial"], job["settings"]
    xy = np.asarray(trial.xy, dtype=float)
    ref = sc.reference_directions(xy, float(trial.heading[0]))
    model, wparams, zwalker = get_model(job["walker"]), job["walker_params"], job["zhang_walker"]
    states = trial_states(trial)  # the walker's causal headings and progress, computed once
    attention = getattr(model, "attention_series", lambda *_: None)(wparams, trial)

    def walker_route(t, v, need, nmax):
        k = max(nmax, int(math.ceil(need / v))) + 2
        att = {} if attention is None else {"attention": attention[t]}
        for _ in range(ROUTE_TRIES):
            r = np.asarray(model.predict_route(wparams, trial, t, k, states=states, **att),
                           dtype=float)
            if sc.arc_lengths(r)[-1] >= need:
                break
            k *= 2
        return r, True

    def zhang_route(t, v, need, nmax):
        k = max(nmax, int(math.ceil(need / v))) + 1
        scene = Scene(as_points(trial.targets[t]), as_points(trial.obstacles[t]),
                      as_points(trial.waypoints))
        r = rollouts(zwalker, scene, xy[t], float(ref[t]), v, k, np.zeros((1, k)),
                     greedy=True)[0][0]
        return r, False

    keep = [] if job["keep"] else None
    rows, clipped = sc.score_trial(trial, {"walker": walker_route, "zhang": zhang_route},
                                   settings, keep=keep)
    walks = model.walk_trial(wparams, trial, int(settings["n_walks"]), job["ppc_seed"])
    per_walk = sc.walks_ppc(walks, trial.waypoints)
    base = {"subject": str(trial.subject), "condition": trial.condition,
            "trial": int(trial.trial)}
    start = sc.walk_start(trial, walks)
    ppc = [{**base, "who": "person", "start_sample": start, **sc.person_ppc(trial, start)},
           {**base, "who": "walker", **{k: float(v.mean()) for k, v in per_walk.items()},
            **{f"{k}_sd": float(v.std(ddof=1)) if len(v) > 1 else math.nan
               for k, v in per_walk.items()}}]
    shown = None
    if job["keep"]:
        ns = np.asarray(walks["n_steps"], dtype=int)
        shown = {"origins": keep, "walks": [np.asarray(walks["xy"])[k, :ns[k] + 1]
                                            for k in range(min(3, len(ns)))]}
    steering = [{**base, **r} for r in steer.step_rows(model, wparams, trial)]
    return {"key": (str(trial.subject), int(trial.trial)), "rows": rows, "clipped": clipped,
            "ppc": ppc, "steering": steering, "shown": shown}


def _map(fn, jobs_list, jobs: int, desc: str):
    from tqdm import tqdm

    if jobs > 1 and len(jobs_list) > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(min(jobs, len(jobs_list))) as ex:
            return list(tqdm(ex.map(fn, jobs_list), total=len(jobs_list), desc=desc,
                             file=sys.stderr))
    return [fn(j) for j in tqdm(jobs_list, desc=desc, file=sys.stderr)]


def code_version() -> dict:
    """The repository's commit and whether the files of the models and this analysis differ."""
    import subprocess

    root = Path(__file__).resolve().parents[1]
    files = ["modfit/models/walker.py", "modfit/kernels/walker.py", "modfit/walkway_rollout.py",
             "analyses/walkway_routes.py", "analyses/walkway_routes_score.py"]
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True,
                              text=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", *files], cwd=root,
                               capture_output=True, text=True, timeout=10).stdout.split("\n")
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "changed_files": None}
    return {"commit": head or None,
            "changed_files": [ln[3:] for ln in dirty if ln.strip()]}


def _clean(x):
    if isinstance(x, dict):
        return {str(k): _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(float(x)) else None
    if isinstance(x, np.ndarray):
        return _clean(x.tolist())
    return x


def run(data_dir: Path, out_dir: Path, *, quick: bool = False, jobs: int = 1, seed: int = 0,
        command: str = "", walker: str = WALKER) -> dict:
    """Every step; writes the outputs into ``out_dir`` and returns the JSON's content.

    ``walker`` is the route-predicting model scored as "the walker" (default
    the default walker, :data:`WALKER`).
    """
    from analyses import walkway_routes_report as rep
    from modfit.formats.atomic import atomic_write
    from modfit.formats.walkway_trials import read_walkway_trials
    from modfit.formats.walkway_vr import read_walkway_vr
    from modfit.models.registry import get_model
    from modfit.walkway_rollout import walker_from_params

    t0 = time.perf_counter()
    code = code_version()  # before anything runs: the code the numbers come from
    timings = {}
    out_dir.mkdir(parents=True, exist_ok=True)
    settings = {**sc.SETTINGS}
    subjects = None
    starts = FULL_STARTS
    if quick:
        subjects = subjects_in(data_dir)[:QUICK["n_subjects"]]
        settings.update(origin_every=QUICK["origin_every"], n_walks=QUICK["n_walks"])
        starts = QUICK["starts"]
    if not hasattr(get_model(walker), "predict_route"):  # fails early and clearly
        from modfit.errors import ModelSpecError

        raise ModelSpecError(f"model {walker!r} does not predict routes")

    t = time.perf_counter()
    log = read_walkway_vr(data_dir, subjects=subjects)
    trials = read_walkway_trials(data_dir, subjects=subjects)
    split = split_trials(trials, settings["n_heldout"])
    conds = [c for c in CONDITIONS if any(k[1] == c for k in split)]
    train = training_log(log, split)
    timings["read_s"] = time.perf_counter() - t

    t = time.perf_counter()
    fits = {}
    for name, model in (("walker", walker), ("zhang", ZHANG)):
        print(f"fitting {model} per subject and condition ...", file=sys.stderr)
        fits[name] = fit_by_condition(train, model, starts=starts, seed=seed, jobs=jobs)
    timings["fits_s"] = time.perf_counter() - t

    t = time.perf_counter()
    zmodel = get_model(ZHANG)
    shown_keys = {}
    for (s, c), v in sorted(split.items(), key=lambda kv: (int(kv[0][0]), kv[0][1])):
        if v["heldout"] and c not in shown_keys:
            shown_keys[c] = (s, v["heldout"][0])
    jobs_list, skipped = [], []
    for (s, c), v in split.items():
        if not v["heldout"] or (s, c) not in fits["walker"] or (s, c) not in fits["zhang"]:
            skipped.append({"key": f"{s}@{c}", "why": "no held-out trial" if not v["heldout"]
                            else "a fit is missing"})
            continue
        for tr in v["heldout"]:
            jobs_list.append({
                "trial": trials[(s, tr)], "settings": settings, "walker": walker,
                "walker_params": fits["walker"][(s, c)]["params"],
                "zhang_walker": walker_from_params(zmodel, fits["zhang"][(s, c)]["params"],
                                                   log.meta),
                "keep": (s, tr) in shown_keys.values(),
                "ppc_seed": _seed(seed, s, tr, 1)})
    jobs_list.sort(key=lambda j: (int(j["trial"].subject), j["trial"].trial))
    results = _map(_trial_job, jobs_list, jobs, "held-out trials")
    timings["score_s"] = time.perf_counter() - t

    scores = pd.DataFrame([r for res in results for r in res["rows"]])
    ppc_table = pd.DataFrame([r for res in results for r in res["ppc"]])
    summary = sc.summarise(scores, conds)
    goal = sc.goal(summary, conds)
    goal_other = {"walker_recent_speed": sc.goal(summary, conds, model="walker"),
                  "true_distance": sc.goal(summary, conds, mode="true", model="walker")}
    ppc = sc.summarise_ppc(ppc_table, conds)
    steering = steer.summarise(
        pd.DataFrame([r for res in results for r in res["steering"]]), conds)
    with atomic_write(out_dir / "route_origins.csv.gz", "wb") as f:
        scores.to_csv(f, index=False, compression="gzip")
    with atomic_write(out_dir / "ppc_trials.csv") as f:
        ppc_table.to_csv(f, index=False)

    t = time.perf_counter()
    shown = {c: (k, next(r["shown"] for r in results if r["key"] == k))
             for c, k in shown_keys.items() if any(r["key"] == k for r in results)}
    rep.plot_routes(out_dir / "routes.png", trials, shown, log.meta.settings,
                    horizon=2.0, conditions=conds)
    rep.plot_errors(out_dir / "route_errors.png", summary, conds)
    timings["figures_s"] = time.perf_counter() - t

    result = {
        "format": RESULT_FORMAT,
        "settings": {
            "data": str(data_dir), "command": command, "quick": quick, "jobs": jobs,
            "seed": seed, "starts": starts, "walker_model": walker, "zhang_model": ZHANG,
            "subjects": sorted({k[0] for k in split}, key=int), "conditions": conds,
            **settings,
            "route_tries": ROUTE_TRIES, "code": code,
            "walker_parameters": list(get_model(walker).parameter_names),
            "definitions": {
                "origin": "samples t >= recent_steps with recent speed v (mean step length over "
                          "the last recent_steps samples) >= min_speed; n = max(1, round(H/v)) "
                          "samples; t + n <= N - 1 at the longest horizon",
                "keep_going": "straight on along the last non-zero displacement direction",
                "path_following": "centre-line point that distance further along the path "
                                  "than the walker's nearest (clipped at the path's end)",
                "walker": "walker_own: the walker's prediction (predict_route of "
                          "walkway-walker from the origin: its position after n of its own "
                          "steps, at its own expected speed); walker: the same route read at "
                          "the arc length of the mode (recent speed or the person's distance)",
                "zhang": "walkway-expert-zhang walked greedily (most probable turn) at speed v",
                "recent": "every predictor walks n*v metres",
                "true": "every predictor walks the person's distance (summed step lengths "
                        "from t to t+n)",
                "error": "distance to the person's position at sample t+n; mean over a "
                         "trial's origins, then over trials",
                "test": "two-sided Wilcoxon signed-rank test over trials (scipy.stats.wilcoxon)",
                "ppc": "walk_trial's sampled walks from the sample it starts at to the path's "
                       "end; the person's measures from the same sample on: targets and "
                       "obstacles = objects gone from the recording by its last line, distance "
                       "to the centre line = mean over samples, time = samples to the end",
            },
        },
        "split": {f"{s}@{c}": v for (s, c), v in sorted(split.items())},
        "fits": {name: {f"{s}@{c}": v for (s, c), v in sorted(f.items())}
                 for name, f in fits.items()},
        "n_heldout_trials": len(jobs_list), "skipped": skipped,
        "n_origins": int(scores[["subject", "trial", "step"]].drop_duplicates().shape[0])
        if len(scores) else 0,
        "clipped_route_readings": {
            name: {k: int(sum(r["clipped"][name][k] for r in results))
                   for k in ("n", "path_ends_first")} for name in ("walker", "zhang")},
        "n_route_readings": int(2 * len(scores)),  # per model: two modes per row
        "errors": summary, "goal": goal, "goal_other": goal_other, "ppc": ppc,
        "ppc_goal": sc.ppc_goal(ppc, conds), "steering": steering,
        "figure_trials": {c: list(k) for c, (k, _) in shown.items()},
        "timings_s": timings,
    }
    result["run_time_s"] = time.perf_counter() - t0
    result = _clean(result)
    with atomic_write(out_dir / "walkway_routes.json") as f:
        f.write(json.dumps(result, indent=1, allow_nan=False) + "\n")
    with atomic_write(out_dir / "walkway_routes.md") as f:
        f.write(rep.render(result))
    return result


def main(argv=None) -> int:
    """Command line entry point."""
    ap = argparse.ArgumentParser(prog="python -m analyses.walkway_routes", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, default=None,
                    help="walkway VR folder (default: $MODFIT_WALKWAY_DATA)")
    ap.add_argument("--out", type=Path, required=True, help="output folder")
    ap.add_argument("--quick", action="store_true",
                    help=f"first {QUICK['n_subjects']} subject(s), every "
                         f"{QUICK['origin_every']}th origin, {QUICK['n_walks']} walks, 1 start")
    ap.add_argument("--jobs", type=int, default=1, help="processes for fits and trials")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--walker", default=WALKER,
                    help=f"the route-predicting model scored as the walker (default {WALKER})")
    ap.add_argument("--doc", type=Path, default=None,
                    help="also write the report here (e.g. docs/walkway-routes.md)")
    ap.add_argument("--doc-only", action="store_true",
                    help="only render the report again from OUT/walkway_routes.json")
    a = ap.parse_args(argv)
    if a.doc_only:
        from analyses.walkway_routes_report import render
        from modfit.formats.atomic import atomic_write

        res = json.loads((a.out / "walkway_routes.json").read_text(encoding="utf-8"))
        for target in [a.out / "walkway_routes.md"] + ([a.doc] if a.doc else []):
            with atomic_write(target) as f:
                f.write(render(res))
        return 0
    try:
        data = resolve_data_dir(a.data)
    except DataNotFound as e:
        print(str(e), file=sys.stderr)
        return 2
    from modfit.errors import ModelSpecError

    command = "python -m analyses.walkway_routes " + " ".join(
        str(x) for x in (argv if argv is not None else sys.argv[1:]))
    try:
        res = run(data, a.out, quick=a.quick, jobs=a.jobs, seed=a.seed, command=command,
                  walker=a.walker)
    except ModelSpecError as e:
        print(f"walkway_routes: {e}", file=sys.stderr)
        return 2
    if a.doc is not None:
        from modfit.formats.atomic import atomic_write

        with atomic_write(a.doc) as f:
            f.write((a.out / "walkway_routes.md").read_text(encoding="utf-8"))
    print(f"wrote {a.out / 'walkway_routes.json'} in {res['run_time_s']:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
