"""Do the walker's instructed module weights rise where the instruction asks for them?

``python -m analyses.walkway_weights --data DIR --out OUTDIR [--starts N] [--model M] [--quick]``

The default walker (``walkway-walker``, or ``--model``) is fitted to every trial of each
walker and condition with the target and obstacle discounts held at
``--gamma`` (0.5 per m: with free discounts, weight and discount trade off),
and each walker's weights are compared across conditions:

- the target weight should be higher in ``targ`` than in ``none`` and in
  ``both`` than in ``obst`` (the conditions that ask for targets against those
  that do not, the other instruction held);
- the obstacle weight higher in ``obst`` than in ``none`` and in ``both``
  than in ``targ``.

The same comparisons are made a second time with the discounts held at each
walker's own values instead: those of a fit to all of the walker's trials,
every condition pooled (a discount is how far ahead a walker values objects;
the instruction is expected to change what the objects are worth, the module
weights). Fits whose weights end at a bound are named in both readings.

A walker "rises" for a module when both of its matched comparisons hold (the
strict reading, fixed before the run). A second reading is reported beside it:
the mean weight over the two conditions that ask for the module above the mean
over the two that do not. The goal (issue 19) is that at least 75 % of walkers
rise for each module. ``--quick`` (the paper's quick build) fits the first
2 walkers with 1 start; its numbers are not the paper's. Outputs:
``walkway_weights.json`` and ``walkway_weights.md`` in OUTDIR.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

COMPARISONS = {
    "w_target": [("targ", "none"), ("both", "obst")],
    "w_obstacle": [("obst", "none"), ("both", "targ")],
}
GOAL_SHARE = 0.75
QUICK = {"n_subjects": 2, "starts": 1}


def weight_table(fits) -> dict:
    """``{subject: {condition: {param: value}}}`` of a by-condition FitResult."""
    out: dict = {}
    for f in fits:
        if f.params:
            out.setdefault(str(f.subject), {})[str(f.condition)] = dict(f.params)
    return out


def bound_table(fits) -> dict:
    """``{subject: {condition: [parameters at a bound]}}`` of a by-condition FitResult."""
    out: dict = {}
    for f in fits:
        if f.params and f.bound_params:
            out.setdefault(str(f.subject), {})[str(f.condition)] = list(f.bound_params)
    return out


def own_discounts(log, model: str, starts: int) -> tuple[dict, list]:
    """Each walker's discounts fitted to all of its trials (conditions pooled), and, with
    them held, the walker's by-condition fits."""
    import modfit

    pooled = modfit.fit(log, model=model, starts=starts)
    gammas = {str(f.subject): {k: float(f.params[k]) for k in ("gamma_target", "gamma_obstacle")}
              for f in pooled.fits if f.params}
    fits = []
    for subj, held in gammas.items():
        fits += list(modfit.fit(log.subset([subj]), model=model, by_condition=True,
                                fixed=held, starts=starts).fits)
    return gammas, fits


def compare(table: dict) -> dict:
    """Per module: each walker's comparisons and the share of walkers whose weight rises."""
    result = {}
    for param, pairs in COMPARISONS.items():
        per = {}
        for subj, conds in sorted(table.items(), key=lambda kv: int(kv[0])):
            checks = {f"{a}>{b}": bool(conds[a][param] > conds[b][param])
                      for a, b in pairs if a in conds and b in conds}
            if len(checks) == len(pairs):
                asked = sum(conds[a][param] for a, _ in pairs) / len(pairs)
                not_asked = sum(conds[b][param] for _, b in pairs) / len(pairs)
                per[subj] = {"checks": checks, "rises": all(checks.values()),
                             "mean_rises": bool(asked > not_asked),
                             "weights": {c: conds[c][param] for c in sorted(conds)}}
        n = len(per)
        share = sum(v["rises"] for v in per.values()) / n if n else float("nan")
        mean_share = sum(v["mean_rises"] for v in per.values()) / n if n else float("nan")
        result[param] = {"walkers": per, "share_rising": share,
                         "share_mean_rising": mean_share,
                         "share_per_comparison": {
                             f"{a}>{b}": (sum(v["checks"][f"{a}>{b}"] for v in per.values()) / n
                                          if n else float("nan")) for a, b in pairs},
                         "goal_met": bool(per) and share >= GOAL_SHARE,
                         "goal_met_mean_reading": bool(per) and mean_share >= GOAL_SHARE}
    return result


