"""Toy models with analytic gradients for the fitter's tests (not a test module itself).

Each declares ``loglik``, ``loglik_batch`` and ``loglik_grad``; :func:`without_gradient`
drops the gradient so the same model can be fitted by finite differences.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from modfit.models.parameters import Parameter
from modfit.models.spec import ModelSpec

LOG2PI = math.log(2 * math.pi)


def without_gradient(spec: ModelSpec) -> ModelSpec:
    """The same model, fitted by finite differences (scipy's L-BFGS-B, no compiled path)."""
    return dataclasses.replace(spec, loglik_grad=None, compiled=None)


# -- Gaussian: mean and standard deviation --------------------------------------------
def gauss_ll_batch(thetas, y):
    mu, sigma = thetas[:, :1], thetas[:, 1:]
    return np.sum(-0.5 * ((y - mu) / sigma) ** 2 - np.log(sigma) - 0.5 * LOG2PI, axis=1)


def gauss_ll_grad(theta, y, which):
    mu, sigma = theta
    r = (y - mu) / sigma
    ll = float(np.sum(-0.5 * r * r - math.log(sigma) - 0.5 * LOG2PI))
    full = np.array([np.sum(r) / sigma, np.sum(r * r - 1.0) / sigma])
    return ll, full[which]


GAUSS = ModelSpec(
    "gauss",
    (
        Parameter("mu", -math.inf, math.inf, 0.0, prior="normal(0, 2)"),
        Parameter("sigma", 0.0, math.inf, 1.0, prior="lognormal(0, 1)"),
    ),
    loglik=lambda th, y: float(gauss_ll_batch(th[None, :], y)[0]),
    loglik_batch=gauss_ll_batch,
    loglik_grad=gauss_ll_grad,
)


# -- Bernoulli ------------------------------------------------------------------------
def bern_ll(theta, y):
    p = theta[0]
    with np.errstate(divide="ignore", invalid="ignore"):
        return float(np.sum(y * np.log(p) + (1 - y) * np.log1p(-p)))


def bern_ll_grad(theta, y, which):
    p = theta[0]
    k, n = float(np.sum(y)), float(len(y))
    with np.errstate(divide="ignore", invalid="ignore"):
        return bern_ll(theta, y), np.array([k / p - (n - k) / (1 - p)])[which]


BERN = ModelSpec(
    "bernoulli", (Parameter("p", 0.0, 1.0, 0.5, prior="beta(3, 3)"),),
    loglik=bern_ll, loglik_grad=bern_ll_grad,
)


# -- two-armed bandit: delta rule, softmax with temperature tau --------------------------
def bandit_ll_grad(theta, data, which=(0, 1)):
    """Log-likelihood and its gradient in (alpha, tau), by forward sensitivities."""
    choices, rewards = data
    alpha, tau = float(theta[0]), float(theta[1])
    Q = [0.0, 0.0]
    dQ = [0.0, 0.0]  # dQ / dalpha
    ll = g_alpha = g_tau = 0.0
    for c, r in zip(choices.tolist(), rewards.tolist(), strict=True):
        # p(c) = 1 / (1 + exp(-(Q[c] - Q[other]) / tau))
        o = 1 - c
        diff = (Q[c] - Q[o]) / tau
        e = math.exp(-abs(diff))
        p_other = e / (1.0 + e) if diff >= 0 else 1.0 / (1.0 + e)
        ll += min(diff, 0.0) - math.log1p(e)
        g_alpha += p_other * (dQ[c] - dQ[o]) / tau
        g_tau += -p_other * (Q[c] - Q[o]) / tau**2
        dQ[c] = (r - Q[c]) + (1.0 - alpha) * dQ[c]
        Q[c] += alpha * (r - Q[c])
    return ll, np.array([g_alpha, g_tau])[np.asarray(which)]


def bandit_ll_batch(thetas, data):
    """Log-likelihoods at the rows of ``thetas`` (the finite-difference fits' points)."""
    choices, rewards = data
    alpha, tau = thetas[:, 0], thetas[:, 1]
    rows = np.arange(thetas.shape[0])
    Q = np.zeros((thetas.shape[0], 2))
    ll = np.zeros(thetas.shape[0])
    for c, r in zip(choices, rewards, strict=True):
        v = Q / tau[:, None]
        ll += v[:, c] - np.logaddexp(v[:, 0], v[:, 1])
        Q[rows, c] += alpha * (r - Q[rows, c])
    return ll


def bandit_sim(alpha, tau, n, rng, p=(0.8, 0.2)):
    Q = np.zeros(2)
    ch, rw = np.zeros(n, dtype=int), np.zeros(n)
    for t in range(n):
        pr1 = 1 / (1 + np.exp(-(Q[1] - Q[0]) / tau))
        c = int(rng.random() < pr1)
        r = float(rng.random() < p[c])
        Q[c] += alpha * (r - Q[c])
        ch[t], rw[t] = c, r
    return ch, rw


BANDIT = ModelSpec(
    "bandit_tau",
    (
        Parameter("alpha", 0.0, 1.0, 0.5, prior="beta(1.2, 1.2)"),
        Parameter("tau", 1e-3, 100.0, 1.0, prior="lognormal(0, 1.5)"),
    ),
    loglik=lambda th, d: float(bandit_ll_batch(th[None, :], d)[0]),
    loglik_batch=bandit_ll_batch,
    loglik_grad=bandit_ll_grad,
    n_obs=lambda d: len(d[0]),
)
