"""Softmax scores of every choice of a replay at once, and their gradient's weights.

A learner's replay alternates a recurrence (values updated trial by trial) and
a score (each choice's softmax log-probability). The score depends on the
values but feeds nothing back into them. So the two-action myopic kernels
(:mod:`modfit.kernels.agent_myopic`) first run the recurrence, storing each
choice's offset ``x = (Q_other - Q_chosen) / tau``, and then score every
choice here, in loops that the compiler turns into SIMD code:
``log p = -softplus(x)`` with ``softplus(x) = max(x, 0) + log1p(e^-|x|)``, one
``exp`` per choice, no overflow, and a NaN reaches the total. A call of libm's
``exp`` inside the recurrence costs more than its own time (every
floating-point register is caller-saved), and this split took that cost out
(see ``docs/speed.md``).

Choices among ``A > 2`` actions, one module's each (the joint bimanual model),
are scored the same way from a row of offsets per choice
(:func:`softmax_rows_sum`): every action's ``x_b = (Q_b - Q_chosen) / tau``,
the chosen one's 0, so ``log p = -log sum_b e^x_b``. While every offset is
below ``X_SHIFT`` the sums are taken as they are; otherwise each row is
shifted by its largest offset first, so that no term overflows.

``exp`` is computed in-line (:func:`exp_into`): ``e^y = 2^k e^r`` with
``k = round(y / ln 2)`` (the round-to-nearest of adding ``1.5 * 2^52``),
``r = y - k ln 2`` in two parts (Cody and Waite), a degree-13 Taylor
polynomial of ``e^r`` on ``|r| <= ln(2) / 2`` (truncation below 1e-17), and
``2^k`` written into the exponent bits. It is within 1 ulp of libm's on
``[-708, 708]``; ``y`` is clamped to that range (a floor of
``e^-708 = 3e-308``, which adds nothing to a sum that is at least 1).

The sum of logs is taken as logs of products of ``PRODUCT_BLOCK`` factors.
The reductions may reassociate (``fastmath``); the exponential's rounding
trick must not, which is why it is in functions of its own.
"""

from __future__ import annotations

import numpy as np

from modfit.kernels.jit import njit

LOG2E = 1.4426950408889634
#: ``ln 2`` split so that ``k * LN2_HI`` is exact for every ``|k| <= 1022``.
LN2_HI = 6.93147180369123816490e-01
LN2_LO = 1.90821492927058770002e-10
#: ``1.5 * 2^52``: adding it rounds to an integer, held in the low mantissa bits.
ROUND_MAGIC = 6755399441055744.0
#: The exponent bias in place: ``(k << 52) + EXP_BIAS`` is the bit pattern of ``2^k``.
EXP_BIAS = 1023 << 52
#: The smallest exponent taken as it is.
Y_MIN = -708.0
#: Factors of one product before its log is taken (each factor is in [1, 2]).
PRODUCT_BLOCK = 64
#: Below this largest offset a row of offsets is scored unshifted.
X_SHIFT = 30.0
#: Row sums in one product before its log is taken (each sum is below ``A e^X_SHIFT``).
ROW_BLOCK = 8


@njit(cache=True, nogil=True, inline="always")
def _exp_parts(v):
    """``(e^r, k + ROUND_MAGIC)`` with ``e^v = 2^k e^r`` (``v`` already clamped)."""
    kd = v * LOG2E + ROUND_MAGIC
    k = kd - ROUND_MAGIC
    r = v - k * LN2_HI - k * LN2_LO
    p = 1.0 / 6227020800.0
    p = p * r + 1.0 / 479001600.0
    p = p * r + 1.0 / 39916800.0
    p = p * r + 1.0 / 3628800.0
    p = p * r + 1.0 / 362880.0
    p = p * r + 1.0 / 40320.0
    p = p * r + 1.0 / 5040.0
    p = p * r + 1.0 / 720.0
    p = p * r + 1.0 / 120.0
    p = p * r + 1.0 / 24.0
    p = p * r + 1.0 / 6.0
    p = p * r + 0.5
    p = p * r + 1.0
    return p * r + 1.0, kd


@njit(cache=True, nogil=True, inline="always")
def _times_two_to_the_k(out, bits):
    """``out[i] *= 2^k_i``, ``bits[i]`` holding ``k_i + ROUND_MAGIC`` as a float's bits."""
    for i in range(out.shape[0]):
        bits[i] = (bits[i] << 52) + EXP_BIAS
    scale = bits.view(np.float64)
    for i in range(out.shape[0]):
        out[i] *= scale[i]


@njit(cache=True, nogil=True, fastmath={"contract"})
def exp_into(y, out):
    """``out[i] = exp(y[i])``, ``y`` clamped to ``[Y_MIN, -Y_MIN]``.

    ``out`` must not be ``y``: the compiler then cannot rule out overlap and
    falls back to scalar code.
    """
    bits = np.empty(y.shape[0], dtype=np.int64)
    scale = bits.view(np.float64)
    for i in range(y.shape[0]):
        out[i], scale[i] = _exp_parts(min(max(y[i], Y_MIN), -Y_MIN))
    _times_two_to_the_k(out, bits)


@njit(cache=True, nogil=True, fastmath={"contract"})
def exp_neg_abs(x, out):
    """``out[i] = exp(-|x[i]|)`` (see :func:`exp_into`)."""
    bits = np.empty(x.shape[0], dtype=np.int64)
    scale = bits.view(np.float64)
    for i in range(x.shape[0]):
        out[i], scale[i] = _exp_parts(max(-abs(x[i]), Y_MIN))
    _times_two_to_the_k(out, bits)


