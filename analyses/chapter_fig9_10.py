"""Figures 9 and 10 of the chapter: reward estimates, values and policies, walkway.

``python -m analyses.chapter_fig9_10 --out DIR [--quick] [--seed S]`` writes

- ``fig9.png``: (a) initial and final reward estimates of the three modules
  over the (distance, angle) grid (mean over the five actions), (b) RMS
  error of the reward estimates over learning (mean and sd over
  repetitions);
- ``fig10.png``: initial and final value functions ``V = max_a Q`` and
  policies (the turn of ``argmax_a Q``) over the same grid;
- ``fig9_rms.csv``, ``fig9_10_tables.csv`` (every grid cell: rhat, V and
  policy, initial and final, repetition 0), ``reward_summary.csv`` (per
  repetition and module) and ``findings.json``.

Heatmaps: rows are distance bins (0 = deep inside the object / on the
walkway, 20 = 4 m and beyond), columns angle bins (left of the plot =
right of the walker); the absent state 441 is not shown.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

from sims import walkway_study as study
from sims.common import mean_sd, provenance, write_csv, write_json

N_GRID = 21
#: Relative error of a module's implied reward counted as "approaches" the
#: true value (quick runs are short; the full run is compared at the same bar).
TOLERANCE = 0.15


def _grid(table_sa: np.ndarray, how: str) -> np.ndarray:
    t = table_sa[: N_GRID * N_GRID]
    if how == "mean":
        v = t.mean(axis=1)
    elif how == "max":
        v = t.max(axis=1)
    else:
        v = t.argmax(axis=1).astype(float)
    return v.reshape(N_GRID, N_GRID)


def make(out_dir, quick: bool = False, seed: int = 0, progress: bool = True) -> dict:
    """Run the walkway study and write figs. 9-10, their CSVs and ``findings.json``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    res = study.run(out_dir=out, quick=quick, seed=seed, progress=progress)
    s, reps = res["settings"], res["results"]
    names = s["modules"]
    true = s["rewards"]
    turns = np.asarray(s["turns"])

    # ---- reward summaries per repetition
    rows = []
    for r, rep in enumerate(reps):
        final = study.reward_summary(rep, true, s["min_visits"])
        start = study.reward_summary({**rep, "R": rep["R0"]}, true, s["min_visits"])
        for f, i0 in zip(final, start, strict=True):
            rows.append({"rep": r, **f, "module": names[f["module"]],
                         "implied_reward_initial": i0["implied_reward"]})
    summ = pd.DataFrame(rows)
    write_csv(summ, out / "reward_summary.csv")

    # ---- RMS over learning
    ck = reps[0]["checkpoints"]
    curves = np.stack([study.rms_curves(rep, s["min_visits"]) for rep in reps])  # [R, C, M]
    rows = []
    m, sd = mean_sd(curves)
    for k, e in enumerate(ck):
        for i, name in enumerate(names):
            rows.append({"episode": int(e), "module": name, "rms_mean": m[k, i],
                         "rms_sd": sd[k, i]})
    write_csv(pd.DataFrame(rows), out / "fig9_rms.csv")

    # ---- tables of repetition 0
    rep = reps[0]
    rows = []
    tabs = {}
    for i, name in enumerate(names):
        tabs[name] = {
            "rhat_initial": _grid(rep["R0"][i], "mean"),
            "rhat_final": _grid(rep["R"][i], "mean"),
            "V_initial": _grid(rep["Q0"][i], "max"),
            "V_final": _grid(rep["Q"][i], "max"),
            "turn_initial": turns[_grid(rep["Q0"][i], "argmax").astype(int)],
            "turn_final": turns[_grid(rep["Q"][i], "argmax").astype(int)],
        }
        visits = rep["visits"][i, : N_GRID * N_GRID].sum(axis=1).reshape(N_GRID, N_GRID)
        for d in range(N_GRID):
            for a in range(N_GRID):
                rows.append({"module": name, "distance_bin": d, "angle_bin": a,
                             "visits": int(visits[d, a]),
                             **{k: float(v[d, a]) for k, v in tabs[name].items()}})
    write_csv(pd.DataFrame(rows), out / "fig9_10_tables.csv")

    # ---- findings
    per_module = {}
    for i, name in enumerate(names):
        sub = summ[summ["module"] == name]
        imp = sub["implied_reward"].to_numpy()
        imp0 = sub["implied_reward_initial"].to_numpy()
        per_module[name] = {
            "true_reward": true[i],
            "implied_reward_mean": float(np.mean(imp)),
            "implied_reward_sd": float(np.std(imp, ddof=1)) if len(imp) > 1 else 0.0,
            "implied_reward_initial_mean": float(np.mean(imp0)),
            "paid_rhat_mean": float(np.nanmean(sub["paid_rhat_mean"])) if
            sub["paid_rhat_mean"].notna().any() else None,
            "unpaid_rhat_mean": float(np.nanmean(sub["unpaid_rhat_mean"])) if
            sub["unpaid_rhat_mean"].notna().any() else None,
            "rewarded_events_mean": float(sub["rewarded_events"].mean()),
            "rms_initial": float(m[0, i]),
            "rms_final": float(m[-1, i]),
            "within_tolerance": bool(abs(np.mean(imp) - true[i]) <= TOLERANCE * true[i]),
            "error_falls": bool(abs(np.mean(imp) - true[i]) < abs(np.mean(imp0) - true[i])),
        }
    findings = {
        "figure": "fig9_10",
        "quick": quick,
        "seed": seed,
        "elapsed_s": round(time.time() - t0, 1),
        "tolerance": TOLERANCE,
        "per_module": per_module,
        "all_modules_approach_true_rewards": bool(
            all(v["within_tolerance"] and v["error_falls"] for v in per_module.values())
        ),
        "summary": {
            n: f"implied reward {v['implied_reward_mean']:.3f} +- {v['implied_reward_sd']:.3f} "
               f"(true {v['true_reward']:g}; initial {v['implied_reward_initial_mean']:.2f}); "
               f"RMS {v['rms_initial']:.3f} -> {v['rms_final']:.3f}"
            for n, v in per_module.items()
        },
        "settings": s,
        "provenance": provenance(study.SETTINGS),
    }
    write_json(findings, out / "findings.json")

    # ---- figures
    def heat(ax, img, title, cmap="viridis", vmin=None, vmax=None):
        im = ax.imshow(img, origin="lower", aspect="auto", cmap=cmap, vmin=vmin, vmax=vmax)
        ax.set_title(title, fontsize=8)
        ax.set_xlabel("angle bin", fontsize=7)
        ax.set_ylabel("distance bin", fontsize=7)
        ax.tick_params(labelsize=6)
        plt.colorbar(im, ax=ax, fraction=0.046)

    fig = plt.figure(figsize=(13, 6))
    for i, name in enumerate(names):
        lo = min(0.0, true[i] * -0.1)
        heat(fig.add_subplot(2, 4, i + 1), tabs[name]["rhat_initial"],
             f"{name}: initial rhat", vmin=lo, vmax=true[i] * 1.1)
        heat(fig.add_subplot(2, 4, i + 5), tabs[name]["rhat_final"],
             f"{name}: final rhat (true {true[i]:g})", vmin=lo, vmax=true[i] * 1.1)
    ax = fig.add_subplot(1, 4, 4)
    for i, name in enumerate(names):
        ax.plot(ck, m[:, i], label=name)
        ax.fill_between(ck, m[:, i] - sd[:, i], m[:, i] + sd[:, i], alpha=0.2)
    ax.set(xlabel="episode", ylabel="RMS error rhat vs true (visit-weighted)",
           title="Fig. 9b")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "fig9.png", dpi=110)
    plt.close(fig)

    fig = plt.figure(figsize=(13, 6))
    for i, name in enumerate(names):
        heat(fig.add_subplot(2, 6, i + 1), tabs[name]["V_initial"], f"{name}: V initial")
        heat(fig.add_subplot(2, 6, i + 7), tabs[name]["V_final"], f"{name}: V final")
        heat(fig.add_subplot(2, 6, i + 4), tabs[name]["turn_initial"],
             f"{name}: policy initial (deg)", cmap="gray", vmin=-15, vmax=15)
        heat(fig.add_subplot(2, 6, i + 10), tabs[name]["turn_final"],
             f"{name}: policy final (deg)", cmap="gray", vmin=-15, vmax=15)
    fig.tight_layout()
    fig.savefig(out / "fig10.png", dpi=110)
    plt.close(fig)
    return findings


def main(argv: list[str] | None = None) -> int:
    from analyses.figures import script_main

    return script_main("fig9_10", argv)


if __name__ == "__main__":
    sys.exit(main())