def _reading(comparison: dict, bound: dict, level: str) -> list[str]:
    lines = []
    for param, res in comparison.items():
        pairs = COMPARISONS[param]
        lines += [f"{level} `{param}`", "",
                  "| walker | none | obst | targ | both | " +
                  " | ".join(f"{a} > {b}" for a, b in pairs) + " | rises | mean rises |",
                  "|---|---|---|---|---|" + "---|" * len(pairs) + "---|---|"]
        for subj, v in res["walkers"].items():
            w = v["weights"]
            at = bound.get(subj, {})
            cells = [f"{w.get(c, float('nan')):.3g}" + ("*" if param in at.get(c, []) else "")
                     for c in ("none", "obst", "targ", "both")]
            checks = ["yes" if v["checks"][f"{a}>{b}"] else "no" for a, b in pairs]
            lines.append(f"| {subj} | " + " | ".join(cells + checks) +
                         f" | {'yes' if v['rises'] else 'no'} |"
                         f" {'yes' if v['mean_rises'] else 'no'} |")
        per_cmp = ", ".join(f"{k}: {x:.0%}" for k, x in res["share_per_comparison"].items())
        lines += ["", f"Share of walkers whose `{param}` rises in both matched comparisons: "
                  f"**{res['share_rising']:.0%}** (goal: at least {GOAL_SHARE:.0%}; "
                  f"{'met' if res['goal_met'] else 'not met'}); per comparison {per_cmp}; "
                  f"mean of the asking conditions above the mean of the others: "
                  f"{res['share_mean_rising']:.0%} "
                  f"({'met' if res['goal_met_mean_reading'] else 'not met'} on that reading).",
                  ""]
    n_bound = sum(param in ps for conds in bound.values() for ps in conds.values()
                  for param in COMPARISONS)
    lines += [f"`*`: the weight ended at a bound of its range ({n_bound} of the weights above); "
              "such a weight says only that the data ask for at least (or at most) that much.",
              ""]
    return lines


def report(summary: dict) -> str:
    lines = ["# Instructed module weights of the walker (discounts held)", "",
             f"Command: `{summary['command']}`; model `{summary.get('model', 'walkway-walker')}`; "
             f"data `{summary['data']}`; {summary['n_walkers']} walkers; run time "
             f"{summary['seconds']:.0f} s.", "",
             f"## Discounts held at {summary['gamma']} per m", ""]
    lines += _reading(summary["comparison"], summary.get("bound", {}), "###")
    own = summary.get("own")
    if own:
        lines += ["## Discounts held at each walker's own", "",
                  "Each walker's target and obstacle discounts fitted to all of its trials, "
                  "every condition pooled, then held while the weights are fitted per "
                  "condition:", "",
                  "| walker | gamma_target | gamma_obstacle |", "|---|---|---|"]
        lines += [f"| {s_} | {g['gamma_target']:.3g} | {g['gamma_obstacle']:.3g} |"
                  for s_, g in sorted(own["discounts"].items(), key=lambda kv: int(kv[0]))]
        lines += [""] + _reading(own["comparison"], own.get("bound", {}), "###")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    from analyses.walkway_data import DataNotFound, resolve_data_dir, subjects_in

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", default=None, help="walkway VR folder (default $MODFIT_WALKWAY_DATA)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--gamma", type=float, default=0.5, help="held discount (per m)")
    p.add_argument("--starts", type=int, default=3)
    p.add_argument("--model", default="walkway-walker",
                   help="the walker fitted (default walkway-walker, the default walker)")
    p.add_argument("--quick", action="store_true",
                   help=f"first {QUICK['n_subjects']} walkers, {QUICK['starts']} start "
                        "(tests; the numbers are not the paper's)")
    args = p.parse_args(argv)
    try:
        data = resolve_data_dir(args.data)
    except DataNotFound as exc:
        print(f"walkway_weights: {exc}", file=sys.stderr)
        return 2
    import modfit
    from modfit.formats.atomic import atomic_write
    from modfit.formats.walkway_vr import read_walkway_vr

    t0 = time.perf_counter()
    subjects = subjects_in(data)[:QUICK["n_subjects"]] if args.quick else None
    starts = QUICK["starts"] if args.quick else args.starts
    log = read_walkway_vr(data, subjects=subjects)
    fixed = {"gamma_target": args.gamma, "gamma_obstacle": args.gamma}
    result = modfit.fit(log, model=args.model, by_condition=True, fixed=fixed,
                        starts=starts)
    table = weight_table(result.fits)
    own_gammas, own_fits = own_discounts(log, args.model, starts)
    own_table = weight_table(own_fits)
    summary = {"command": "python -m analyses.walkway_weights " + " ".join(
        argv if argv is not None else sys.argv[1:]), "data": str(data), "model": args.model,
        "gamma": args.gamma,
        "quick": args.quick, "starts": starts, "n_walkers": len(table), "weights": table,
        "comparison": compare(table), "bound": bound_table(result.fits),
        "own": {"discounts": own_gammas, "weights": own_table,
                "comparison": compare(own_table), "bound": bound_table(own_fits)},
        "seconds": time.perf_counter() - t0}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    with atomic_write(out / "walkway_weights.json") as f:
        json.dump(summary, f, indent=1)
    with atomic_write(out / "walkway_weights.md") as f:
        f.write(report(summary))
    for param, res in summary["own"]["comparison"].items():
        print(f"{param}, discounts held at the walker's own: rises for "
              f"{res['share_rising']:.0%} of walkers in both matched comparisons")
    for param, res in summary["comparison"].items():
        print(f"{param}: rises for {res['share_rising']:.0%} of walkers in both matched "
              f"comparisons ({'goal met' if res['goal_met'] else 'goal not met'}); "
              f"{res['share_mean_rising']:.0%} by the mean of the asking conditions")
    print(f"wrote {out / 'walkway_weights.json'} and {out / 'walkway_weights.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
