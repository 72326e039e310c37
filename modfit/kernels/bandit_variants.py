"""The bandit variants' choice and learning rules, their likelihood and exact gradient.

One kernel family for every variant of :mod:`modfit.models.bandit_variants`:
each variant is the same rule with some of its options at their neutral
values. The options, in ``settings`` order (``S_*``):

- ``alpha_pos``, ``alpha_neg``: the learning rate after a non-negative and after
  a negative prediction error ``delta = r - Q_c`` (equal: the delta rule;
  hBayesDM's ``pst_gainloss_Q`` splits at the same place);
- ``tau``: the softmax temperature;
- ``phi``: forgetting, each unchosen value moves toward ``q0`` by
  ``phi * (q0 - Q_b)`` (0: none);
- ``kappa``: perseveration, a bonus ``kappa`` in logit units for repeating the
  block's previous choice (0: none);
- ``eps``: lapse, ``P = (1 - eps) softmax + eps / A`` (0: none);
- ``q0``: the initial value of every arm at each block's start;
- ``eta``: Pearce-Hall, each arm's associability ``G_b`` (1 at a block's
  start) multiplies its learning rate and tracks the chosen arm's absolute
  prediction error at rate ``eta`` (0: ``G = 1``, a constant rate).

One step ``t`` (arm ``c`` chosen, reward ``r``):

1. ``u_b = Q_b / tau + kappa [b == last]``; ``log P(c) = log((1 - eps)
   softmax(u)_c + eps / A)``;
2. ``delta = r - Q_c``; ``Q_c += a G_c delta``, ``a = alpha_pos`` if
   ``delta >= 0`` else ``alpha_neg``; ``G_c += eta (|delta| - G_c)``;
3. ``Q_b += phi (q0 - Q_b)`` for every ``b != c``; ``last = c``.

The simulator (:meth:`modfit.models.bandit_variants.BanditVariant.simulate`)
draws from :func:`choice_probs` (:func:`logits`, then :func:`lapse_logp`) and
learns with :func:`learn`; the likelihood (:func:`variant_loglik_grad`)
scores with the same :func:`logits` and :func:`lapse_logp` and learns with
the same :func:`learn`, with forward-mode sensitivities of ``Q`` and ``G``
beside them for the gradient. The data
are the packed arrays of :mod:`modfit.kernels.agent_grad` (``steps``:
flags, row, action; ``rewards``: G, then the module's own reward, which the
rule learns from), and the signature is the learner kernels', so the compiled
optimiser (:mod:`modfit.kernels.learner_fit`, code ``KERNEL_VARIANT``) runs
every start in one call. Plain-Python reference:
:mod:`modfit.kernels.reference.bandit_variants`.

The compiled optimiser inlines :func:`variant_loglik_grad` (and so this
file's inlined helpers); numba's cache checks only the source file of the
function it caches, so after editing this file delete the
``learner_fit._*_variant*`` files under ``__pycache__`` (or touch
``learner_fit.py``). ``tests/test_bandit_variants_fit.py`` compares the
compiled optimiser's optima with scipy's, which a stale cache fails.

At ``r - Q_c == 0`` exactly the rule has a kink (the two rates meet, and
``|delta|`` bends); the kernel returns the derivative of the branch it takes
(``alpha_pos``'s, and ``d|delta| = 0``; ``Q_c`` does not move there).
"""

from __future__ import annotations

import math

import numpy as np

from modfit.kernels.agent_grad import D_A, D_NACT, D_RESET, D_ROWS, FIRST, settings_from
from modfit.kernels.jit import njit

#: Positions of the options in ``settings`` (and in ``layout`` / ``base``).
S_ALPHA_POS, S_ALPHA_NEG, S_TAU, S_PHI, S_KAPPA, S_EPS, S_Q0, S_ETA = range(8)
N_SETTINGS = 8
#: Option names in ``settings`` order.
SETTING_NAMES = ("alpha_pos", "alpha_neg", "tau", "phi", "kappa", "eps", "q0", "eta")


@njit(cache=True, nogil=True, inline="always")
def logits(Q, row, nA, last, s, u):
    """``u_b = Q[row + b] / tau + kappa [b == last]`` into ``u``; return ``log sum exp u``."""
    tau, kappa = s[S_TAU], s[S_KAPPA]
    top = -np.inf
    for b in range(nA):
        u[b] = Q[row + b] / tau
        if b == last:
            u[b] += kappa
        top = max(top, u[b])
    z = 0.0
    for b in range(nA):
        z += math.exp(u[b] - top)
    return top + math.log(z)


