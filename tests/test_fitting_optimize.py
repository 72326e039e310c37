"""MLE / MAP fits, Laplace standard errors and evidence, flags, failures, results files."""

from __future__ import annotations

import math
import warnings
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from modfit.errors import ModelSpecError
from modfit.fitting import ConvergenceWarning, FitResult, fit_subject, fit_subjects
from modfit.models.parameters import Parameter
from modfit.models.spec import ModelSpec

LOG2PI = math.log(2 * math.pi)


# -- toy models ---------------------------------------------------------------
def gauss_ll(theta, y):
    mu, sigma = theta
    return float(np.sum(-0.5 * ((y - mu) / sigma) ** 2 - np.log(sigma) - 0.5 * LOG2PI))


def gauss_ll_batch(thetas, y):
    mu, sigma = thetas[:, :1], thetas[:, 1:]
    return np.sum(-0.5 * ((y - mu) / sigma) ** 2 - np.log(sigma) - 0.5 * LOG2PI, axis=1)


GAUSS = ModelSpec(
    "gauss",
    (
        Parameter("mu", -math.inf, math.inf, 0.0, prior="normal(0, 2)"),
        Parameter("sigma", 0.0, math.inf, 1.0, prior="lognormal(0, 1)"),
    ),
    loglik=gauss_ll,
    loglik_batch=gauss_ll_batch,
)


def bern_ll(theta, y):
    p = theta[0]
    with np.errstate(divide="ignore"):
        return float(np.sum(y * np.log(p) + (1 - y) * np.log1p(-p)))


BERN = ModelSpec("bernoulli", (Parameter("p", 0.0, 1.0, 0.5, prior="beta(3, 3)"),), bern_ll)


def bandit_batch(thetas, data):
    """Two-armed bandit Q-learner, softmax with inverse temperature; rows of thetas."""
    choices, rewards = data
    alpha, beta = thetas[:, 0], thetas[:, 1]
    K = thetas.shape[0]
    Q = np.zeros((K, 2))
    ll = np.zeros(K)
    rows = np.arange(K)
    for c, r in zip(choices, rewards, strict=True):
        v = beta[:, None] * Q
        ll += v[:, c] - np.logaddexp(v[:, 0], v[:, 1])
        Q[rows, c] += alpha * (r - Q[rows, c])
    return ll


def bandit_sim(alpha, beta, n, rng, p=(0.8, 0.2)):
    Q = np.zeros(2)
    ch, rw = np.zeros(n, dtype=int), np.zeros(n)
    for t in range(n):
        pr1 = 1 / (1 + np.exp(-beta * (Q[1] - Q[0])))
        c = int(rng.random() < pr1)
        r = float(rng.random() < p[c])
        Q[c] += alpha * (r - Q[c])
        ch[t], rw[t] = c, r
    return ch, rw


BANDIT = ModelSpec(
    "bandit_q",
    (
        Parameter("alpha", 0.0, 1.0, 0.5, prior="beta(1.2, 1.2)"),
        Parameter("beta", 0.0, 20.0, 2.0, prior="gamma(2, 2)"),
    ),
    loglik=lambda th, d: float(bandit_batch(th[None, :], d)[0]),
    loglik_batch=bandit_batch,
    n_obs=lambda d: len(d[0]),
)


# -- MLE ----------------------------------------------------------------------
def test_gaussian_mle_and_analytic_standard_errors():
    y = np.random.default_rng(1).normal(2.0, 1.5, 400)
    n = y.size
    f = fit_subject(GAUSS, y, seed=0)
    m, s = y.mean(), y.std()
    assert f.converged and not f.at_bound and f.error is None
    assert f.params["mu"] == pytest.approx(m, abs=1e-6)
    assert f.params["sigma"] == pytest.approx(s, rel=1e-6)
    assert f.se["mu"] == pytest.approx(s / math.sqrt(n), rel=0.01)
    assert f.se["sigma"] == pytest.approx(s / math.sqrt(2 * n), rel=0.01)
    ll = float(np.sum(stats.norm.logpdf(y, m, s)))
    assert f.loglik == pytest.approx(ll, abs=1e-6)
    assert f.aic == pytest.approx(4 - 2 * ll, abs=1e-5)
    assert f.bic == pytest.approx(2 * math.log(n) - 2 * ll, abs=1e-5)
    # mfit's MLE convention: flat unit prior on the natural scale
    logdet_hx = math.log(n / s**2) + math.log(2 * n / s**2)
    assert f.lme == pytest.approx(ll + LOG2PI - 0.5 * logdet_hx, abs=1e-3)
    assert f.n_starts == 5 and f.n_starts_at_best == 5
    assert f.optima_range[1] == pytest.approx(f.logpost)
    assert f.hessian.shape == (2, 2) and f.hessian_pd