@njit(cache=True, nogil=True, fastmath={"reassoc", "contract"})
def _softplus_total(x, e):
    """``sum_i max(x_i, 0) + log(1 + e_i)`` with ``e = exp(-|x|)``, by blocks of products."""
    n = x.shape[0]
    top = 0.0
    for i in range(n):
        top += 0.5 * (x[i] + abs(x[i]))  # max(x, 0), NaN kept
    logs = 0.0
    for start in range(0, n, PRODUCT_BLOCK):
        product = 1.0
        for i in range(start, min(n, start + PRODUCT_BLOCK)):
            product *= 1.0 + e[i]
        logs += np.log(product)
    return top + logs


@njit(cache=True, nogil=True)
def softplus_sum(x, e):
    """``sum_i log(1 + exp(x_i))``; ``e`` is scratch of ``len(x)``.

    On return ``e`` holds ``exp(-|x|)``, which :func:`logistic_moments` reuses.
    """
    exp_neg_abs(x, e)
    return _softplus_total(x, e)


@njit(cache=True, nogil=True, fastmath={"reassoc", "contract"})
def logistic_moments(x, e, D, g):
    """``g[k] = sum_i p_i D[i, k]``; return ``sum_i p_i x_i``, ``p_i = 1 / (1 + e^-x_i)``.

    ``e`` must hold ``exp(-|x|)`` (as :func:`softplus_sum` leaves it), so
    ``p = 1 / (1 + e)`` where ``x > 0`` and ``e / (1 + e)`` elsewhere.
    """
    K = D.shape[1]
    for k in range(K):
        g[k] = 0.0
    px = 0.0
    for i in range(x.shape[0]):
        num = 1.0 if x[i] > 0.0 else e[i]
        p = num / (1.0 + e[i])
        px += p * x[i]
        for k in range(K):
            g[k] += p * D[i, k]
    return px


@njit(cache=True, nogil=True)
def softplus_each(x, e, out):
    """``out[i] = log(1 + exp(x_i))`` given ``e = exp(-|x|)`` (per-choice scores, when kept)."""
    for i in range(x.shape[0]):
        out[i] = 0.5 * (x[i] + abs(x[i])) + np.log1p(e[i])



@njit(cache=True, nogil=True, fastmath={"reassoc", "contract"})
def _largest(x):
    """``max(x)``, NaN if any entry is NaN."""
    top, nan = -np.inf, False
    for i in range(x.shape[0]):
        top = max(top, x[i])
        nan |= x[i] != x[i]
    return np.nan if nan else top


@njit(cache=True, nogil=True, fastmath={"reassoc", "contract"})
def _shift_rows(X, Y, tops):
    """``tops[c] = max_b X[c, b]``, ``Y[c] = X[c] - tops[c]``."""
    C, A = X.shape
    for c in range(C):
        top = X[c, 0]
        for b in range(1, A):
            top = max(top, X[c, b])
        tops[c] = top
        for b in range(A):
            Y[c, b] = X[c, b] - top


@njit(cache=True, nogil=True, fastmath={"reassoc", "contract"})
def _log_row_sums(E, tops, S):
    """``S[c] = sum_b E[c, b]``; return ``sum_c tops[c] + log S[c]``."""
    C, A = E.shape
    total = 0.0
    for c in range(C):
        total += tops[c]
        s = 0.0
        for b in range(A):
            s += E[c, b]
        S[c] = s
    for start in range(0, C, ROW_BLOCK):
        product = 1.0
        for c in range(start, min(C, start + ROW_BLOCK)):
            product *= S[c]
        total += np.log(product)
    return total


@njit(cache=True, nogil=True)
def softmax_rows_sum(X, E, tops, S):
    """``sum_c log sum_b exp X[c, b]``: ``-sum log p`` of choices among ``A`` actions.

    Row ``c`` of ``X`` (``C x A``) holds choice ``c``'s offsets
    ``(U_b - U_chosen) / tau``, the chosen action's 0. ``E`` (``C x A``),
    ``tops`` and ``S`` (``C``) are scratch; on return ``E[c] / S[c]`` are
    choice ``c``'s probabilities and ``tops[c] + log S[c]`` its ``-log p``,
    which :func:`softmax_rows_moments` and :func:`softmax_rows_each` reuse.
    NaN if any offset is NaN.
    """
    top = _largest(X.reshape(X.size))
    if top < X_SHIFT:
        tops[:] = 0.0
        exp_into(X.reshape(X.size), E.reshape(E.size))
    else:
        if top != top:
            return np.nan
        Y = np.empty_like(X)
        _shift_rows(X, Y, tops)
        exp_into(Y.reshape(Y.size), E.reshape(E.size))
    return _log_row_sums(E, tops, S)


@njit(cache=True, nogil=True, fastmath={"reassoc", "contract"})
def softmax_rows_moments(X, E, S, D, g, k_size):
    """``g[k] = sum_cb p_cb D[c, b, k]``; return ``sum_cb p_cb X[c, b]``, ``p = E[c] / S[c]``.

    ``k_size``: as :func:`modfit.kernels.agent_myopic.myopic_loglik_grad_sized`.
    """
    C, A = X.shape
    K = len(k_size) if len(k_size) > 0 else D.shape[2]
    for k in range(K):
        g[k] = 0.0
    px = 0.0
    for c in range(C):
        inv = 1.0 / S[c]
        for b in range(A):
            p = E[c, b] * inv
            px += p * X[c, b]
            for k in range(K):
                g[k] += p * D[c, b, k]
    return px


@njit(cache=True, nogil=True)
def softmax_rows_each(tops, S, out):
    """``out[c] = tops[c] + log S[c]``: choice ``c``'s ``-log p`` after :func:`softmax_rows_sum`."""
    for c in range(S.shape[0]):
        out[c] = tops[c] + np.log(S[c])
