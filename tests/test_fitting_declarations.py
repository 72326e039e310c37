"""Priors, Parameter, ModelSpec.select and the transforms."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from modfit.errors import ModelSpecError
from modfit.fitting.transforms import Transform
from modfit.models.parameters import Parameter
from modfit.models.priors import PRIORS, parse_prior
from modfit.models.spec import ModelSpec

CASES = [
    ("normal(0.5, 2)", stats.norm(0.5, 2)),
    ("beta(2, 5)", stats.beta(2, 5)),
    ("gamma(2, 0.5)", stats.gamma(2, scale=0.5)),
    ("lognormal(0.5, 1.5)", stats.lognorm(1.5, scale=math.exp(0.5))),
    ("uniform(-1, 2)", stats.uniform(-1, 3)),
    ("halfnormal(2)", stats.halfnorm(scale=2)),
    ("truncnormal(0.5, 1, 0, inf)", stats.truncnorm(-0.5, np.inf, loc=0.5)),
]


@pytest.mark.parametrize("text,ref", CASES)
def test_prior_logpdf_matches_scipy_and_round_trips(text, ref):
    p = parse_prior(text)
    assert parse_prior(str(p)) == p
    x = np.array([0.05, 0.3, 0.9, 1.7])
    np.testing.assert_allclose(p.logpdf(x), ref.logpdf(x), rtol=1e-10, atol=1e-12)
    assert isinstance(p.logpdf(0.3), float)


@pytest.mark.parametrize("text,ref", CASES)
def test_prior_sample_moments(text, ref):
    p = parse_prior(text)
    draws = p.sample(np.random.default_rng(0), 20000)
    assert draws.shape == (20000,)
    lo, hi = p.support
    assert np.all((draws >= lo) & (draws <= hi))
    assert abs(draws.mean() - ref.mean()) < 5 * ref.std() / math.sqrt(20000) + 1e-9
    # seeded: the same generator state gives the same draws
    again = p.sample(np.random.default_rng(0), 20000)
    np.testing.assert_array_equal(draws, again)


def test_prior_outside_support_is_minus_inf():
    assert parse_prior("beta(2, 2)").logpdf(1.5) == -math.inf
    assert parse_prior("gamma(2, 1)").logpdf(-1.0) == -math.inf
    assert parse_prior("lognormal(0, 1)").logpdf(0.0) == -math.inf
    assert parse_prior("truncnormal(0, 1, -1, 1)").logpdf(2.0) == -math.inf


@given(
    mu=st.floats(-1e3, 1e3, allow_nan=False),
    sigma=st.floats(1e-3, 1e3, allow_nan=False),
)
@settings(max_examples=50, deadline=None)
def test_normal_text_round_trip_is_exact(mu, sigma):
    p = parse_prior(f"normal({mu!r}, {sigma!r})")
    assert parse_prior(str(p)) == p


@pytest.mark.parametrize(
    "text,needle",
    [
        (
            "normall(0, 1)",
            "unknown distribution 'normall' (did you mean 'normal'?); known: normal, beta",
        ),
        ("normal(1)", "normal takes 2 arguments"),
        ("halfnormal(1, 2)", "halfnormal takes 1 argument (halfnormal(sigma)), got 2"),
        ("normal(0, x)", "argument 2 (sigma) is not a number"),
        ("normal 0 1", "does not parse"),
        ("normal(0, -1)", "sigma must be a finite number > 0"),
        ("uniform(1, 0)", "lo must be < hi"),
    ],
)
def test_prior_errors_say_what_parses(text, needle):
    with pytest.raises(ModelSpecError) as e:
        parse_prior(text)
    assert needle in str(e.value)


def test_prior_names_are_the_known_list():
    assert list(PRIORS) == [
        "normal", "beta", "gamma", "lognormal", "uniform", "halfnormal", "truncnormal"
    ]


def test_parameter_checks():
    p = Parameter("alpha", 0.0, 1.0, 0.3, prior="beta(2, 2)")
    assert str(p.prior) == "beta(2, 2)"
    Parameter("mu", -math.inf, math.inf, 0.0)
    with pytest.raises(ModelSpecError, match="outside its bounds"):
        Parameter("alpha", 0.0, 1.0, 1.5)
    with pytest.raises(ModelSpecError, match="lower must be < upper"):
        Parameter("alpha", 1.0, 0.0, 0.5)
    with pytest.raises(ModelSpecError, match="parameter 'alpha'.*unknown distribution"):
        Parameter("alpha", 0.0, 1.0, 0.5, prior="bta(1, 1)")
    with pytest.raises(ModelSpecError, match="parameter name"):
        Parameter("1a", 0.0, 1.0, 0.5)


def _spec():
    return ModelSpec(
        "toy",
        (
            Parameter("alpha", 0.0, 1.0, 0.3),
            Parameter("beta", 0.0, math.inf, 2.0),
            Parameter("gamma", 0.0, 1.0, 0.9),
        ),
        loglik=lambda theta, data: float(-np.sum((theta - data) ** 2)),
    )


def test_select_maps_free_vector_into_full():
    spec = _spec()
    v = spec.select(["beta"], {"gamma": 0.5})
    assert v.free == ("beta",) and v.k == 1
    np.testing.assert_array_equal(v.full(np.array([4.0])), [0.3, 4.0, 0.5])
    np.testing.assert_array_equal(v.full(np.array([[4.0], [5.0]]))[:, 1], [4.0, 5.0])
    # free=None: all but fixed, in declared order
    assert spec.select(None, {"alpha": 0.1}).free == ("beta", "gamma")
    assert spec.select(["gamma", "alpha"]).free == ("alpha", "gamma")


@pytest.mark.parametrize(
    "free,fixed,needle",
    [
        (["alpah"], {}, "no parameter 'alpah' (did you mean 'alpha'?)"),
        (None, {"gama": 0.1}, "did you mean 'gamma'?"),
        (None, {"alpha": 1.5}, "fixed value 1.5 of 'alpha' is outside its bounds [0.0, 1.0]"),
        (["alpha"], {"alpha": 0.5}, "both free and fixed"),
        (["alpha", "alpha"], {}, "repeated"),
        (None, {"alpha": 0.1, "beta": 1.0, "gamma": 0.5}, "no free parameter"),
    ],
)
def test_select_errors(free, fixed, needle):
    with pytest.raises(ModelSpecError) as e:
        _spec().select(free, fixed)
    assert needle in str(e.value)


def test_spec_rejects_duplicates_and_counts_obs():
    p = Parameter("a", 0, 1, 0.5)
    with pytest.raises(ModelSpecError, match="duplicate"):
        ModelSpec("x", (p, p), loglik=lambda t, d: 0.0)
    spec = ModelSpec("x", (p,), loglik=lambda t, d: 0.0)
    assert spec.n_obs(np.zeros(7)) == 7
    with pytest.raises(ModelSpecError, match="n_obs"):
        spec.n_obs(object())


def test_loglik_batch_fallback_and_nan_to_minus_inf():
    spec = ModelSpec(
        "x", (Parameter("a", -5, 5, 0.0),),
        loglik=lambda t, d: math.nan if t[0] > 1 else -t[0] ** 2,
    )
    v = spec.select()
    np.testing.assert_array_equal(v.loglik_batch(np.array([[0.0], [2.0]]), None), [0.0, -np.inf])
    assert v.loglik(np.array([2.0]), None) == -math.inf


def test_transforms_round_trip_and_jacobian():
    t = Transform([0.0, 0.0, -math.inf, -math.inf], [1.0, math.inf, 2.0, math.inf])
    assert t.names() == ["logit", "log", "log(upper)", "identity"]
    x = np.array([0.3, 2.0, 1.5, -4.0])
    z = t.to_unbounded(x)
    np.testing.assert_allclose(t.to_natural(z), x, rtol=1e-12)
    h = 1e-6
    num = (t.to_natural(z + h) - t.to_natural(z - h)) / (2 * h)
    np.testing.assert_allclose(t.dx_dz(z), num, rtol=1e-6)
    np.testing.assert_allclose(t.log_abs_dx_dz(z), np.log(np.abs(num)), rtol=1e-6, atol=1e-8)
    assert t.log_jacobian(z) == pytest.approx(np.sum(np.log(np.abs(num))), rel=1e-6)
    # batches, extremes stay inside the bounds, bounds map to finite z
    Z = np.array([[60.0, 800.0, 800.0, 1.0], [-60.0, -800.0, -800.0, 1.0]])
    X = t.to_natural(Z)
    assert np.all(X >= t.lower) and np.all(X <= t.upper)
    assert np.all(np.isfinite(t.to_unbounded(np.array([0.0, 0.0, 2.0, 0.0]))))
    assert np.all(np.isfinite(t.log_abs_dx_dz(np.array([-800.0, 3.0, 3.0, 0.0]))))


@given(st.floats(-30, 30), st.floats(-10, 10), st.floats(0.01, 100))
@settings(max_examples=60, deadline=None)
def test_logit_transform_round_trip(z, lo, width):
    t = Transform([lo], [lo + width])
    zz = np.array([z])
    x = t.to_natural(zz)
    assert lo <= x[0] <= lo + width
    if abs(z) < 15:
        np.testing.assert_allclose(t.to_unbounded(x), zz, atol=1e-6 * max(1, width))
