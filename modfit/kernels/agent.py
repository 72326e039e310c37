"""Compiled step kernels of the modular agent (numba).

One definition of the model serves the simulator and the likelihood: both call
:func:`action_logprob` / :func:`act` to score or choose an action and
:func:`learn_step` to learn from its outcome. The plain-Python reference of every
function here is in :mod:`modfit.kernels.reference.agent`; tests compare them.

Array conventions (see ``docs/architecture.md``): ``Q``, ``R`` (reward estimates
``rhat``) and ``P`` (their variances) are ``[M, S, A]``; ``C`` is the full
covariance ``[M*S*A, M*S*A]`` of the Kalman rule (``[1, 1]`` otherwise);
``pend_s``/``pend_a`` hold each module's transition waiting for its SARSA target
(-1 when none). ``hp`` is ``AgentConfig.packed()``.

The likelihood loop works on whole [T, M] arrays and a row index (`_row_*`,
inlined): no per-step array views, which cost more than the arithmetic. The
1-D functions (`act`, `action_logprob`, `credit_update`, `learn_step`) serve
the simulator with the same code.

Order of one step (MODEL.md 2-5), the same in simulation and replay:

1. score the action(s) with a softmax over the (summed) Q values, eq. 10;
2. complete each active module's pending SARSA update with the current state
   and action as ``(s', a')`` (eqs. 17-18);
3. credit assignment from the global reward G (eqs. 14-16 or 20), every active
   module using the same prediction error (a Jacobi step);
4. the step's own ``(s, a)`` becomes pending; it is completed at once, without
   a bootstrap term, when the module's discount is 0 or when the episode ends
   under the terminal rule;
5. under the time-out rule (Pardo et al. 2018), an episode that ends at its
   step limit completes every active module's pending transition at once with
   a bootstrap on the observed final state, ``rhat + gamma * max_a Q(s', a)``
   (:func:`timeout_update`; the simulator calls it, a replay cannot: logs do
   not record the final state).
"""

from __future__ import annotations

import numpy as np

from modfit.agent.config import (
    HP_ALPHA,
    HP_BETA,
    HP_P0,
    HP_Q,
    HP_Q0,
    HP_R0,
    HP_SIGMA_OBS2,
    HP_TAU,
)
from modfit.kernels.jit import njit

CREDIT_FIXED, CREDIT_VARIANCE, CREDIT_NOISE, CREDIT_ORACLE, CREDIT_KALMAN = 0, 1, 2, 3, 4


@njit(cache=True)
def replay_state(M, S, A, kalman_n):
    """The arrays a replay of ``M`` modules learns in (``Q, R, P [M, S, A]``, the Kalman
    covariance ``C``, the pending states and actions, and a work row of ``A``), unset."""
    return (np.empty((M, S, A)), np.empty((M, S, A)), np.empty((M, S, A)),
            np.empty((kalman_n, kalman_n)), np.empty(M, dtype=np.int64),
            np.empty(M, dtype=np.int64), np.empty(A))


@njit(cache=True)
def init_state(Q, R, P, C, pend_s, pend_a, hp, credit):
    """Set every table to its initial value (in place)."""
    Q[:] = hp[HP_Q0]
    R[:] = hp[HP_R0]
    P[:] = hp[HP_P0]
    C[:] = 0.0
    if credit == CREDIT_KALMAN:
        for k in range(C.shape[0]):
            C[k, k] = hp[HP_P0]
    pend_s[:] = -1
    pend_a[:] = -1


@njit(cache=True, inline="always")
def shared_utilities(Q, states, active, t, n_actions, tau, work):
    """Row ``t``'s utilities with a shared action space, ``sum_active Q[i, s_i, a] / tau``,
    into ``work[:n]``; returns the first active module (-1 if none: ``work`` is untouched)."""
    M = active.shape[1]
    first = -1
    for i in range(M):
        if active[t, i]:
            first = i
            break
    if first < 0:
        return first
    n = n_actions[first]
    for a in range(n):
        work[a] = 0.0
    for i in range(M):
        if active[t, i]:
            s = states[t, i]
            for a in range(n):
                work[a] += Q[i, s, a]
    for a in range(n):
        work[a] /= tau
    return first


