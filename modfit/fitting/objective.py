"""One subject's objective in the transformed space: value and gradient.

``logpost(z) = loglik(x(z)) + logprior(z)``, with ``x(z)`` the transform of
:mod:`modfit.fitting.transforms`. The prior term is absent for MLE,
:class:`NaturalPrior` (natural-scale priors plus the transform's
log-Jacobian) for MAP, and :class:`GaussianPrior` (a Gaussian on ``z``) for
the E-step of hierarchical fits. Both priors give their exact gradient in
``z``.

The gradient of ``logpost`` comes from the model's exact gradient when it
declares one (``ModelSpec.loglik_grad``): one pass gives the log-likelihood
and ``d loglik / dx``, the chain rule applies ``dx/dz`` once, and the prior's
analytic gradient is added. Otherwise it is a central finite difference of
``logpost`` (all ``2k + 1`` points scored in one ``loglik_batch`` call).

A point is *impossible* where the likelihood is NaN, ``-inf`` or ``+inf``, or
``z`` itself is not finite: the minimised objective is then a large finite
penalty with a zero gradient, so L-BFGS-B's line search backs off. Where the
value is finite but the exact gradient is not (a softmax saturated at an
extreme temperature), that point's gradient is taken by finite differences
instead and the point is counted in :attr:`Problem.n_bad_grad`, so the fit
can say so.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from modfit.errors import ModelSpecError
from modfit.fitting.laplace import fd_steps
from modfit.fitting.transforms import Transform
from modfit.models.priors import Prior
from modfit.models.spec import FreeParams

__all__ = ["GTOL", "PENALTY", "GaussianPrior", "NaturalPrior", "Problem", "flat_point"]

PENALTY = 1e10
"""The objective L-BFGS-B sees where the model is impossible."""

GTOL = 1e-6
"""Both optimisers stop when the largest projected gradient is at most this."""

_FLAT_GRADIENT = 1e-4
"""A line search that gave up where max |gradient| <= this * max(1, |objective|) converged."""


def flat_point(f: float, g: np.ndarray) -> str | None:
    """The note for a failed line search at a flat point, or ``None`` if the point is not flat.

    A line search gives up when rounding (or finite-difference) noise
    dominates, often at the optimum: only a flat gradient counts as converged.
    """
    gmax = float(np.max(np.abs(g))) if g.size else 0.0
    if gmax <= _FLAT_GRADIENT * max(1.0, abs(f)):
        return f"at a flat point (max |gradient| {gmax:.2g})"
    return None

_GRAD_REL = 6e-6  # ~eps**(1/3): central-difference step, relative to max(1, |z|)


class NaturalPrior:
    """Natural-scale priors seen on ``z``: ``sum_i log p_i(x_i(z)) + log|dx_i/dz_i|``.

    Parameters
    ----------
    transform : Transform
    priors : sequence of Prior
        One per free parameter, in order.
    """

    def __init__(self, transform: Transform, priors: Sequence[Prior]) -> None:
        if len(priors) != transform.k:
            raise ModelSpecError(f"expected {transform.k} priors, got {len(priors)}")
        self.transform = transform
        self.priors = tuple(priors)

    def __call__(self, Z: np.ndarray) -> np.ndarray:
        """Log prior density on ``z`` at the rows of ``Z`` (or at one point)."""
        X = self.transform.to_natural(Z)
        out = self.transform.log_jacobian(Z)
        for i, p in enumerate(self.priors):
            out = out + p.logpdf(X[..., i])
        return np.asarray(out, dtype=float)

    def value_and_grad(
        self, z: np.ndarray, x: np.ndarray, dx_dz: np.ndarray
    ) -> tuple[float, np.ndarray]:
        """Log prior at one point ``z`` (natural ``x``, derivative ``dx_dz``) and its gradient."""
        value = float(self.transform.log_jacobian(z))
        grad = self.transform.dlog_jacobian_dz(z)
        for i, p in enumerate(self.priors):
            value += float(p.logpdf(x[i]))
            grad[i] += float(p.grad_logpdf(x[i])) * dx_dz[i]
        return value, grad


class GaussianPrior:
    """A Gaussian ``N(mu, cov)`` on the transformed space (the group prior of EM).

    Parameters
    ----------
    mu : ndarray (k,)
    cov : ndarray (k, k)
        Positive definite.
    """

    def __init__(self, mu: np.ndarray, cov: np.ndarray) -> None:
        self.mu = np.asarray(mu, dtype=float)
        L = np.linalg.cholesky(np.asarray(cov, dtype=float))
        self._const = (-0.5 * self.mu.shape[0] * math.log(2 * math.pi)
                       - float(np.sum(np.log(np.diag(L)))))
        self._Linv = np.linalg.inv(L)
        self._precision = self._Linv.T @ self._Linv

    @property
    def precision(self) -> np.ndarray:
        """``cov^-1``."""
        return self._precision

    @property
    def log_const(self) -> float:
        """The log normalising constant, ``-(k log 2 pi + log det cov) / 2``."""
        return self._const

    def __call__(self, Z: np.ndarray) -> np.ndarray:
        """Log density at the rows of ``Z``."""
        d = (np.atleast_2d(Z) - self.mu) @ self._Linv.T
        return self._const - 0.5 * np.sum(d * d, axis=-1)

    def value_and_grad(
        self, z: np.ndarray, x: np.ndarray, dx_dz: np.ndarray
    ) -> tuple[float, np.ndarray]:
        """Log density at one point and its gradient ``-cov^-1 (z - mu)``."""
        r = self._precision @ (z - self.mu)
        return float(self._const - 0.5 * (z - self.mu) @ r), -r


LogPrior = NaturalPrior | GaussianPrior


@dataclass
class Problem:
    """One subject's objective in the transformed space.

    Attributes
    ----------
    view : FreeParams
    data : Any
        One subject's data, passed unchanged to the model.
    transform : Transform
    prior : NaturalPrior, GaussianPrior or None
        The prior term on ``z`` (``None`` for MLE).
    optimizer : {"auto", "scipy"}
        ``"auto"``: the compiled L-BFGS where the model has a compiled
        likelihood (:mod:`modfit.fitting.compiled_starts`), else scipy's
        L-BFGS-B; ``"scipy"``: scipy's always.
    n_fev : int
        Likelihood values computed so far (every parameter vector counts
        once: alone, with its gradient or as a finite-difference point).
    n_gev : int
        Gradients computed so far (exact passes or finite-difference ones).
    n_bad_grad : int
        Points where the value was finite but the exact gradient was not.
    """

    view: FreeParams
    data: Any
    transform: Transform
    prior: LogPrior | None = None
    optimizer: str = "auto"
    n_fev: int = field(default=0, init=False)
    n_gev: int = field(default=0, init=False)
    n_bad_grad: int = field(default=0, init=False)
    last_bad_grad: np.ndarray | None = field(default=None, init=False, repr=False)

    @property
    def exact_gradient(self) -> bool:
        """Whether gradients come from the model's exact ``loglik_grad``."""
        return self.view.has_gradient

    def reset_counts(self) -> None:
        """Zero the evaluation counters (one optimiser start begins)."""
        self.n_fev = self.n_gev = self.n_bad_grad = 0
        self.last_bad_grad = None

    # -- values ------------------------------------------------------------
    def logpost_batch(self, Z: np.ndarray) -> np.ndarray:
        """Objective at the rows of ``Z``; ``-inf`` where impossible."""
        Z = np.atleast_2d(np.asarray(Z, dtype=float))
        self.n_fev += Z.shape[0]
        with np.errstate(all="ignore"):
            out = self.view.loglik_batch(self.transform.to_natural(Z), self.data)
            if self.prior is not None:
                out = out + self.prior(Z)
        return np.where(np.isnan(out) | (out == np.inf), -np.inf, out)

    def logpost(self, z: np.ndarray) -> float:
        """Objective at one point; ``-inf`` where impossible."""
        z = np.asarray(z, dtype=float)
        if not np.isfinite(z).all():
            return -math.inf
        self.n_fev += 1
        with np.errstate(all="ignore"):
            v = self.view.loglik(self.transform.to_natural(z), self.data)
            if self.prior is not None and math.isfinite(v):
                v += float(np.asarray(self.prior(z)).reshape(-1)[0])
        return v if math.isfinite(v) else -math.inf

    def loglik(self, z: np.ndarray) -> float:
        """Log-likelihood at one point of the transformed space."""
        with np.errstate(all="ignore"):
            return float(self.view.loglik(self.transform.to_natural(z), self.data))

    # -- gradients ---------------------------------------------------------
    def logpost_and_grad(self, z: np.ndarray) -> tuple[float, np.ndarray]:
        """``logpost(z)`` and its gradient in ``z``.

        Returns ``(-inf, zeros)`` where the point is impossible. The gradient
        is exact when the model has one (finite differences at points where
        the exact one is not finite), else a central finite difference.
        """
        z = np.asarray(z, dtype=float)
        k = z.shape[0]
        if not np.isfinite(z).all():
            return -math.inf, np.zeros(k)
        if not self.exact_gradient:
            return self._fd_logpost_and_grad(z)
        x, dx_dz = self.transform.natural_and_dx_dz(z)
        self.n_fev += 1
        self.n_gev += 1
        ll, g_x = self.view.loglik_grad(x, self.data)
        if not math.isfinite(ll):
            return -math.inf, np.zeros(k)
        if self.prior is None and np.isfinite(g_x).all():  # the common case, kept lean
            return ll, g_x * dx_dz
        with np.errstate(all="ignore"):
            grad = g_x * dx_dz
            value = ll
            if self.prior is not None:
                pv, pg = self.prior.value_and_grad(z, x, dx_dz)
                value += pv
                grad = grad + pg
        if not math.isfinite(value):
            return -math.inf, np.zeros(k)
        if not np.isfinite(grad).all():
            self.n_bad_grad += 1
            self.last_bad_grad = z.copy()
            fd_value, fd_grad = self._fd_logpost_and_grad(z)
            return (value, fd_grad) if math.isfinite(fd_value) else (-math.inf, np.zeros(k))
        return value, grad

    def _fd_logpost_and_grad(self, z: np.ndarray) -> tuple[float, np.ndarray]:
        k = z.shape[0]
        h = fd_steps(z, _GRAD_REL)
        E = np.diag(h)
        f = self.logpost_batch(np.vstack([z[None, :], z + E, z - E]))
        self.n_gev += 1
        f0, fp, fm = f[0], f[1:k + 1], f[k + 1:]
        if not np.isfinite(f0):
            return -math.inf, np.zeros(k)
        okp, okm = np.isfinite(fp), np.isfinite(fm)
        with np.errstate(all="ignore"):
            g = np.where(
                okp & okm,
                (fp - fm) / (2 * h),
                np.where(okp, (fp - f0) / h, np.where(okm, (f0 - fm) / h, 0.0)),
            )
        return float(f0), g

    def objective(self, z: np.ndarray) -> tuple[float, np.ndarray]:
        """What L-BFGS-B minimises: ``-logpost`` and its gradient (``PENALTY`` if impossible)."""
        value, grad = self.logpost_and_grad(z)
        if not math.isfinite(value):
            return PENALTY, np.zeros_like(grad)
        return -value, -grad
