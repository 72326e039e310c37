"""The NUTS log densities and their exact gradients (no sampling: fast)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from nuts_toys import RateMeanData, rate_mean_data, rate_mean_loglik, rate_mean_spec

from modfit.errors import ModelSpecError
from modfit.fitting.log_density import (
    GROUP_MU_SD,
    HierarchicalDensity,
    SubjectsDensity,
)
from modfit.fitting.prior_grad import grad_log_abs_dx_dz, grad_logpdf
from modfit.fitting.transforms import Transform
from modfit.models.priors import parse_prior


def central_diff(f, u, h=1e-6):
    g = np.empty_like(u)
    for i in range(u.size):
        e = np.zeros_like(u)
        e[i] = h * max(1.0, abs(u[i]))
        g[i] = (f(u + e) - f(u - e)) / (2 * e[i])
    return g


def datasets(n_subjects=3, seed=0):
    rng = np.random.default_rng(seed)
    return {f"s{i}": rate_mean_data(rng.uniform(0.2, 0.8), rng.normal(), 30, rng)
            for i in range(n_subjects)}


@pytest.mark.parametrize("text,x", [
    ("normal(1, 2)", [-1.0, 0.3, 4.0]), ("truncnormal(0, 1, 0, inf)", [0.2, 1.5]),
    ("halfnormal(0.5)", [0.1, 2.0]), ("beta(2, 5)", [0.1, 0.5, 0.9]),
    ("gamma(2, 0.5)", [0.2, 3.0]), ("lognormal(0, 1.5)", [0.05, 1.0, 7.0]),
    ("uniform(0, 3)", [0.5, 2.0]),
])
def test_prior_gradients_match_differences(text, x):
    prior = parse_prior(text)
    x = np.array(x)
    h = 1e-6 * np.maximum(1.0, np.abs(x))
    fd = (prior.logpdf(x + h) - prior.logpdf(x - h)) / (2 * h)
    np.testing.assert_allclose(grad_logpdf(prior, x), fd, rtol=1e-6, atol=1e-8)


def test_jacobian_gradient_matches_differences():
    lo = np.array([0.0, 1e-3, -np.inf, -np.inf])
    hi = np.array([1.0, np.inf, 2.0, np.inf])
    t = Transform(lo, hi)
    z = np.array([0.7, -1.3, 0.4, 2.0])
    fd = np.array([
        (t.log_abs_dx_dz(z + e)[i] - t.log_abs_dx_dz(z - e)[i]) / 2e-6
        for i, e in enumerate(np.eye(4) * 1e-6)
    ])
    np.testing.assert_allclose(grad_log_abs_dx_dz(lo, hi, z), fd, rtol=1e-6, atol=1e-9)


def test_subjects_density_value_by_hand_and_gradient():
    ds = datasets(2)
    view = rate_mean_spec().select()
    dens = SubjectsDensity(view, ds)
    u = np.array([0.3, -0.4, -1.1, 0.8])
    v, g = dens.logp_grad(u)
    # by hand: p = expit(z), m = z; beta(1,1) prior is flat, the logit Jacobian is
    # p (1 - p); normal(0, 10) on m
    want = 0.0
    for (zp, m), d in zip(u.reshape(2, 2), ds.values(), strict=True):
        p = 1 / (1 + math.exp(-zp))
        want += rate_mean_loglik(np.array([p, m]), d) + math.log(p * (1 - p))
        want += -0.5 * (m / 10) ** 2 - math.log(10) - 0.5 * math.log(2 * math.pi)
    assert v == pytest.approx(want, rel=1e-12)
    fd = central_diff(lambda w: dens.logp_grad(w)[0], u)
    np.testing.assert_allclose(g, fd, rtol=1e-6, atol=1e-7)


@pytest.mark.parametrize("priors", [None, {"p": "beta(2, 3)", "m": "normal(1, 2)"}])
def test_hierarchical_gradient_matches_differences(priors):
    ds = datasets(4, seed=3)
    dens = HierarchicalDensity(rate_mean_spec().select(), ds, priors)
    rng = np.random.default_rng(5)
    for _ in range(3):
        u = rng.normal(0, 0.7, dens.n_dim)
        v, g = dens.logp_grad(u)
        assert math.isfinite(v)
        fd = central_diff(lambda w: dens.logp_grad(w)[0], u)
        np.testing.assert_allclose(g, fd, rtol=1e-6, atol=1e-6)


def test_hierarchical_value_by_hand():
    ds = datasets(2, seed=1)
    dens = HierarchicalDensity(rate_mean_spec().select(), ds)
    mu, log_sd = np.array([0.2, -0.5]), np.array([-0.3, 0.1])
    eta = np.array([[0.5, -1.0], [1.5, 0.25]])
    u = np.concatenate([mu, log_sd, eta.ravel()])
    sd = np.exp(log_sd)
    want = 0.0
    for s, d in enumerate(ds.values()):
        z = mu + sd * eta[s]
        want += rate_mean_loglik(np.array([1 / (1 + math.exp(-z[0])), z[1]]), d)
    want += -0.5 * np.sum(eta**2)
    # defaults p = 0.5, m = 0: mu ~ normal(0, 2) (constant dropped)
    want += -0.5 * np.sum((mu / GROUP_MU_SD) ** 2)
    # sd ~ halfnormal(1), with the log-sd Jacobian
    want += np.sum(-0.5 * sd**2 + math.log(2) - 0.5 * math.log(2 * math.pi) + log_sd)
    assert dens.logp_grad(u)[0] == pytest.approx(want, rel=1e-12)
    # the draw's natural-scale values
    out = dens.expand(u)
    assert out["m"] == pytest.approx(mu[1] + sd[1] * eta[:, 1])
    assert out["group_median"][0] == pytest.approx(1 / (1 + math.exp(-mu[0])))


def test_non_finite_likelihood_is_impossible_not_an_error():
    d = RateMeanData(heads=1, n=3, sum_y=0.0, sum_y2=0.0, flips=np.ones(3), y=np.zeros(3))
    dens = SubjectsDensity(rate_mean_spec().select(), {"s": d})
    v, g = dens.logp_grad(np.array([800.0, 0.0]))  # p rounds to 1: log(1 - p) = -inf
    assert v == -math.inf and np.all(g == 0)


def test_model_without_gradient_is_refused_by_name():
    with pytest.raises(ModelSpecError, match="'plain' has no exact gradient"):
        SubjectsDensity(rate_mean_spec(with_gradient=False, name="plain").select(), datasets(2))


def test_hierarchical_needs_two_subjects():
    with pytest.raises(ModelSpecError, match="at least 2 subjects; got 1"):
        HierarchicalDensity(rate_mean_spec().select(), datasets(1))


def test_group_prior_for_a_fixed_parameter_is_refused():
    view = rate_mean_spec().select(free=["p"])
    with pytest.raises(ModelSpecError, match="not a free parameter"):
        HierarchicalDensity(view, datasets(2), {"m": "normal(0, 1)"})


def test_jacobian_terms_agree_with_transform():
    from modfit.fitting.prior_grad import JacobianTerms

    lo = np.array([0.0, 1e-3, -np.inf, -np.inf, -50.0])
    hi = np.array([1.0, np.inf, 2.0, np.inf, 50.0])
    t = Transform(lo, hi)
    Z = np.random.default_rng(0).normal(0, 3, (7, 5))
    Z[0] = [40.0, -30.0, 25.0, 1e3, -40.0]  # far tails: clipped to the bounds
    X, D, L, G = JacobianTerms(lo, hi).terms(Z)
    np.testing.assert_allclose(X, t.to_natural(Z), rtol=1e-14)
    np.testing.assert_allclose(D, t.dx_dz(Z), rtol=1e-14, atol=1e-300)
    np.testing.assert_allclose(L, t.log_abs_dx_dz(Z), rtol=1e-13)
    np.testing.assert_allclose(G, grad_log_abs_dx_dz(lo, hi, Z), rtol=1e-14)