@njit(cache=True, nogil=True, inline="always")
def lapse_logp(log_soft, nA, eps):
    """``log((1 - eps) exp(log_soft) + eps / nA)``, exact at ``eps = 0``."""
    if eps <= 0.0:
        return log_soft
    a = math.log1p(-eps) + log_soft if eps < 1.0 else -np.inf
    b = math.log(eps / nA)
    top = max(a, b)
    return top + math.log(math.exp(a - top) + math.exp(b - top))


@njit(cache=True, nogil=True)
def choice_probs(Q, row, nA, last, s, out):
    """Every arm's probability (step 1) into ``out[:nA]``: what the simulator draws from."""
    u = np.empty(nA)
    lse = logits(Q, row, nA, last, s, u)
    for b in range(nA):
        out[b] = math.exp(lapse_logp(u[b] - lse, nA, s[S_EPS]))


@njit(cache=True, nogil=True, inline="always")
def rate_is_pos(delta):
    """Whether ``alpha_pos`` (rather than ``alpha_neg``) learns from ``delta``."""
    return delta >= 0.0


@njit(cache=True, nogil=True)
def learn(Q, G, row, nA, c, r, s):
    """Steps 2-3: the chosen arm learns from ``r`` (``Q``, its associability ``G``),
    the others forget toward ``q0``."""
    e = row + c
    delta = r - Q[e]
    a = s[S_ALPHA_POS] if rate_is_pos(delta) else s[S_ALPHA_NEG]
    Q[e] += a * G[e] * delta
    G[e] += s[S_ETA] * (abs(delta) - G[e])
    phi, q0 = s[S_PHI], s[S_Q0]
    for b in range(nA):
        if b != c:
            Q[row + b] += phi * (q0 - Q[row + b])


@njit(cache=True, nogil=True, inline="always")
def _units(which, layout, n_params):
    """``units[j, k] = 1`` when requested parameter ``k`` sets option ``j`` (several may)."""
    K = which.shape[0]
    units = np.zeros((N_SETTINGS, K))
    for k in range(K):
        if which[k] < 0 or which[k] >= n_params:
            raise ValueError("loglik_grad: a position in `which` is outside the parameter vector")
        for j in range(N_SETTINGS):
            if layout[j] == which[k]:
                units[j, k] = 1.0
    return units


