"""Fitting recovers what generated the data (small versions of the recovery studies)."""

import numpy as np
import pytest

from modfit.fit import fit
from modfit.fitting.compare import compare
from modfit.simulation import simulate_log


def draw(rng, n, **ranges):
    return {
        f"s{i + 1:02d}": {k: float(rng.uniform(*r)) for k, r in ranges.items()} for i in range(n)
    }


def recovered(truth, result, name):
    subjects = list(truth)
    true = np.array([truth[s][name] for s in subjects])
    est = result.params_.loc[subjects, name].to_numpy()
    return np.corrcoef(true, est)[0, 1]


def test_bimanual_decomposed_recovers_alpha_and_tau():
    truth = draw(np.random.default_rng(0), 30, alpha=(0.1, 0.7), tau=(0.1, 0.5))
    log = simulate_log("bimanual", "bimanual-decomposed", subjects=list(truth),
                       subject_params=truth, seed=11)
    result = fit(log, "bimanual-decomposed", starts=3, progress=False)
    assert recovered(truth, result, "alpha") > 0.9
    assert recovered(truth, result, "tau") > 0.9
    assert result.subjects_["converged"].all()


def test_bimanual_credit_recovers_beta():
    truth = draw(np.random.default_rng(1), 30, beta=(0.05, 0.9))
    fixed = {"alpha": 0.3, "tau": 0.2}
    log = simulate_log("bimanual", "bimanual-credit", subjects=list(truth), params=fixed,
                       subject_params=truth, seed=12, task_settings={"feedback": "summed"},
                       n_episodes=3)
    result = fit(log, "bimanual-credit", free=["beta"], fixed=fixed, starts=3, progress=False)
    assert recovered(truth, result, "beta") > 0.8


def test_walkway_expert_recovers_weights_with_discounts_fixed():
    truth = draw(np.random.default_rng(2), 12, w_obstacle=(0.5, 6.0), w_litter=(0.5, 6.0))
    fixed = {"gamma_path": 0.5, "gamma_obstacle": 0.5, "gamma_litter": 0.5, "kappa": 1.0,
             "w_path": 2.0}
    sixteen = [float(t) for t in np.arange(-157.5, 180.1, 22.5)]
    # weights are identified by the steps near objects: a dense scene, 800 steps a subject
    scene = {"turns": sixteen, "episode_len": 100, "n_obstacles": 20, "n_targets": 20}
    log = simulate_log("walkway", "walkway-expert", subjects=list(truth), params=fixed,
                       subject_params=truth, seed=13, n_episodes=8, task_settings=scene)
    result = fit(log, "walkway-expert", free=["w_obstacle", "w_litter"], fixed=fixed,
                 starts=2, progress=False, by_condition=False)
    assert recovered(truth, result, "w_obstacle") > 0.7
    assert recovered(truth, result, "w_litter") > 0.7


def test_model_comparison_picks_the_generating_bimanual_model():
    rng = np.random.default_rng(3)
    winners = []
    for model in ("bimanual-decomposed", "bimanual-joint", "bimanual-credit"):
        truth = draw(rng, 6, alpha=(0.2, 0.5), tau=(0.1, 0.3), beta=(0.2, 0.5))
        settings = {"feedback": "summed"}
        log = simulate_log("bimanual", model, subjects=list(truth), subject_params=truth,
                           seed=14, task_settings=settings)
        fits = [
            fit(log, m, starts=2, progress=False)
            for m in ("bimanual-decomposed", "bimanual-joint", "bimanual-credit")
        ]
        table = compare(fits)
        winners.append((model, table["best_bic"].idxmax(), table["best_bic"].max()))
    for model, best, n in winners:
        assert best == model and n >= 4, winners


def test_fit_cli_writes_fits_and_sidecar(tmp_path, capsys):
    from modfit.cli.main import main

    out = tmp_path / "fits.csv"
    code = main(["fit", "datasets/bimanual_example.csv", "--model",
                 "bimanual-decomposed,bimanual-joint", "--starts", "2", "--out", str(out),
                 "--no-progress"])
    assert code == 0
    import pandas as pd

    table = pd.read_csv(out)
    assert set(table["model"]) == {"bimanual-decomposed", "bimanual-joint"}
    for col in ["subject", "model", "alpha", "se_alpha", "loglik", "n_obs", "k", "aic", "bic",
                "lme", "converged", "at_bound", "n_starts"]:
        assert col in table.columns
    assert (tmp_path / "fits.csv.json").exists()
    assert "pxp" in capsys.readouterr().out


def test_plain_bandit_csv_with_user_columns(tmp_path):
    from modfit.cli.main import main

    log = simulate_log("bandit", "bandit", n_subjects=3, seed=5, params={"alpha": 0.4})
    steps = log.steps
    user = steps.rename(columns={"subject": "participant", "episode": "block",
                                 "action": "arm", "reward": "won"})[
        ["participant", "block", "arm", "won"]
    ]
    user["arm"] = user["arm"].map({0: "left", 1: "right"})
    path = tmp_path / "bandit.csv"
    user.to_csv(path, index=False)
    out = tmp_path / "fits.csv"
    code = main(["fit", str(path), "--task", "bandit", "--columns",
                 "subject=participant,episode=block,choice=arm,reward=won",
                 "--out", str(out), "--no-progress", "--starts", "2"])
    assert code == 0
    import pandas as pd

    table = pd.read_csv(out)
    assert len(table) == 3 and table["converged"].all()


@pytest.mark.parametrize(
    "args, message",
    [
        (["--model", "bimanual-decomposd"], "did you mean"),
        (["--model", "bimanual-decomposed", "--free", "alpah"], "alpah"),
        (["--model", "bimanual-decomposed", "--fix", "tau=-1"], "outside its bounds"),
        (["--model", "bimanual-decomposed", "--prior", "alpha=betta(2,2)"], "betta"),
        (["--model", "walkway-expert"], "walkway"),
    ],
)
def test_fit_bad_arguments(args, message, tmp_path, capsys):
    from modfit.cli.main import main

    code = main(["fit", "datasets/bimanual_example.csv", *args, "--out",
                 str(tmp_path / "f.csv"), "--no-progress"])
    assert code == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
