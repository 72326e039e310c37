"""From the best start to a :class:`SubjectFit`: Laplace approximation, criteria and flags.

The Hessian of ``-logpost`` at the optimum comes from central differences of
the exact gradient when the model has one (``2k`` gradient passes,
symmetrised), else from second differences of the value; see
:mod:`modfit.fitting.laplace`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from modfit.fitting.laplace import hessian_fd, hessian_from_gradient, laplace
from modfit.fitting.objective import Problem
from modfit.fitting.results import SubjectFit
from modfit.models.spec import FreeParams

__all__ = ["StartRun", "finish_fit", "at_bound"]

_HESS_REL = 1e-4  # ~eps**(1/4): second differences of the value
_HESS_GRAD_REL = 1e-5  # ~eps**(1/3): first differences of the exact gradient
_BEST_WITHIN = 0.01


@dataclass
class StartRun:
    """One optimiser start.

    Attributes
    ----------
    z : ndarray or None
        Where it ended (transformed space); ``None`` when it failed.
    logpost : float
        The objective there (``-inf`` when it failed).
    success : bool
        The optimiser reported success (or stopped at a flat point) and the
        value is finite.
    message : str
        The optimiser's message and any notes on non-finite values.
    n_fev, n_gev : int
        Likelihood values and gradients this start computed.
    """

    z: np.ndarray | None
    logpost: float
    success: bool
    message: str
    n_fev: int = 0
    n_gev: int = 0


def at_bound(x: np.ndarray, view: FreeParams, rel: float = 1e-6) -> tuple[str, ...]:
    """Free parameters within ``rel`` (of the width, or of ``max(1, |bound|)``) of a bound."""
    out = []
    for xi, p in zip(x, view.parameters, strict=True):
        width = p.upper - p.lower
        hit = False
        for b in (p.lower, p.upper):
            if math.isfinite(b):
                scale = width if math.isfinite(width) else max(1.0, abs(b))
                hit |= abs(xi - b) <= rel * scale
        if hit:
            out.append(p.name)
    return tuple(out)


def _hessian(problem: Problem, z: np.ndarray) -> np.ndarray:
    if problem.exact_gradient:
        bad_before = problem.n_bad_grad

        def neg_grad(zz: np.ndarray) -> np.ndarray:
            value, grad = problem.logpost_and_grad(zz)
            return -grad if math.isfinite(value) else np.full(zz.shape, np.nan)

        H = hessian_from_gradient(neg_grad, z, _HESS_GRAD_REL)
        if problem.n_bad_grad == bad_before and np.all(np.isfinite(H)):
            return H
    H, _ = hessian_fd(lambda Z: -problem.logpost_batch(Z), z, _HESS_REL)
    return H


def finish_fit(
    problem: Problem,
    best: StartRun | None,
    runs: list[StartRun],
    *,
    subject: str,
    method: str,
    flat_natural_prior: bool,
    condition: str | None = None,
) -> SubjectFit:
    """Laplace approximation and the SubjectFit at the best run."""
    view = problem.view
    spec = view.spec
    fev = tuple(r.n_fev for r in runs)
    gev = tuple(r.n_gev for r in runs)
    gradient = "exact" if problem.exact_gradient else "finite differences"
    try:
        n_obs = int(spec.n_obs(problem.data))
    except Exception:  # the data itself may be what failed
        n_obs = 0
    if best is None:
        msgs = sorted({r.message for r in runs})
        return SubjectFit.failed(
            subject, spec.name, method, spec.names, view.free,
            f"every start failed ({len(runs)}): {'; '.join(msgs)}",
            n_obs=n_obs, n_starts=len(runs), condition=condition,
            fev_per_start=fev, gev_per_start=gev, gradient=gradient,
        )
    z = best.z
    assert z is not None
    x = problem.transform.to_natural(z)
    full = view.full(x)
    ll = problem.loglik(z)
    H = _hessian(problem, z)
    lap = laplace(H, z, best.logpost, problem.transform.dx_dz(z),
                  flat_natural_prior=flat_natural_prior)
    k = view.k
    finite = [r.logpost for r in runs if r.z is not None and np.isfinite(r.logpost)]
    bound = at_bound(x, view)
    return SubjectFit(
        subject=str(subject), model=spec.name, method=method,
        params={n: float(v) for n, v in zip(spec.names, full, strict=True)},
        se={n: float(s) for n, s in zip(view.free, lap.se, strict=True)},
        loglik=ll, logpost=float(best.logpost), n_obs=n_obs, k=k,
        aic=2 * k - 2 * ll,
        bic=(k * math.log(n_obs) - 2 * ll) if n_obs > 0 else math.nan,
        lme=lap.lme, converged=bool(best.success), at_bound=bool(bound),
        n_starts=len(runs),
        n_starts_at_best=sum(v >= best.logpost - _BEST_WITHIN for v in finite),
        optima_range=(float(min(finite)), float(max(finite))),
        hessian=H, hessian_pd=lap.pd, error=None, condition=condition,
        message=best.message, free=view.free, bound_params=bound, z=z, cov_z=lap.cov_z,
        fev_per_start=fev, gev_per_start=gev, gradient=gradient,
    )
