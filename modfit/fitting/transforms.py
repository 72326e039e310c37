"""Smooth bijections between a parameter's natural range and the real line.

=================  =============================  ==========================================
bounds             natural from unbounded ``z``   ``log|dx/dz|``
=================  =============================  ==========================================
``[lo, hi]``       ``lo + (hi - lo) * expit(z)``  ``log(hi-lo) - softplus(z) - softplus(-z)``
``[lo, inf)``      ``lo + exp(z)``                ``z``
``(-inf, hi]``     ``hi - exp(z)``                ``z``
``(-inf, inf)``    ``z``                          ``0``
=================  =============================  ==========================================

The Jacobian term turns a density on the natural scale into one on ``z``:
``log p_z(z) = log p_x(x(z)) + log|dx/dz|``. MAP fits and the Laplace
approximation work in ``z``, so they add it; its derivative
(:meth:`Transform.dlog_jacobian_dz`) is ``1 - 2 expit(z)`` for two bounds, ``1``
for one and ``0`` for none.

The transform runs on every objective evaluation, so the parameters are
sorted into their four kinds once, at construction, and each method touches
only the columns of each kind; one point (the optimiser's case) is
transformed element by element in plain floats, a batch with numpy (the
tests check that the two agree).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

__all__ = ["Transform"]

_BOTH, _LOWER, _UPPER, _NONE = 0, 1, 2, 3


_EXP_MAX = 709.0  # math.exp overflows above ~709.78


def _expit(z: np.ndarray) -> np.ndarray:
    with np.errstate(over="ignore"):
        return 1.0 / (1.0 + np.exp(-z))


def _expit_scalar(z: float) -> float:
    e = math.exp(-abs(z)) if z == z else math.nan
    return 1.0 / (1.0 + e) if z >= 0 else e / (1.0 + e)


def _exp_scalar(z: float) -> float:
    return math.inf if z >= _EXP_MAX else math.exp(z)


class Transform:
    """Elementwise transform of a parameter vector, one kind per parameter.

    Parameters
    ----------
    lower, upper : array_like
        Natural-scale bounds, shape ``(k,)``; ``-inf``/``inf`` for none.

    Notes
    -----
    Every method takes arrays whose last axis has length ``k`` (a vector or a
    batch of vectors).
    """

    def __init__(self, lower: Sequence[float] | np.ndarray, upper: Sequence[float] | np.ndarray):
        lo = np.asarray(lower, dtype=float).reshape(-1)
        hi = np.asarray(upper, dtype=float).reshape(-1)
        if lo.shape != hi.shape or np.any(~(lo < hi)):
            raise ValueError(f"bounds must satisfy lower < upper, got {lo} and {hi}")
        self.lower, self.upper = lo, hi
        flo, fhi = np.isfinite(lo), np.isfinite(hi)
        self.kind = np.where(flo & fhi, _BOTH, np.where(flo, _LOWER, np.where(fhi, _UPPER, _NONE)))
        self._both = np.flatnonzero(self.kind == _BOTH)
        self._low = np.flatnonzero(self.kind == _LOWER)
        self._up = np.flatnonzero(self.kind == _UPPER)
        self._one = np.flatnonzero((self.kind == _LOWER) | (self.kind == _UPPER))
        self._both_lo, self._both_width = lo[self._both], (hi - lo)[self._both]
        self._log_both_width = np.log(self._both_width)
        self._low_lo, self._up_hi = lo[self._low], hi[self._up]
        self._plan = [(int(i), int(self.kind[i]), float(lo[i]), float(hi[i]))
                      for i in np.flatnonzero(self.kind != _NONE)]

    @classmethod
    def for_params(cls, params) -> Transform:
        """Transform for a sequence of :class:`~modfit.models.parameters.Parameter`."""
        return cls([p.lower for p in params], [p.upper for p in params])

    @property
    def k(self) -> int:
        """Number of parameters."""
        return int(self.lower.shape[0])

    def names(self) -> list[str]:
        """The kind of each transform: ``logit``, ``log``, ``log(upper)`` or ``identity``."""
        return [["logit", "log", "log(upper)", "identity"][k] for k in self.kind]

    def natural_and_dx_dz(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Natural-scale values from unbounded ``z`` and ``dx/dz``, in one pass.

        The values are clipped into the closed bounds (rounding can step
        outside them); ``dx/dz`` is positive except for upper-only bounds.
        """
        z = np.asarray(z, dtype=float)
        if z.ndim == 1:
            return self._one_point(z)
        x = z.copy()
        d = np.ones_like(z)
        if self._both.size:
            s = _expit(z[..., self._both])
            x[..., self._both] = np.minimum(
                self._both_lo + self._both_width * s, self.upper[self._both]
            )
            d[..., self._both] = self._both_width * s * (1.0 - s)
        if self._one.size:
            with np.errstate(over="ignore"):
                if self._low.size:
                    e = np.exp(z[..., self._low])
                    x[..., self._low] = self._low_lo + e
                    d[..., self._low] = e
                if self._up.size:
                    e = np.exp(z[..., self._up])
                    x[..., self._up] = self._up_hi - e
                    d[..., self._up] = -e
        return x, d

    def _one_point(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x = z.tolist()
        d = [1.0] * len(x)
        for i, kind, lo, hi in self._plan:
            if kind == _BOTH:
                s = _expit_scalar(x[i])
                x[i], d[i] = min(lo + (hi - lo) * s, hi), (hi - lo) * s * (1.0 - s)
            else:
                e = _exp_scalar(x[i])
                x[i], d[i] = (lo + e, e) if kind == _LOWER else (hi - e, -e)
        return np.array(x), np.array(d)

    def to_natural(self, z: np.ndarray) -> np.ndarray:
        """Natural-scale values from unbounded ``z`` (inside the closed bounds)."""
        return self.natural_and_dx_dz(z)[0]

    def to_unbounded(self, x: np.ndarray, eps: float = 1e-12) -> np.ndarray:
        """Unbounded values from natural-scale ``x``.

        Values on (or beyond) a bound are first moved ``eps`` (relative to the
        width, or to ``max(1, |bound|)`` for one bound) inside, so the result is
        finite.
        """
        x = np.asarray(x, dtype=float)
        z = x.copy()
        with np.errstate(divide="ignore", invalid="ignore"):
            if self._both.size:
                margin = eps * self._both_width
                u = np.clip(x[..., self._both], self._both_lo + margin,
                            self.upper[self._both] - margin)
                u = (u - self._both_lo) / self._both_width
                z[..., self._both] = np.log(u) - np.log1p(-u)
            if self._low.size:
                margin = eps * np.maximum(1.0, np.abs(self._low_lo))
                z[..., self._low] = np.log(np.maximum(x[..., self._low] - self._low_lo, margin))
            if self._up.size:
                margin = eps * np.maximum(1.0, np.abs(self._up_hi))
                z[..., self._up] = np.log(np.maximum(self._up_hi - x[..., self._up], margin))
        return z

    def dx_dz(self, z: np.ndarray) -> np.ndarray:
        """Elementwise derivative ``dx/dz`` (positive except for upper-only bounds)."""
        return self.natural_and_dx_dz(z)[1]

    def log_abs_dx_dz(self, z: np.ndarray) -> np.ndarray:
        """Elementwise ``log|dx/dz|``, computed stably."""
        z = np.asarray(z, dtype=float)
        out = np.zeros_like(z)
        if self._both.size:
            zb = z[..., self._both]
            out[..., self._both] = (
                self._log_both_width - np.logaddexp(0.0, zb) - np.logaddexp(0.0, -zb)
            )
        if self._one.size:
            out[..., self._one] = z[..., self._one]
        return out

    def log_jacobian(self, z: np.ndarray) -> np.ndarray | float:
        """``sum_i log|dx_i/dz_i|`` over the last axis."""
        out = np.sum(self.log_abs_dx_dz(z), axis=-1)
        return float(out) if np.ndim(out) == 0 else out

    def dlog_jacobian_dz(self, z: np.ndarray) -> np.ndarray:
        """Elementwise derivative of ``log|dx_i/dz_i|`` with respect to ``z_i``."""
        z = np.asarray(z, dtype=float)
        out = np.zeros_like(z)
        if self._both.size:
            out[..., self._both] = 1.0 - 2.0 * _expit(z[..., self._both])
        if self._one.size:
            out[..., self._one] = 1.0
        return out
