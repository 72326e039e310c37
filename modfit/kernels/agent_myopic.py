"""Specialised replay of myopic delta-rule learners (gamma = 0), value and gradient.

With every discount 0 (the bandit and bimanual models) a learner has no
pending SARSA update: after credit assignment each active module's value
moves toward its reward estimate at once, ``Q += alpha * (rhat - Q)``, and the
episode-end rule does not matter. These kernels are the steps of
:mod:`modfit.kernels.agent_grad` for that case (credit rules ``fixed``,
``noise``, ``oracle``), on the same packed data and with the same signature;
tests compare them with the generic kernel and with the plain-Python
reference.

What makes them fast: no pending updates and no variance table, and the
values never depend on the choice probabilities.

- Every softmax one module's over two actions (the bandit and the bimanual
  models but the joint one): the replay runs in two passes. The first is the
  recurrence alone; it stores each choice's offset
  ``x = (Q_other - Q_chosen) / tau`` and, for the gradient, its sensitivity
  ``d(Q_other - Q_chosen)``. The second scores every choice at once in SIMD
  loops (:mod:`modfit.kernels.choice_scores`): ``log p = -softplus(x)`` and
  the gradient ``-sum p (dx - x dtau) / tau`` with ``p = sigmoid(x)``.
- Every softmax one module's over the same ``A > 2`` actions (the joint
  bimanual model): the gradient runs the same two passes, with a row of
  offsets ``x_b = (Q_b - Q_chosen) / tau`` per choice, scored by
  :func:`modfit.kernels.choice_scores.softmax_rows_sum`. The value alone
  (:func:`rows_loglik`) needs one ``exp`` per choice, not ``A``: only the
  chosen entry changes at a step, so the recurrence stores its new value,
  the ``exp`` of all of them is taken at once, and a table of
  ``exp((Q - q0) / tau)`` is replayed from those.
- Otherwise (a softmax over summed modules, or modules with different
  numbers of actions) the softmax log-probability is ``-log sum_b exp(x_b)``
  with ``x_b = (U_b - U_a) / tau`` (``U`` the summed values, ``a`` the chosen
  action), one ``exp`` per action other than the chosen one and no ``log``
  per step: the sums are multiplied together and their ``log`` taken when the
  product grows large and at the end. A module choosing among more than two
  actions alone keeps the table ``E = exp((Q - c_row) / tau)`` (``c_row`` a
  per-row offset, moved when an entry leaves ``exp(+-E_RANGE)``; until then
  the row is scored the shifted way), refreshed with one ``exp`` when a value
  changes, so its sum costs no ``exp`` at all. A step whose largest ``x_b``
  exceeds ``X_BIG`` (a nearly impossible choice) is scored by the shifted,
  overflow-free form instead.

These kernels inline ``settings_from`` and ``unit_rows`` of
:mod:`modfit.kernels.agent_grad`; numba's cache does not see a change there, so
after editing those two, clear ``__pycache__`` (or touch this file).
"""

from __future__ import annotations

import math

import numpy as np

from modfit.agent.config import HP_ALPHA, HP_BETA, HP_Q0, HP_R0, HP_TAU
from modfit.kernels.agent_grad import (
    CREDIT_FIXED,
    CREDIT_NOISE,
    D_A,
    D_CREDIT,
    D_NACT,
    D_RESET,
    D_ROWS,
    D_SHARED,
    FIRST,
    settings_from,
    unit_rows,
)
from modfit.kernels.choice_scores import (
    exp_into,
    logistic_moments,
    softmax_rows_each,
    softmax_rows_moments,
    softmax_rows_sum,
    softplus_each,
    softplus_sum,
)
from modfit.kernels.jit import njit

#: The kernels' variants (:func:`myopic_variant`): every softmax one module's over two
#: actions; one module's over the same A > 2 actions; anything else (the exp table).
TWO_CHOICE, ROWS, TABLE = 0, 1, 2
#: The most free parameters that get a gradient kernel compiled for their count.
MAX_SIZED = 4
#: Above this offset ``exp`` is not multiplied into the running product.
X_BIG = 30.0
#: ``exp(X_BIG)``: a per-step sum above it is folded into the log at once.
S_BIG = math.exp(X_BIG)
#: The running product of per-step sums is folded into the log above this.
PRODUCT_MAX = 1e250
#: Exponent range of the table ``E = exp((Q - c_row) / tau)``; beyond it the row is rebased.
E_RANGE = 300.0
#: Below this the chosen action's table entry is not trusted (the shifted form is used).
E_TINY = 1e-250
#: :func:`rows_loglik` scores from a table of ``exp((Q - q0) / tau)`` while every
#: ``|Q - q0| / tau`` is within this: a ratio is then at most ``A exp(2 Y_RANGE)``, and
#: ``PRODUCT_MAX`` times that stays finite.
Y_RANGE = 50.0