def test_batch_and_loop_likelihoods_agree():
    y = np.random.default_rng(2).normal(-1.0, 0.7, 100)
    loop = ModelSpec("g", GAUSS.parameters, gauss_ll)
    a, b = fit_subject(GAUSS, y), fit_subject(loop, y)
    for k in ("mu", "sigma"):
        assert a.params[k] == pytest.approx(b.params[k], rel=1e-6)
        assert a.se[k] == pytest.approx(b.se[k], rel=1e-4)


def test_bandit_mle_recovers_parameters():
    rng = np.random.default_rng(5)
    data = bandit_sim(0.3, 5.0, 600, rng)
    f = fit_subject(BANDIT, data, starts=4, seed=1)
    assert f.converged
    assert f.params["alpha"] == pytest.approx(0.3, abs=3 * f.se["alpha"] + 0.05)
    assert f.params["beta"] == pytest.approx(5.0, abs=3 * f.se["beta"] + 0.5)
    assert f.n_obs == 600 and f.k == 2


def test_fixed_and_free():
    y = np.random.default_rng(3).normal(1.0, 2.0, 200)
    f = fit_subject(GAUSS, y, fixed={"sigma": 2.0})
    assert f.params["sigma"] == 2.0 and f.k == 1 and set(f.se) == {"mu"}
    assert f.se["mu"] == pytest.approx(2.0 / math.sqrt(200), rel=0.01)
    with pytest.raises(ModelSpecError, match="did you mean 'sigma'"):
        fit_subject(GAUSS, y, fixed={"sigm": 2.0})


# -- MAP ----------------------------------------------------------------------
def test_map_is_the_transformed_scale_mode_and_shifts_toward_prior():
    y = np.array([1] * 9 + [0] * 1)
    mle = fit_subject(BERN, y)
    assert mle.params["p"] == pytest.approx(0.9, abs=1e-5)
    mp = fit_subject(BERN, y, method="map")
    # beta(a, b) prior, logit scale: the mode of p^(k+a) (1-p)^(n-k+b) -> (k+a)/(n+a+b)
    assert mp.params["p"] == pytest.approx((9 + 3) / (10 + 6), abs=1e-5)
    assert mp.params["p"] < mle.params["p"]
    # an overriding prior, stronger toward 0.5
    strong = fit_subject(BERN, y, method="map", priors={"p": "beta(50, 50)"})
    assert strong.params["p"] == pytest.approx(59 / 110, abs=1e-5)
    assert mp.logpost != mp.loglik


def test_map_laplace_evidence_is_exact_for_a_conjugate_gaussian():
    sigma, m0, tau = 1.0, 0.5, 2.0
    y = np.random.default_rng(4).normal(1.2, sigma, 30)
    spec = ModelSpec(
        "gmean", (Parameter("mu", -math.inf, math.inf, 0.0, prior=f"normal({m0}, {tau})"),),
        loglik=lambda th, d: float(np.sum(stats.norm.logpdf(d, th[0], sigma))),
    )
    f = fit_subject(spec, y, method="map")
    n = y.size
    cov = sigma**2 * np.eye(n) + tau**2 * np.ones((n, n))
    exact = stats.multivariate_normal(np.full(n, m0), cov).logpdf(y)
    assert f.lme == pytest.approx(exact, abs=1e-4)
    post_var = 1 / (n / sigma**2 + 1 / tau**2)
    assert f.params["mu"] == pytest.approx(post_var * (y.sum() / sigma**2 + m0 / tau**2), abs=1e-6)
    assert f.se["mu"] == pytest.approx(math.sqrt(post_var), rel=1e-3)


def test_map_needs_a_prior_for_unbounded_parameters():
    spec = ModelSpec("g", (Parameter("mu", -math.inf, math.inf, 0.0),), lambda t, d: 0.0)
    with pytest.raises(ModelSpecError, match="MAP needs a prior for 'mu'"):
        fit_subject(spec, np.zeros(3), method="map")
    with pytest.raises(ModelSpecError, match="method must be"):
        fit_subject(spec, np.zeros(3), method="mcmc")


# -- flags and failures --------------------------------------------------------
def test_at_bound_flag():
    f = fit_subject(BERN, np.ones(20))
    assert f.at_bound and f.bound_params == ("p",)
    assert f.params["p"] > 1 - 1e-6
    g = fit_subject(BERN, np.array([1, 0, 1, 1]))
    assert not g.at_bound


