"""The expert modular model on the real human walkway trials (Zhang et al. 2018 data).

Run::

    python -m analyses.walkway_human --data DIR --out OUT [--quick] [--jobs 2]
        [--doc docs/walkway-human.md]

``DIR`` is any folder of the walkway VR format (``subjSS/SS_TRIAL_TASK.data``;
any subjects, any number of trials); without ``--data`` the folder named by
``$MODFIT_WALKWAY_DATA`` is used. Every number lands in
``OUT/walkway_human.json``; tables as CSV, figures as PNG; the results page is
rendered from the JSON by :mod:`analyses.walkway_report`.

Steps:

0. Read the trials (:mod:`analyses.walkway_data`, the reader
   :mod:`modfit.formats.walkway_vr`), the path oriented the way each trial is
   walked; for comparison the path angle with the files' own waypoint order.
1. Per subject and condition, the expert fits, normalised weights and the key
   claim; 2. ``walkway-expert-latent``'s active set per trial
   (:mod:`analyses.walkway_fits`).
3. Leave-one-trial-out prediction of the next heading (:mod:`analyses.walkway_cv`).
4. From the same held-out fits: where the walker goes over the next 1 and 2 m
   (:mod:`analyses.walkway_rollout`) and whole trials walked by the model
   (:mod:`analyses.walkway_ppc`).
5. Scored as Zhang et al. scored (:mod:`analyses.walkway_zhang`).
6. Figures (:mod:`analyses.walkway_figures`).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

# one BLAS thread: the fits are many small problems (L-BFGS-B is 3x slower with threads)
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from analyses import walkway_cv as cv  # noqa: E402
from analyses import walkway_ppc as ppc  # noqa: E402
from analyses import walkway_rollout as ro  # noqa: E402
from analyses import walkway_zhang as zh  # noqa: E402
from analyses.walkway_data import (  # noqa: E402
    DataNotFound,
    load_walkway,
    near_path_ends,
    resolve_data_dir,
    subjects_in,
)
from analyses.walkway_figures import plot_heldout, plot_trajectories, plot_weights  # noqa: E402
from analyses.walkway_fits import (  # noqa: E402
    CONDITIONS,
    MODULES,
    claim_test,
    condition_datasets,
    fit_conditions,
    latent_agreement,
    table_records,
    weight_means,
)

#: Version of ``walkway_human.json``'s layout: a saved result of another
#: version is not reused (the paper build runs the analysis again).
RESULT_VERSION = 3
FIXED_GAMMA = 0.5
"""Common discount of the fixed-discount fit (distances in metres)."""
QUICK_N_SUBJECTS = 2
"""``--quick`` uses the folder's first subjects (numeric order)."""
QUICK_ROLLOUT = {"n_walks": 5, "origin_every": 4}
QUICK_PPC = {"n_walks": 5}


