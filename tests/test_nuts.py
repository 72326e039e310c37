"""NUTS fits end to end: posteriors, files, diagnostics, bad input (small and fast)."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys
import warnings

import numpy as np
import pandas as pd
import pytest
from nuts_toys import rate_mean_data, rate_mean_pointwise, rate_mean_spec, with_fd_gradient

pytest.importorskip("nutpie")
az = pytest.importorskip("arviz")

from modfit.cli.main import main  # noqa: E402
from modfit.errors import UserError  # noqa: E402
from modfit.fitting.nuts import check_sampler_settings, sample_posterior  # noqa: E402
from modfit.fitting.optimize import ConvergenceWarning  # noqa: E402
from modfit.fitting.posterior import PosteriorResult, write_netcdf  # noqa: E402

SETTINGS = dict(chains=2, draws=300, tune=300, seed=3, progress=False)


def toy_datasets(n_subjects=4, n=40, seed=0):
    rng = np.random.default_rng(seed)
    return {f"s{i}": rate_mean_data(rng.uniform(0.2, 0.8), rng.normal(), n, rng)
            for i in range(n_subjects)}


@pytest.fixture(scope="module")
def per_subject():
    ds = toy_datasets()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        r = sample_posterior(rate_mean_spec(), ds, pointwise=rate_mean_pointwise, **SETTINGS)
    return ds, r


def test_posterior_means_match_the_conjugate_posterior(per_subject):
    ds, r = per_subject
    for s, d in ds.items():
        # p: beta(1, 1) prior -> beta(heads + 1, n - heads + 1)
        a, b = d.heads + 1, d.n - d.heads + 1
        p_mean, p_sd = a / (a + b), math.sqrt(a * b / ((a + b) ** 2 * (a + b + 1)))
        # m: normal(0, 10) prior, unit noise -> normal(sum y / (n + 0.01), 1 / (n + 0.01))
        prec = d.n + 0.01
        m_mean, m_sd = d.sum_y / prec, math.sqrt(1 / prec)
        row = r.params_.loc[s]
        # 5 Monte Carlo standard errors with an ESS of at least 150
        assert abs(row["p"] - p_mean) < 5 * p_sd / math.sqrt(150)
        assert abs(row["m"] - m_mean) < 5 * m_sd / math.sqrt(150)
        assert r.bse_.loc[s, "p"] == pytest.approx(p_sd, rel=0.2)
        assert r.bse_.loc[s, "m"] == pytest.approx(m_sd, rel=0.2)


def test_result_tables_and_inference_data(per_subject):
    ds, r = per_subject
    assert isinstance(r, PosteriorResult) and r.method == "nuts"
    idata = r.posterior_
    assert {"posterior", "sample_stats", "log_likelihood", "observed_data"} <= set(idata.groups())
    assert idata.posterior["p"].dims == ("chain", "draw", "subject")
    assert list(idata.posterior["subject"].values) == list(ds)
    n_obs = sum(2 * d.n for d in ds.values())
    assert idata.log_likelihood["y"].shape == (2, 300, n_obs)
    df = r.subjects_
    for col in ("sd_p", "hdi_low_p", "hdi_high_p", "r_hat_p", "ess_bulk_p", "ess_tail_m",
                "n_divergent", "n_maxdepth", "flags"):
        assert col in df.columns
    assert (df["hdi_low_p"] < df["p"]).all() and (df["p"] < df["hdi_high_p"]).all()
    # the per-observation log-likelihoods add up to the subject's at each draw
    theta = np.array([idata.posterior[n].isel(chain=0, draw=7, subject=1).item()
                      for n in ("p", "m")])
    s1 = np.asarray(idata.log_likelihood["obs_subject"].values == "s1")
    assert idata.log_likelihood["y"].isel(chain=0, draw=7).values[s1].sum() == pytest.approx(
        rate_mean_spec().loglik(theta, ds["s1"]))
    loo = az.loo(idata)
    assert math.isfinite(loo.elpd_loo)
    assert "nuts" in r.summary() and "divergent transitions: " in r.summary()


def test_files_load_with_arviz_alone(per_subject, tmp_path):
    _, r = per_subject
    out = r.to_csv(tmp_path / "FITS.csv")
    nc = tmp_path / "FITS.nc"
    assert out.exists() and nc.exists()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []
    df = pd.read_csv(out)
    assert "r_hat_m" in df.columns and len(df) == 4
    from modfit.fitting.results import FitResult

    back = FitResult.from_csv(out)
    pd.testing.assert_frame_equal(back.params_, r.params_, check_exact=False, rtol=1e-12)
    assert back.method == "nuts" and back.settings_["posterior_file"] == "FITS.nc"
    code = (
        "import sys, arviz as az\n"
        f"d = az.from_netcdf({str(nc)!r})\n"
        "assert 'modfit' not in sys.modules\n"
        "print(d.posterior['m'].dims, float(az.loo(d).elpd_loo))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=tmp_path, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "('chain', 'draw', 'subject')" in done.stdout


def test_hierarchical_posterior_has_group_variables():
    ds = toy_datasets(3, seed=2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        r = sample_posterior(rate_mean_spec(), ds, hierarchical=True,
                             priors={"p": "beta(2, 2)"}, chains=2, draws=150, tune=200, seed=3,
                             progress=False)
    post = r.posterior_.posterior
    assert post["mu_z"].dims == ("chain", "draw", "parameter")
    assert list(post["parameter"].values) == ["p", "m"]
    assert r.group_ is not None and "r_hat_mu_z" in r.group_.columns
    assert r.settings_["priors"]["p"] == "group median ~ beta(2, 2)"
    # the group median is x(mu_z)
    mu = post["mu_z"].sel(parameter="p").values
    np.testing.assert_allclose(post["group_median"].sel(parameter="p").values,
                               1 / (1 + np.exp(-mu)))
    assert r.method == "nuts-hierarchical" and "group" in r.summary()


def test_non_finite_density_counts_as_divergence():
    spec = rate_mean_spec()

    def cliff(theta, data, which):  # impossible above m = 0.2: a wall NUTS runs into
        v, g = spec.loglik_grad(theta, data, which)
        return (math.nan if theta[1] > 0.2 else v), g

    rng = np.random.default_rng(1)
    ds = {"a": rate_mean_data(0.5, 0.2, 30, rng)}
    with pytest.warns(ConvergenceWarning, match="divergent"):
        r = sample_posterior(dataclasses.replace(spec, loglik_grad=cliff), ds, **SETTINGS)
    assert r.diagnostics_.n_divergent > 0
    assert (r.posterior_.posterior["m"].values <= 0.2).all()
    assert r.subjects_["flags"].str.contains("divergent transition").all()
    assert not r.subjects_["converged"].any()
    assert "divergent" in r.summary()


def test_too_few_draws_are_flagged():
    with pytest.warns(ConvergenceWarning, match="ess < 400"):
        r = sample_posterior(rate_mean_spec(), toy_datasets(2), chains=2, draws=30, tune=50,
                             seed=0, progress=False)
    assert not r.subjects_["converged"].any()
    assert r.subjects_["flags"].str.contains("ess < 400").all()


@pytest.mark.parametrize("chains,draws,tune,match", [
    (0, 10, 10, "--chains 0: expected at least 1"),
    (2, -5, 10, "--draws -5: expected at least 1"),
    (2, 10, -1, "--tune -1: expected at least 0"),
    (2.5, 10, 10, "--chains 2.5: expected a whole number"),
])
def test_bad_sampler_settings(chains, draws, tune, match):
    with pytest.raises(UserError, match=match):
        check_sampler_settings(chains, draws, tune)


def test_interrupted_write_leaves_no_file(per_subject, tmp_path, monkeypatch):
    _, r = per_subject

    def interrupted(self, *a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(type(r.posterior_), "to_netcdf", interrupted)
    with pytest.raises(KeyboardInterrupt):
        r.to_csv(tmp_path / "FITS.csv")
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(KeyboardInterrupt):
        write_netcdf(r.posterior_, tmp_path / "x.nc")
    assert list(tmp_path.iterdir()) == []


# -- the real models, through modfit.fit and the CLI ---------------------------------------
BUNDLED = "datasets/bimanual_credit_sim.csv"


@pytest.fixture
def fd_gradients(monkeypatch):
    """Give the learner models a difference gradient if they have no exact one yet."""
    from modfit.models.agent_models import AgentModel

    original = AgentModel.spec

    def spec(self, meta=None):
        s = original(self, meta)
        return s if s.loglik_grad is not None else with_fd_gradient(s)

    monkeypatch.setattr(AgentModel, "spec", spec)


def test_cli_errors(tmp_path, capsys):
    out = str(tmp_path / "F.csv")
    assert main(["fit", BUNDLED, "--sampler", "nuts", "--chains", "0", "--out", out]) == 2
    assert "--chains 0: expected at least 1" in capsys.readouterr().err
    assert main(["fit", BUNDLED, "--sampler", "nuts", "--draws", "-3", "--out", out]) == 2
    assert "--draws -3: expected at least 1" in capsys.readouterr().err


def test_cli_one_subject_hierarchical_is_refused(tmp_path, capsys, fd_gradients):
    out = str(tmp_path / "F.csv")
    one = tmp_path / "one.csv"
    df = pd.read_csv("datasets/bimanual_example.csv")
    df[df["subject"] == "P01"].to_csv(one, index=False)
    code = main(["fit", str(one), "--sampler", "nuts", "--hierarchical", "--out", out,
                 "--no-progress"])
    assert code == 2
    assert "--hierarchical needs at least 2 subjects" in capsys.readouterr().err
    assert not (tmp_path / "F.csv").exists()


def test_cli_interrupt_leaves_no_output(tmp_path, monkeypatch, fd_gradients):
    import modfit.fitting.nuts as nuts

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(nuts, "run_nuts", interrupted)
    code = main(["fit", BUNDLED, "--sampler", "nuts", "--out", str(tmp_path / "F.csv"),
                 "--no-progress"])
    assert code == 130
    assert list(tmp_path.iterdir()) == []


def test_ctrl_c_while_sampling_raises():
    """An interrupt in the middle of sampling propagates (nutpie alone would return the
    draws so far as a finished trace)."""
    import _thread
    import threading

    spec = rate_mean_spec()
    calls = {"n": 0}

    def slow_grad(theta, data, which):
        calls["n"] += 1
        if calls["n"] == 300:
            threading.Timer(0.05, _thread.interrupt_main).start()
        return spec.loglik_grad(theta, data, which)

    with pytest.raises(KeyboardInterrupt):
        sample_posterior(dataclasses.replace(spec, loglik_grad=slow_grad), toy_datasets(2),
                         chains=2, draws=20000, tune=500, seed=0, progress=False)
    assert calls["n"] < 20000, calls  # stopped soon, not at the end of 2 x 20500 draws


def test_outside_a_terminal_progress_is_a_line_on_stderr(monkeypatch, capsys):
    # pytest's captured stderr is not a terminal: nutpie's display would show nothing there
    monkeypatch.setenv("TQDM_MININTERVAL", "0")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)  # 50 draws: diagnostics complain
        sample_posterior(rate_mean_spec(), toy_datasets(2, 20),
                         **{**SETTINGS, "progress": True, "draws": 50, "tune": 50})
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("NUTS: ")]
    assert lines and "gradient evaluations so far (2 chains x (50 tuning + 50 draws))" in lines[0]
    calls = [int(ln.split(", ")[1].split()[0].replace(",", "")) for ln in lines]
    assert calls == sorted(calls) and calls[-1] >= 100  # at least one per draw


def test_progress_lines_come_at_most_every_interval():
    import io

    from modfit.fitting.nuts import LogProgress

    out = io.StringIO()
    log = LogProgress(1, 10, 10, every=3600.0, stream=out)
    for _ in range(1000):
        log.tick()
    assert out.getvalue() == "" and log.calls == 1000