@njit(cache=True, inline="always")
def _row_logprob(Q, states, actions, active, t, n_actions, tau, shared, work):
    """Log-probability of row ``t``'s action(s), eq. 10 (``work``: scratch of size A)."""
    M = active.shape[1]
    if shared:
        first = shared_utilities(Q, states, active, t, n_actions, tau, work)
        if first < 0:
            return 0.0
        n = n_actions[first]
        top = -np.inf
        for a in range(n):
            if work[a] > top:
                top = work[a]
        z = 0.0
        for a in range(n):
            z += np.exp(work[a] - top)
        return work[actions[t, first]] - top - np.log(z)
    total = 0.0
    for i in range(M):
        if active[t, i]:
            s = states[t, i]
            n = n_actions[i]
            top = -np.inf
            for a in range(n):
                work[a] = Q[i, s, a] / tau
                if work[a] > top:
                    top = work[a]
            z = 0.0
            for a in range(n):
                z += np.exp(work[a] - top)
            total += work[actions[t, i]] - top - np.log(z)
    return total


@njit(cache=True)
def _sample(work, n, top, z, u):
    """Index drawn by ``u`` from probabilities ``exp(work - top) / z``."""
    c = 0.0
    for a in range(n):
        c += np.exp(work[a] - top) / z
        if u < c:
            return a
    return n - 1


@njit(cache=True, inline="always")
def _softmax_terms(work, n):
    top = -np.inf
    for a in range(n):
        if work[a] > top:
            top = work[a]
    z = 0.0
    for a in range(n):
        z += np.exp(work[a] - top)
    return top, z


@njit(cache=True)
def action_logprob(Q, states, actions, active, n_actions, tau, shared, work):
    """Log-probability of one step's action(s) under the current values (1-D arrays)."""
    M = active.shape[0]
    return _row_logprob(
        Q, states.reshape((1, M)), actions.reshape((1, M)), active.reshape((1, M)), 0,
        n_actions, tau, shared, work,
    )


@njit(cache=True)
def act(Q, states, active, n_actions, tau, shared, rng, actions_out, work):
    """Choose the step's action(s) by eq. 10; return their log-probability.

    One ``rng.random()`` draw for a shared action, one per active module (in
    module order) for separate actions. ``actions_out`` gets -1 for inactive
    modules and, with shared actions, the same action for every active module.
    """
    M = active.shape[0]
    for i in range(M):
        actions_out[i] = -1
    if shared:
        first = -1
        for i in range(M):
            if active[i]:
                first = i
                break
        if first < 0:
            return 0.0
        n = n_actions[first]
        for a in range(n):
            work[a] = 0.0
        for i in range(M):
            if active[i]:
                for a in range(n):
                    work[a] += Q[i, states[i], a]
        for a in range(n):
            work[a] /= tau
        top, z = _softmax_terms(work, n)
        a = _sample(work, n, top, z, rng.random())
        for i in range(M):
            if active[i]:
                actions_out[i] = a
        return work[a] - top - np.log(z)
    total = 0.0
    for i in range(M):
        if active[i]:
            n = n_actions[i]
            for a in range(n):
                work[a] = Q[i, states[i], a] / tau
            top, z = _softmax_terms(work, n)
            a = _sample(work, n, top, z, rng.random())
            actions_out[i] = a
            total += work[a] - top - np.log(z)
    return total


@njit(cache=True, inline="always")
def _row_credit(R, P, C, states, actions, active, t, G, own_r, hp, credit):
    M = active.shape[1]
    beta = hp[HP_BETA]
    sigma2 = hp[HP_SIGMA_OBS2]
    qn = hp[HP_Q]
    if credit == CREDIT_FIXED or credit == CREDIT_VARIANCE:
        pred = 0.0
        psum = 0.0
        for i in range(M):
            if active[t, i]:
                pred += R[i, states[t, i], actions[t, i]]
                psum += P[i, states[t, i], actions[t, i]]
        delta = G - pred
        for i in range(M):
            if active[t, i]:
                s = states[t, i]
                a = actions[t, i]
                if credit == CREDIT_FIXED:
                    R[i, s, a] += beta * delta
                else:
                    denom = psum + sigma2
                    b = P[i, s, a] / denom if denom > 0.0 else 0.0
                    R[i, s, a] += b * delta
                    P[i, s, a] = (1.0 - b) * P[i, s, a] + qn
    elif credit == CREDIT_NOISE:
        for i in range(M):
            if active[t, i]:
                s = states[t, i]
                a = actions[t, i]
                R[i, s, a] += beta * (G - R[i, s, a])
    elif credit == CREDIT_ORACLE:
        for i in range(M):
            if active[t, i]:
                s = states[t, i]
                a = actions[t, i]
                R[i, s, a] += beta * (own_r[t, i] - R[i, s, a])
    else:
        _kalman_update(R, C, states, actions, active, t, G, sigma2, qn)