@njit(cache=True, nogil=True, inline="always")
def _credit_error(steps, t, M, R, G):
    """The fixed rule's ``delta = G - sum of the active modules' rhat`` at step ``t``."""
    delta = G
    for i in range(M):
        row = steps[t, 1 + i]
        if row >= 0:
            delta -= R[row + steps[t, 1 + M + i]]
    return delta


@njit(cache=True, nogil=True, inline="always")
def _learn(e, credit, G, own_reward, delta, alpha, beta, Q, R):
    """The chosen entry ``e``'s credit and value updates.

    ``rhat += beta * err``, then ``Q += alpha * (rhat - Q)``; ``err`` is ``delta``
    (fixed rule), ``G - rhat`` (noise) or ``own_reward - rhat`` (oracle).
    """
    if credit == CREDIT_FIXED:
        R[e] += beta * delta
    elif credit == CREDIT_NOISE:
        R[e] += beta * (G - R[e])
    else:
        R[e] += beta * (own_reward - R[e])
    Q[e] += alpha * (R[e] - Q[e])


@njit(cache=True, nogil=True, inline="always")
def _offsets(Q, steps, t, lo, hi, M, a, nA, itau, x):
    """``x[b] = (U_b - U_a) / tau`` over modules ``lo..hi-1``; return ``max_b x[b]``."""
    for b in range(nA):
        x[b] = 0.0
    for j in range(lo, hi):
        row = steps[t, 1 + j]
        if row >= 0:
            qa = Q[row + a]
            for b in range(nA):
                x[b] += Q[row + b] - qa
    top = 0.0
    for b in range(nA):
        x[b] *= itau
        if x[b] > top:
            top = x[b]
    return top


@njit(cache=True, nogil=True, inline="always")
def _sum_exp(x, a, nA, shift):
    """``sum_b exp(x_b - shift)``, with ``exp(x_a - shift)`` as the first term."""
    s = 1.0 if shift == 0.0 else np.exp(-shift)
    x[a] = -np.inf
    for b in range(nA):
        s += np.exp(x[b] - shift)
    x[a] = 0.0
    return s


@njit(cache=True, nogil=True, inline="always")
def _reset_table(E, c_row, stale, q0):
    E[:] = 1.0
    c_row[:] = q0
    stale[:] = False


@njit(cache=True, nogil=True, inline="always")
def _refresh(E, c_row, stale, Q, row, e, itau):
    """Keep ``E[e] = exp((Q[e] - c_row[row]) / tau)`` after ``Q[e]`` changed.

    ``c_row`` and ``stale`` are indexed by the row's first entry. Out of range,
    the row is marked stale: it is scored the shifted way and rebased
    (:func:`_rebase`) the next time it is scored.
    """
    y = (Q[e] - c_row[row]) * itau
    E[e] = np.exp(min(max(y, -E_RANGE), E_RANGE))
    if abs(y) >= E_RANGE:
        stale[row] = True


@njit(cache=True, nogil=True, inline="always")
def _rebase(E, c_row, stale, Q, row, nA, itau):
    """Offset the row by its largest value (every entry then <= 1)."""
    top = Q[row]
    for b in range(1, nA):
        top = max(top, Q[row + b])
    c_row[row] = top
    for b in range(nA):
        E[row + b] = np.exp((Q[row + b] - top) * itau)
    stale[row] = False


@njit(cache=True, nogil=True, inline="always")
def _table_sum(E, row, a, nA):
    """``(sum_b E[row + b], E[row + a])``: one module's softmax from the table."""
    num = 0.0
    for b in range(nA):
        num += E[row + b]
    return num, E[row + a]


@njit(cache=True, nogil=True, inline="always")
def _active_range(M, i, shared):
    """The modules whose values enter softmax ``i``: all (shared) or module ``i`` alone."""
    if shared:
        return 0, M
    return i, i + 1


@njit(cache=True, nogil=True, inline="always")
def _two_choice_modules(dims, M, shared):
    """Every softmax is one module's over two actions (the bandit and bimanual case)."""
    if shared and M > 1:
        return False
    for i in range(M):
        if dims[D_NACT + i] != 2:
            return False
    return True


@njit(cache=True, nogil=True, inline="always")
def _one_module_rows(dims, M, shared):
    """Every softmax is one module's, over the same ``A > 2`` actions (the joint bimanual case)."""
    if shared and M > 1:
        return False
    A = dims[D_A]
    for i in range(M):
        if dims[D_NACT + i] != A:
            return False
    return A > 2


