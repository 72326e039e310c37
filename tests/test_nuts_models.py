"""NUTS on the registered learner models and the bundled log, against MAP and EB.

The models carry their exact gradient: a model without one fails here (it
would otherwise fall back to finite differences, or be refused by NUTS).
"""

from __future__ import annotations

import warnings

import numpy as np
import pandas as pd
import pytest

pytest.importorskip("nutpie")

from modfit.cli.main import main  # noqa: E402
from modfit.fit import fit  # noqa: E402
from modfit.fitting.optimize import ConvergenceWarning  # noqa: E402
from modfit.formats import read_log  # noqa: E402
from modfit.models.registry import get_model  # noqa: E402

BUNDLED = "datasets/bimanual_credit_sim.csv"
MODEL = "bimanual-credit"
FREE = ["alpha", "tau"]
FIXED = {"beta": 0.3}  # the generating value (datasets/README.md)


@pytest.fixture(scope="module")
def log():
    log = read_log(BUNDLED)
    assert get_model(MODEL).spec(log.meta).loglik_grad is not None, f"{MODEL}: no exact gradient"
    return log


def quiet_fit(*args, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        return fit(*args, **kwargs)


def test_posterior_means_follow_map_and_group_follows_eb(log):
    subjects = log.subjects[:8]
    common = dict(free=FREE, fixed=FIXED, subjects=subjects, seed=2, progress=False)
    nuts = quiet_fit(log, MODEL, sampler="nuts", chains=2, draws=200, tune=250, **common)
    mapfit = quiet_fit(log, MODEL, method="map", starts=2, **common)
    for p in FREE:
        r = np.corrcoef(nuts.params_[p], mapfit.params_.loc[nuts.params_.index, p])[0, 1]
        assert r > 0.9, (p, r)
    hier = quiet_fit(log, MODEL, sampler="nuts", hierarchical=True, chains=2, draws=200,
                     tune=250, **common)
    eb = quiet_fit(log, MODEL, hierarchical=True, starts=2, **common)
    post = hier.posterior_.posterior
    for p in FREE:
        mu = post["mu_z"].sel(parameter=p).values.ravel()
        # EB's group mean lies inside the posterior of the group mean
        lo, hi = np.quantile(mu, [0.005, 0.995])
        assert lo <= eb.group_.loc[p, "mu_z"] <= hi, (p, lo, hi, eb.group_.loc[p, "mu_z"])
    # and the hierarchical posterior means recover the generating alpha about as well as EB
    truth = 0.3
    err_nuts = np.abs(hier.params_["alpha"] - truth).mean()
    err_eb = np.abs(eb.params_["alpha"] - truth).mean()
    assert err_nuts <= 1.5 * err_eb + 0.01, (err_nuts, err_eb)


def test_cli_nuts_fit_writes_csv_and_posterior(log, tmp_path, capsys):
    one = tmp_path / "FITS.csv"
    args = ["fit", BUNDLED, "--model", MODEL, "--free", ",".join(FREE), "--fix", "beta=0.3",
            "--sampler", "nuts", "--hierarchical", "--chains", "2", "--draws", "150",
            "--tune", "200", "--seed", "4", "--out", str(one), "--no-progress"]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "nuts-hierarchical" in out and "FITS.nc" in out
    df = pd.read_csv(one)
    assert len(df) == len(log.subjects)
    assert {"hdi_low_alpha", "r_hat_tau", "ess_bulk_alpha"} <= set(df.columns)
    import arviz as az

    idata = az.from_netcdf(tmp_path / "FITS.nc")
    n_obs = int(idata.observed_data["n_obs"].sum())
    assert idata.log_likelihood["y"].sizes["obs"] == n_obs


def test_hierarchical_posterior_recovers_simulated_bandit_parameters_as_well_as_eb():
    """Simulated bandit subjects with known parameters: posterior means vs EB estimates."""
    from modfit.simulation import simulate_log

    rng = np.random.default_rng(11)
    subjects = [f"s{i:02d}" for i in range(14)]
    truth = pd.DataFrame({"alpha": rng.uniform(0.15, 0.6, len(subjects)),
                          "tau": rng.uniform(0.15, 0.5, len(subjects))}, index=subjects)
    sim = simulate_log("bandit", "bandit", n_subjects=len(subjects), subjects=subjects, seed=5,
                       subject_params={s: dict(truth.loc[s]) for s in subjects})
    common = dict(free=["alpha", "tau"], seed=3, progress=False)
    hier = quiet_fit(sim, "bandit", sampler="nuts", hierarchical=True, chains=2, draws=250,
                     tune=300, **common)
    eb = quiet_fit(sim, "bandit", hierarchical=True, starts=2, **common)
    for p in ("alpha", "tau"):
        err_nuts = np.sqrt(((hier.params_.loc[subjects, p] - truth[p]) ** 2).mean())
        err_eb = np.sqrt(((eb.params_.loc[subjects, p] - truth[p]) ** 2).mean())
        print(f"{p}: RMSE posterior mean {err_nuts:.4f}, EB {err_eb:.4f}")
        assert err_nuts <= 1.15 * err_eb + 0.01, (p, err_nuts, err_eb)
