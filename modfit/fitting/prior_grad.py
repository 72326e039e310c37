"""Derivatives the samplers need beside the values: priors and the transforms' Jacobians.

``d log p(x) / dx`` for every distribution of :mod:`modfit.models.priors`, and
``d log|dx/dz| / dz`` for the transforms of :mod:`modfit.fitting.transforms`.
A prior that brings its own ``grad_logpdf`` method is used as it is.
"""

from __future__ import annotations

import numpy as np
from scipy import special

from modfit.models import priors as P

__all__ = ["grad_logpdf", "grad_log_abs_dx_dz"]


def grad_logpdf(prior: P.Prior, x: np.ndarray | float) -> np.ndarray:
    """``d log p(x) / dx`` on the natural scale (0 where the density is flat).

    Raises
    ------
    TypeError
        For a prior class this module does not know and that has no
        ``grad_logpdf`` of its own.
    """
    own = getattr(prior, "grad_logpdf", None)
    if callable(own):
        return np.asarray(own(x), dtype=float)
    x = np.asarray(x, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        if isinstance(prior, P.Normal | P.TruncNormal):
            return -(x - prior.mu) / prior.sigma**2
        if isinstance(prior, P.HalfNormal):
            return -x / prior.sigma**2
        if isinstance(prior, P.Beta):
            return (prior.a - 1.0) / x - (prior.b - 1.0) / (1.0 - x)
        if isinstance(prior, P.Gamma):
            return (prior.shape - 1.0) / x - 1.0 / prior.scale
        if isinstance(prior, P.LogNormal):
            return -(1.0 + (np.log(x) - prior.mu) / prior.sigma**2) / x
        if isinstance(prior, P.Uniform):
            return np.zeros_like(x)
    raise TypeError(f"no gradient known for the prior {prior} ({type(prior).__name__})")


def grad_log_abs_dx_dz(lower: np.ndarray, upper: np.ndarray, z: np.ndarray) -> np.ndarray:
    """``d log|dx/dz| / dz`` for the transform the bounds imply.

    ``1 - 2 expit(z)`` for two finite bounds, ``1`` for one, ``0`` for none.
    """
    z = np.asarray(z, dtype=float)
    flo, fhi = np.isfinite(lower), np.isfinite(upper)
    both = 1.0 - 2.0 * special.expit(z)
    return np.where(flo & fhi, both, np.where(flo | fhi, 1.0, 0.0))