@njit(cache=True)
def credit_update(R, P, C, states, actions, active, G, own_r, hp, credit):
    """Update the active modules' reward estimates from the global reward G (1-D arrays)."""
    M = active.shape[0]
    _row_credit(
        R, P, C, states.reshape((1, M)), actions.reshape((1, M)), active.reshape((1, M)), 0,
        G, own_r.reshape((1, M)), hp, credit,
    )


@njit(cache=True)
def _kalman_update(R, C, states, actions, active, t, G, sigma2, qn):
    M, S, A = R.shape
    r = R.reshape(-1)
    n = r.shape[0]
    idx = np.empty(M, dtype=np.int64)
    m = 0
    for i in range(M):
        if active[t, i]:
            idx[m] = (i * S + states[t, i]) * A + actions[t, i]
            m += 1
    pred = 0.0
    for j in range(m):
        pred += r[idx[j]]
    ph = np.zeros(n)
    for j in range(m):
        col = idx[j]
        for k in range(n):
            ph[k] += C[k, col]
    s_innov = sigma2
    for j in range(m):
        s_innov += ph[idx[j]]
    if s_innov <= 0.0:
        return
    y = G - pred
    for k in range(n):
        gain = ph[k] / s_innov
        r[k] += gain * y
    for k in range(n):
        gk = ph[k] / s_innov
        if gk != 0.0:
            for l in range(n):
                C[k, l] -= gk * ph[l]
    for j in range(m):
        C[idx[j], idx[j]] += qn


@njit(cache=True, inline="always")
def _row_learn(
    Q, R, P, C, pend_s, pend_a, states, actions, active, t, G, own_r, hp, gamma, credit,
    last_step, terminal,
):
    alpha = hp[HP_ALPHA]
    M = active.shape[1]
    for i in range(M):
        if active[t, i] and pend_s[i] >= 0:
            ps = pend_s[i]
            pa = pend_a[i]
            target = R[i, ps, pa] + gamma[i] * Q[i, states[t, i], actions[t, i]]
            Q[i, ps, pa] += alpha * (target - Q[i, ps, pa])
            pend_s[i] = -1
            pend_a[i] = -1
    _row_credit(R, P, C, states, actions, active, t, G, own_r, hp, credit)
    for i in range(M):
        if active[t, i]:
            s = states[t, i]
            a = actions[t, i]
            if gamma[i] == 0.0 or (last_step and terminal):
                Q[i, s, a] += alpha * (R[i, s, a] - Q[i, s, a])
            else:
                pend_s[i] = s
                pend_a[i] = a


@njit(cache=True)
def learn_step(
    Q, R, P, C, pend_s, pend_a, states, actions, active, G, own_r, hp, gamma, credit,
    last_step, terminal,
):
    """Learn from one step's outcome: pending SARSA, credit assignment, new pending.

    ``terminal``: this step's end, when ``last_step``, is a terminal state (no
    bootstrap term). A time-out leaves the step pending for :func:`timeout_update`.
    """
    M = active.shape[0]
    _row_learn(
        Q, R, P, C, pend_s, pend_a, states.reshape((1, M)), actions.reshape((1, M)),
        active.reshape((1, M)), 0, G, own_r.reshape((1, M)), hp, gamma, credit, last_step,
        terminal,
    )


