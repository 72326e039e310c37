"""Plain-Python reference of :mod:`modfit.kernels.choice_scores`, written as the formulas."""

from __future__ import annotations

import math


def exp_neg_abs(x: list[float]) -> list[float]:
    """``exp(-|x|)`` by libm, with the kernel's floor on the exponent (-708)."""
    return [math.exp(max(-abs(v), -708.0)) for v in x]


def softplus(v: float) -> float:
    """``log(1 + e^v)``, the score of a two-action choice whose offset is ``v``."""
    return max(v, 0.0) + math.log1p(math.exp(-abs(v)))


def softplus_sum(x: list[float]) -> float:
    return math.fsum(softplus(v) for v in x)


def logistic_moments(x: list[float], D: list[list[float]]) -> tuple[list[float], float]:
    """``(sum_i p_i D[i], sum_i p_i x_i)`` with ``p_i = 1 / (1 + e^-x_i)``."""
    p = [1.0 / (1.0 + math.exp(-v)) if v > -700 else math.exp(v) for v in x]
    K = len(D[0]) if D else 0
    g = [math.fsum(p[i] * D[i][k] for i in range(len(x))) for k in range(K)]
    return g, math.fsum(pi * v for pi, v in zip(p, x, strict=True))

