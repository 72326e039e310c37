"""Non-finite parameter vectors and gradients: a clear flag on the subject, never a crash."""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
import pytest
from fitting_toys import GAUSS, gauss_ll_grad

from modfit.fitting import ConvergenceWarning, fit_subject, fit_subjects


def nan_gradient_near(centre: float, width: float = 0.5):
    """GAUSS whose exact gradient is NaN (value still finite) where |mu - centre| < width."""

    def grad(theta, y, which):
        ll, g = gauss_ll_grad(theta, y, which)
        return (ll, g * np.nan) if abs(theta[0] - centre) < width else (ll, g)

    return dataclasses.replace(GAUSS, name="gauss_nan_grad", loglik_grad=grad)


def test_a_start_that_is_not_finite_fails_alone_and_says_so():
    y = np.random.default_rng(1).normal(1.0, 1.0, 60)
    f = fit_subject(GAUSS, y, starts=np.array([[math.nan, 1.0], [0.0, 1.0], [0.0, math.inf]]))
    assert f.error is None and f.converged and f.n_starts == 3
    assert f.params["mu"] == pytest.approx(y.mean(), abs=1e-6)
    assert f.n_starts_at_best == 1
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a failed fit is an error, not a ConvergenceWarning
        bad = fit_subject(GAUSS, y, starts=np.array([[math.nan, 1.0]]))
    assert bad.error is not None and "the start is not finite (mu=nan, sigma=1)" in bad.error
    assert not bad.converged and math.isnan(bad.loglik)


def test_gradient_nan_on_the_way_uses_differences_and_is_noted():
    y = np.random.default_rng(2).normal(5.0, 1.0, 80)
    spec = nan_gradient_near(2.0)
    f = fit_subject(spec, y, starts=np.array([[2.0, 1.0]]))
    assert f.converged and f.error is None
    assert f.params["mu"] == pytest.approx(y.mean(), abs=1e-6)
    assert "exact gradient was not finite at" in f.message and "mu=2" in f.message


def test_gradient_nan_at_the_optimum_is_not_converged():
    y = np.random.default_rng(3).normal(2.0, 1.0, 80)
    spec = nan_gradient_near(2.0)
    with pytest.warns(ConvergenceWarning, match="1 subject"):
        r = fit_subjects(spec, {"s1": y}, starts=2, progress=False)
    f = r["s1"]
    assert not f.converged and f.error is None
    assert "NOT converged: the exact gradient is not finite at the optimum" in f.message
    # finite differences carried the search: the reported point is still the optimum
    assert f.params["mu"] == pytest.approx(y.mean(), abs=1e-5)
    assert "s1: not converged" in r.summary()


def test_a_gradient_of_the_wrong_shape_fails_the_subject_with_its_reason():
    spec = dataclasses.replace(GAUSS, loglik_grad=lambda t, y, w: (0.0, np.zeros(3)))
    r = fit_subjects(spec, {"a": np.zeros(5)}, starts=2, progress=False)
    assert "loglik_grad returned a gradient of shape (3,) for 2 free parameter(s)" in r.failed_["a"]


def test_a_likelihood_that_is_never_finite_is_a_failed_fit_not_a_crash():
    spec = dataclasses.replace(GAUSS, loglik=lambda t, y: math.inf,
                               loglik_grad=lambda t, y, w: (math.nan, np.zeros(len(w))))
    r = fit_subjects(spec, {"a": np.zeros(5)}, starts=2, progress=False)
    assert "every start failed (2)" in r.failed_["a"]
    assert "the model is impossible at the start" in r.failed_["a"]
