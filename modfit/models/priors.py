"""Prior distributions, written as text (``"normal(0, 1)"``) and parsed into small objects.

Each prior has ``logpdf(x)`` (natural scale, ``-inf`` outside its support),
its derivative ``grad_logpdf(x)`` (for exact-gradient MAP fits), ``sample(rng,
size)`` and a ``str`` that parses back to an equal prior. The
same objects serve as the generating distributions of recovery studies.

Examples
--------
>>> p = parse_prior("beta(2, 5)")
>>> str(p)
'beta(2, 5)'
>>> parse_prior(str(p)) == p
True
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, fields
from typing import ClassVar

import numpy as np

from modfit.common import did_you_mean
from modfit.errors import ModelSpecError

__all__ = [
    "Prior",
    "Normal",
    "Beta",
    "Gamma",
    "LogNormal",
    "Uniform",
    "HalfNormal",
    "TruncNormal",
    "parse_prior",
    "as_prior",
    "PRIORS",
]

_LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)


def _fmt(v: float) -> str:
    """Shortest text that parses back to exactly ``v``."""
    v = float(v)
    if math.isinf(v):
        return "inf" if v > 0 else "-inf"
    if v.is_integer() and abs(v) < 1e15:
        return str(int(v))
    return repr(v)


def _finish(out: np.ndarray, x) -> float | np.ndarray:
    return float(out) if np.ndim(x) == 0 else out


def _xlogy(c: float, x: np.ndarray) -> np.ndarray:
    """``c * log(x)``, zero when ``c == 0`` (also at ``x == 0``)."""
    if c == 0:
        return np.zeros_like(x)
    with np.errstate(divide="ignore", invalid="ignore"):
        return c * np.log(x)


def _xlog1my(c: float, x: np.ndarray) -> np.ndarray:
    """``c * log(1 - x)``, zero when ``c == 0``."""
    if c == 0:
        return np.zeros_like(x)
    with np.errstate(divide="ignore", invalid="ignore"):
        return c * np.log1p(-x)


def _c_over(c: float, x: np.ndarray) -> np.ndarray:
    """``c / x``, zero when ``c == 0``: the derivative of :func:`_xlogy`."""
    if c == 0:
        return np.zeros_like(x)
    with np.errstate(divide="ignore", invalid="ignore"):
        return c / x


@dataclass(frozen=True)
class Prior:
    """Base class: a univariate distribution on the natural scale."""

    name: ClassVar[str] = ""

    @property
    def args(self) -> tuple[float, ...]:
        """The distribution's arguments, in the order the text form takes them."""
        return tuple(getattr(self, f.name) for f in fields(self))

    @property
    def support(self) -> tuple[float, float]:
        """Lower and upper end of the support."""
        return (-math.inf, math.inf)

    def logpdf(self, x) -> float | np.ndarray:
        """Log density at ``x`` (scalar or array); ``-inf`` outside the support."""
        raise NotImplementedError

    def grad_logpdf(self, x) -> float | np.ndarray:
        """Derivative of :meth:`logpdf` with respect to ``x`` (inside the support)."""
        raise NotImplementedError

    def log_density_terms(self) -> tuple[float, float, float, float, float] | None:
        """``(A, B, C, D, E)`` with ``logpdf(x) = c + A x + B x^2 + C log x + D log(1 - x)
        + E (log x)^2`` on the support, or ``None`` when the family is not of that form.

        Compiled MAP fits (:mod:`modfit.kernels.learner_fit`) read priors this
        way; a family without it is fitted by scipy's optimiser instead.
        """
        return None

    def compiled_row(self) -> np.ndarray | None:
        """``[A, B, C, D, E, c, lo, hi]`` (see :meth:`log_density_terms`), or ``None``.

        ``c`` is taken from :meth:`logpdf` at a point inside the support.
        """
        terms = self.log_density_terms()
        if terms is None:
            return None
        A, B, C, D, E = terms
        lo, hi = self.support
        if math.isfinite(lo) and math.isfinite(hi):
            x = 0.5 * (lo + hi)
        elif math.isfinite(lo):
            x = lo + 1.0
        elif math.isfinite(hi):
            x = hi - 1.0
        else:
            x = float(getattr(self, "mu", 0.0))
        core = A * x + B * x * x
        if C or E:
            core += C * math.log(x) + E * math.log(x) ** 2
        if D:
            core += D * math.log1p(-x)
        c = float(self.logpdf(x)) - core
        return np.array([A, B, C, D, E, c, lo, hi], dtype=float)

    def sample(self, rng: np.random.Generator, size=None) -> float | np.ndarray:
        """Draw ``size`` values with the generator ``rng``."""
        raise NotImplementedError

    def __str__(self) -> str:
        return f"{self.name}({', '.join(_fmt(a) for a in self.args)})"

    def _check(self, cond: bool, what: str) -> None:
        if not cond:
            raise ModelSpecError(f"{self}: {what}")


