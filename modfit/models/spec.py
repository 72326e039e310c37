"""A model declared as data: parameters, a likelihood, and which parameters a fit frees.

A :class:`ModelSpec` is everything the fitting layer needs to know about a
model. Adding a model is one declaration::

    spec = ModelSpec(
        name="bernoulli",
        parameters=(Parameter("p", 0.0, 1.0, 0.5, prior="beta(1, 1)"),),
        loglik=lambda theta, y: float(np.sum(y * np.log(theta[0])
                                             + (1 - y) * np.log1p(-theta[0]))),
    )

``loglik(theta, data)`` receives the full natural-scale parameter vector, in
declared order, and one subject's data. ``loglik_batch(thetas, data)``
(optional) receives ``thetas`` of shape ``(K, P)`` and returns ``K``
log-likelihoods; the fitters use it to evaluate all finite-difference points
in one call.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from modfit.common import did_you_mean
from modfit.errors import ModelSpecError
from modfit.models.parameters import Parameter

__all__ = ["CompiledLikelihood", "ModelSpec", "FreeParams", "default_n_obs"]


def default_n_obs(data: Any) -> int:
    """Number of observations in one subject's data, for BIC.

    Uses ``data.n_steps`` (a :class:`~modfit.agent.spec.ReplayData`), then
    ``len(data)``; anything else needs an explicit ``n_obs`` in the ModelSpec.
    """
    n = getattr(data, "n_steps", None)
    if n is not None:
        return int(n)
    try:
        return len(data)
    except TypeError:
        raise ModelSpecError(
            f"cannot count observations in data of type {type(data).__name__}: "
            "give the ModelSpec an n_obs(data) function"
        ) from None


def _closest(name: str, valid: Sequence[str]) -> str:
    return f"{did_you_mean(name, valid, cutoff=0.4)}; parameters are: {', '.join(valid)}"


@dataclass(frozen=True)
class CompiledLikelihood:
    """A model's likelihood as the compiled optimiser calls it (:mod:`modfit.kernels.learner_fit`).

    Parameters
    ----------
    kernel : callable
        ``kernel(theta, which) -> int or None``: the code of the kernel
        (``learner_fit.KERNEL_*``) that computes the log-likelihood and its
        gradient with respect to ``theta[which]`` when the parameters at
        ``which`` move and the others stay as in ``theta``; ``None`` when no
        compiled kernel covers that case.
    arrays : callable
        ``arrays(data) -> (layout, base, dims, steps, rewards)``: one
        subject's data as the kernel reads it.
    """

    kernel: Callable[[np.ndarray, np.ndarray], int | None]
    arrays: Callable[[Any], tuple[np.ndarray, ...]]


@dataclass(frozen=True)
class ModelSpec:
    """A model: its parameters and its log-likelihood.

    Parameters
    ----------
    name : str
        Model name, used in results and model comparison.
    parameters : tuple of Parameter
        Declared parameters; their order is the order of ``theta``.
    loglik : callable
        ``loglik(theta, data) -> float``: log-likelihood of one subject's data
        at the full natural-scale vector ``theta`` (shape ``(P,)``). May return
        ``-inf`` or NaN in a bad region; the fitters treat both as "impossible".
    description : str
        One line for tables.
    loglik_batch : callable, optional
        ``loglik_batch(thetas, data) -> ndarray``: ``thetas`` has shape
        ``(K, P)``, the result shape ``(K,)``. Used, when given, for gradients
        and Hessians.
    n_obs : callable
        ``n_obs(data) -> int``: the number of observations, BIC's ``n``.
        Default :func:`default_n_obs`.
    loglik_grad : callable, optional
        ``loglik_grad(theta, data, which) -> (float, ndarray)``: the
        log-likelihood at the full natural-scale vector ``theta`` and its exact
        gradient with respect to ``theta[which]`` (``which``: int64 positions,
        in the order given), computed in one pass. Fitters and samplers use it
        when given; a model without it falls back to finite differences (MLE,
        MAP, EM) or is refused (NUTS).
    compiled : CompiledLikelihood, optional
        How the compiled optimiser reaches the model's value-and-gradient
        kernel; MLE and MAP fits and EM's E-steps then run every start of a
        subject in one compiled call (:mod:`modfit.fitting.compiled_starts`).
        Without it they use scipy's L-BFGS-B on ``loglik_grad``.
    """

    name: str
    parameters: tuple[Parameter, ...]
    loglik: Callable[[np.ndarray, Any], float]
    description: str = ""
    loglik_batch: Callable[[np.ndarray, Any], np.ndarray] | None = None
    n_obs: Callable[[Any], int] = field(default=default_n_obs)
    loglik_grad: Callable[[np.ndarray, Any, np.ndarray], tuple[float, np.ndarray]] | None = None
    compiled: CompiledLikelihood | None = None

    def __post_init__(self) -> None:
        params = tuple(self.parameters)
        if not params:
            raise ModelSpecError(f"model {self.name!r}: declare at least one parameter")
        for p in params:
            if not isinstance(p, Parameter):
                raise ModelSpecError(
                    f"model {self.name!r}: parameters must be Parameter objects, "
                    f"got {type(p).__name__}"
                )
        names = [p.name for p in params]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ModelSpecError(f"model {self.name!r}: duplicate parameter names {dup}")
        if not callable(self.loglik):
            raise ModelSpecError(f"model {self.name!r}: loglik must be callable")
        object.__setattr__(self, "parameters", params)

    # -- lookups --------------------------------------------------------------
    @property
    def names(self) -> tuple[str, ...]:
        """Parameter names in declared order."""
        return tuple(p.name for p in self.parameters)

    @property
    def defaults(self) -> np.ndarray:
        """Default values, shape ``(P,)``."""
        return np.array([p.default for p in self.parameters], dtype=float)

    def index(self, name: str) -> int:
        """Position of parameter ``name``; ModelSpecError naming the closest one."""
        try:
            return self.names.index(name)
        except ValueError:
            raise ModelSpecError(
                f"model {self.name!r} has no parameter {name!r}{_closest(name, self.names)}"
            ) from None

    def parameter(self, name: str) -> Parameter:
        """The :class:`Parameter` called ``name``."""
        return self.parameters[self.index(name)]

    # -- selecting free parameters ------------------------------------------
    def select(
        self,
        free: Sequence[str] | None = None,
        fixed: Mapping[str, float] | None = None,
    ) -> FreeParams:
        """Choose which parameters a fit estimates.

        Parameters
        ----------
        free : list of str, optional
            Parameters to estimate. ``None``: every parameter not in ``fixed``.
        fixed : dict, optional
            Parameters held at given values. Parameters neither free nor fixed
            stay at their default.

        Returns
        -------
        FreeParams

        Raises
        ------
        ModelSpecError
            For an unknown name (with the closest valid one), a name both free
            and fixed, a repeated free name, a fixed value that is not finite or
            is out of bounds, or no free parameter at all.
        """
        fixed = dict(fixed or {})
        for name in fixed:
            self.index(name)
        if free is None:
            free_names = tuple(n for n in self.names if n not in fixed)
        else:
            if isinstance(free, str):
                free = [free]
            free_names = tuple(free)
            for name in free_names:
                self.index(name)
            dup = sorted({n for n in free_names if free_names.count(n) > 1})
            if dup:
                raise ModelSpecError(f"model {self.name!r}: free parameters repeated: {dup}")
            both = [n for n in free_names if n in fixed]
            if both:
                raise ModelSpecError(
                    f"model {self.name!r}: parameter(s) {both} are both free and fixed; "
                    "choose one"
                )
        if not free_names:
            raise ModelSpecError(f"model {self.name!r}: no free parameter left to fit")
        base = self.defaults.copy()
        clean: dict[str, float] = {}
        for name, value in fixed.items():
            p = self.parameter(name)
            try:
                v = float(value)
            except (TypeError, ValueError):
                raise ModelSpecError(
                    f"fixed value of {name!r} must be a number, got {value!r}"
                ) from None
            if not np.isfinite(v) or not p.contains(v):
                raise ModelSpecError(
                    f"fixed value {v} of {name!r} is outside its bounds [{p.lower}, {p.upper}]"
                )
            base[self.index(name)] = v
            clean[name] = v
        # keep declared order for the free parameters
        free_names = tuple(n for n in self.names if n in free_names)
        idx = np.array([self.index(n) for n in free_names], dtype=np.int64)
        return FreeParams(spec=self, free=free_names, fixed=clean, index=idx, base=base)


@dataclass(frozen=True, eq=False)
class FreeParams:
    """A view of a model with some parameters free and the rest held.

    Built by :meth:`ModelSpec.select`. Free parameters keep declared order.

    Attributes
    ----------
    spec : ModelSpec
    free : tuple of str
        Names of the free parameters.
    fixed : dict
        Fixed parameters and their values.
    index : ndarray of int
        Positions of the free parameters in the full vector.
    base : ndarray
        The full vector with fixed values and defaults; free entries are
        overwritten by :meth:`full`.
    """

    spec: ModelSpec
    free: tuple[str, ...]
    fixed: dict[str, float]
    index: np.ndarray
    base: np.ndarray

    @property
    def k(self) -> int:
        """Number of free parameters."""
        return len(self.free)

    @property
    def parameters(self) -> tuple[Parameter, ...]:
        """The free :class:`Parameter` objects."""
        return tuple(self.spec.parameters[i] for i in self.index)

    @property
    def lower(self) -> np.ndarray:
        """Lower bounds of the free parameters."""
        return np.array([p.lower for p in self.parameters])

    @property
    def upper(self) -> np.ndarray:
        """Upper bounds of the free parameters."""
        return np.array([p.upper for p in self.parameters])

    @property
    def defaults(self) -> np.ndarray:
        """Defaults of the free parameters."""
        return self.base[self.index].copy()

    def full(self, x: np.ndarray) -> np.ndarray:
        """Full natural-scale vector(s) from free values ``x`` (shape ``(k,)`` or ``(K, k)``)."""
        x = np.asarray(x, dtype=float)
        if x.ndim == 1:
            out = self.base.copy()
        else:
            out = np.broadcast_to(self.base, x.shape[:-1] + self.base.shape).copy()
        out[..., self.index] = x
        return out

    def loglik(self, x: np.ndarray, data: Any) -> float:
        """Log-likelihood at free values ``x``; NaN becomes ``-inf``."""
        v = float(self.spec.loglik(self.full(x), data))
        return -np.inf if np.isnan(v) else v

    @property
    def has_gradient(self) -> bool:
        """Whether the model computes its exact gradient (``spec.loglik_grad``)."""
        return self.spec.loglik_grad is not None

    def loglik_grad(self, x: np.ndarray, data: Any) -> tuple[float, np.ndarray]:
        """Log-likelihood at free values ``x`` and its exact gradient with respect to ``x``.

        A NaN log-likelihood becomes ``-inf``; the gradient is returned as the
        kernel computed it (it may hold NaN or inf where the model is extreme).

        Raises
        ------
        ModelSpecError
            When the model has no exact gradient, or its gradient does not
            have one entry per free parameter.
        """
        if self.spec.loglik_grad is None:
            raise ModelSpecError(f"model {self.spec.name!r} has no exact gradient")
        v, g = self.spec.loglik_grad(self.full(x), data, self.index)
        v = float(v)
        g = np.asarray(g, dtype=float)
        if g.shape != (self.k,):
            raise ModelSpecError(
                f"model {self.spec.name!r}: loglik_grad returned a gradient of shape "
                f"{g.shape} for {self.k} free parameter(s) {list(self.free)}"
            )
        return (-np.inf if np.isnan(v) else v), g

    def loglik_batch(self, X: np.ndarray, data: Any) -> np.ndarray:
        """Log-likelihoods at the rows of ``X`` (shape ``(K, k)``); NaN becomes ``-inf``.

        Uses the model's ``loglik_batch`` when it has one, else loops.
        """
        full = self.full(np.atleast_2d(X))
        if self.spec.loglik_batch is not None:
            out = np.asarray(self.spec.loglik_batch(full, data), dtype=float).reshape(-1)
            if out.shape[0] != full.shape[0]:
                raise ModelSpecError(
                    f"model {self.spec.name!r}: loglik_batch returned {out.shape[0]} values "
                    f"for {full.shape[0]} parameter vectors"
                )
        else:
            out = np.array([float(self.spec.loglik(t, data)) for t in full])
        return np.where(np.isnan(out), -np.inf, out)
