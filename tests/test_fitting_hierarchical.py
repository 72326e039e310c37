"""Empirical-Bayes EM with a Gaussian group prior on the transformed scale."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import special, stats

from modfit.errors import ModelSpecError
from modfit.fitting import FitResult, fit_hierarchical, fit_subjects
from modfit.models.parameters import Parameter
from modfit.models.spec import ModelSpec


def _mean_ll(theta, y):
    return float(np.sum(-0.5 * (y - theta[0]) ** 2 - 0.5 * math.log(2 * math.pi)))


GMEAN = ModelSpec("gmean", (Parameter("mu", -math.inf, math.inf, 0.0),), _mean_ll)


def _bern_ll(theta, y):
    p = theta[0]
    with np.errstate(divide="ignore"):
        return float(np.sum(y * np.log(p) + (1 - y) * np.log1p(-p)))


BERN = ModelSpec("bernoulli", (Parameter("p", 0.0, 1.0, 0.5),), _bern_ll)


def test_gaussian_em_reaches_the_marginal_likelihood_optimum():
    # y_sj ~ N(m_s, 1), m_s ~ N(mu, tau^2): the Laplace step is exact, so EM's
    # fixed point is ML-II: mu = mean(ybar), tau^2 = var(ybar) - 1/n.
    rng = np.random.default_rng(0)
    n, S = 10, 25
    ds = {f"s{i}": rng.normal(rng.normal(1.0, 0.8), 1.0, n) for i in range(S)}
    ybar = np.array([y.mean() for y in ds.values()])
    r = fit_hierarchical(GMEAN, ds, tol=1e-7, max_iter=500, progress=False, starts=1)
    assert r.group_converged_ and r.n_iter_ > 2
    g = r.group_.loc["mu"]
    assert g["mu_z"] == pytest.approx(ybar.mean(), abs=1e-4)
    assert g["sd_z"] ** 2 == pytest.approx(ybar.var() - 1 / n, rel=0.01)
    # identity transform: natural moments are the transformed ones
    assert g["mean"] == pytest.approx(g["mu_z"]) and g["sd"] == pytest.approx(g["sd_z"])
    # posterior means shrink each subject toward mu by tau^2 / (tau^2 + 1/n)
    w = g["sd_z"] ** 2 / (g["sd_z"] ** 2 + 1 / n)
    expect = g["mu_z"] + w * (ybar - g["mu_z"])
    np.testing.assert_allclose(r.params_["mu"].to_numpy(), expect, atol=1e-4)
    # the total log posterior never decreases (EM)
    assert np.all(np.diff(r.history_) > -1e-6)
    # per-subject LME is the exact marginal under the group prior
    s0 = next(iter(ds))
    y = ds[s0]
    cov = np.eye(n) + g["sd_z"] ** 2 * np.ones((n, n))
    exact = stats.multivariate_normal(np.full(n, g["mu_z"]), cov).logpdf(y)
    assert r.lme_[s0] == pytest.approx(exact, abs=1e-3)


def test_bernoulli_em_shrinks_noisy_subjects_and_recovers_group_mean():
    rng = np.random.default_rng(1)
    S, mu_true, sd_true = 40, 0.6, 0.5
    z = rng.normal(mu_true, sd_true, S)
    n_trials = np.where(np.arange(S) % 2 == 0, 12, 200)  # half noisy, half precise
    ds = {f"s{i}": (rng.random(n) < special.expit(zi)).astype(float)
          for i, (zi, n) in enumerate(zip(z, n_trials, strict=True))}
    r = fit_hierarchical(BERN, ds, tol=1e-4, progress=False, starts=2, seed=3)
    mle = fit_subjects(BERN, ds, progress=False, starts=1)
    assert isinstance(r, FitResult) and r.method == "hierarchical"
    mu = r.group_.loc["p", "mu_z"]
    assert mu == pytest.approx(mu_true, abs=0.25)
    z_h = special.logit(r.params_["p"].to_numpy())
    z_m = special.logit(np.clip(mle.params_["p"].to_numpy(), 1e-9, 1 - 1e-9))
    # every estimate moves toward the group mean, noisy subjects much more
    assert np.all(np.abs(z_h - mu) <= np.abs(z_m - mu) + 1e-6)
    move = np.abs(z_m - z_h)
    assert np.median(move[n_trials == 12]) > 3 * np.median(move[n_trials == 200])
    # natural-scale group mean by quadrature, median = x(mu)
    assert r.group_.loc["p", "median"] == pytest.approx(special.expit(mu))
    assert 0 < r.group_.loc["p", "mean"] < 1
    text = r.summary()
    assert "EM:" in text and "group" in text


def test_full_covariance_and_csv(tmp_path):
    rng = np.random.default_rng(2)

    def ll(theta, y):
        mu, sigma = theta
        return float(np.sum(stats.norm.logpdf(y, mu, sigma)))

    spec = ModelSpec("g2", (Parameter("mu", -math.inf, math.inf, 0.0),
                            Parameter("sigma", 0.0, math.inf, 1.0)), ll)
    ds = {f"s{i}": rng.normal(rng.normal(0, 1), math.exp(rng.normal(0, 0.3)), 30)
          for i in range(12)}
    r = fit_hierarchical(spec, ds, cov="full", tol=1e-3, max_iter=30, progress=False,
                         starts=1)
    C = r.group_cov_z_
    assert C.shape == (2, 2) and np.allclose(C, C.T) and np.all(np.linalg.eigvalsh(C) > 0)
    back = FitResult.from_csv(r.to_csv(tmp_path / "h.csv"))
    np.testing.assert_allclose(back.group_cov_z_, C)
    np.testing.assert_allclose(back.group_.to_numpy(), r.group_.to_numpy())
    assert back.n_iter_ == r.n_iter_


def test_hierarchical_errors():
    with pytest.raises(ModelSpecError, match="cov must be"):
        fit_hierarchical(GMEAN, {"a": np.zeros(2), "b": np.zeros(2)}, cov="block")
    with pytest.raises(ModelSpecError, match="at least 2 subjects"):
        fit_hierarchical(GMEAN, {"a": np.zeros(2)})
