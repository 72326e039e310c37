"""Figures and the markdown report of :mod:`analyses.walkway_routes` (numbers from its JSON)."""

from __future__ import annotations

import math

import numpy as np

from analyses import walkway_routes_score as sc

LABELS = {"walker_own": "modular walker", "walker": "walker's route at the baselines' distance",
          "keep_going": "keep going", "path_following": "path following",
          "zhang": "Zhang (greedy)"}
STYLES = {"walker": "--", "keep_going": ":"}
COLOURS = {"walker_own": "tab:green", "walker": "tab:olive", "keep_going": "tab:gray",
           "path_following": "tab:orange", "zhang": "tab:purple"}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_routes(path, trials: dict, shown: dict, geo: dict, *, horizon: float,
                conditions, n_origins: int = 6) -> None:
    """One held-out trial per condition: the person's walk and, from a few origins, the routes.

    ``shown`` is ``{condition: ((subject, trial), {"origins": [(t, v, ns, {name: route})]})}``.
    """
    plt = _plt()
    conds = [c for c in conditions if c in shown]
    n = max(len(conds), 1)
    cols = min(n, 2)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(6.8 * cols, 6.0 * rows), squeeze=False)
    for ax in axes.ravel()[len(conds):]:
        ax.set_visible(False)
    hs = [float(h) for h in sc.SETTINGS["horizons_m"]]
    hi = hs.index(float(horizon))
    for ax, c in zip(axes.ravel(), conds, strict=False):
        key, data = shown[c]
        tr = trials[key]
        W = np.asarray(tr.waypoints)
        ax.plot(W[:, 0], W[:, 1], "-", color="0.88", lw=22, solid_capstyle="round", zorder=0)
        ax.plot(W[:, 0], W[:, 1], "--", color="0.6", lw=0.8, zorder=1, label="path centre line")
        for i, xy in enumerate(tr.targets[0]):
            ax.add_patch(plt.Circle(xy, float(geo["target_radius"]), color="tab:blue", alpha=0.5,
                                    label="target" if i == 0 else None))
        for i, xy in enumerate(tr.obstacles[0]):
            ax.add_patch(plt.Circle(xy, float(geo["obstacle_radius"]), color="tab:red",
                                    alpha=0.6, label="obstacle" if i == 0 else None))
        ax.plot(tr.xy[:, 0], tr.xy[:, 1], "k-", lw=1.3, label="person", zorder=3)
        ax.plot(*tr.xy[0], "ko", ms=6, zorder=3)
        org = data["origins"]
        pick = (np.unique(np.linspace(0, len(org) - 1, min(n_origins, len(org))).round()
                          .astype(int)) if org else [])
        for j, i in enumerate(pick):
            t, v, ns, routes = org[i]
            d = ns[hi] * v
            start = tr.xy[t]
            seg = np.asarray(routes["walker"])[:ns[hi] + 1]  # n of its own steps
            ax.plot(seg[:, 0], seg[:, 1], "-", color=COLOURS["walker_own"], lw=2.2, zorder=4,
                    label=f"walker's predicted route ({horizon:g} m horizon)" if j == 0 else None)
            pf = sc.path_following(W, start, d)
            ax.plot(*pf, "x", color=COLOURS["path_following"], ms=9, mew=2.2, zorder=5,
                    label="path-following point" if j == 0 else None)
            ax.plot(*tr.xy[t + ns[hi]], "o", mfc="white", mec="k", ms=6, zorder=5,
                    label=f"person after {horizon:g} m" if j == 0 else None)
            ax.plot(*start, "s", color=COLOURS["walker_own"], ms=5, zorder=5,
                    label="origin" if j == 0 else None)
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("z (m)")
        ax.set_title(f"subject {tr.subject}, trial {tr.trial} ({c}), held out")
    if conds:
        h, lab = axes[0][0].get_legend_handles_labels()
        fig.legend(h, lab, loc="lower center", ncol=5, fontsize=9, frameon=False)
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_errors(path, summary: dict, conditions) -> None:
    """Mean held-out error against horizon, per condition (columns) and mode (rows)."""
    plt = _plt()
    conds = [c for c in conditions if any(c in summary[h]["recent"] for h in summary)]
    modes = [("recent", "walked at the recent speed"), ("true", "walked the person's distance")]
    fig, axes = plt.subplots(2, max(len(conds), 1), figsize=(3.6 * max(len(conds), 1), 6.6),
                             squeeze=False, sharey=True)
    hs = sorted(summary, key=float)
    for r, (mode, title) in enumerate(modes):
        for ax, c in zip(axes[r], conds, strict=False):
            methods = list(summary[hs[0]][mode][c]["err"])
            for m in [m for m in LABELS if m in methods]:
                ax.plot([float(h) for h in hs], [summary[h][mode][c]["err"][m] for h in hs],
                        marker="o", ls=STYLES.get(m, "-"), color=COLOURS[m], label=LABELS[m],
                        ms=4)
            ax.set_title(f"{c}: {title}", fontsize=9)
            ax.set_xlabel("horizon (m)")
            ax.grid(alpha=0.3)
        axes[r][0].set_ylabel("mean position error (m)")
    axes[0][0].legend(fontsize=7)
    axes[1][0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _f(x, nd=3):
    return "NA" if x is None else f"{x:.{nd}f}"


def _p(p):
    return "NA" if p is None else (f"{p:.3f}" if p >= 0.001 else f"{p:.1e}")


def _table(header, rows) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return "\n".join(out + ["| " + " | ".join(str(x) for x in r) + " |" for r in rows])


def _vs(v):
    return f"{_f(v['ratio'], 2)} ({_f(v['better'], 2)}, p={_p(v['p'])})"


def error_table(per: dict, conds) -> str:
    """Mean errors per condition (rows) and predictor (columns)."""
    methods = [m for m in LABELS if m in per["all"]["err"]]
    rows = [[c, per[c]["n_trials"], per[c]["n_origins"]] + [_f(per[c]["err"][m]) for m in methods]
            for c in [c for c in conds if c in per] + ["all"]]
    return _table(["condition", "trials", "origins"] + [LABELS[m] for m in methods], rows)


def ratio_table(per: dict, conds) -> str:
    """Per condition: each model's mean error / each baseline's (share of trials better, p)."""
    pairs = [(m, b) for m in sc.MODELS if m in per["all"]["vs"] for b in per["all"]["vs"][m]]
    rows = [[c] + [_vs(per[c]["vs"][m][b]) for m, b in pairs]
            for c in [c for c in conds if c in per] + ["all"]]
    return _table(["condition"] + [f"{LABELS[m]} / {LABELS[b]}" for m, b in pairs], rows)


def _goal_rows(g) -> list:
    return [[c] + [f"{_f(r[b]['ratio'], 2)} (p={_p(r[b]['p'])}): {'yes' if r[b]['met'] else 'no'}"
                   for b in ("keep_going", "path_following")] + ["yes" if r["met"] else "no"]
            for c, r in g["by_condition"].items()]


def render(res: dict) -> str:
    """The report (markdown) from the JSON ``res``."""
    st = res["settings"]
    conds = st["conditions"]
    hs = sorted(res["errors"], key=float)
    L = ["# Walkway: where will a real walker be? (issue 19)\n",
         "Generated by `analyses/walkway_routes.py` (do not edit by hand). Command:\n",
         f"    {st['command'] or 'python -m analyses.walkway_routes'}\n",
         f"Data: `{st['data']}`; subjects {', '.join(st['subjects'])}; "
         f"{res['n_heldout_trials']} held-out trials, {res['n_origins']} origins"
         f"{' (quick run)' if st['quick'] else ''}; run time {res['run_time_s']:.0f} s.  ",
         f"Code: commit `{(st['code']['commit'] or 'unknown')[:12]}`"
         + (f", with changes to {', '.join(st['code']['changed_files'])}"
            if st["code"]["changed_files"] else "") + ".\n",
         "## Set-up\n",
         f"Per walker and condition the {st['n_heldout']} highest-numbered trials are held out "
         f"(at least one trial stays in training); `{st.get('walker_model', 'walkway-walker')}` "
         "(the walker below) and `walkway-expert-zhang` "
         f"are fitted per subject and condition on the rest ({st['starts']} optimiser "
         "starts). Every score below is on held-out trials.\n"]
    d = st["definitions"]
    L += [f"- origins: {d['origin']} (recent_steps = {st['recent_steps']}, min_speed = "
          f"{st['min_speed_m_per_sample']} m; "
          + ("every origin" if st["origin_every"] == 1 else
             f"one origin in {st['origin_every']}") + ");",
          f"- keep going: {d['keep_going']}; path following: {d['path_following']};",
          f"- walker: {d['walker']}; Zhang: {d['zhang']};",
          f"- error: {d['error']}; test: {d['test']}.",
          "- Cells of the ratio columns: walker's mean error / the baseline's (share of trials "
          "where the walker is better, p).\n"]
    g = res["goal"]
    L.append("## The goal\n")
    L.append(f"Goal: at {g['horizon_m']} m the walker's mean error is at most "
             f"{g['max_ratio']}x both keep going and path following in every condition, with "
             f"p < {g['alpha']}.\n")
    L.append(_table(["condition", "walker / keep going", "walker / path following", "met"],
                    _goal_rows(g)) + "\n")
    failed = [c for c, r in g["by_condition"].items() if not r["met"]]
    L.append("**The goal is met.**\n" if g["met"] else
             f"**The goal is not met** (not in: {', '.join(failed) or 'no condition scored'}).\n")
    go = res["goal_other"]
    L.append("The walker's prediction is its position after n of its own steps, at its own "
             "expected speed (what `modfit predict --queries` answers); the baselines walk at the "
             "recent speed. To show steering and speed apart, the same criterion for the "
             "walker's route walked at the recent speed: "
             f"{'met' if go['walker_recent_speed']['met'] else 'not met'}; with every predictor "
             "walked the person's true distance: "
             f"{'met' if go['true_distance']['met'] else 'not met'}.\n")
    L.append(_table(["condition", "route at recent speed / keep going",
                     "route at recent speed / path following", "met"],
                    _goal_rows(go["walker_recent_speed"])) + "\n")
    L.append(_table(["condition", "true distance / keep going", "true distance / path following",
                     "met"], _goal_rows(go["true_distance"])) + "\n")
    for mode, heading in (
            ("recent", "## Position errors, walked at the recent speed (m)\n"),
            ("true", "## Position errors, every predictor walked the person's true distance (m)"
                     "\n\nSteering alone: the speed each predictor assumes no longer matters.\n")):
        L.append(heading)
        for h in hs:
            L.append(f"### Horizon {h} m\n")
            L.append(error_table(res["errors"][h][mode], conds) + "\n")
            L.append(ratio_table(res["errors"][h][mode], conds) + "\n")
    L.append("## Predictive check of whole trials\n")
    L.append(f"{st['n_walks']} walks of the walker per held-out trial: {d['ppc']}. People: "
             "mean ± SD over the held-out "
             "trials; model: mean over trials of the per-trial means over walks; `within`: the "
             "model's mean lies within the people's mean ± 1 SD. A walk that does not reach the "
             "path's end counts with the steps it was allowed (walk_trial's limit). Targets and "
             "obstacles are counted on the people's recorded paths by the walks' own rule (a "
             "segment between samples within the object's radius), so that both sides are the "
             "same measure; the VR trigger's counts (objects gone from the recording) are shown "
             "too, against the same walks: they differ where the trigger reaches beyond the "
             "radii.\n")
    names = {"targets": "targets collected", "obstacles": "obstacles touched",
             "targets_recorded": "targets collected (people: the VR trigger's count)",
             "obstacles_recorded": "obstacles touched (people: the VR trigger's count)",
             "path_distance": "distance to centre line (m)", "steps": "time to finish (steps)"}
    rows = []
    for c in conds:
        if c not in res["ppc"]:
            continue
        e = res["ppc"][c]["measures"]
        for m in [m for m in sc.PPC_MEASURES + sc.PPC_RECORDED if m in e]:
            x = e[m]
            rows.append([c, names[m], f"{_f(x['person_mean'], 2)} ± {_f(x['person_sd'], 2)}",
                         _f(x["model_mean"], 2), "within" if x["within"] else "outside"])
        rows.append([c, "walks reaching the end", "1", _f(e["reached_end"]["model_mean"], 2),
                     ""])
    L.append(_table(["condition", "measure", "people", "walker", ""], rows) + "\n")
    pg = res.get("ppc_goal")
    if pg:
        yn = {True: "yes", False: "no"}
        L.append(f"Goal: the walks' distance to the centre line at most {pg['distance_ratio']}x "
                 "the people's, and targets collected and obstacles touched within the people's "
                 "mean ± 1 SD, in every condition.\n")
        L.append(_table(
            ["condition", "distance walker / people", "targets within", "obstacles within",
             "met"],
            [[c, f"{e['path_distance_ratio']:.2f}: {yn[e['path_distance']]}", yn[e["targets"]],
              yn[e["obstacles"]], yn[e["met"]]] for c, e in pg["by_condition"].items()]) + "\n")
        L.append(f"**The predictive check's goal is {'met' if pg['met'] else 'not met'}.**\n")
    if "steering" in res:
        from analyses import walkway_steering as steer

        L.append("## Steering per step, in the person's state\n")
        L.extend(steer.report(res["steering"]))
    L.append("## Figures\n")
    L.append("In the output folder. `routes.png`: one held-out trial per condition, the "
             "person's walk, the path, targets (blue) and obstacles (red), and from several "
             "origins the walker's predicted 2 m route with the path-following point and the "
             "person's position. `route_errors.png`: error against horizon per condition, at "
             "the recent speed (top) and walked the person's distance (bottom).\n")
    L.append("## Notes\n")
    cl = res["clipped_route_readings"]
    L.append(f"- Readings of a predicted route at an arc length past its end (read at its last "
             f"point), of {res['n_route_readings']} per model: "
             + "; ".join(f"{LABELS[m]} {c['n']} (in {c['path_ends_first']} of them the path "
                         "ends within the distance read)" for m, c in cl.items())
             + f". The walker's route is predicted again with twice the steps, up to "
             f"{st['route_tries']} times, while it is too short.")
    for k in res.get("skipped", []):
        L.append(f"- Not scored: {k['key']} ({k['why']}).")
    L.append("- 'modular walker' is the walker's prediction (its position after n of its own "
             "steps); \"walker's route at the baselines' distance\" reads the same route at the "
             "recent speed's (or the person's) distance, which leaves out its speed prediction.")
    L.append("- The log's geometry settings (the candidate-step length, the median step of the "
             "whole log) come from every trial read, held-out ones included.\n")
    return "\n".join(L) + "\n"