@njit(cache=True)
def timeout_update(Q, R, pend_s, pend_a, next_states, active, n_actions, hp, gamma):
    """Complete the pending transitions of an episode that timed out (Pardo et al. 2018).

    Each active module's pending ``(s, a)`` (the episode's last step) gets the
    SARSA update with the bootstrap value of the observed final state
    ``s' = next_states[i]``: ``Q += alpha * (rhat(s, a) + gamma * max_a' Q(s', a') - Q)``.
    The maximum stands in for the next action, which the agent never takes.
    """
    alpha = hp[HP_ALPHA]
    for i in range(active.shape[0]):
        if active[i] and pend_s[i] >= 0:
            ps = pend_s[i]
            pa = pend_a[i]
            s2 = next_states[i]
            best = Q[i, s2, 0]
            for a in range(1, n_actions[i]):
                if Q[i, s2, a] > best:
                    best = Q[i, s2, a]
            target = R[i, ps, pa] + gamma[i] * best
            Q[i, ps, pa] += alpha * (target - Q[i, ps, pa])
            pend_s[i] = -1
            pend_a[i] = -1


@njit(cache=True)
def schedule_softmax(V, n_choose, temp, rng, out):
    """Choose ``n_choose`` modules without replacement by softmax over ``V / temp``.

    Eq. 13, sampled sequentially: one ``rng.random()`` draw per chosen module.
    """
    M = V.shape[0]
    for i in range(M):
        out[i] = False
    weights = np.empty(M)
    for _ in range(min(n_choose, M)):
        m = -np.inf
        for i in range(M):
            if not out[i] and V[i] / temp > m:
                m = V[i] / temp
        total = 0.0
        for i in range(M):
            weights[i] = 0.0 if out[i] else np.exp(V[i] / temp - m)
            total += weights[i]
        u = rng.random() * total
        c = 0.0
        pick = -1
        for i in range(M):
            if not out[i]:
                pick = i
                c += weights[i]
                if u < c:
                    break
        out[pick] = True


@njit(cache=True)
def initial_values(Q, states, n_actions):
    """V_i(s_i) = max_a Q_i(s_i, a) for every module (the scheduler's input)."""
    M = states.shape[0]
    V = np.empty(M)
    for i in range(M):
        s = states[i]
        best = Q[i, s, 0]
        for a in range(1, n_actions[i]):
            if Q[i, s, a] > best:
                best = Q[i, s, a]
        V[i] = best
    return V


@njit(cache=True)
def replay_loglik(
    hp, gamma, credit, terminal, reset_each, shared, n_actions, S, A, kalman_n,
    episode, active, states, actions, reward, own_r, logp_out,
):
    """Log-likelihood of one subject's actions, replaying the agent's learning.

    The agent learns along the observed states, actions and rewards; each
    step's action log-probability is written to ``logp_out`` and summed.
    """
    T, M = active.shape
    Q, R, P, C, pend_s, pend_a, work = replay_state(M, S, A, kalman_n)
    init_state(Q, R, P, C, pend_s, pend_a, hp, credit)
    total = 0.0
    for t in range(T):
        if t > 0 and reset_each and episode[t] != episode[t - 1]:
            init_state(Q, R, P, C, pend_s, pend_a, hp, credit)
        last = t == T - 1 or episode[t + 1] != episode[t]
        lp = _row_logprob(Q, states, actions, active, t, n_actions, hp[HP_TAU], shared, work)
        logp_out[t] = lp
        total += lp
        _row_learn(
            Q, R, P, C, pend_s, pend_a, states, actions, active, t, reward[t], own_r, hp,
            gamma, credit, last, terminal,
        )
    return total


@njit(cache=True)
def replay_loglik_batch(
    HP, GAMMA, credit, terminal, reset_each, shared, n_actions, S, A, kalman_n,
    episode, active, states, actions, reward, own_r,
):
    """:func:`replay_loglik` for K parameter rows at once (parallel over rows)."""
    K = HP.shape[0]
    out = np.empty(K)
    for k in range(K):
        logp = np.empty(episode.shape[0])
        out[k] = replay_loglik(
            HP[k], GAMMA[k], credit, terminal, reset_each, shared, n_actions, S, A, kalman_n,
            episode, active, states, actions, reward, own_r, logp,
        )
    return out
