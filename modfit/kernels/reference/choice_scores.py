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



def softmax_row_score(row: list[float]) -> float:
    """``log sum_b e^x_b``: ``-log p`` of a choice whose offsets (the chosen one's 0) are given."""
    top = max(row)
    return top + math.log(math.fsum(math.exp(v - top) for v in row))


def softmax_rows_moments(
    rows: list[list[float]], D: list[list[list[float]]]
) -> tuple[list[float], float]:
    """``(sum_cb p_cb D[c][b], sum_cb p_cb x_cb)`` with ``p_cb = e^x_cb / sum_b e^x_cb``."""
    K = len(D[0][0]) if D and D[0] else 0
    g, px = [0.0] * K, []
    for r, Dr in zip(rows, D, strict=True):
        log_z = softmax_row_score(r)
        for v, Dv in zip(r, Dr, strict=True):
            p = math.exp(v - log_z)
            px.append(p * v)
            for k in range(K):
                g[k] += p * Dv[k]
    return g, math.fsum(px)
