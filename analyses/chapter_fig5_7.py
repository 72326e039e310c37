"""Figures 5, 6 and 7 of the chapter: module selection and credit in foraging.

``python -m analyses.chapter_fig5_7 --out DIR [--quick] [--seed S]`` writes

- ``fig5.png``: (b) average reward per step, (c) RMS error of the learned
  values against the modules' optimal ``Q*``, for ``beta`` in
  {0.01, 0.1, 0.2, 0.5} with the eq. 13 scheduler and the random scheduler;
- ``fig6.png``: (a) RMS error of the reward estimates against the true
  per-module rewards, (b) number of correctly chosen modules per episode;
- ``fig7.png``: which modules were selected (white: present in the
  episode, black: not present, grey: not active) at evenly spaced episodes
  of one run (``FIG7_CONDITION``);
- ``fig5_reward.csv``, ``fig5_6_rms.csv``, ``fig6_correct.csv``,
  ``fig7_raster.csv``, ``summary.csv`` and ``findings.json``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

from sims import foraging_study as study
from sims.common import bin_centres, bin_means, mean_sd, provenance, write_csv, write_json

#: The learner fig. 7 shows (the chapter does not say; modfit: beta = 0.1).
FIG7_CONDITION = "beta0.1"
#: Episodes shown in fig. 7's raster.
FIG7_COLUMNS = 60
N_BINS = 100
#: Betas the chapter says learn the rewards.
GOOD_BETAS = ("beta0.01", "beta0.1", "beta0.2")
#: Correct modules (of 4) in the last tenth above which a learner "schedules" (modfit's
#: threshold for fig. 6b; the random scheduler gets about 0.8).
SCHEDULES_AT = 3.0


def make(out_dir, quick: bool = False, seed: int = 0, progress: bool = True) -> dict:
    """Run the foraging study and write figs. 5-7, their CSVs and ``findings.json``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    res = study.run(out_dir=out, quick=quick, seed=seed, progress=progress)
    s, names, R = res["settings"], res["conditions"], res["results"]
    E = s["n_episodes"]
    centres = bin_centres(E, N_BINS)
    label = {c: f"beta = {c[4:]}" for c in names if c.startswith("beta")}
    label["random"] = f"random scheduler, beta = {s['random_beta']:g}"
    colors = dict(zip(names, ["tab:blue", "tab:green", "tab:orange", "tab:red", "k"], strict=False))

    # ---- per-episode curves (binned)
    rps = {c: bin_means(R[c]["reward_per_step"], N_BINS, axis=1) for c in names}
    cor = {c: bin_means(R[c]["correct"], N_BINS, axis=1) for c in names}
    rows = []
    for c in names:
        m, sd = mean_sd(rps[c])
        m2, sd2 = mean_sd(cor[c])
        rows += [{"condition": c, "episode": ep, "reward_per_step_mean": m[k],
                  "reward_per_step_sd": sd[k], "correct_mean": m2[k], "correct_sd": sd2[k]}
                 for k, ep in enumerate(centres)]
    frame = pd.DataFrame(rows)
    write_csv(frame[["condition", "episode", "reward_per_step_mean", "reward_per_step_sd"]],
              out / "fig5_reward.csv")
    write_csv(frame[["condition", "episode", "correct_mean", "correct_sd"]],
              out / "fig6_correct.csv")

    # ---- checkpoint curves
    ck = R[names[0]]["checkpoints"][0]
    rows = []
    for c in names:
        for key in ("q_rms_visited", "r_rms_visited", "q_rms", "r_rms", "r_rms_food",
                    "r_rms_predator"):
            m, sd = mean_sd(R[c][key])
            rows += [{"condition": c, "quantity": key, "episode": int(e), "mean": m[k],
                      "sd": sd[k]} for k, e in enumerate(ck)]
    write_csv(pd.DataFrame(rows), out / "fig5_6_rms.csv")

    # ---- raster of fig. 7
    act = R[FIG7_CONDITION]["active"][0]
    rel = R[FIG7_CONDITION]["relevant"][0]
    cols = np.unique(np.linspace(0, E - 1, min(E, FIG7_COLUMNS)).astype(int))
    code = np.where(act[cols], np.where(rel[cols], 2, 1), 0)  # 0 inactive, 1 wrong, 2 right
    rows = [{"episode": int(e), "module": int(m), "code": int(code[k, m])}
            for k, e in enumerate(cols) for m in range(act.shape[1])]
    write_csv(pd.DataFrame(rows), out / "fig7_raster.csv")

    # ---- summary and findings
    tail = max(1, E // 10)
    summ = []
    for c in names:
        r = R[c]
        with np.errstate(invalid="ignore"):
            summ.append({
                "condition": c,
                "reward_per_step_last10pct": float(r["reward_per_step"][:, -tail:].mean()),
                "reward_per_step_last10pct_sd": float(r["reward_per_step"][:, -tail:]
                                                      .mean(axis=1).std()),
                "correct_last10pct": float(r["correct"][:, -tail:].mean()),
                "r_rms_initial": float(r["r_rms_visited"][:, 0].mean()),
                "r_rms_final": float(r["r_rms_visited"][:, -1].mean()),
                "r_rms_min": float(np.nanmin(r["r_rms_visited"].mean(axis=0))),
                "q_rms_initial": float(r["q_rms_visited"][:, 0].mean()),
                "q_rms_final": float(r["q_rms_visited"][:, -1].mean()),
                "r_rms_all_entries_final": float(r["r_rms"][:, -1].mean()),
                "q_rms_all_entries_final": float(r["q_rms"][:, -1].mean()),
            })
    summary = pd.DataFrame(summ)
    write_csv(summary, out / "summary.csv")
    by = {row["condition"]: row for row in summ}
    good = [c for c in GOOD_BETAS if c in by]
    learn = {c: by[c]["r_rms_final"] < by[c]["r_rms_initial"] for c in good}
    b05 = by.get("beta0.5")
    b05_fails = bool(
        b05 is not None
        and not (b05["r_rms_final"] <= min(by[c]["r_rms_final"] for c in good))
        and not (b05["r_rms_final"] < b05["r_rms_initial"] * 0.99)
    )
    random_less = bool(
        by["random"]["reward_per_step_last10pct"]
        < min(by[c]["reward_per_step_last10pct"] for c in good)
    )
    findings = {
        "figure": "fig5_7",
        "quick": quick,
        "seed": seed,
        "elapsed_s": round(time.time() - t0, 1),
        "per_condition": by,
        "good_betas_learn_rewards": learn,
        "all_good_betas_learn_rewards": bool(all(learn.values())),
        "beta05_does_not_learn_rewards": b05_fails,
        "random_earns_less_than_good_betas": random_less,
        "learns_to_schedule": {c: bool(by[c]["correct_last10pct"] >= SCHEDULES_AT) for c in names},
        "schedules_at": SCHEDULES_AT,
        "summary": {
            "r_rms initial -> final": {
                c: f"{by[c]['r_rms_initial']:.3f} -> {by[c]['r_rms_final']:.3f}" for c in names
            },
            "reward/step last 10%": {
                c: round(by[c]["reward_per_step_last10pct"], 3) for c in names
            },
            "correct modules last 10%": {c: round(by[c]["correct_last10pct"], 2) for c in names},
            "q_rms visited initial -> final": {
                c: f"{by[c]['q_rms_initial']:.2f} -> {by[c]['q_rms_final']:.2f}" for c in names
            },
        },
        "settings": s,
        "provenance": provenance(study.SETTINGS),
    }
    write_json(findings, out / "findings.json")

    # ---- figures
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for c in names:
        m, sd = mean_sd(rps[c])
        axes[0].plot(centres, m, label=label[c], color=colors[c])
        axes[0].fill_between(centres, m - sd, m + sd, color=colors[c], alpha=0.15)
        with np.errstate(invalid="ignore"):
            qv = R[c]["q_rms_visited"]
            qm = np.where(np.isfinite(qv), qv, np.nan).mean(axis=0)
        axes[1].plot(ck, qm, label=label[c], color=colors[c])
    axes[0].set(xlabel="episode", ylabel="average reward per step", title="Fig. 5b")
    axes[1].set(xlabel="episode", ylabel="RMS error Q vs Q* (visit-weighted)", title="Fig. 5c")
    axes[0].legend(fontsize=7)
    for ax in axes:
        ax.set_xscale("log")
    fig.tight_layout()
    fig.savefig(out / "fig5.png", dpi=120)
    plt.close(fig)

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for c in names:
        with np.errstate(invalid="ignore"):
            rv = R[c]["r_rms_visited"]
            rm = np.where(np.isfinite(rv), rv, np.nan)
        m, sd = mean_sd(rm)
        axes[0].plot(ck, m, label=label[c], color=colors[c])
        axes[0].fill_between(ck, m - sd, m + sd, color=colors[c], alpha=0.15)
        m, sd = mean_sd(cor[c])
        axes[1].plot(centres, m, label=label[c], color=colors[c])
    axes[0].set(xlabel="episode", ylabel="RMS error rhat vs r (visit-weighted)", title="Fig. 6a")
    axes[1].set(xlabel="episode", ylabel="correctly chosen modules (of 4)", title="Fig. 6b",
                ylim=(0, 4.1))
    axes[0].legend(fontsize=7)
    for ax in axes:
        ax.set_xscale("log")
    fig.tight_layout()
    fig.savefig(out / "fig6.png", dpi=120)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(10, 3.5))
    shade = np.array([0.6, 0.0, 1.0])[code.T]
    ax.imshow(shade, cmap="gray", vmin=0, vmax=1, aspect="auto", interpolation="nearest",
              extent=(-0.5, len(cols) - 0.5, act.shape[1] - 0.5, -0.5))
    ticks = np.linspace(0, len(cols) - 1, 6).astype(int)
    ax.set_xticks(ticks, [str(cols[t] + 1) for t in ticks])
    ax.set(xlabel="episode", ylabel="module (0-14 food, 15-19 predator)",
           title=f"Fig. 7: selected modules ({label[FIG7_CONDITION]}); white = present, "
                 "black = not present, grey = not active")
    fig.tight_layout()
    fig.savefig(out / "fig7.png", dpi=120)
    plt.close(fig)
    return findings


def main(argv: list[str] | None = None) -> int:
    from analyses.figures import script_main

    return script_main("fig5_7", argv)


if __name__ == "__main__":
    sys.exit(main())
