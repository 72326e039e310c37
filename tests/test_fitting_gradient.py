"""The fitter with exact gradients: chain rule and priors, fits, Hessians, evaluation counts."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from fitting_toys import BANDIT, GAUSS, bandit_sim, without_gradient

from modfit.fitting import FitResult, fit_hierarchical, fit_subject, fit_subjects
from modfit.fitting.laplace import hessian_from_gradient
from modfit.fitting.objective import GaussianPrior, NaturalPrior, Problem
from modfit.fitting.starts import resolve_priors
from modfit.fitting.transforms import Transform
from modfit.models.priors import PRIORS, Prior, parse_prior


def central(f, z, h=1e-6):
    z = np.asarray(z, dtype=float)
    out = np.empty_like(z)
    for i in range(z.size):
        e = np.zeros_like(z)
        e[i] = h
        out[i] = (f(z + e) - f(z - e)) / (2 * h)
    return out


# -- priors and transforms ------------------------------------------------------
@pytest.mark.parametrize("text", [
    "normal(0.5, 2)", "beta(2.5, 1.5)", "beta(1, 3)", "gamma(2, 0.5)", "gamma(1, 2)",
    "lognormal(0.3, 0.8)", "uniform(0, 4)", "halfnormal(1.5)", "truncnormal(1, 2, 0, 5)",
])
def test_prior_gradient_is_the_derivative_of_logpdf(text):
    p = parse_prior(text)
    for x in (0.2, 0.45, 0.7):
        num = (p.logpdf(x + 1e-7) - p.logpdf(x - 1e-7)) / 2e-7
        assert p.grad_logpdf(x) == pytest.approx(num, rel=1e-6, abs=1e-7)
    xs = np.array([0.2, 0.7])
    np.testing.assert_allclose(p.grad_logpdf(xs), [p.grad_logpdf(0.2), p.grad_logpdf(0.7)])


def test_every_prior_has_a_gradient():
    for cls in PRIORS.values():
        assert cls.grad_logpdf is not Prior.grad_logpdf, cls


def test_transform_by_hand():
    t = Transform([0.0, 2.0, -math.inf, -math.inf], [1.0, math.inf, 2.0, math.inf])
    x, d = t.natural_and_dx_dz(np.array([0.0, math.log(3.0), 0.0, -1.5]))
    np.testing.assert_allclose(x, [0.5, 5.0, 1.0, -1.5])
    np.testing.assert_allclose(d, [0.25, 3.0, -1.0, 1.0])
    np.testing.assert_allclose(t.dlog_jacobian_dz(np.array([0.0, 7.0, -3.0, 2.0])),
                               [0.0, 1.0, 1.0, 0.0])


def test_one_point_and_batch_transforms_agree():
    t = Transform([0.0, 1e-3, -math.inf, -math.inf], [1.0, 100.0, 2.0, math.inf])
    points = list(np.random.default_rng(0).normal(0.0, 20.0, (100, 4)))
    points += [np.full(4, 800.0), np.full(4, -800.0), np.full(4, math.nan), np.full(4, 40.0)]
    for z in points:
        x, d = t.natural_and_dx_dz(z)
        X, D = t.natural_and_dx_dz(z[None, :])
        np.testing.assert_allclose(x, X[0], rtol=1e-14)
        np.testing.assert_allclose(d, D[0], rtol=1e-12, atol=1e-300)
        assert np.all((x >= t.lower) & (x <= t.upper) | np.isnan(x))


def test_log_jacobian_derivative_matches_differences():
    t = Transform([0.0, 1e-3, -math.inf, -math.inf], [1.0, 100.0, 2.0, math.inf])
    z = np.array([0.7, -1.2, 0.4, 3.0])
    num = central(lambda zz: t.log_jacobian(zz), z)
    np.testing.assert_allclose(t.dlog_jacobian_dz(z), num, rtol=1e-6, atol=1e-8)
    Z = np.array([z, -z])
    np.testing.assert_allclose(t.dlog_jacobian_dz(Z)[1], t.dlog_jacobian_dz(-z))


# -- the objective's gradient ------------------------------------------------------
def _gauss_problem(prior_kind):
    y = np.random.default_rng(1).normal(2.0, 1.5, 50)
    view = GAUSS.select()
    t = Transform.for_params(view.parameters)
    if prior_kind == "map":
        prior = NaturalPrior(t, resolve_priors(view, None, "map"))
    elif prior_kind == "group":
        prior = GaussianPrior(np.array([1.0, 0.2]), np.array([[2.0, 0.3], [0.3, 0.5]]))
    else:
        prior = None
    return Problem(view, y, t, prior)


@pytest.mark.parametrize("prior_kind", ["mle", "map", "group"])
def test_exact_objective_gradient_matches_finite_differences(prior_kind):
    problem = _gauss_problem(prior_kind)
    for z in (np.array([1.5, 0.2]), np.array([-0.5, 1.1])):
        value, grad = problem.logpost_and_grad(z)
        assert value == pytest.approx(problem.logpost(z), rel=1e-12)
        num = central(problem.logpost, z)
        np.testing.assert_allclose(grad, num, rtol=1e-6)


def test_map_gradient_with_bounded_priors():
    view = BANDIT.select()
    t = Transform.for_params(view.parameters)
    problem = Problem(view, bandit_sim(0.3, 0.4, 80, np.random.default_rng(2)), t,
                      NaturalPrior(t, resolve_priors(view, None, "map")))
    z = np.array([-0.4, -0.7])
    _, grad = problem.logpost_and_grad(z)
    np.testing.assert_allclose(grad, central(problem.logpost, z), rtol=1e-6)


def test_hessian_from_gradient_is_exact_for_a_quadratic():
    A = np.array([[3.0, 1.0], [1.0, 2.0]])
    H = hessian_from_gradient(lambda z: A @ z, np.array([0.3, -2.0]))
    np.testing.assert_allclose(H, A, rtol=1e-9)
    assert np.all(np.isnan(hessian_from_gradient(lambda z: z * np.nan, np.zeros(2))))


# -- fits ------------------------------------------------------------------------
def test_gaussian_fit_with_gradient_is_exact_and_cheaper():
    y = np.random.default_rng(3).normal(2.0, 1.5, 400)
    exact, fd = fit_subject(GAUSS, y), fit_subject(without_gradient(GAUSS), y)
    n, s = y.size, y.std()
    assert exact.converged and exact.gradient == "exact" and fd.gradient == "finite differences"
    assert exact.params["mu"] == pytest.approx(y.mean(), abs=1e-7)
    assert exact.params["sigma"] == pytest.approx(s, rel=1e-7)
    assert exact.se["mu"] == pytest.approx(s / math.sqrt(n), rel=1e-4)
    assert exact.se["sigma"] == pytest.approx(s / math.sqrt(2 * n), rel=1e-4)
    assert exact.lme == pytest.approx(fd.lme, abs=1e-3)
    assert exact.n_fev < fd.n_fev / 2
    assert len(exact.fev_per_start) == 5 and all(v > 0 for v in exact.gev_per_start)


def test_exact_gradient_fits_reach_the_finite_difference_loglik():
    rng = np.random.default_rng(4)
    data = {f"s{i}": bandit_sim(a, t, 120, rng)
            for i, (a, t) in enumerate([(0.3, 0.3), (0.7, 0.15), (0.5, 3.0)])}
    exact = fit_subjects(BANDIT, data, starts=3, progress=False)
    fd = fit_subjects(without_gradient(BANDIT), data, starts=3, progress=False)
    for s in data:
        assert exact[s].loglik >= fd[s].loglik - 1e-6, s
    assert exact.evaluations()["mean_fev_per_start"] < fd.evaluations()["mean_fev_per_start"]
    mp = fit_subjects(BANDIT, data, starts=3, progress=False, method="map")
    mp_fd = fit_subjects(without_gradient(BANDIT), data, starts=3, progress=False, method="map")
    for s in data:
        assert mp[s].logpost >= mp_fd[s].logpost - 1e-6, s


def test_hierarchical_fit_with_gradient_matches_finite_differences():
    rng = np.random.default_rng(5)
    ds = {f"s{i}": rng.normal(rng.normal(1.0, 0.5), 1.0, 30) for i in range(6)}
    exact = fit_hierarchical(GAUSS, ds, fixed={"sigma": 1.0}, progress=False, starts=2)
    fd = fit_hierarchical(without_gradient(GAUSS), ds, fixed={"sigma": 1.0}, progress=False,
                          starts=2)
    assert exact.group_converged_ and exact.settings_["gradient"].startswith("exact")
    np.testing.assert_allclose(exact.group_["mu_z"], fd.group_["mu_z"], atol=1e-4)
    assert sum(exact.history_[-1:]) >= sum(fd.history_[-1:]) - 1e-5


def test_evaluations_in_summary_sidecar_and_csv(tmp_path):
    rng = np.random.default_rng(6)
    ds = {f"s{i}": rng.normal(0.5, 1.0, 40) for i in range(3)}
    r = fit_subjects(GAUSS, ds, starts=2, progress=False)
    ev = r.evaluations()
    assert ev["gradient"] == "exact" and ev["starts"] == 6
    assert ev["total_fev"] == sum(f.n_fev for f in r.fits) == int(r.subjects_["n_fev"].sum())
    assert "evaluations (exact gradient)" in r.summary()
    path = r.to_csv(tmp_path / "fit.csv")
    meta = json.loads((tmp_path / "fit.csv.json").read_text())
    assert meta["evaluations"]["per_fit"][1]["fev"] == list(r.fits[1].fev_per_start)
    assert meta["settings"]["hessian"] == "central differences of the exact gradient"
    back = FitResult.from_csv(path)
    assert [f.fev_per_start for f in back.fits] == [f.fev_per_start for f in r.fits]
    assert back.evaluations()["total_gev"] == ev["total_gev"]