def _positive(p: Prior, **kw: float) -> None:
    for k, v in kw.items():
        p._check(math.isfinite(v) and v > 0, f"{k} must be a finite number > 0, got {_fmt(v)}")


def _finite(p: Prior, **kw: float) -> None:
    for k, v in kw.items():
        p._check(math.isfinite(v), f"{k} must be finite, got {_fmt(v)}")


@dataclass(frozen=True)
class Normal(Prior):
    """Normal distribution with mean ``mu`` and standard deviation ``sigma``."""

    mu: float
    sigma: float
    name: ClassVar[str] = "normal"

    def __post_init__(self) -> None:
        _finite(self, mu=self.mu)
        _positive(self, sigma=self.sigma)

    def logpdf(self, x):
        x = np.asarray(x, dtype=float)
        z = (x - self.mu) / self.sigma
        return _finish(-0.5 * z * z - math.log(self.sigma) - _LOG_SQRT_2PI, x)

    def grad_logpdf(self, x):
        x = np.asarray(x, dtype=float)
        return _finish(-(x - self.mu) / self.sigma**2, x)

    def log_density_terms(self):
        v = self.sigma**2
        return (self.mu / v, -0.5 / v, 0.0, 0.0, 0.0)

    def sample(self, rng, size=None):
        return rng.normal(self.mu, self.sigma, size)


@dataclass(frozen=True)
class Beta(Prior):
    """Beta distribution on [0, 1] with shapes ``a`` and ``b``."""

    a: float
    b: float
    name: ClassVar[str] = "beta"

    def __post_init__(self) -> None:
        _positive(self, a=self.a, b=self.b)

    @property
    def support(self):
        return (0.0, 1.0)

    def logpdf(self, x):
        x = np.asarray(x, dtype=float)
        log_beta = math.lgamma(self.a) + math.lgamma(self.b) - math.lgamma(self.a + self.b)
        with np.errstate(invalid="ignore"):
            out = _xlogy(self.a - 1, x) + _xlog1my(self.b - 1, x) - log_beta
        out = np.where((x >= 0) & (x <= 1), out, -np.inf)
        return _finish(np.where(np.isnan(out), -np.inf, out), x)

    def grad_logpdf(self, x):
        x = np.asarray(x, dtype=float)
        return _finish(_c_over(self.a - 1, x) - _c_over(self.b - 1, 1.0 - x), x)

    def log_density_terms(self):
        return (0.0, 0.0, self.a - 1.0, self.b - 1.0, 0.0)

    def sample(self, rng, size=None):
        return rng.beta(self.a, self.b, size)


@dataclass(frozen=True)
class Gamma(Prior):
    """Gamma distribution with ``shape`` and ``scale`` (mean = shape * scale)."""

    shape: float
    scale: float
    name: ClassVar[str] = "gamma"

    def __post_init__(self) -> None:
        _positive(self, shape=self.shape, scale=self.scale)

    @property
    def support(self):
        return (0.0, math.inf)

    def logpdf(self, x):
        x = np.asarray(x, dtype=float)
        with np.errstate(invalid="ignore"):
            out = (
                _xlogy(self.shape - 1, x)
                - x / self.scale
                - math.lgamma(self.shape)
                - self.shape * math.log(self.scale)
            )
        out = np.where(x >= 0, out, -np.inf)
        return _finish(np.where(np.isnan(out), -np.inf, out), x)

    def grad_logpdf(self, x):
        x = np.asarray(x, dtype=float)
        return _finish(_c_over(self.shape - 1, x) - 1.0 / self.scale, x)

    def log_density_terms(self):
        return (-1.0 / self.scale, 0.0, self.shape - 1.0, 0.0, 0.0)

    def sample(self, rng, size=None):
        return rng.gamma(self.shape, self.scale, size)


