"""Certified maximum-likelihood weights of a linear-in-weights softmax."""

import numpy as np
import pytest
from scipy.optimize import minimize
from scipy.special import logsumexp

from modfit.checks import (
    SolverStatusError,
    certification_gap,
    certify_softmax_weights,
    softmax_loglik,
)
from modfit.errors import UserError

THETA = np.array([1.5, -0.8, 0.4])


def synth(T, seed=0, mask_prob=0.0):
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(T, 5, THETA.size))
    mask = rng.random((T, 5)) >= mask_prob
    mask[np.arange(T), rng.integers(5, size=T)] = True  # at least one action available
    U = np.where(mask, X @ THETA, -np.inf)
    p = np.exp(U - logsumexp(U, axis=1, keepdims=True))
    actions = np.array([rng.choice(5, p=row) for row in p])
    return X, actions, mask


def test_recovers_generating_weights_for_large_T():
    X, actions, _ = synth(3000)
    cert = certify_softmax_weights(X, actions)
    assert cert.status == "optimal"
    np.testing.assert_allclose(cert.theta, THETA, atol=0.12)
    assert cert.loglik == pytest.approx(cert.objective, abs=1e-5)
    assert cert.solve_time > 0


def test_availability_masks_and_bounds():
    X, actions, mask = synth(2000, seed=1, mask_prob=0.4)
    cert = certify_softmax_weights(X, actions, mask=mask)
    np.testing.assert_allclose(cert.theta, THETA, atol=0.15)
    assert cert.loglik == pytest.approx(softmax_loglik(cert.theta, X, actions, mask))
    boxed = certify_softmax_weights(X, actions, mask=mask, lower=-0.5, upper=[1.0, np.inf, 1.0])
    assert boxed.theta[0] == pytest.approx(1.0, abs=1e-6)  # the bound is active
    assert boxed.theta[1] >= -0.5 - 1e-7
    assert boxed.loglik < cert.loglik


def test_gap_of_a_perturbed_theta_is_positive_and_of_scipys_optimum_is_zero():
    X, actions, mask = synth(1500, seed=2, mask_prob=0.3)
    cert = certify_softmax_weights(X, actions, mask=mask)
    bad = certification_gap(
        cert.theta + np.array([0.3, -0.2, 0.1]), X, actions, mask=mask, certificate=cert
    )
    assert bad["gap"] > 1.0

    res = minimize(
        lambda th: -softmax_loglik(th, X, actions, mask),
        np.zeros(3),
        method="BFGS",
        options={"gtol": 1e-8},
    )
    ok = certification_gap(res.x, X, actions, mask=mask)
    assert abs(ok["gap"]) < 1e-4
    assert ok["within_bounds"]
    np.testing.assert_allclose(ok["theta_certified"], res.x, atol=1e-3)


def test_separable_choices_without_bounds_are_not_certified():
    X = np.zeros((20, 2, 1))
    X[:, 0, 0] = 1.0
    actions = np.zeros(20, dtype=int)  # always the action with the larger feature
    with pytest.raises(SolverStatusError, match="status"):
        certify_softmax_weights(X, actions)
    cert = certify_softmax_weights(X, actions, upper=5.0)
    assert cert.theta[0] == pytest.approx(5.0, abs=1e-5)


def test_input_errors():
    X, actions, mask = synth(10)
    with pytest.raises(UserError, match="unavailable"):
        m = mask.copy()
        m[0, actions[0]] = False
        certify_softmax_weights(X, actions, mask=m)
    with pytest.raises(UserError, match=r"\[T, A, K\]"):
        certify_softmax_weights(X[:, :, 0], actions)
