"""The bandit variants fitted: recovery, MAP, EM, NUTS and the commands (issue 22, item 7).

Recovery at the tests' size (40 subjects x 200 trials, one block, MLE, the
generating distributions of ``modfit.recovery.distributions``): over seeds
1-8 the lowest (median) Spearman rho of each variant's own parameter was
alpha_neg 0.74 (0.83), phi 0.33 (0.57), kappa 0.71 (0.88), eta 0.29 (0.53),
and eps 0.52 (0.73) with tau held at its generating 0.2 (with tau free, eps
trades off with it and is barely recovered at 200 trials;
``docs/bandit-variants.md``). Each threshold lies below that lowest value and
at or above 0.27, a one-sided 5% test of no correlation at 40 subjects.
"""

from __future__ import annotations

import warnings

import numpy as np
import pandas as pd
import pytest

from modfit.cli.main import main
from modfit.fit import fit
from modfit.fitting.optimize import ConvergenceWarning
from modfit.recovery import parameter_recovery
from modfit.simulation import simulate_log

#: variant -> (its own parameter, held settings of the study, lowest Spearman rho accepted)
RECOVERY = {
    "bandit-gainloss": ("alpha_neg", {}, 0.6),
    "bandit-forget": ("phi", {}, 0.3),
    "bandit-sticky": ("kappa", {}, 0.6),
    "bandit-lapse": ("eps", {"tau": 0.2}, 0.4),
    "bandit-pearcehall": ("eta", {}, 0.27),
}


def quiet(fn, *args, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        return fn(*args, **kwargs)


@pytest.mark.parametrize("name", sorted(RECOVERY))
def test_a_small_study_recovers_the_variants_own_parameter(name):
    param, fixed, threshold = RECOVERY[name]
    res = quiet(parameter_recovery, "bandit", name, n_subjects=40, n_trials=200, n_episodes=1,
                fixed=fixed or None, seed=1, progress=False, plots=False)
    row = res.parameters_.set_index("parameter").loc[param]
    assert row["spearman_rho"] > threshold, res.summary()


@pytest.fixture(scope="module")
def sticky_log():
    """Three subjects who stick, alternate and do neither, one block of 150 trials each."""
    kappas = {"s01": 1.5, "s02": -1.0, "s03": 0.0}
    return simulate_log("bandit", "bandit-sticky", n_subjects=3, n_episodes=1, seed=2,
                        task_settings={"n_trials": 150}, params={"alpha": 0.4, "tau": 0.25},
                        subject_params={s: {"kappa": k} for s, k in kappas.items()}), kappas


def test_map_and_em_fit_a_variant(sticky_log):
    log, kappas = sticky_log
    mle = quiet(fit, log, "bandit-sticky", starts=2, progress=False)
    assert all("compiled L-BFGS" in f.message for f in mle.fits)
    est = mle.params_["kappa"]
    assert est["s01"] > est["s03"] > est["s02"]
    mapfit = quiet(fit, log, "bandit-sticky", method="map", starts=2, progress=False)
    assert mapfit.params_["kappa"].between(-5, 5).all()
    assert (mapfit.logpost_ > mapfit.loglik_ - 50).all()
    em = quiet(fit, log, "bandit-sticky", hierarchical=True, starts=2, progress=False)
    assert set(em.group_.index) == {"alpha", "tau", "kappa"}
    assert em.params_["kappa"]["s01"] > em.params_["kappa"]["s02"]


@pytest.mark.parametrize("method", ["mle", "map"])
def test_the_compiled_optimiser_reaches_scipys_optimum(sticky_log, method):
    log, _ = sticky_log
    for name in ("bandit-sticky", "bandit-gainloss", "bandit-lapse", "bandit-pearcehall"):
        fast = quiet(fit, log, name, method=method, starts=3, seed=4, progress=False)
        slow = quiet(fit, log, name, method=method, starts=3, seed=4, progress=False,
                     optimizer="scipy")
        assert all("compiled" in f.message for f in fast.fits)
        assert not any("compiled" in f.message for f in slow.fits)
        np.testing.assert_allclose(fast.logpost_, slow.logpost_, atol=1e-4)


def test_nuts_samples_a_variant_on_two_tiny_subjects(sticky_log):
    pytest.importorskip("nutpie")
    log, kappas = sticky_log
    res = quiet(fit, log, "bandit-sticky", sampler="nuts", chains=2, draws=150, tune=150,
                subjects=["s01", "s02"], seed=3, progress=False)
    table = res.subjects_.set_index("subject")
    assert np.isfinite(table["r_hat_kappa"]).all()
    assert table.loc["s01", "kappa"] > table.loc["s02", "kappa"]
    for s in ("s01", "s02"):
        row = table.loc[s]
        assert row["hdi_low_kappa"] < kappas[s] < row["hdi_high_kappa"], row
    post = res.posterior_.posterior
    assert post["kappa"].sizes["chain"] == 2 and post["kappa"].sizes["draw"] == 150


def test_the_commands_simulate_fit_recover_and_list_a_variant(tmp_path, capsys):
    sim = tmp_path / "lapse.csv"
    assert main(["simulate", "bandit", "--model", "bandit-lapse", "--subjects", "3",
                 "--param", "eps=0.2", "--seed", "1", "--out", str(sim), "--no-progress"]) == 0
    fits = tmp_path / "fits.csv"
    assert main(["fit", str(sim), "--model", "bandit-lapse,bandit", "--starts", "2",
                 "--out", str(fits), "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "model 'bandit-lapse'" in out and "free: alpha, tau, eps" in out
    assert set(pd.read_csv(fits)["model"]) == {"bandit-lapse", "bandit"}
    assert main(["fit", "datasets/bandit_example.csv", "--task", "bandit", "--arms", "L,R",
                 "--columns", "subject=id,episode=block,choice=arm,reward=win,trial=trial",
                 "--model", "bandit-gainloss", "--starts", "2", "--out",
                 str(tmp_path / "example.csv"), "--no-progress"]) == 0
    assert "free: alpha_pos, alpha_neg, tau" in capsys.readouterr().out
    study = tmp_path / "study"
    assert main(["recover", "bandit", "--model", "bandit-forget", "--subjects", "4",
                 "--trials", "60", "--executor", "serial", "--no-plots", "--out", str(study),
                 "--no-progress"]) == 0
    assert "4 subjects x 1 episode x 60 trials" in capsys.readouterr().out
    assert set(pd.read_csv(study / "parameters.csv")["parameter"]) == {"alpha", "tau", "phi"}
    assert main(["fit", "--list-models", "--model", "bandit-sticky"]) == 0
    rows = {ln.split()[0]: ln for ln in capsys.readouterr().out.splitlines()
            if ln.startswith("  ")}
    assert "[-5, 5]" in rows["kappa"] and "normal(0,1)" in rows["kappa"]
    assert " free " in rows["kappa"] and "perseveration" in rows["kappa"]
