"""One model parameter declared as data: name, bounds, default and prior."""

from __future__ import annotations

import math
from dataclasses import dataclass

from modfit.errors import ModelSpecError
from modfit.models.priors import Prior, as_prior

__all__ = ["Parameter"]


@dataclass(frozen=True)
class Parameter:
    """A model parameter.

    Parameters
    ----------
    name : str
        Identifier (letters, digits, ``_``), used as a column name in results.
    lower, upper : float
        Bounds on the natural scale; either may be ``-inf`` / ``inf``. Fitting
        works in an unbounded space through the transform these bounds imply
        (see :mod:`modfit.fitting.transforms`).
    default : float
        The value used when the parameter is neither free nor fixed, and the
        first optimiser start. Must lie inside ``[lower, upper]``.
    prior : Prior or str, optional
        Default prior on the natural scale (text such as ``"beta(2, 2)"`` is
        parsed). Used by MAP fits unless the fit overrides it.
    description : str
        One line for tables and documentation.

    Raises
    ------
    ModelSpecError
        For a bad name, ``lower >= upper``, a default outside the bounds or a
        prior that does not parse.
    """

    name: str
    lower: float
    upper: float
    default: float
    prior: Prior | str | None = None
    description: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.isidentifier():
            raise ModelSpecError(
                f"parameter name {self.name!r}: expected letters, digits and '_', "
                "not starting with a digit"
            )
        lo, hi, d = float(self.lower), float(self.upper), float(self.default)
        if math.isnan(lo) or math.isnan(hi) or not lo < hi:
            raise ModelSpecError(
                f"parameter {self.name!r}: lower must be < upper, got [{lo}, {hi}]"
            )
        if not math.isfinite(d) or not lo <= d <= hi:
            raise ModelSpecError(
                f"parameter {self.name!r}: default {d} is outside its bounds [{lo}, {hi}]"
            )
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)
        object.__setattr__(self, "default", d)
        try:
            object.__setattr__(self, "prior", as_prior(self.prior))
        except ModelSpecError as e:
            raise ModelSpecError(f"parameter {self.name!r}: {e}") from None

    @property
    def bounds(self) -> tuple[float, float]:
        """``(lower, upper)``."""
        return (self.lower, self.upper)

    def contains(self, value: float) -> bool:
        """True when ``value`` lies inside the closed bounds."""
        return bool(self.lower <= value <= self.upper)
