"""The replay-wide choice scores (kernels.choice_scores) against their plain-Python reference."""

import math

import numpy as np
import pytest

from modfit.kernels import choice_scores as scores
from modfit.kernels.reference import choice_scores as ref

ULP = np.finfo(float).eps


def test_exponential_is_within_one_ulp_of_libm_over_its_range():
    x = np.concatenate([np.linspace(-708.0, 708.0, 200_001), [0.0, 1e-300, -1e-300, 0.5, 1.0]])
    out = np.empty_like(x)
    scores.exp_neg_abs(x, out)
    expected = np.array(ref.exp_neg_abs(list(x)))
    assert np.max(np.abs(out / expected - 1.0)) <= 1.01 * ULP


def test_exponential_floors_its_argument_and_keeps_nan():
    x = np.array([-1e4, 1e4, -np.inf, np.nan])
    out = np.empty(4)
    scores.exp_neg_abs(x, out)
    assert out[0] == pytest.approx(math.exp(-708.0), rel=1e-15) and out[1] == out[0]
    assert out[2] == out[0] and np.isnan(out[3])


@pytest.mark.parametrize("n", [1, 3, 64, 65, 200, 1000])
def test_softplus_sum_and_moments_equal_the_reference(n):
    rng = np.random.default_rng(n)
    x = rng.normal(0.0, 8.0, n)
    x[:: 7] *= 40.0  # nearly certain and nearly impossible choices
    D = rng.normal(size=(n, 3))
    e, g = np.empty(n), np.empty(3)
    total = scores.softplus_sum(x, e)
    assert total == pytest.approx(ref.softplus_sum(list(x)), rel=1e-14)
    px = scores.logistic_moments(x, e, D, g)
    g_ref, px_ref = ref.logistic_moments(list(x), D.tolist())
    np.testing.assert_allclose(g, g_ref, rtol=1e-13, atol=1e-13)
    assert px == pytest.approx(px_ref, rel=1e-13, abs=1e-13)
    each = np.empty(n)
    scores.softplus_each(x, e, each)
    # the floor at -708 leaves at most e^-708 = 3e-308 on a nearly certain choice
    np.testing.assert_allclose(each, [ref.softplus(v) for v in x], rtol=1e-14, atol=4e-308)


def test_hand_worked_scores():
    # x = 0: log 2 and p = 1/2; x = log 3: log 4 and p = 3/4; x = -log 3: log(4/3), p = 1/4
    x = np.array([0.0, math.log(3.0), -math.log(3.0)])
    e, g = np.empty(3), np.empty(1)
    total = scores.softplus_sum(x, e)
    assert total == pytest.approx(math.log(2.0) + math.log(4.0) + math.log(4.0 / 3.0), rel=1e-15)
    px = scores.logistic_moments(x, e, np.ones((3, 1)), g)
    assert g[0] == pytest.approx(0.5 + 0.75 + 0.25, rel=1e-15)
    assert px == pytest.approx(0.75 * math.log(3.0) - 0.25 * math.log(3.0), rel=1e-14)


def test_a_nan_offset_makes_the_total_nan():
    x = np.array([0.5, np.nan, -2.0])
    e = np.empty(3)
    assert np.isnan(scores.softplus_sum(x, e))


def test_an_infinite_offset_gives_an_infinite_total():
    x = np.array([0.5, np.inf])
    e = np.empty(2)
    assert scores.softplus_sum(x, e) == np.inf


def test_exp_into_agrees_with_exp_neg_abs_and_clamps_both_ends():
    y = np.array([-800.0, -1.5, 0.0, 2.0, 800.0])
    out, neg = np.empty(5), np.empty(5)
    scores.exp_into(y, out)
    scores.exp_neg_abs(-np.abs(y), neg)
    np.testing.assert_allclose(out[:3], neg[:3], rtol=0)
    np.testing.assert_allclose(out, np.exp(np.clip(y, -708, 708)), rtol=2.3e-16)



@pytest.mark.parametrize(("n", "A", "scale"), [(1, 3, 1.0), (60, 4, 3.0), (300, 4, 3.0),
                                               (50, 4, 400.0), (40, 9, 50.0)])
def test_softmax_rows_equal_the_reference(n, A, scale):
    """Unshifted (offsets below X_SHIFT) and shifted (larger) rows; the chosen offset is 0."""
    rng = np.random.default_rng(n * A)
    X = rng.normal(0.0, scale, (n, A))
    X[np.arange(n), rng.integers(0, A, n)] = 0.0
    D = rng.normal(size=(n, A, 2))
    E, tops, S, g = np.empty((n, A)), np.empty(n), np.empty(n), np.empty(2)
    total = scores.softmax_rows_sum(X, E, tops, S)
    rows = X.tolist()
    assert total == pytest.approx(math.fsum(ref.softmax_row_score(r) for r in rows), rel=1e-13)
    px = scores.softmax_rows_moments(X, E, S, D, g, (0, 0))
    g_ref, px_ref = ref.softmax_rows_moments(rows, D.tolist())
    np.testing.assert_allclose(g, g_ref, rtol=1e-12, atol=1e-12)
    assert px == pytest.approx(px_ref, rel=1e-12, abs=1e-12)
    g_any = np.empty(2)
    assert scores.softmax_rows_moments(X, E, S, D, g_any, ()) == pytest.approx(px, rel=1e-14)
    np.testing.assert_allclose(g_any, g, rtol=1e-13)
    each = np.empty(n)
    scores.softmax_rows_each(tops, S, each)
    np.testing.assert_allclose(each, [ref.softmax_row_score(r) for r in rows], rtol=1e-13,
                               atol=1e-15)


def test_softmax_rows_hand_worked_and_nan():
    # offsets (0, log 3): p = (1/4, 3/4), -log p_chosen = log 4
    X = np.array([[0.0, math.log(3.0), -math.inf]])
    E, tops, S = np.empty((1, 3)), np.empty(1), np.empty(1)
    assert scores.softmax_rows_sum(X, E, tops, S) == pytest.approx(math.log(4.0), rel=1e-15)
    np.testing.assert_allclose(E[0] / S[0], [0.25, 0.75, 0.0], atol=1e-300, rtol=1e-15)
    X = np.array([[0.0, np.nan, 1.0]])
    assert np.isnan(scores.softmax_rows_sum(X, E, tops, S))
