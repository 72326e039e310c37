"""Parameter recovery: tables, identifiability rule, determinism across executors, errors."""

import json

import numpy as np
import pandas as pd
import pytest

from modfit.errors import UserError
from modfit.recovery import parameter_recovery, parameter_space
from modfit.recovery.distributions import draw_parameters
from modfit.recovery.executors import ProcessExecutor
from modfit.recovery.parameter_recovery import parameter_summary

SMALL = dict(n_subjects=10, n_trials=200, starts=2, seed=3, progress=False)


@pytest.fixture(scope="module")
def serial_study(tmp_path_factory):
    out = tmp_path_factory.mktemp("serial") / "study"
    return parameter_recovery("bimanual", "bimanual-decomposed", out=out, **SMALL)


def test_outputs_and_columns(serial_study):
    out = serial_study.out
    for name in ("recovery.csv", "parameters.csv", "correlations.csv", "scatter.png",
                 "study.json"):
        assert (out / name).exists(), name
    assert len(list((out / "subjects").glob("*.json"))) == 10
    rec = pd.read_csv(out / "recovery.csv")
    for col in ("true_alpha", "fit_alpha", "se_alpha", "true_tau", "fit_tau", "se_tau",
                "loglik", "converged", "at_bound"):
        assert col in rec.columns
    params = pd.read_csv(out / "parameters.csv").set_index("parameter")
    assert list(params.index) == ["alpha", "tau"]
    for col in ("pearson_r", "spearman_rho", "bias", "rmse", "share_at_bound", "identifiable"):
        assert col in params.columns
    corr = pd.read_csv(out / "correlations.csv", index_col=0)
    assert np.allclose(np.diag(corr.to_numpy()), 1.0)
    study = json.loads((out / "study.json").read_text())
    assert study["status"] == "complete"
    assert study["settings"]["distributions"]["alpha"] == "beta(2, 3)"
    assert "numpy" in study["versions"]


def test_small_study_recovers_alpha_and_tau(serial_study):
    p = serial_study.parameters_.set_index("parameter")
    assert p.loc["tau", "pearson_r"] > 0.8
    assert p.loc["alpha", "pearson_r"] > 0.6
    assert p["identifiable"].all()
    t = serial_study.recovery_
    assert t["error"].isna().all()
    # MLE reaches at least the likelihood of the generating parameters
    assert np.isfinite(t["loglik_true"]).all()
    assert not t["missed_optimum"].any()
    assert (t["loglik"] >= t["loglik_true"] - 1e-3).all()
    # true values are drawn inside the bounds and differ between subjects
    assert t["true_alpha"].between(0, 1).all() and t["true_alpha"].nunique() == 10


def test_one_worker_and_two_processes_give_identical_tables(serial_study, tmp_path):
    with ProcessExecutor(2) as ex:
        par = parameter_recovery("bimanual", "bimanual-decomposed", out=tmp_path / "p",
                                 executor=ex, **SMALL)
    assert par.timing_["workers"] == 2
    for name in ("recovery.csv", "parameters.csv", "correlations.csv"):
        assert (tmp_path / "p" / name).read_text() == (serial_study.out / name).read_text()


def test_rerun_with_same_settings_resumes_and_other_settings_are_refused(serial_study):
    again = parameter_recovery("bimanual", "bimanual-decomposed", out=serial_study.out, **SMALL)
    assert again.timing_["ran"] == 0 and again.timing_["resumed"] == 10
    pd.testing.assert_frame_equal(again.recovery_, serial_study.recovery_)
    with pytest.raises(UserError, match="other settings.*n_trials"):
        parameter_recovery("bimanual", "bimanual-decomposed", out=serial_study.out,
                           **{**SMALL, "n_trials": 100})


def test_not_a_study_folder_is_refused(tmp_path):
    (tmp_path / "x.txt").write_text("hello")
    with pytest.raises(UserError, match="not a modfit study"):
        parameter_recovery("bimanual", "bimanual-decomposed", out=tmp_path, **SMALL)


def test_distribution_and_parameter_errors():
    with pytest.raises(UserError, match="unknown distribution 'betta'"):
        parameter_space("bimanual", "bimanual-decomposed", param_dist={"alpha": "betta(2,2)"})
    with pytest.raises(UserError, match="no such parameter; its parameters"):
        parameter_space("bimanual", "bimanual-decomposed", param_dist={"kappa": "beta(2,2)"})
    with pytest.raises(UserError, match="not free"):
        parameter_space("bimanual", "bimanual-decomposed", free=["alpha"],
                        param_dist={"tau": "uniform(0.1, 0.3)"})
    with pytest.raises(UserError, match="both free"):
        parameter_space("bimanual", "bimanual-decomposed", free=["alpha"], fixed={"alpha": 0.2})
    with pytest.raises(UserError, match="--trials"):
        parameter_recovery("walkway", "modular", n_subjects=2, n_trials=10, progress=False)
    with pytest.raises(UserError, match="unknown model"):
        parameter_space("bimanual", "bimanual-decomposd")


def test_defaults_held_values_and_draws_inside_bounds():
    s = parameter_space("foraging", "modular")
    assert s.free == ("beta", "tau")
    assert s.held["gamma"] == 0.9 and s.held["alpha"] == 0.1
    s = parameter_space("bimanual", "bimanual-credit", fixed={"alpha": 0.3},
                        param_dist={"tau": "uniform(0.1, 0.2)"})
    assert s.free == ("beta", "tau") and s.held["alpha"] == 0.3
    rng = np.random.default_rng(0)
    for _ in range(50):
        v = draw_parameters(s, rng)
        assert 0.05 <= v["beta"] <= 0.9 and 0.1 <= v["tau"] <= 0.2
    # a distribution wider than the bounds is kept inside them
    wide = parameter_space("bandit", "bandit", param_dist={"alpha": "normal(0.5, 3)"})
    vals = [draw_parameters(wide, rng)["alpha"] for _ in range(50)]
    assert min(vals) >= 0 and max(vals) <= 1
    e = parameter_space("walkway", "walkway-expert")
    assert e.distributions["w_path"] == "uniform(0.5, 10)"
    assert e.distributions["gamma_obstacle"] == "uniform(0.2, 0.9)"
    assert e.distributions["kappa"] == "uniform(0, 4)"


def test_identifiability_rule_flags_low_correlation_and_bound_fits():
    rng = np.random.default_rng(0)
    t = rng.uniform(0, 1, 40)
    table = pd.DataFrame({
        "true_a": t, "fit_a": t + rng.normal(0, 0.02, 40),
        "true_b": t, "fit_b": rng.uniform(0, 1, 40),
        "true_c": t, "fit_c": t,
        "bound_params": ["c"] * 30 + [""] * 10,
        "converged": True, "error": None,
    })
    s = parameter_summary(table, ["a", "b", "c"]).set_index("parameter")
    assert s.loc["a", "identifiable"] and s.loc["a", "pearson_r"] > 0.99
    assert not s.loc["b", "identifiable"] and "< 0.5" in s.loc["b", "reason"]
    assert not s.loc["c", "identifiable"] and "at a bound" in s.loc["c", "reason"]
    assert s.loc["c", "share_at_bound"] == pytest.approx(0.75)
