"""Toy models with hand-derived gradients for the NUTS tests (not part of modfit).

``rate_mean``: each subject has ``n`` coin flips with success rate ``p`` in
[0, 1] and ``n`` normal observations with mean ``m`` and SD 1. The
log-likelihood depends on the data only through ``(heads, n, sum y, sum y^2)``::

    ll = heads log p + (n - heads) log(1 - p) - (sum (y - m)^2) / 2 - n log(2 pi) / 2
    dll/dp = heads / p - (n - heads) / (1 - p)
    dll/dm = sum y - n m
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from modfit.models.parameters import Parameter
from modfit.models.spec import ModelSpec


@dataclasses.dataclass
class RateMeanData:
    heads: int
    n: int
    sum_y: float
    sum_y2: float
    flips: np.ndarray
    y: np.ndarray

    def __len__(self) -> int:
        return 2 * self.n


def rate_mean_loglik(theta: np.ndarray, d: RateMeanData) -> float:
    p, m = float(theta[0]), float(theta[1])
    if not 0.0 < p < 1.0:
        return -math.inf
    return (d.heads * math.log(p) + (d.n - d.heads) * math.log1p(-p)
            - 0.5 * (d.sum_y2 - 2 * m * d.sum_y + d.n * m * m)
            - 0.5 * d.n * math.log(2 * math.pi))


def rate_mean_grad(theta: np.ndarray, d: RateMeanData, which: np.ndarray):
    p, m = np.float64(theta[0]), np.float64(theta[1])
    with np.errstate(divide="ignore", invalid="ignore"):
        full = np.array([d.heads / p - (d.n - d.heads) / (1.0 - p), d.sum_y - d.n * m])
    return rate_mean_loglik(theta, d), full[np.asarray(which)]


def rate_mean_pointwise(theta: np.ndarray, d: RateMeanData) -> np.ndarray:
    p, m = float(theta[0]), float(theta[1])
    flips = np.where(d.flips == 1, np.log(p), np.log1p(-p))
    return np.concatenate([flips, -0.5 * (d.y - m) ** 2 - 0.5 * math.log(2 * math.pi)])


def rate_mean_spec(with_gradient: bool = True, name: str = "rate-mean") -> ModelSpec:
    return ModelSpec(
        name=name,
        parameters=(
            Parameter("p", 0.0, 1.0, 0.5, prior="beta(1, 1)"),
            Parameter("m", -math.inf, math.inf, 0.0, prior="normal(0, 10)"),
        ),
        loglik=rate_mean_loglik,
        loglik_grad=rate_mean_grad if with_gradient else None,
    )


def rate_mean_data(p: float, m: float, n: int, rng: np.random.Generator) -> RateMeanData:
    flips = (rng.uniform(size=n) < p).astype(np.int64)
    y = rng.normal(m, 1.0, n)
    return RateMeanData(int(flips.sum()), n, float(y.sum()), float((y * y).sum()), flips, y)


def with_fd_gradient(spec: ModelSpec, rel: float = 1e-6) -> ModelSpec:
    """``spec`` with a central-difference ``loglik_grad`` (tests of models whose exact
    gradient is not merged yet; the difference steps are relative to ``max(1, |theta|)``)."""

    def grad(theta, data, which):
        theta = np.asarray(theta, dtype=float)
        which = np.asarray(which)
        h = rel * np.maximum(1.0, np.abs(theta[which]))
        pts = np.repeat(theta[None, :], 2 * len(which) + 1, axis=0)
        for i, (j, hj) in enumerate(zip(which, h, strict=True)):
            pts[1 + 2 * i, j] += hj
            pts[2 + 2 * i, j] -= hj
        vals = (spec.loglik_batch(pts, data) if spec.loglik_batch is not None
                else np.array([spec.loglik(t, data) for t in pts]))
        return float(vals[0]), (vals[1::2] - vals[2::2]) / (2 * h)

    return dataclasses.replace(spec, loglik_grad=grad)