def test_nan_region_is_avoided():
    def ll(theta, y):
        if theta[0] > 2.6:  # the model is undefined here
            return math.nan
        return gauss_ll(theta, y)

    y = np.random.default_rng(6).normal(2.5, 0.3, 100)
    spec = ModelSpec("g", GAUSS.parameters, ll)
    f = fit_subject(spec, y, starts=3)
    assert f.error is None and np.isfinite(f.loglik)
    assert f.params["mu"] == pytest.approx(y.mean(), abs=1e-4)


def test_every_start_failing_is_reported_not_raised():
    spec = ModelSpec("broken", GAUSS.parameters, lambda t, d: math.nan)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no ConvergenceWarning for a failed fit
        f = fit_subject(spec, np.zeros(5), starts=3)
    assert f.error is not None and "every start failed (3)" in f.error
    assert math.isnan(f.loglik) and not f.converged


def test_failing_subject_is_listed_while_others_fit():
    rng = np.random.default_rng(7)
    ds = {"s1": rng.normal(0, 1, 50), "bad": None, "s3": rng.normal(1, 1, 50)}
    r = fit_subjects(GAUSS, ds, progress=False, starts=2)
    assert list(r.failed_) == ["bad"] and "TypeError" in r.failed_["bad"]
    assert list(r.params_.index) == ["s1", "s3"]
    assert r.subjects_.shape[0] == 3
    assert "bad: failed" in r.summary()


def test_not_converged_warns_and_is_recorded():
    y = np.random.default_rng(8).normal(3.0, 1.0, 50)
    with pytest.warns(ConvergenceWarning, match="did not converge"):
        f = fit_subject(GAUSS, y, maxiter=1, starts=1)
    assert not f.converged and "ITERATIONS" in f.message.upper()
    with pytest.warns(ConvergenceWarning, match="1 subject"):
        r = fit_subjects(GAUSS, {"a": y}, maxiter=1, starts=1, progress=False)
    text = r.summary()
    assert "not converged" in text and "converged: 0/1" in text


# -- many subjects, results --------------------------------------------------------
@pytest.fixture(scope="module")
def gauss_result():
    rng = np.random.default_rng(9)
    ds = {f"s{i:02d}": rng.normal(rng.normal(1.0, 0.5), 1.0, 40) for i in range(6)}
    return ds, fit_subjects(GAUSS, ds, progress=False, starts=3, seed=11)


def test_fit_subjects_tables(gauss_result):
    ds, r = gauss_result
    assert isinstance(r, FitResult) and r.n_subjects == 6 and not r.failed_
    assert list(r.params_.columns) == ["mu", "sigma"]
    assert list(r.bse_.columns) == ["mu", "sigma"]
    for s, y in ds.items():
        assert r.params_.loc[s, "mu"] == pytest.approx(y.mean(), abs=1e-5)
    head = ["subject", "model", "mu", "sigma", "se_mu", "se_sigma", "loglik", "n_obs", "k",
            "aic", "bic", "lme", "converged", "at_bound", "n_starts"]
    assert list(r.subjects_.columns[: len(head)]) == head
    # the log-likelihood at each subject's estimates, computed again from the data
    for s, y in ds.items():
        want = gauss_ll(np.array([r.params_.loc[s, "mu"], r.params_.loc[s, "sigma"]]), y)
        assert r.loglik_.loc[s] == pytest.approx(want, rel=1e-9)
        assert r.subjects_.set_index("subject").loc[s, "loglik"] == pytest.approx(want, rel=1e-9)
    assert r.settings_["seed"] == 11 and r.settings_["method"] == "mle"
    text = r.summary()
    for word in ("gauss", "mle", "mu", "sigma", "converged: 6/6", "sum BIC"):
        assert word in text


def test_map_fn_and_seeds_are_reproducible(gauss_result):
    ds, r = gauss_result
    with ThreadPoolExecutor(2) as ex:
        r2 = fit_subjects(GAUSS, ds, progress=False, starts=3, seed=11, map_fn=ex.map)
    pd.testing.assert_frame_equal(r.params_, r2.params_)
    pd.testing.assert_frame_equal(r.subjects_, r2.subjects_)


def test_csv_round_trip(gauss_result, tmp_path):
    _, r = gauss_result
    path = r.to_csv(tmp_path / "fit.csv")
    import json

    meta = json.loads((tmp_path / "fit.csv.json").read_text())
    assert meta["versions"]["numpy"] == np.__version__ and meta["settings"]["seed"] == 11
    back = FitResult.from_csv(path)
    assert back.model == "gauss" and back.method == "mle" and back.free == ("mu", "sigma")
    pd.testing.assert_frame_equal(back.params_, r.params_, check_exact=False, rtol=1e-12)
    pd.testing.assert_series_equal(back.lme_, r.lme_, check_exact=False, rtol=1e-12)
    assert back.summary().splitlines()[0] == r.summary().splitlines()[0]
    assert not list(tmp_path.glob("*.tmp"))