def _clean(x):
    if isinstance(x, dict):
        return {str(k): _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, (np.bool_, bool)):
        return bool(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return None if not math.isfinite(float(x)) else float(x)
    if isinstance(x, np.ndarray):
        return _clean(x.tolist())
    return x


def _by_cond(df: pd.DataFrame) -> dict:
    out = {}
    for c, sub in df.groupby("condition", sort=False):
        out[c] = {r["variant"]: {k: r[k] for k in r.index if k not in ("variant", "condition")}
                  for _, r in sub.iterrows()}
    return out


def _heldout_steps(datasets, meta, variants, *, starts, seed, max_folds, jobs):
    if jobs > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(jobs) as ex:
            return cv.leave_one_trial_out(datasets, meta, variants, starts=starts, seed=seed,
                                          max_folds=max_folds, map_fn=ex.map)
    return cv.leave_one_trial_out(datasets, meta, variants, starts=starts, seed=seed,
                                  max_folds=max_folds)


def _in_sample(fits: dict, datasets: dict) -> pd.DataFrame:
    """Step scores of the full fits on their own (fitted) trials."""
    parts = []
    for name in ("zhang", "expert", "expert_vm"):
        table = fits[name]
        v = next(x for x in cv.make_variants(MODULES) if x.name == name)
        for key, data in datasets.items():
            s, c = key.split("@")
            row = table[(table["subject"] == s) & (table["condition"] == c)].iloc[0]
            params = {p: row[p] for p in row.index if p.startswith(("w_", "gamma_"))
                      or p in ("kappa", "nu")}
            sc = cv.step_scores(cv.predict(v, params, data), data)
            sc.insert(0, "variant", name)
            parts.append(sc)
    return pd.concat(parts, ignore_index=True)


def run(data_dir: Path, out_dir: Path, *, quick: bool = False, jobs: int = 1, seed: int = 0,
        compare_reader: bool = True, command: str = "") -> dict:
    """Run every step; write CSV, PNG and ``walkway_human.json`` into ``out_dir``.

    Parameters
    ----------
    data_dir : Path
        A walkway VR folder (any subjects and trials of the format).
    out_dir : Path
        Output folder (created).
    quick : bool
        The folder's first :data:`QUICK_N_SUBJECTS` subjects, one optimiser
        start, one held-out trial per subject and condition, fewer walks.
    jobs : int
        Processes for the held-out fits.
    seed : int
        Root of every random number.
    compare_reader : bool
        Also run the held-out fits with the files' waypoint order.
    command : str
        The command line, recorded in the JSON.

    Returns
    -------
    dict
        The JSON written to ``out_dir / "walkway_human.json"``.
    """
    t0 = time.perf_counter()
    out_dir.mkdir(parents=True, exist_ok=True)
    subjects = subjects_in(data_dir)[:QUICK_N_SUBJECTS] if quick else None
    starts_fit, starts_cv = (1, 1) if quick else (6, 3)
    max_folds = 1 if quick else None
    rollout_settings = {**ro.SETTINGS, **(QUICK_ROLLOUT if quick else {})}
    ppc_settings = {**ppc.SETTINGS, **(QUICK_PPC if quick else {})}
    timings = {}

    log, records, directions = load_walkway(data_dir, subjects)
    directions.to_csv(out_dir / "path_direction.csv", index=False)
    meta = log.meta
    conds = [c for c in CONDITIONS if c in set(log.steps["condition"])]
    variants = cv.make_variants(meta.module_names)
    if quick:
        keep = {"uniform", "keep_going", "keep_going_vm", "path_only", "zhang", "expert",
                "expert_vm"}
        variants = [v for v in variants if v.name in keep]

    # 1. fits per subject and condition
    t = time.perf_counter()
    fits = {
        "expert": fit_conditions(log, "walkway-expert", starts=starts_fit, seed=seed),
        "zhang": fit_conditions(log, "walkway-expert-zhang", starts=starts_fit, seed=seed),
        "expert_fixed_gamma": fit_conditions(
            log, "walkway-expert", starts=starts_fit, seed=seed,
            fixed={f"gamma_{m}": FIXED_GAMMA for m in MODULES}),
        "expert_vm": fit_conditions(log, "walkway-expert-vm", starts=starts_fit, seed=seed),
    }
    for name, table in fits.items():
        table.to_csv(out_dir / f"fits_{name}.csv", index=False)
    timings["fits_s"] = time.perf_counter() - t

    # 2. latent activation
    t = time.perf_counter()
    latent, latent_trials = latent_agreement(log, starts=starts_fit, seed=seed)
    latent_trials.to_csv(out_dir / "latent_trials.csv", index=False)
    timings["latent_s"] = time.perf_counter() - t

    # 3. held-out prediction of the next heading
    t = time.perf_counter()
    datasets = condition_datasets(log)
    steps = _heldout_steps(datasets, meta, variants, starts=starts_cv, seed=seed,
                           max_folds=max_folds, jobs=jobs)
    steps.to_csv(out_dir / "heldout_steps.csv.gz", index=False)
    summary = cv.summarise(steps)
    summary.to_csv(out_dir / "heldout_summary.csv", index=False)
    trials = cv.trial_table(steps)
    comps = pd.concat([cv.versus(trials, v.name) for v in variants if v.name != "keep_going"],
                      ignore_index=True)
    comps.to_csv(out_dir / "heldout_vs_keep_going.csv", index=False)
    comps_vm = None
    if "keep_going_vm" in {v.name for v in variants}:
        comps_vm = pd.concat(
            [cv.versus(trials, v, "keep_going_vm") for v in ("path_persist", "expert", "expert_vm")
             if v in {x.name for x in variants}], ignore_index=True)
        comps_vm.to_csv(out_dir / "heldout_vs_keep_going_vm.csv", index=False)
    timings["heldout_s"] = time.perf_counter() - t

    # 4. multi-step prediction and the predictive check, with the held-out fits
    t = time.perf_counter()
    walk_variants = [v for v in variants if v.name in ro.ROLLOUT_VARIANTS]
    walkers = ro.walkers_for(ro.fold_params(steps, [v.name for v in walk_variants]),
                             walk_variants, meta)
    origins = ro.origin_scores(log, records, walkers, settings=rollout_settings, seed=seed)
    origins.to_csv(out_dir / "rollout_origins.csv.gz", index=False)
    rollout_summary = ro.summarise(origins, conds)
    horizon = f"{max(rollout_settings['horizons_m']):g}"
    goals = {m: ro.goal(rollout_summary, m, horizon, conds)
             for m in ("expert", "expert_vm") if m in {v.name for v in walk_variants}}
    timings["rollout_s"] = time.perf_counter() - t
    t = time.perf_counter()
    ppc_walkers = {k: w for k, w in walkers.items() if k[0] in ppc.PPC_VARIANTS}
    ppc_table, ppc_walks = ppc.trial_walks(log, records, ppc_walkers, settings=ppc_settings,
                                           seed=seed)
    ppc_table.to_csv(out_dir / "ppc_trials.csv", index=False)
    ppc_summary = ppc.summarise(ppc_table, conds)
    timings["ppc_s"] = time.perf_counter() - t

    # the path angle with the files' waypoint order (the models with persistence)
    reader = None
    if compare_reader:
        t = time.perf_counter()
        raw = log.steps.copy()
        raw["info_angle_path"] = raw["info_angle_path_file_order"]
        from modfit.formats import BehaviourLog

        raw_log = BehaviourLog(raw, meta, path=log.path, validate=False)
        chosen = [v for v in variants if v.name in ("expert", "expert_vm")]
        raw_steps = cv.leave_one_trial_out(condition_datasets(raw_log), meta, chosen,
                                           starts=starts_cv, seed=seed, max_folds=max_folds)
        reader = cv.summarise(raw_steps)
        reader.to_csv(out_dir / "heldout_summary_file_order_path_angle.csv", index=False)
        timings["reader_compare_s"] = time.perf_counter() - t

    # in sample (fitted trials), as the original study reports; and scored as it scored
    in_sample_steps = _in_sample(fits, datasets)
    in_sample = cv.summarise(in_sample_steps)
    in_sample.to_csv(out_dir / "in_sample_summary.csv", index=False)
    ends = pd.Series(near_path_ends(log, records, zh.EXCLUDE_M), index=pd.MultiIndex.from_arrays(
        [log.steps["subject"].astype(str), log.steps["info_trial"].astype(int),
         log.steps["step"].astype(int)]))
    zhang_scored = {
        "exclude_m": zh.EXCLUDE_M,
        "in_sample": zh.table(in_sample_steps, ends, cv.summarise, conds),
        "heldout": zh.table(steps, ends, cv.summarise, conds),
    }

    # 6. figures
    t = time.perf_counter()
    plot_subject = log.subjects[0]
    plot_trajectories(out_dir / "trajectories.png", log, steps, records, plot_subject)
    plot_weights(out_dir / "normalised_weights.png",
                 {"free discounts (walkway-expert)": fits["expert"],
                  "no persistence (walkway-expert-zhang)": fits["zhang"],
                  f"discounts fixed at {FIXED_GAMMA}": fits["expert_fixed_gamma"]})
    plot_heldout(out_dir / "heldout_errors.png", summary, variants)
    ro.plot(out_dir / "rollout_errors.png", rollout_summary, conds)
    ppc_variant = "expert_vm" if any(k[0] == "expert_vm" for k in ppc_walks) else "expert"
    ppc_subject = next((k[1] for k in ppc_walks if k[0] == ppc_variant), plot_subject)
    ppc.plot(out_dir / "ppc_trials.png", log, records, ppc_walks, ppc_variant, ppc_subject, conds)
    timings["figures_s"] = time.perf_counter() - t

    param_cols = ([f"w_{m}" for m in MODULES] + [f"gamma_{m}" for m in MODULES]
                  + ["kappa", "nu"])
    fit_cols = (["subject", "condition"] + param_cols + [f"se_{p}" for p in param_cols]
                + [f"wn_{m}" for m in MODULES] + [f"se_wn_{m}" for m in MODULES]
                + ["loglik", "n_obs", "loglik_per_step", "converged", "at_bound", "bound_params",
                   "hessian_pd", "n_starts_at_best"])
    beats = {}
    kg = summary[summary["variant"] == "keep_going"].set_index("condition")
    for v in variants:
        if v.name == "keep_going":
            continue
        s = summary[summary["variant"] == v.name].set_index("condition")
        beats[v.name] = {c: {col: bool(s.loc[c, col] < kg.loc[c, col]) if "err" in col
                             else bool(s.loc[c, col] > kg.loc[c, col])
                             for col in ("err_argmax", "err_circmean", "err_argmax_moving",
                                         "err_circmean_moving", "loglik_per_step")}
                         for c in s.index}
    geo = meta.settings
    result = {
        "format": "modfit.walkway_human/1",
        "settings": {
            "data": str(data_dir), "quick": quick, "command": command,
            "subjects": list(log.subjects), "conditions": conds,
            "n_steps": int(len(log.steps)), "n_trials": int(log.steps.groupby(
                ["subject", "episode"]).ngroups),
            "trials_per_condition": {c: int(log.steps[log.steps["condition"] == c].groupby(
                ["subject", "episode"]).ngroups) for c in conds},
            "starts_fit": starts_fit, "starts_heldout": starts_cv, "seed": seed,
            "max_folds": max_folds, "fixed_gamma": FIXED_GAMMA,
            "moving_min_m": cv.MOVING_MIN_M, "jobs": jobs,
            "n_turns": len(geo["candidate_turns_deg"]),
            "turn_step_deg": float(geo["candidate_turns_deg"][1] - geo["candidate_turns_deg"][0]),
            "path_lookahead_m": float(geo["path_lookahead"]),
            "weight_upper_bound": 50.0,
            "variants": {v.name: {"label": v.label, "model": v.model, "free": list(v.free),
                                  "fixed": v.fixed, "tie_weights": v.tie_weights}
                         for v in variants},
            "error_definition": "mean over steps within a trial, then over trials, of "
                                "|wrap(info_move_dir - predicted direction)|; predicted "
                                "direction = info_ref_dir + argmax turn (or the circular mean "
                                "of the turns weighted by P)",
            "loglik_definition": "sum over held-out steps of log P(observed action) / steps",
            "rollout": rollout_settings,
            "ppc": ppc_settings,
            "zhang_original": zh.ORIGINAL,
        },
        "path_direction": {
            "n_trials": int(len(directions)),
            "n_reversed": int(directions["reversed"].sum()),
            "ahead_share_file_order": float(directions["ahead_file_order"].mean()),
            "ahead_share_fixed": float(directions["ahead_fixed"].mean()),
            "note": "share of moving steps with the path look-ahead point in front of the "
                    "walker (|angle| < 90 deg), mean over trials",
        },
        "fits": {name: table_records(t, fit_cols) for name, t in fits.items()},
        "normalised_weights": {
            name: weight_means(t, [f"wn_{m}" for m in MODULES]) for name, t in fits.items()},
        "claims": {name: claim_test(t) for name, t in fits.items()},
        "latent": latent,
        "heldout": {
            "by_condition": _by_cond(summary),
            "vs_keep_going": table_records(comps, list(comps.columns)),
            "vs_keep_going_vm": None if comps_vm is None else table_records(
                comps_vm, list(comps_vm.columns)),
            "beats_keep_going": beats,
        },
        "in_sample": {"by_condition": _by_cond(in_sample)},
        "file_order_path_angle_heldout": (
            None if reader is None else {"by_condition": _by_cond(reader)}
        ),
        "rollout": {"by_horizon": rollout_summary, "goal": goals,
                    "n_origins": int(len(origins) // max(len(rollout_settings["horizons_m"]), 1))},
        "ppc": {"by_condition": ppc_summary, "plot": {"variant": ppc_variant,
                                                      "subject": ppc_subject}},
        "zhang_scored": zhang_scored,
        "zhang_differences": zh.differences(geo),
        "timings_s": timings,
        "result_version": RESULT_VERSION,
    }
    result["run_time_s"] = time.perf_counter() - t0
    result = _clean(result)
    text = json.dumps(result, indent=1, allow_nan=False)
    from modfit.formats.atomic import atomic_write

    with atomic_write(out_dir / "walkway_human.json") as f:
        f.write(text + "\n")
    return result


def main(argv=None) -> int:
    """Command line entry point."""
    from analyses.walkway_report import write_doc

    ap = argparse.ArgumentParser(prog="python -m analyses.walkway_human", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, default=None,
                    help="walkway VR folder (default: $MODFIT_WALKWAY_DATA)")
    ap.add_argument("--out", type=Path, required=True, help="output folder")
    ap.add_argument("--quick", action="store_true",
                    help=f"first {QUICK_N_SUBJECTS} subjects, 1 start, 1 fold per key")
    ap.add_argument("--jobs", type=int, default=1, help="processes for the held-out fits")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--doc", type=Path, default=None,
                    help="also write the results page (e.g. docs/walkway-human.md)")
    ap.add_argument("--no-reader-compare", action="store_true",
                    help="skip the held-out run with the path angle of the files' waypoint order")
    ap.add_argument("--doc-only", action="store_true",
                    help="only write --doc from an existing OUT/walkway_human.json")
    a = ap.parse_args(argv)
    if a.doc_only:
        if a.doc is None:
            ap.error("--doc-only needs --doc")
        res = json.loads((a.out / "walkway_human.json").read_text(encoding="utf-8"))
        write_doc(res, a.doc)
        return 0
    try:
        data = resolve_data_dir(a.data)
    except DataNotFound as e:
        print(str(e), file=sys.stderr)
        return 2
    command = "python -m analyses.walkway_human " + " ".join(
        str(x) for x in (argv if argv is not None else sys.argv[1:]))
    res = run(data, a.out, quick=a.quick, jobs=a.jobs, seed=a.seed,
              compare_reader=not a.no_reader_compare, command=command)
    if a.doc is not None:
        write_doc(res, a.doc)
    print(f"wrote {a.out / 'walkway_human.json'} in {res['run_time_s']:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
