"""Where the optimiser starts, and the priors and box it works in.

The first start is the declared defaults; the others are drawn from
``np.random.default_rng(seed)``: from the priors (MAP, when every free
parameter has one) or uniformly in a box of the transformed space.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from modfit.errors import ModelSpecError
from modfit.fitting.transforms import Transform
from modfit.models.priors import Prior, Uniform, as_prior
from modfit.models.spec import FreeParams

__all__ = ["Z_LIMIT", "resolve_priors", "start_points", "z_bounds"]

Z_LIMIT = 30.0
"""``|z|`` box of logit and log transforms: keeps the optimiser off infinity."""


def resolve_priors(
    view: FreeParams, priors: Mapping[str, Prior | str] | None, method: str
) -> list[Prior | None]:
    """The prior of each free parameter: the fit's override, else the declared one.

    For ``method="map"`` a free parameter without a prior gets ``uniform(lo, hi)``
    when both its bounds are finite; an unbounded one without a prior is a
    :class:`ModelSpecError` (its evidence would be undefined).
    """
    priors = dict(priors or {})
    for name in priors:
        view.spec.index(name)
        if name not in view.free:
            raise ModelSpecError(f"prior given for {name!r}, which is not a free parameter")
    out: list[Prior | None] = []
    for p in view.parameters:
        pr = as_prior(priors[p.name] if p.name in priors else p.prior)
        if pr is None and method == "map":
            if math.isfinite(p.lower) and math.isfinite(p.upper):
                pr = Uniform(p.lower, p.upper)
            else:
                raise ModelSpecError(
                    f"MAP needs a prior for {p.name!r} (bounds [{p.lower}, {p.upper}]); "
                    f"declare one on the Parameter or pass priors={{{p.name!r}: "
                    "'normal(0, 10)'}"
                )
        out.append(pr)
    return out


def start_points(
    view: FreeParams,
    transform: Transform,
    starts: int | np.ndarray,
    rng: np.random.Generator,
    priors: Sequence[Prior | None] | None = None,
) -> np.ndarray:
    """Starting points in the transformed space, shape ``(n, k)``.

    Parameters
    ----------
    starts : int or array_like
        A count (the first start is the defaults, the rest random) or explicit
        natural-scale starting points of shape ``(n, k)``. Explicit rows are
        used as given: a row that is not finite fails its start (the fit says
        which), it is not moved.
    priors : sequence, optional
        When every entry is a prior, random starts are drawn from them;
        otherwise uniformly: ``z ~ U(-3, 3)`` for two bounds, the default's
        ``z`` ``+- 2`` for one bound or none (scaled by ``max(1, |default|)``).
    """
    if not np.isscalar(starts):
        X = np.atleast_2d(np.asarray(starts, dtype=float))
        if X.shape[1] != view.k:
            raise ModelSpecError(
                f"explicit starts need {view.k} columns ({', '.join(view.free)}), "
                f"got {X.shape[1]}"
            )
        return transform.to_unbounded(X, eps=1e-6)
    n = int(np.asarray(starts))
    if n < 1:
        raise ModelSpecError(f"starts must be >= 1, got {n}")
    z0 = transform.to_unbounded(view.defaults, eps=1e-6)
    Z = np.empty((n, view.k))
    Z[0] = z0
    if n == 1:
        return Z
    drawn = [p for p in (priors or []) if p is not None]
    use_priors = priors is not None and len(drawn) == len(priors)
    for i, p in enumerate(view.parameters):
        kind = transform.kind[i]
        if use_priors:
            x = np.asarray(drawn[i].sample(rng, n - 1), dtype=float)
            x = np.clip(x, p.lower, p.upper)
            Z[1:, i] = transform.to_unbounded(_column(view, x, i), eps=1e-6)[:, i]
        elif kind == 0:
            Z[1:, i] = rng.uniform(-3.0, 3.0, n - 1)
        else:
            c = z0[i] if abs(z0[i]) < 10 else 0.0
            scale = 1.0 if kind != 3 else max(1.0, abs(c))
            Z[1:, i] = c + scale * rng.uniform(-2.0, 2.0, n - 1)
    return Z


def _column(view: FreeParams, x: np.ndarray, i: int) -> np.ndarray:
    X = np.tile(view.defaults, (x.shape[0], 1))
    X[:, i] = x
    return X


def z_bounds(transform: Transform) -> list[tuple[float | None, float | None]]:
    """L-BFGS-B's bounds in ``z``: ``+-Z_LIMIT`` for bounded parameters, none otherwise."""
    return [(None, None) if kind == 3 else (-Z_LIMIT, Z_LIMIT) for kind in transform.kind]