@njit(cache=True, nogil=True)
def variant_loglik_grad(theta, which, layout, base, dims, steps, rewards, logp_out, grad_out,
                        k_size):
    """Log-likelihood of one subject's choices and its gradient wrt ``theta[which]``.

    ``layout[j]`` is the position in ``theta`` of option ``j`` (-1: held at
    ``base[j]``; two options may share a position, e.g. one learning rate
    for gains and losses). ``grad_out`` (size ``K``) receives the gradient,
    ``logp_out`` (size ``T``, or 0 to skip) each step's log-probability.
    ``k_size`` is unused (the learner kernels' signature). Returns the
    log-likelihood.
    """
    s = settings_from(theta, layout, base)
    units = _units(which, layout, theta.shape[0])
    tau, eps = s[S_TAU], s[S_EPS]
    phi, q0, eta = s[S_PHI], s[S_Q0], s[S_ETA]
    K = which.shape[0]
    nA = dims[D_NACT]
    n = dims[D_ROWS] * dims[D_A]
    reset_each = dims[D_RESET] == 1
    T = steps.shape[0]
    Q, dQ = np.empty(n), np.empty((n, K))
    G, dG = np.empty(n), np.empty((n, K))
    u, p, du = np.empty(nA), np.empty(nA), np.empty((nA, K))
    keep_logp = logp_out.shape[0] == T
    lapse = eps > 0.0
    log_unif = -math.log(nA)
    for k in range(K):
        grad_out[k] = 0.0
    total = 0.0
    last = -1
    for t in range(T):
        if t == 0 or (reset_each and (steps[t, 0] & FIRST) != 0):
            for e in range(n):
                Q[e] = q0
                G[e] = 1.0
                for k in range(K):
                    dQ[e, k] = units[S_Q0, k]
                    dG[e, k] = 0.0
            last = -1
        row, c = steps[t, 1], steps[t, 2]
        if row < 0:
            if keep_logp:
                logp_out[t] = 0.0
            continue
        # 1. the choice's log-probability and its derivative
        lse = logits(Q, row, nA, last, s, u)
        for b in range(nA):
            p[b] = math.exp(u[b] - lse)
            for k in range(K):
                du[b, k] = (dQ[row + b, k] - units[S_TAU, k] * Q[row + b] / tau) / tau
                if b == last:
                    du[b, k] += units[S_KAPPA, k]
        log_soft = u[c] - lse
        lp = lapse_logp(log_soft, nA, eps)
        w = 1.0  # d log P / d log softmax_c
        if lapse:
            w = math.exp(math.log1p(-eps) + log_soft - lp) if eps < 1.0 else 0.0
        for k in range(K):
            mean = 0.0
            for b in range(nA):
                mean += p[b] * du[b, k]
            g = w * (du[c, k] - mean)
            if units[S_EPS, k] != 0.0:
                g += math.exp(log_unif - lp) - math.exp(log_soft - lp)
            grad_out[k] += g
        if keep_logp:
            logp_out[t] = lp
        total += lp
        # 2. the chosen arm learns (derivatives first: they read the values before)
        e = row + c
        delta = rewards[t, 1] - Q[e]
        pos = rate_is_pos(delta)
        a = s[S_ALPHA_POS] if pos else s[S_ALPHA_NEG]
        unit_a = S_ALPHA_POS if pos else S_ALPHA_NEG
        rate, sign = a * G[e], (1.0 if delta > 0.0 else (-1.0 if delta < 0.0 else 0.0))
        for k in range(K):
            d_rate = units[unit_a, k] * G[e] + a * dG[e, k]
            d_delta = -dQ[e, k]
            dG[e, k] = ((1.0 - eta) * dG[e, k] + units[S_ETA, k] * (abs(delta) - G[e])
                        + eta * sign * d_delta)
            dQ[e, k] = (1.0 - rate) * dQ[e, k] + d_rate * delta
        # 3. the others forget toward q0
        for b in range(nA):
            if b != c:
                f = row + b
                for k in range(K):
                    dQ[f, k] = ((1.0 - phi) * dQ[f, k] + units[S_PHI, k] * (q0 - Q[f])
                                + phi * units[S_Q0, k])
        learn(Q, G, row, nA, c, rewards[t, 1], s)
        last = c
    return total


@njit(cache=True, nogil=True)
def variant_loglik_rows(thetas, layout, base, dims, steps, rewards):
    """The log-likelihood alone at each row of ``thetas``."""
    none = np.empty(0, dtype=np.int64)
    no_logp, no_grad = np.empty(0), np.empty(0)
    out = np.empty(thetas.shape[0])
    for r in range(thetas.shape[0]):
        out[r] = variant_loglik_grad(thetas[r], none, layout, base, dims, steps, rewards,
                                     no_logp, no_grad, 0)
    return out


@njit(cache=True, nogil=True)
def variant_choice_probs(thetas, layout, base, dims, steps, rewards, out):
    """Every trial's arm probabilities given the observed history, at each row of ``thetas``.

    ``out`` is ``[K, T, 1, A]``: ``out[k, t, 0, b]`` the probability of arm ``b``
    at trial ``t`` (after learning from the trials before it, as observed);
    NaN for actions the module does not have and at steps it is inactive.
    """
    nA = dims[D_NACT]
    n = dims[D_ROWS] * dims[D_A]
    reset_each = dims[D_RESET] == 1
    Q, G = np.empty(n), np.empty(n)
    probs = np.empty(nA)
    out[:] = np.nan
    for r in range(thetas.shape[0]):
        s = settings_from(thetas[r], layout, base)
        last = -1
        for t in range(steps.shape[0]):
            if t == 0 or (reset_each and (steps[t, 0] & FIRST) != 0):
                Q[:] = s[S_Q0]
                G[:] = 1.0
                last = -1
            row, c = steps[t, 1], steps[t, 2]
            if row < 0:
                continue
            choice_probs(Q, row, nA, last, s, probs)
            for b in range(nA):
                out[r, t, 0, b] = probs[b]
            learn(Q, G, row, nA, c, rewards[t, 1], s)
            last = c
