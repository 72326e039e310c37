"""The compiled optimiser of learner fits (kernels/learner_fit) against its reference, scipy."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from modfit.fit import prepare_datasets
from modfit.fitting.compiled_starts import prior_rows
from modfit.fitting.objective import GaussianPrior, NaturalPrior, Problem
from modfit.fitting.optimize import fit_subject, fit_subjects
from modfit.fitting.starts import Z_LIMIT, resolve_priors, start_points
from modfit.fitting.transforms import Transform
from modfit.kernels import learner_fit as lf
from modfit.kernels.reference import learner_fit as ref
from modfit.models.registry import get_model
from modfit.simulation import simulate_log

TOL, GTOL, MAXITER = 1e-10, 1e-6, 1000


# -- the reference on textbook functions ---------------------------------------------
def test_reference_finds_a_box_constrained_quadratic_minimum():
    A = np.array([[4.0, 1.0], [1.0, 3.0]])
    b = np.array([1.0, -20.0])  # the unconstrained minimum has z1 = -81/11 < -5: the box binds

    def fun(z):
        return 0.5 * z @ A @ z - b @ z, A @ z - b

    lo, hi = np.array([-5.0, -5.0]), np.array([5.0, 2.0])
    r = ref.minimize(fun, np.array([3.0, -4.0]), lo, hi, ftol=1e-14, gtol=1e-10, maxiter=200)
    # on z1 = -5 the minimum in z0 is (1 + 5) / 4
    np.testing.assert_allclose(r.z, [(b[0] + A[0, 1] * 5.0) / A[0, 0], -5.0], atol=1e-8)
    assert r.status in (lf.CONVERGED_GTOL, lf.CONVERGED_FTOL)


def test_reference_minimises_rosenbrock():
    def fun(z):
        x, y = z
        f = (1 - x) ** 2 + 100 * (y - x * x) ** 2
        return f, np.array([-2 * (1 - x) - 400 * x * (y - x * x), 200 * (y - x * x)])

    inf = np.full(2, np.inf)
    r = ref.minimize(fun, np.array([-1.2, 1.0]), -inf, inf, ftol=1e-15, gtol=1e-9, maxiter=500)
    np.testing.assert_allclose(r.z, [1.0, 1.0], atol=1e-6)
    assert r.n_iter < 100


def test_reference_reports_an_impossible_start_and_the_iteration_limit():
    inf = np.full(1, np.inf)
    r = ref.minimize(lambda z: (math.inf, np.zeros(1)), np.zeros(1), -inf, inf,
                     ftol=TOL, gtol=GTOL, maxiter=10)
    assert r.status == lf.START_IMPOSSIBLE
    r = ref.minimize(lambda z: (float(np.cosh(z[0])), np.sinh(z)), np.array([3.0]), -inf, inf,
                     ftol=0.0, gtol=0.0, maxiter=2)
    assert r.status == lf.MAXITER and r.n_iter == 2


# -- one learner subject as the compiled objective sees it -------------------------------
TASKS = {"bandit": "bandit", "modular": "gridworld"}


def subject_problem(model_name: str, seed: int, settings=None, prior=None):
    m = get_model(model_name)
    task = TASKS.get(model_name, "bimanual")
    log = simulate_log(task, model_name, n_subjects=1, seed=seed, task_settings=settings,
                       n_episodes=15 if task == "gridworld" else None)
    spec = m.spec(log.meta)
    datasets, _, _ = prepare_datasets(m, log)
    view = spec.select(m.default_free_for(log.meta))
    transform = Transform.for_params(view.parameters)
    if prior == "gaussian":
        A = np.random.default_rng(seed).normal(0.0, 0.5, (view.k, view.k))
        prior = GaussianPrior(np.linspace(-1.0, 0.5, view.k), A @ A.T + np.eye(view.k))
    elif prior == "map":
        prior = NaturalPrior(transform, resolve_priors(view, None, "map"))
    problem = Problem(view, next(iter(datasets.values())), transform, prior)
    code = spec.compiled.kernel(view.base, view.index)
    return problem, code


def compiled_objective(problem: Problem, code: int):
    view, t = problem.view, problem.transform
    kinds = np.ascontiguousarray(t.kind, dtype=np.int64)
    theta = view.base.copy()
    arrays = view.spec.compiled.arrays(problem.data)
    scratch = np.empty((3, view.k))

    def fun(z):
        g = np.empty(view.k)
        f = lf.objective(code, np.asarray(z, dtype=float), kinds, t.lower, t.upper, theta,
                         view.index, *arrays, prior_rows(problem), scratch, g)
        return f, g

    return fun, kinds


CASES = [("bandit", None, None), ("bimanual-credit", {"feedback": "summed"}, None),
         ("bimanual-decomposed", None, "gaussian"), ("modular", None, None),
         ("bandit", None, "map"), ("bimanual-credit", {"feedback": "summed"}, "map")]


def test_the_kernel_follows_the_discount():
    assert subject_problem("bandit", 1)[1] == lf.KERNEL_MYOPIC
    assert subject_problem("modular", 1)[1] == lf.KERNEL_REPLAY


@pytest.mark.parametrize(("model", "settings", "prior"), CASES)
def test_compiled_objective_is_the_fitters_objective(model, settings, prior):
    problem, code = subject_problem(model, 3, settings, prior)
    fun, _ = compiled_objective(problem, code)
    rng = np.random.default_rng(0)
    for z in rng.uniform(-2.0, 2.0, (5, problem.view.k)):
        f, g = fun(z)
        expected_f, expected_g = problem.objective(z)
        assert f == pytest.approx(expected_f, rel=1e-12)
        np.testing.assert_allclose(g, expected_g, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize(("model", "settings", "prior"), CASES)
def test_compiled_optimiser_matches_the_reference_iterate_for_iterate(model, settings, prior):
    problem, code = subject_problem(model, 4, settings, prior)
    fun, kinds = compiled_objective(problem, code)
    z_hi = np.where(kinds == lf.NONE, np.inf, Z_LIMIT)
    Z0 = start_points(problem.view, problem.transform, 4, np.random.default_rng(1))
    view, t = problem.view, problem.transform
    n, k = Z0.shape
    Z, G = np.empty((n, k)), np.empty((n, k))
    f, status = np.empty(n), np.empty(n, dtype=np.int64)
    evals, iters = np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64)
    lf.minimize_starts(code, Z0, kinds, t.lower, t.upper, -z_hi, z_hi, view.base.copy(),
                       view.index, *view.spec.compiled.arrays(problem.data), prior_rows(problem),
                       TOL, GTOL, MAXITER, Z, G, f, status, evals, iters)
    for r in range(n):
        expected = ref.minimize(fun, Z0[r], -z_hi, z_hi, ftol=TOL, gtol=GTOL, maxiter=MAXITER)
        assert (status[r], evals[r], iters[r]) == (expected.status, expected.n_eval,
                                                   expected.n_iter)
        np.testing.assert_allclose(Z[r], expected.z, rtol=1e-7, atol=1e-9)
        assert f[r] == pytest.approx(expected.f, rel=1e-12)


# -- fits: the compiled path against scipy's -----------------------------------------------
def bandit_datasets(n_subjects: int = 6, seed: int = 5):
    m = get_model("bandit")
    rng = np.random.default_rng(seed)
    subject_params = {f"s{i:02d}": {"alpha": rng.uniform(0.15, 0.6), "tau": rng.uniform(0.3, 1.5)}
                      for i in range(n_subjects)}
    log = simulate_log("bandit", "bandit", subjects=list(subject_params), seed=seed,
                       subject_params=subject_params)
    spec = m.spec(log.meta)
    datasets, _, _ = prepare_datasets(m, log)
    return spec, datasets, m.default_free_for(log.meta)


def test_compiled_fits_reach_scipys_and_finite_differences_loglik():
    spec, datasets, free = bandit_datasets()
    compiled = fit_subjects(spec, datasets, free=free, starts=4, progress=False)
    scipy_exact = fit_subjects(dataclasses.replace(spec, compiled=None), datasets, free=free,
                               starts=4, progress=False)
    fd = fit_subjects(dataclasses.replace(spec, compiled=None, loglik_grad=None), datasets,
                      free=free, starts=4, progress=False)
    for s in datasets:
        assert "compiled L-BFGS" in compiled[s].message
        assert "compiled" not in scipy_exact[s].message
        assert compiled[s].loglik >= scipy_exact[s].loglik - 1e-6, s
        assert compiled[s].loglik >= fd[s].loglik - 1e-6, s
        np.testing.assert_allclose(compiled[s].se[free[0]], scipy_exact[s].se[free[0]],
                                   rtol=1e-3)
    ev = compiled.evaluations()
    assert 0 < ev["mean_fev_per_start"] < fd.evaluations()["mean_fev_per_start"]
    assert ev["total_fev"] == sum(f.n_fev for f in compiled.fits)


def test_a_start_the_compiled_optimiser_cannot_take_is_re_run_by_scipy():
    spec, datasets, free = bandit_datasets(1)
    data = next(iter(datasets.values()))
    starts = np.array([[np.nan, 1.0], [0.4, 1.0]])
    fit = fit_subject(spec, data, free=free, starts=starts)
    assert fit.converged and "compiled L-BFGS" in fit.message
    run_messages = fit_subject(spec, data, free=free, starts=starts[:1])
    assert run_messages.error is not None
    assert "the start is not finite" in run_messages.error
    assert "re-run by scipy" in run_messages.error


def test_hierarchical_fits_run_their_e_steps_compiled():
    from modfit.fitting.hierarchical import fit_hierarchical

    spec, datasets, free = bandit_datasets(8, seed=7)
    kwargs = dict(free=free, starts=2, progress=False)
    compiled = fit_hierarchical(spec, datasets, **kwargs)
    scipy_exact = fit_hierarchical(dataclasses.replace(spec, compiled=None), datasets, **kwargs)
    assert all("compiled L-BFGS" in f.message for f in compiled.fits)
    np.testing.assert_allclose(compiled.group_["mu_z"], scipy_exact.group_["mu_z"], atol=1e-3)


def test_compiled_map_fits_reach_scipys_posterior_mode():
    spec, datasets, free = bandit_datasets()
    priors = {"alpha": "beta(2, 2)", "tau": "gamma(2, 0.5)"}
    kwargs = dict(free=free, starts=3, progress=False, method="map", priors=priors)
    compiled = fit_subjects(spec, datasets, **kwargs)
    scipy_map = fit_subjects(spec, datasets, optimizer="scipy", **kwargs)
    for s in datasets:
        assert "compiled L-BFGS" in compiled[s].message
        assert compiled[s].logpost >= scipy_map[s].logpost - 1e-6, s
        assert compiled[s].lme == pytest.approx(scipy_map[s].lme, abs=1e-3)


def test_the_iteration_limit_is_reported():
    spec, datasets, free = bandit_datasets(1)
    data = next(iter(datasets.values()))
    with pytest.warns(UserWarning, match="did not converge"):
        short = fit_subject(spec, data, free=free, starts=1, maxiter=1)
    assert not short.converged and "iteration limit" in short.message


def test_optimizer_scipy_turns_the_compiled_path_off_and_is_recorded():
    spec, datasets, free = bandit_datasets(2)
    scipy_fit = fit_subjects(spec, datasets, free=free, starts=2, progress=False,
                             optimizer="scipy")
    auto_fit = fit_subjects(spec, datasets, free=free, starts=2, progress=False)
    assert all("compiled" not in f.message for f in scipy_fit.fits)
    assert scipy_fit.settings_["optimizer"] == "scipy L-BFGS-B"
    assert auto_fit.settings_["optimizer"].startswith("compiled L-BFGS")
    with pytest.raises(Exception, match="optimizer must be one of"):
        fit_subjects(spec, datasets, free=free, optimizer="newton", progress=False)


PRIORS = ["normal(0.3, 2)", "beta(2.5, 1.5)", "beta(1, 3)", "gamma(2, 0.5)", "lognormal(0, 1.5)",
          "uniform(-1, 4)", "halfnormal(2)", "truncnormal(1, 2, 0, 5)"]


@pytest.mark.parametrize("text", PRIORS)
def test_every_prior_family_has_its_compiled_form(text):
    from modfit.models.priors import as_prior

    prior = as_prior(text)
    A, B, C, D, E, c, lo, hi = prior.compiled_row()
    assert (lo, hi) == prior.support
    top = min(hi, 10.0)
    for x in np.linspace(max(lo, -10.0), top, 23)[1:-1]:
        lx = math.log(x) if (C or E) else 0.0
        value = c + A * x + B * x * x + C * lx + E * lx * lx + (D * math.log1p(-x) if D else 0.0)
        slope = A + 2 * B * x + ((C + 2 * E * lx) / x if (C or E) else 0.0) - (
            D / (1 - x) if D else 0.0)
        assert value == pytest.approx(float(prior.logpdf(x)), rel=1e-10, abs=1e-12)
        assert slope == pytest.approx(float(prior.grad_logpdf(x)), rel=1e-10, abs=1e-12)
