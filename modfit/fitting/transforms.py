"""Smooth bijections between a parameter's natural range and the real line.

=================  =============================  ==========================
bounds             natural from unbounded ``z``   ``log|dx/dz|``
=================  =============================  ==========================
``[lo, hi]``       ``lo + (hi - lo) * expit(z)``  ``log(hi-lo) - softplus(z) - softplus(-z)``
``[lo, inf)``      ``lo + exp(z)``                ``z``
``(-inf, hi]``     ``hi - exp(z)``                ``z``
``(-inf, inf)``    ``z``                          ``0``
=================  =============================  ==========================

The Jacobian term turns a density on the natural scale into one on ``z``:
``log p_z(z) = log p_x(x(z)) + log|dx/dz|``. MAP fits and the Laplace
approximation work in ``z``, so they add it.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy import special

__all__ = ["Transform"]

_BOTH, _LOWER, _UPPER, _NONE = 0, 1, 2, 3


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
        self._width = np.where(flo & fhi, hi - lo, 1.0)
        self._lo0 = np.where(flo, lo, 0.0)
        self._hi0 = np.where(fhi, hi, 0.0)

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

    def to_natural(self, z: np.ndarray) -> np.ndarray:
        """Natural-scale values from unbounded ``z``."""
        z = np.asarray(z, dtype=float)
        with np.errstate(over="ignore"):
            ez = np.exp(np.where(self.kind == _LOWER, z, 0.0) + np.where(self.kind == _UPPER, z, 0))
            x = np.select(
                [self.kind == _BOTH, self.kind == _LOWER, self.kind == _UPPER],
                [self._lo0 + self._width * special.expit(z), self._lo0 + ez, self._hi0 - ez],
                z,
            )
        # keep x inside the closed bounds despite rounding
        return np.clip(x, self.lower, self.upper)

    def to_unbounded(self, x: np.ndarray, eps: float = 1e-12) -> np.ndarray:
        """Unbounded values from natural-scale ``x``.

        Values on (or beyond) a bound are first moved ``eps`` (relative to the
        width, or to ``max(1, |bound|)`` for one bound) inside, so the result is
        finite.
        """
        x = np.asarray(x, dtype=float)
        scale_lo = np.where(self.kind == _BOTH, self._width, np.maximum(1.0, np.abs(self._lo0)))
        scale_hi = np.where(self.kind == _BOTH, self._width, np.maximum(1.0, np.abs(self._hi0)))
        x = np.clip(x, self.lower + eps * scale_lo, self.upper - eps * scale_hi)
        with np.errstate(divide="ignore", invalid="ignore"):
            u = (x - self._lo0) / self._width
            return np.select(
                [self.kind == _BOTH, self.kind == _LOWER, self.kind == _UPPER],
                [special.logit(u), np.log(x - self._lo0), np.log(self._hi0 - x)],
                x,
            )

    def dx_dz(self, z: np.ndarray) -> np.ndarray:
        """Elementwise derivative ``dx/dz`` (positive except for upper-only bounds)."""
        z = np.asarray(z, dtype=float)
        with np.errstate(over="ignore"):
            s = special.expit(z)
            return np.select(
                [self.kind == _BOTH, self.kind == _LOWER, self.kind == _UPPER],
                [self._width * s * (1.0 - s), np.exp(z), -np.exp(z)],
                np.ones_like(z),
            )

    def log_abs_dx_dz(self, z: np.ndarray) -> np.ndarray:
        """Elementwise ``log|dx/dz|``, computed stably."""
        z = np.asarray(z, dtype=float)
        both = np.log(self._width) - np.logaddexp(0.0, z) - np.logaddexp(0.0, -z)
        return np.select(
            [self.kind == _BOTH, (self.kind == _LOWER) | (self.kind == _UPPER)],
            [both, z],
            np.zeros_like(z),
        )

    def log_jacobian(self, z: np.ndarray) -> np.ndarray | float:
        """``sum_i log|dx_i/dz_i|`` over the last axis."""
        out = np.sum(self.log_abs_dx_dz(z), axis=-1)
        return float(out) if np.ndim(out) == 0 else out