@dataclass(frozen=True)
class LogNormal(Prior):
    """Log-normal: ``log(x)`` is normal with mean ``mu`` and sd ``sigma``."""

    mu: float
    sigma: float
    name: ClassVar[str] = "lognormal"

    def __post_init__(self) -> None:
        _finite(self, mu=self.mu)
        _positive(self, sigma=self.sigma)

    @property
    def support(self):
        return (0.0, math.inf)

    def logpdf(self, x):
        x = np.asarray(x, dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            lx = np.log(np.where(x > 0, x, np.nan))
            z = (lx - self.mu) / self.sigma
            out = -0.5 * z * z - lx - math.log(self.sigma) - _LOG_SQRT_2PI
        return _finish(np.where(x > 0, out, -np.inf), x)

    def grad_logpdf(self, x):
        x = np.asarray(x, dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            z = (np.log(x) - self.mu) / self.sigma
            return _finish(-(z / self.sigma + 1.0) / x, x)

    def log_density_terms(self):
        v = self.sigma**2
        return (0.0, 0.0, self.mu / v - 1.0, 0.0, -0.5 / v)

    def sample(self, rng, size=None):
        return rng.lognormal(self.mu, self.sigma, size)


@dataclass(frozen=True)
class Uniform(Prior):
    """Uniform distribution on [``lo``, ``hi``]."""

    lo: float
    hi: float
    name: ClassVar[str] = "uniform"

    def __post_init__(self) -> None:
        _finite(self, lo=self.lo, hi=self.hi)
        self._check(self.lo < self.hi, f"lo must be < hi, got {_fmt(self.lo)}, {_fmt(self.hi)}")

    @property
    def support(self):
        return (float(self.lo), float(self.hi))

    def logpdf(self, x):
        x = np.asarray(x, dtype=float)
        inside = (x >= self.lo) & (x <= self.hi)
        return _finish(np.where(inside, -math.log(self.hi - self.lo), -np.inf), x)

    def grad_logpdf(self, x):
        x = np.asarray(x, dtype=float)
        return _finish(np.zeros_like(x), x)

    def log_density_terms(self):
        return (0.0, 0.0, 0.0, 0.0, 0.0)

    def sample(self, rng, size=None):
        return rng.uniform(self.lo, self.hi, size)


@dataclass(frozen=True)
class HalfNormal(Prior):
    """Half-normal on [0, inf): the absolute value of a normal(0, ``sigma``)."""

    sigma: float
    name: ClassVar[str] = "halfnormal"

    def __post_init__(self) -> None:
        _positive(self, sigma=self.sigma)

    @property
    def support(self):
        return (0.0, math.inf)

    def logpdf(self, x):
        x = np.asarray(x, dtype=float)
        z = x / self.sigma
        out = -0.5 * z * z - math.log(self.sigma) - _LOG_SQRT_2PI + math.log(2.0)
        return _finish(np.where(x >= 0, out, -np.inf), x)

    def grad_logpdf(self, x):
        x = np.asarray(x, dtype=float)
        return _finish(-x / self.sigma**2, x)

    def log_density_terms(self):
        return (0.0, -0.5 / self.sigma**2, 0.0, 0.0, 0.0)

    def sample(self, rng, size=None):
        return np.abs(rng.normal(0.0, self.sigma, size))


@dataclass(frozen=True)
class TruncNormal(Prior):
    """Normal(``mu``, ``sigma``) truncated to [``lo``, ``hi``] (either may be infinite)."""

    mu: float
    sigma: float
    lo: float
    hi: float
    name: ClassVar[str] = "truncnormal"

    def __post_init__(self) -> None:
        _finite(self, mu=self.mu)
        _positive(self, sigma=self.sigma)
        self._check(self.lo < self.hi, f"lo must be < hi, got {_fmt(self.lo)}, {_fmt(self.hi)}")
        self._check(
            self._log_mass() > -700, "the interval [lo, hi] holds no mass of the normal"
        )

    def _ab(self) -> tuple[float, float]:
        return ((self.lo - self.mu) / self.sigma, (self.hi - self.mu) / self.sigma)

    def _log_mass(self) -> float:
        from scipy import special

        a, b = self._ab()
        # log(Phi(b) - Phi(a)), stable in both tails
        if a > 0:
            a, b = -b, -a
        lb, la = special.log_ndtr(b), special.log_ndtr(a)
        if la == -math.inf:
            return float(lb)
        return float(lb + math.log1p(-math.exp(min(la - lb, 0.0))) if lb > la else -math.inf)

    @property
    def support(self):
        return (float(self.lo), float(self.hi))

    def logpdf(self, x):
        x = np.asarray(x, dtype=float)
        z = (x - self.mu) / self.sigma
        out = -0.5 * z * z - math.log(self.sigma) - _LOG_SQRT_2PI - self._log_mass()
        return _finish(np.where((x >= self.lo) & (x <= self.hi), out, -np.inf), x)

    def grad_logpdf(self, x):
        x = np.asarray(x, dtype=float)
        return _finish(-(x - self.mu) / self.sigma**2, x)

    def log_density_terms(self):
        v = self.sigma**2
        return (self.mu / v, -0.5 / v, 0.0, 0.0, 0.0)

    def sample(self, rng, size=None):
        from scipy import stats

        a, b = self._ab()
        return stats.truncnorm.rvs(a, b, loc=self.mu, scale=self.sigma, size=size,
                                   random_state=rng)


PRIORS: dict[str, type[Prior]] = {
    cls.name: cls for cls in (Normal, Beta, Gamma, LogNormal, Uniform, HalfNormal, TruncNormal)
}
"""Every distribution the text form knows, by name."""

_CALL = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*\((.*)\)\s*$", re.DOTALL)
_NUMBER = re.compile(r"^[+-]?(inf|infinity|nan|(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?)$", re.IGNORECASE)


def _signature(cls: type[Prior]) -> str:
    return f"{cls.name}({', '.join(f.name for f in fields(cls))})"


def parse_prior(text: str) -> Prior:
    """Parse a prior written as ``"name(arg, ...)"``.

    Parameters
    ----------
    text : str
        For example ``"normal(0, 1)"``, ``"beta(2, 2)"``, ``"gamma(2, 0.5)"``
        (shape, scale), ``"lognormal(0, 1)"``, ``"uniform(0, 1)"``,
        ``"halfnormal(1)"``, ``"truncnormal(0, 1, 0, inf)"``.

    Returns
    -------
    Prior

    Raises
    ------
    ModelSpecError
        When the text is not a known distribution with the right number of
        numeric arguments, or the arguments are out of range.
    """
    if not isinstance(text, str):
        raise ModelSpecError(f"a prior is text like 'normal(0, 1)', got {type(text).__name__}")
    known = ", ".join(_signature(c) for c in PRIORS.values())
    m = _CALL.match(text)
    if m is None:
        raise ModelSpecError(
            f"prior {text!r} does not parse: expected 'name(arg, ...)', e.g. 'normal(0, 1)'; "
            f"known: {known}"
        )
    name, body = m.group(1), m.group(2)
    cls = PRIORS.get(name.lower())
    if cls is None:
        hint = did_you_mean(name.lower(), PRIORS)
        raise ModelSpecError(
            f"unknown distribution {name!r}{hint}; known: {', '.join(PRIORS)}"
        )
    parts = [p.strip() for p in body.split(",")] if body.strip() else []
    want = len(fields(cls))
    if len(parts) != want:
        raise ModelSpecError(
            f"{cls.name} takes {want} argument{'s' if want != 1 else ''} "
            f"({_signature(cls)}), got {len(parts)} in {text!r}"
        )
    values = []
    for i, (p, f) in enumerate(zip(parts, fields(cls), strict=True), start=1):
        if not _NUMBER.match(p):
            raise ModelSpecError(
                f"{text!r}: argument {i} ({f.name}) is not a number: {p!r}"
            )
        values.append(float(p))
    return cls(*values)


def as_prior(prior: Prior | str | None) -> Prior | None:
    """Return ``prior`` as a :class:`Prior` (parsing text); ``None`` stays ``None``."""
    if prior is None or isinstance(prior, Prior):
        return prior
    return parse_prior(prior)