@njit(cache=True, nogil=True)
def myopic_variant(dims, n_modules):
    """Which of the kernels below fits this data: ``TWO_CHOICE``, ``ROWS`` or ``TABLE``."""
    shared = dims[D_SHARED] == 1
    if _two_choice_modules(dims, n_modules, shared):
        return TWO_CHOICE
    if _one_module_rows(dims, n_modules, shared):
        return ROWS
    return TABLE


@njit(cache=True, nogil=True)
def myopic_loglik(theta, layout, base, dims, steps, rewards):
    """Log-likelihood of a myopic learner's actions (see the module docstring).

    It picks the kernel for the data on each call, so it compiles all three;
    callers that know the variant (:func:`myopic_variant`) call
    ``VALUE_KERNELS[variant]`` instead.
    """
    variant = myopic_variant(dims, (steps.shape[1] - 1) // 2)
    if variant == TWO_CHOICE:
        return two_choice_loglik(theta, layout, base, dims, steps, rewards)
    if variant == ROWS:
        return rows_loglik(theta, layout, base, dims, steps, rewards)
    return table_loglik(theta, layout, base, dims, steps, rewards)


@njit(cache=True, nogil=True)
def rows_loglik(theta, layout, base, dims, steps, rewards):
    """:func:`rows_loglik_grad`'s value alone, with one ``exp`` per choice instead of ``A``.

    Only the chosen entry of a table changes at a step, so the softmax is
    scored from a table ``E = exp((Q - q0) / tau)`` (1 after a reset), in
    three passes:

    1. the recurrence alone, storing each chosen entry's new scaled value
       ``y = (Q_e - q0) / tau``;
    2. ``E_new = exp(y)`` for all of them at once (:func:`exp_into`);
    3. the table replayed from those: choice ``c`` scores
       ``-log p = log(sum_b E_b / E_a)``, before its entry is replaced.

    While every ``|y| <= Y_RANGE`` no entry over- or underflows and the
    running product of the ratios (each ``>= 1``) stays finite. Otherwise (a
    very small ``tau``, or NaN) the value is :func:`rows_loglik_grad`'s.
    """
    hp = settings_from(theta, layout, base)
    Y = _scaled_new_values(hp, dims, steps, rewards)
    if Y.shape[0] == 0:
        return rows_loglik_grad(theta, np.empty(0, dtype=np.int64), layout, base, dims, steps,
                                rewards, np.empty(0), np.empty(0), ())
    E_new = np.empty_like(Y)
    exp_into(Y, E_new)
    return -_table_log_ratios(E_new, dims, steps)


@njit(cache=True, nogil=True, inline="always")
def _scaled_new_values(hp, dims, steps, rewards):
    """Pass 1 of :func:`rows_loglik`: each choice's new ``(Q_e - q0) / tau``; empty past Y_RANGE."""
    alpha, beta, itau, q0 = hp[HP_ALPHA], hp[HP_BETA], 1.0 / hp[HP_TAU], hp[HP_Q0]
    credit, reset_each = dims[D_CREDIT], dims[D_RESET] == 1
    T = steps.shape[0]
    M = (steps.shape[1] - 1) // 2
    n = dims[D_ROWS] * dims[D_A]
    Q, R = np.empty(n), np.empty(n)
    Y = np.empty(T * M)
    c = 0
    in_range = True
    for t in range(T):
        if t == 0 or (reset_each and (steps[t, 0] & FIRST) != 0):
            Q[:] = q0
            R[:] = hp[HP_R0]
        G = rewards[t, 0]
        delta = _credit_error(steps, t, M, R, G) if credit == CREDIT_FIXED else G
        for i in range(M):
            row = steps[t, 1 + i]
            if row < 0:
                continue
            e = row + steps[t, 1 + M + i]
            _learn(e, credit, G, rewards[t, 1 + i], delta, alpha, beta, Q, R)
            y = (Q[e] - q0) * itau
            Y[c] = y
            c += 1
            if not abs(y) <= Y_RANGE:
                in_range = False
    return Y[:c] if in_range else Y[:0]


@njit(cache=True, nogil=True, inline="always")
def _table_log_ratios(E_new, dims, steps):
    """Pass 3 of :func:`rows_loglik`: ``sum_c log(sum_b E_b / E_a)`` over the replayed table."""
    A, reset_each = dims[D_A], dims[D_RESET] == 1
    T = steps.shape[0]
    M = (steps.shape[1] - 1) // 2
    E = np.empty(dims[D_ROWS] * A)
    log_part, product = 0.0, 1.0
    c = 0
    for t in range(T):
        if t == 0 or (reset_each and (steps[t, 0] & FIRST) != 0):
            E[:] = 1.0
        for i in range(M):
            row = steps[t, 1 + i]
            if row < 0:
                continue
            e = row + steps[t, 1 + M + i]
            product *= _row_total(E, row, A) / E[e]
            E[e] = E_new[c]
            c += 1
            if product > PRODUCT_MAX:
                log_part += np.log(product)
                product = 1.0
    return log_part + np.log(product)


@njit(cache=True, nogil=True, inline="always")
def _row_total(E, row, A):
    """``sum_b E[row + b]``, summed pairwise for three and four actions (a shorter dependency)."""
    if A == 4:
        return (E[row] + E[row + 1]) + (E[row + 2] + E[row + 3])
    if A == 3:
        return (E[row] + E[row + 1]) + E[row + 2]
    s = 0.0
    for b in range(A):
        s += E[row + b]
    return s


@njit(cache=True, nogil=True)
def table_loglik(theta, layout, base, dims, steps, rewards):
    """:func:`myopic_loglik` for the other cases: the ``exp`` table (module docstring)."""
    hp = settings_from(theta, layout, base)
    alpha, beta, itau = hp[HP_ALPHA], hp[HP_BETA], 1.0 / hp[HP_TAU]
    credit, shared, reset_each = dims[D_CREDIT], dims[D_SHARED] == 1, dims[D_RESET] == 1
    A = dims[D_A]
    T = steps.shape[0]
    M = (steps.shape[1] - 1) // 2
    Q, R = np.empty(dims[D_ROWS] * A), np.empty(dims[D_ROWS] * A)
    E, c_row = np.empty(dims[D_ROWS] * A), np.empty(dims[D_ROWS] * A)
    stale = np.empty(dims[D_ROWS] * A, dtype=np.bool_)
    tables = not (shared and M > 1)
    x = np.empty(A)
    log_part, product = 0.0, 1.0
    for t in range(T):
        if t == 0 or (reset_each and (steps[t, 0] & FIRST) != 0):
            Q[:] = hp[HP_Q0]
            R[:] = hp[HP_R0]
            _reset_table(E, c_row, stale, hp[HP_Q0])
        for i in range(M):
            if steps[t, 1 + i] < 0:
                continue
            a = steps[t, 1 + M + i]
            nA = dims[D_NACT + i]
            lo, hi = _active_range(M, i, shared)
            row = steps[t, 1 + i]
            if nA == 2 and hi - lo == 1:
                top = (Q[row + 1 - a] - Q[row + a]) * itau
                if top < X_BIG:
                    product *= 1.0 + np.exp(top)
                else:
                    log_part += top + np.log1p(np.exp(-top))
            else:
                num, e_a = _table_sum(E, row, a, nA)
                if tables and not stale[row] and e_a > E_TINY and num < S_BIG * e_a:
                    product *= num / e_a
                else:
                    top = _offsets(Q, steps, t, lo, hi, M, a, nA, itau, x)
                    if top < X_BIG:
                        product *= _sum_exp(x, a, nA, 0.0)
                    else:
                        log_part += top + np.log(_sum_exp(x, a, nA, top))
                    if tables and stale[row]:
                        _rebase(E, c_row, stale, Q, row, nA, itau)
            if product > PRODUCT_MAX:
                log_part += np.log(product)
                product = 1.0
            if shared:
                break
        G = rewards[t, 0]
        delta = _credit_error(steps, t, M, R, G) if credit == CREDIT_FIXED else G
        for i in range(M):
            row = steps[t, 1 + i]
            if row < 0:
                continue
            e = row + steps[t, 1 + M + i]
            _learn(e, credit, G, rewards[t, 1 + i], delta, alpha, beta, Q, R)
            if tables:
                _refresh(E, c_row, stale, Q, row, e, itau)
    return -(log_part + np.log(product))


@njit(cache=True, nogil=True)
def two_choice_loglik(theta, layout, base, dims, steps, rewards):
    """:func:`myopic_loglik` when every softmax is one module's over two actions.

    The recurrence runs first and stores each choice's offset
    ``x = (Q_other - Q_chosen) / tau``; :mod:`modfit.kernels.choice_scores` then
    scores all choices at once (``log p = -softplus(x)``). One and two modules
    (the bandit and the bimanual models) run copies compiled for that count,
    whose loops over the modules are unrolled (~10% faster).
    """
    M = (steps.shape[1] - 1) // 2
    if M == 1:
        return _two_choice_value(theta, layout, base, dims, steps, rewards, (0,))
    if M == 2:
        return _two_choice_value(theta, layout, base, dims, steps, rewards, (0, 0))
    return _two_choice_value(theta, layout, base, dims, steps, rewards, ())


@njit(cache=True, nogil=True, inline="always")
def _two_choice_value(theta, layout, base, dims, steps, rewards, m_size):
    """:func:`two_choice_loglik` for ``len(m_size)`` modules (``()``: read from ``steps``)."""
    hp = settings_from(theta, layout, base)
    alpha, beta, itau = hp[HP_ALPHA], hp[HP_BETA], 1.0 / hp[HP_TAU]
    credit, reset_each = dims[D_CREDIT], dims[D_RESET] == 1
    T = steps.shape[0]
    M = len(m_size) if len(m_size) > 0 else (steps.shape[1] - 1) // 2
    Q, R = np.empty(dims[D_ROWS] * 2), np.empty(dims[D_ROWS] * 2)
    x = np.empty(T * M)
    c = 0
    for t in range(T):
        if t == 0 or (reset_each and (steps[t, 0] & FIRST) != 0):
            Q[:] = hp[HP_Q0]
            R[:] = hp[HP_R0]
        G = rewards[t, 0]
        delta = _credit_error(steps, t, M, R, G) if credit == CREDIT_FIXED else G
        for i in range(M):
            row = steps[t, 1 + i]
            if row < 0:
                continue
            a = steps[t, 1 + M + i]
            e = row + a
            x[c] = (Q[row + 1 - a] - Q[e]) * itau
            c += 1
            _learn(e, credit, G, rewards[t, 1 + i], delta, alpha, beta, Q, R)
    return -softplus_sum(x[:c], np.empty(c))


@njit(cache=True, nogil=True)
def myopic_loglik_grad(theta, which, layout, base, dims, steps, rewards, logp_out, grad_out):
    """:func:`myopic_loglik` and its gradient wrt ``theta[which]`` (signature of the generic)."""
    return myopic_loglik_grad_sized(theta, which, layout, base, dims, steps, rewards, logp_out,
                                    grad_out, ())


def k_size_for(n_free: int) -> tuple:
    """The ``k_size`` of :func:`myopic_loglik_grad_sized` for ``n_free`` free parameters.

    Up to :data:`MAX_SIZED` parameters, a tuple of that length: a copy compiled
    for the count. More: ``()``, the copy that reads it at run time.
    """
    return (0,) * n_free if n_free <= MAX_SIZED else ()


@njit(cache=True, nogil=True)
def myopic_loglik_grad_sized(theta, which, layout, base, dims, steps, rewards, logp_out,
                             grad_out, k_size):
    """:func:`myopic_loglik_grad` compiled for ``len(k_size)`` free parameters.

    ``k_size`` is a tuple whose length, part of its type, is ``len(which)``;
    numba compiles one copy per length, in which the loops over the parameters
    have a known count and are unrolled (the gradient 20-25% faster). ``()``
    gives the copy that reads the count from ``which`` at run time. Callers
    pass :func:`k_size_for`'s tuple. Like :func:`myopic_loglik` it compiles
    all three kernels; ``GRAD_KERNELS[variant]`` is the one for a variant.
    """
    args = (theta, which, layout, base, dims, steps, rewards, logp_out, grad_out, k_size)
    variant = myopic_variant(dims, (steps.shape[1] - 1) // 2)
    if variant == TWO_CHOICE:
        return two_choice_loglik_grad(*args)
    if variant == ROWS:
        return rows_loglik_grad(*args)
    return table_loglik_grad(*args)


@njit(cache=True, nogil=True)
def table_loglik_grad(theta, which, layout, base, dims, steps, rewards, logp_out, grad_out,
                      k_size):
    """:func:`myopic_loglik_grad_sized` for the other cases: the ``exp`` table."""
    hp = settings_from(theta, layout, base)
    alpha, beta, itau = hp[HP_ALPHA], hp[HP_BETA], 1.0 / hp[HP_TAU]
    units = unit_rows(which, layout, theta.shape[0])
    d_alpha, d_beta, d_tau = units[HP_ALPHA], units[HP_BETA], units[HP_TAU]
    credit, shared, reset_each = dims[D_CREDIT], dims[D_SHARED] == 1, dims[D_RESET] == 1
    A = dims[D_A]
    T = steps.shape[0]
    M = (steps.shape[1] - 1) // 2
    K = len(k_size) if len(k_size) > 0 else which.shape[0]
    n = dims[D_ROWS] * A
    Q, R = np.empty(n), np.empty(n)
    dQ, dR = np.empty((n, K)), np.empty((n, K))
    E, c_row = np.empty(n), np.empty(n)
    stale = np.empty(n, dtype=np.bool_)
    tables = not (shared and M > 1)
    x = np.empty(A)
    dx = np.empty((A, K))
    d_delta = np.empty(K)
    keep_logp = logp_out.shape[0] == T
    for k in range(K):
        grad_out[k] = 0.0
    log_part, product = 0.0, 1.0
    for t in range(T):
        if t == 0 or (reset_each and (steps[t, 0] & FIRST) != 0):
            Q[:] = hp[HP_Q0]
            R[:] = hp[HP_R0]
            _reset_table(E, c_row, stale, hp[HP_Q0])
            for e in range(n):
                for k in range(K):
                    dQ[e, k] = units[HP_Q0, k]
                    dR[e, k] = units[HP_R0, k]
        step_lp = 0.0
        for i in range(M):
            if steps[t, 1 + i] < 0:
                continue
            a = steps[t, 1 + M + i]
            nA = dims[D_NACT + i]
            lo, hi = _active_range(M, i, shared)
            if nA == 2 and hi - lo == 1:
                row = steps[t, 1 + i]
                o = 1 - a
                x_o = (Q[row + o] - Q[row + a]) * itau
                if x_o < X_BIG:
                    shift = 0.0
                    e_o = np.exp(x_o)
                    s = 1.0 + e_o
                    product *= s
                    p = e_o / s
                else:
                    shift = x_o
                    s = 1.0 + np.exp(-x_o)
                    log_part += x_o + np.log1p(np.exp(-x_o))
                    p = 1.0 / s
                for k in range(K):
                    grad_out[k] -= p * ((dQ[row + o, k] - dQ[row + a, k]) - x_o * d_tau[k]) * itau
            else:
                row = steps[t, 1 + i]
                num, e_a = _table_sum(E, row, a, nA)
                if tables and not stale[row] and e_a > E_TINY and num < S_BIG * e_a:
                    # one module's softmax from the table (the chosen action's term is 0)
                    shift = 0.0
                    s = num / e_a
                    product *= s
                    q_a = Q[row + a]
                    inv_num = itau / num
                    for b in range(nA):
                        if b == a:  # x_a = 0 and d x_a = 0: no term
                            continue
                        p = E[row + b] * inv_num
                        x_b = (Q[row + b] - q_a) * itau
                        for k in range(K):
                            d_x = dQ[row + b, k] - dQ[row + a, k]
                            grad_out[k] -= p * (d_x - x_b * d_tau[k])
                else:
                    top = _offsets(Q, steps, t, lo, hi, M, a, nA, itau, x)
                    for b in range(nA):
                        for k in range(K):
                            dx[b, k] = 0.0
                    for j in range(lo, hi):
                        row_j = steps[t, 1 + j]
                        if row_j >= 0:
                            for b in range(nA):
                                for k in range(K):
                                    dx[b, k] += dQ[row_j + b, k] - dQ[row_j + a, k]
                    shift = top if top >= X_BIG else 0.0
                    s = _sum_exp(x, a, nA, shift)
                    for b in range(nA):
                        if b != a:
                            p = np.exp(x[b] - shift) / s
                            for k in range(K):
                                grad_out[k] -= p * (dx[b, k] - x[b] * d_tau[k]) * itau
                    if shift == 0.0:
                        product *= s
                    else:
                        log_part += top + np.log(s)
                    if tables and stale[row]:
                        _rebase(E, c_row, stale, Q, row, nA, itau)
            if keep_logp:
                step_lp -= shift + np.log(s)
            if product > PRODUCT_MAX:
                log_part += np.log(product)
                product = 1.0
            if shared:
                break
        if keep_logp:
            logp_out[t] = step_lp
        G = rewards[t, 0]
        delta = G
        for k in range(K):
            d_delta[k] = 0.0
        if credit == CREDIT_FIXED:
            for i in range(M):
                row = steps[t, 1 + i]
                if row >= 0:
                    e = row + steps[t, 1 + M + i]
                    delta -= R[e]
                    for k in range(K):
                        d_delta[k] -= dR[e, k]
        for i in range(M):
            row = steps[t, 1 + i]
            if row < 0:
                continue
            e = row + steps[t, 1 + M + i]
            if credit == CREDIT_FIXED:
                for k in range(K):
                    dR[e, k] += d_beta[k] * delta + beta * d_delta[k]
                R[e] += beta * delta
            else:
                target = G if credit == CREDIT_NOISE else rewards[t, 1 + i]
                for k in range(K):
                    dR[e, k] = d_beta[k] * (target - R[e]) + (1.0 - beta) * dR[e, k]
                R[e] += beta * (target - R[e])
            for k in range(K):
                dQ[e, k] += d_alpha[k] * (R[e] - Q[e]) + alpha * (dR[e, k] - dQ[e, k])
            Q[e] += alpha * (R[e] - Q[e])
            if tables:
                _refresh(E, c_row, stale, Q, row, e, itau)
    return -(log_part + np.log(product))


@njit(cache=True, nogil=True, inline="always")
def _reset_with_sensitivities(Q, R, dQ, dR, hp, units, K):
    """Tables at their initial values, and their sensitivities to the free parameters."""
    Q[:] = hp[HP_Q0]
    R[:] = hp[HP_R0]
    for e in range(Q.shape[0]):
        for k in range(K):
            dQ[e, k] = units[HP_Q0, k]
            dR[e, k] = units[HP_R0, k]


@njit(cache=True, nogil=True, inline="always")
def _fixed_credit_error(steps, t, M, R, dR, G, d_delta, K):
    """The fixed rule's ``delta = G - sum of the active rhat``, its sensitivities in ``d_delta``."""
    delta = G
    for k in range(K):
        d_delta[k] = 0.0
    for i in range(M):
        row = steps[t, 1 + i]
        if row >= 0:
            e = row + steps[t, 1 + M + i]
            delta -= R[e]
            for k in range(K):
                d_delta[k] -= dR[e, k]
    return delta


@njit(cache=True, nogil=True, inline="always")
def _learn_with_sensitivities(e, target, delta, fixed, alpha, beta, d_alpha, d_beta, d_delta, Q,
                              R, dQ, dR, K):
    """Credit then value update of the chosen entry ``e``, with the sensitivities, in one pass.

    ``rhat += beta * err`` (``err = delta`` for the fixed rule, else
    ``target - rhat``), then ``Q += alpha * (rhat - Q)``; the derivatives are
    taken at the old tables.
    """
    err = delta if fixed else target - R[e]
    r_new = R[e] + beta * err
    q_err = r_new - Q[e]
    for k in range(K):
        if fixed:
            dr = dR[e, k] + d_beta[k] * delta + beta * d_delta[k]
        else:
            dr = d_beta[k] * err + (1.0 - beta) * dR[e, k]
        dR[e, k] = dr
        dQ[e, k] += d_alpha[k] * q_err + alpha * (dr - dQ[e, k])
    R[e] = r_new
    Q[e] += alpha * q_err


@njit(cache=True, nogil=True, inline="always")
def _score_gradient(grad_out, px, d_tau, itau, K):
    """``d log L = -sum p (dU - x dtau) / tau`` from the scores' moments.

    On entry ``grad_out[k] = sum p dU_k``; ``px = sum p x``.
    """
    for k in range(K):
        grad_out[k] = -(grad_out[k] - px * d_tau[k]) * itau


@njit(cache=True, nogil=True)
def two_choice_loglik_grad(theta, which, layout, base, dims, steps, rewards, logp_out, grad_out,
                           k_size):
    """:func:`myopic_loglik_grad_sized` when every softmax is one module's over two actions.

    As :func:`two_choice_loglik`, with each choice's ``d(Q_other - Q_chosen)``
    stored beside its offset; the score's derivative is then
    ``-sum p (dx - x dtau) / tau`` with ``p = sigmoid(x)``, in one pass.
    """
    hp = settings_from(theta, layout, base)
    alpha, beta, itau = hp[HP_ALPHA], hp[HP_BETA], 1.0 / hp[HP_TAU]
    units = unit_rows(which, layout, theta.shape[0])
    d_alpha, d_beta, d_tau = units[HP_ALPHA], units[HP_BETA], units[HP_TAU]
    credit, reset_each = dims[D_CREDIT], dims[D_RESET] == 1
    fixed = credit == CREDIT_FIXED
    T = steps.shape[0]
    M = (steps.shape[1] - 1) // 2
    K = len(k_size) if len(k_size) > 0 else which.shape[0]
    n = dims[D_ROWS] * 2
    Q, R = np.empty(n), np.empty(n)
    dQ, dR = np.empty((n, K)), np.empty((n, K))
    d_delta = np.empty(K)
    x, dx = np.empty(T * M), np.empty((T * M, K))
    c = 0
    for t in range(T):
        if t == 0 or (reset_each and (steps[t, 0] & FIRST) != 0):
            _reset_with_sensitivities(Q, R, dQ, dR, hp, units, K)
        G = rewards[t, 0]
        delta = _fixed_credit_error(steps, t, M, R, dR, G, d_delta, K) if fixed else G
        for i in range(M):
            row = steps[t, 1 + i]
            if row < 0:
                continue
            a = steps[t, 1 + M + i]
            e, o = row + a, row + 1 - a
            x[c] = (Q[o] - Q[e]) * itau
            for k in range(K):
                dx[c, k] = dQ[o, k] - dQ[e, k]
            target = G if credit == CREDIT_NOISE else rewards[t, 1 + i]
            _learn_with_sensitivities(e, target, delta, fixed, alpha, beta, d_alpha, d_beta,
                                      d_delta, Q, R, dQ, dR, K)
            c += 1
    x, dx = x[:c], dx[:c]
    e_abs = np.empty(c)
    total = softplus_sum(x, e_abs)
    _score_gradient(grad_out, logistic_moments(x, e_abs, dx, grad_out), d_tau, itau, K)
    if logp_out.shape[0] == T:
        scores = np.empty(c)
        softplus_each(x, e_abs, scores)
        _per_step_logp(steps, M, scores, logp_out)
    return -total


@njit(cache=True, nogil=True)
def rows_loglik_grad(theta, which, layout, base, dims, steps, rewards, logp_out, grad_out,
                     k_size):
    """:func:`myopic_loglik_grad_sized` when every softmax is one module's over ``A > 2`` actions.

    The first pass stores each choice's row of offsets
    ``x_b = (Q_b - Q_chosen) / tau`` and their sensitivities; the second
    (:func:`modfit.kernels.choice_scores.softmax_rows_sum`) scores them. With
    ``which`` empty it is the value alone.
    """
    hp = settings_from(theta, layout, base)
    alpha, beta, itau = hp[HP_ALPHA], hp[HP_BETA], 1.0 / hp[HP_TAU]
    units = unit_rows(which, layout, theta.shape[0])
    d_alpha, d_beta, d_tau = units[HP_ALPHA], units[HP_BETA], units[HP_TAU]
    credit, reset_each = dims[D_CREDIT], dims[D_RESET] == 1
    fixed = credit == CREDIT_FIXED
    A = dims[D_A]
    T = steps.shape[0]
    M = (steps.shape[1] - 1) // 2
    K = len(k_size) if len(k_size) > 0 else which.shape[0]
    n = dims[D_ROWS] * A
    Q, R = np.empty(n), np.empty(n)
    dQ, dR = np.empty((n, K)), np.empty((n, K))
    d_delta = np.empty(K)
    X, D = np.empty((T * M, A)), np.empty((T * M, A, K))
    c = 0
    for t in range(T):
        if t == 0 or (reset_each and (steps[t, 0] & FIRST) != 0):
            _reset_with_sensitivities(Q, R, dQ, dR, hp, units, K)
        G = rewards[t, 0]
        delta = _fixed_credit_error(steps, t, M, R, dR, G, d_delta, K) if fixed else G
        for i in range(M):
            row = steps[t, 1 + i]
            if row < 0:
                continue
            e = row + steps[t, 1 + M + i]
            q_a = Q[e]
            for b in range(A):
                X[c, b] = (Q[row + b] - q_a) * itau
                for k in range(K):
                    D[c, b, k] = dQ[row + b, k] - dQ[e, k]
            c += 1
            target = G if credit == CREDIT_NOISE else rewards[t, 1 + i]
            _learn_with_sensitivities(e, target, delta, fixed, alpha, beta, d_alpha, d_beta,
                                      d_delta, Q, R, dQ, dR, K)
    X, D = X[:c], D[:c]
    E, tops, S = np.empty_like(X), np.empty(c), np.empty(c)
    total = softmax_rows_sum(X, E, tops, S)
    if K > 0:
        px = softmax_rows_moments(X, E, S, D, grad_out, k_size)
        _score_gradient(grad_out, px, d_tau, itau, K)
    if logp_out.shape[0] == T:
        scores = np.empty(c)
        softmax_rows_each(tops, S, scores)
        _per_step_logp(steps, M, scores, logp_out)
    return -total


@njit(cache=True, nogil=True)
def _per_step_logp(steps, M, scores, logp_out):
    """``logp_out[t]``: minus the summed scores of step ``t``'s choices, in replay order."""
    c = 0
    for t in range(steps.shape[0]):
        logp_out[t] = 0.0
        for i in range(M):
            if steps[t, 1 + i] >= 0:
                logp_out[t] -= scores[c]
                c += 1


@njit(cache=True, nogil=True)
def myopic_loglik_batch(thetas, layout, base, dims, steps, rewards):
    """:func:`myopic_loglik` at each row of ``thetas``."""
    out = np.empty(thetas.shape[0])
    for r in range(thetas.shape[0]):
        out[r] = myopic_loglik(thetas[r], layout, base, dims, steps, rewards)
    return out


#: The value and value + gradient kernels of each variant, indexed by :func:`myopic_variant`.
VALUE_KERNELS = (two_choice_loglik, rows_loglik, table_loglik)
GRAD_KERNELS = (two_choice_loglik_grad, rows_loglik_grad, table_loglik_grad)
