"""A subject's optimiser starts in one compiled call, when the model allows it.

Maximum-likelihood and MAP fits (and EM's E-steps) of a model that declares a
:class:`~modfit.models.spec.CompiledLikelihood` run every start through the
compiled projected L-BFGS of :mod:`modfit.kernels.learner_fit`, on the box
of :func:`~modfit.fitting.starts.z_bounds` and with the stopping rules of
scipy's L-BFGS-B (``ftol``, ``gtol = 1e-6``, ``maxiter``). A start that this
optimiser cannot finish cleanly (an impossible or non-finite start, a
gradient that is not finite on the way, a line search that gives up away
from a flat point) is re-run by :func:`modfit.fitting.optimize.run_starts`'s
scipy path, which handles those cases and says how.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from modfit.fitting.finish import StartRun
from modfit.fitting.objective import GTOL, GaussianPrior, NaturalPrior, Problem, flat_point
from modfit.fitting.starts import Z_LIMIT

__all__ = ["CompiledPlan", "compiled_plan", "run_compiled_starts"]


class CompiledPlan(NamedTuple):
    """What the compiled call needs beyond the problem: the kernel and the prior's rows."""

    code: int
    prior: np.ndarray


def _messages(lf) -> dict[int, str]:
    return {
        lf.CONVERGED_GTOL: "converged: projected gradient <= gtol (compiled L-BFGS)",
        lf.CONVERGED_FTOL: "converged: relative reduction of the objective <= ftol "
                           "(compiled L-BFGS)",
        lf.MAXITER: "stopped: the iteration limit was reached (compiled L-BFGS)",
        lf.LINE_SEARCH: "the line search gave up (compiled L-BFGS)",
    }


def compiled_plan(problem: Problem) -> CompiledPlan | None:
    """The kernel and prior rows for ``problem``, or ``None`` when it must use scipy.

    Maximum-likelihood problems, MAP problems whose priors all have a
    compiled form (:meth:`~modfit.models.priors.Prior.compiled_row`; every
    family modfit declares does) and EM's E-step (a Gaussian prior on ``z``),
    of models with a :class:`~modfit.models.spec.CompiledLikelihood`
    covering the free set.
    """
    compiled = problem.view.spec.compiled
    if problem.optimizer != "auto" or compiled is None:
        return None
    code = compiled.kernel(problem.view.base, problem.view.index)
    prior = prior_rows(problem)
    if code is None or prior is None:
        return None
    return CompiledPlan(code, prior)


def prior_rows(problem: Problem) -> np.ndarray | None:
    """The prior as :func:`modfit.kernels.learner_fit.objective` reads it (``None``: no form)."""
    from modfit.kernels.learner_fit import PRIOR_GAUSSIAN, PRIOR_NATURAL

    k = problem.view.k
    prior = problem.prior
    if prior is None:
        return np.empty((0, 1))
    if isinstance(prior, GaussianPrior):
        rows = np.zeros((k + 3, k))
        rows[0, 0] = PRIOR_GAUSSIAN
        rows[1] = prior.mu
        rows[2:k + 2] = prior.precision
        rows[k + 2, 0] = prior.log_const
        return rows
    if isinstance(prior, NaturalPrior):
        terms = [p.compiled_row() for p in prior.priors]
        if any(t is None for t in terms):
            return None
        rows = np.zeros((k + 1, 8))
        rows[0, 0] = PRIOR_NATURAL
        rows[1:] = np.array(terms)
        return rows
    return None


def run_compiled_starts(
    problem: Problem,
    Z0: np.ndarray,
    plan: CompiledPlan,
    *,
    tol: float,
    maxiter: int,
    fallback: Callable[[np.ndarray], StartRun],
) -> list[StartRun]:
    """Every row of ``Z0`` in one compiled call; ``fallback(z0)`` re-runs what it cannot finish."""
    from modfit.kernels import learner_fit as lf  # numba: only once a compiled fit runs

    view, transform = problem.view, problem.transform
    Z0 = np.ascontiguousarray(np.atleast_2d(Z0), dtype=np.float64)
    n, k = Z0.shape
    kinds = np.ascontiguousarray(transform.kind, dtype=np.int64)
    z_hi = np.where(kinds == lf.NONE, np.inf, Z_LIMIT)
    messages = _messages(lf)
    compiled = view.spec.compiled
    assert compiled is not None
    layout, base, dims, steps, rewards = compiled.arrays(problem.data)
    Z, G = np.empty((n, k)), np.empty((n, k))
    f, status = np.empty(n), np.empty(n, dtype=np.int64)
    evals, iters = np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64)
    finite_rows = np.isfinite(Z0).all(axis=1)
    lf.minimize_starts(
        plan.code, np.where(finite_rows[:, None], Z0, 0.0), kinds, transform.lower, transform.upper,
        -z_hi, z_hi, view.base.copy(), np.ascontiguousarray(view.index, dtype=np.int64),
        layout, base, dims, steps, rewards, plan.prior, tol, GTOL, maxiter, Z, G, f,
        status, evals, iters,
    )
    runs = []
    for r in range(n):
        s = int(status[r])
        flat = flat_point(float(f[r]), G[r]) if s == lf.LINE_SEARCH else None
        if not finite_rows[r] or s in (lf.START_IMPOSSIBLE, lf.BAD_GRADIENT) or (
            s == lf.LINE_SEARCH and flat is None
        ):
            run = fallback(Z0[r])  # resets and counts the problem's evaluations
            run.n_fev, run.n_gev = problem.n_fev + int(evals[r]), problem.n_gev + int(evals[r])
            run.message = f"{run.message} (re-run by scipy's L-BFGS-B)"
        else:
            msg = messages[s] if flat is None else f"{messages[s]} {flat}"
            run = StartRun(Z[r].copy(), -float(f[r]), s != lf.MAXITER, msg,
                           n_fev=int(evals[r]), n_gev=int(evals[r]))
        runs.append(run)
    return runs
