"""Every choice's probabilities in a learner's replay: the one-step-ahead predictive.

The likelihood replay (:func:`modfit.kernels.agent.replay_loglik`) scores only the
observed action of each step. A posterior predictive check needs the whole softmax
(eq. 10) at each step: the probability of every action the subject could have taken
next, given the history it actually had. :func:`replay_choice_probs` is that replay:
the same learning step (``_row_learn``) along the observed states, actions and
rewards, writing each step's softmax over every action instead of one log-probability.

Output convention: ``probs_out[t, c, a]`` for chooser ``c``: with a shared action
space one chooser per step (``c = 0``, the summed values of the active modules);
with separate actions one per module, NaN for an inactive module and for actions
``a >= n_actions[c]``. The plain-Python reference is
:func:`modfit.kernels.reference.agent_predictive.reference_choice_probs`.
"""

from __future__ import annotations

import numpy as np

from modfit.agent.config import HP_TAU
from modfit.kernels.agent import _row_learn, init_state, replay_state, shared_utilities
from modfit.kernels.jit import njit


@njit(cache=True, inline="always")
def _softmax_into(work, n, out_row):
    top = -np.inf
    for a in range(n):
        if work[a] > top:
            top = work[a]
    z = 0.0
    for a in range(n):
        out_row[a] = np.exp(work[a] - top)
        z += out_row[a]
    for a in range(n):
        out_row[a] /= z


@njit(cache=True, inline="always")
def _row_probs(Q, states, active, t, n_actions, tau, shared, work, probs_out):
    """Softmax probabilities of row ``t``'s choice(s) (eq. 10) into ``probs_out[t]``."""
    M = active.shape[1]
    probs_out[t, :, :] = np.nan
    if shared:
        first = shared_utilities(Q, states, active, t, n_actions, tau, work)
        if first >= 0:
            _softmax_into(work, n_actions[first], probs_out[t, 0])
        return
    for i in range(M):
        if active[t, i]:
            s = states[t, i]
            n = n_actions[i]
            for a in range(n):
                work[a] = Q[i, s, a] / tau
            _softmax_into(work, n, probs_out[t, i])


@njit(cache=True, nogil=True)
def replay_choice_probs(
    hp, gamma, credit, terminal, reset_each, shared, n_actions, S, A, kalman_n,
    episode, active, states, actions, reward, own_r, probs_out,
):
    """Each step's choice probabilities, replaying the agent's learning on the data.

    Arguments as :func:`modfit.kernels.agent.replay_loglik`, with ``probs_out``
    ``[T, C, A]`` (``C = 1`` with shared actions, else ``M``) in place of
    ``logp_out``. The probabilities at step ``t`` depend on steps ``< t`` only.
    """
    T, M = active.shape
    Q, R, P, C, pend_s, pend_a, work = replay_state(M, S, A, kalman_n)
    init_state(Q, R, P, C, pend_s, pend_a, hp, credit)
    for t in range(T):
        if t > 0 and reset_each and episode[t] != episode[t - 1]:
            init_state(Q, R, P, C, pend_s, pend_a, hp, credit)
        last = t == T - 1 or episode[t + 1] != episode[t]
        _row_probs(Q, states, active, t, n_actions, hp[HP_TAU], shared, work, probs_out)
        _row_learn(
            Q, R, P, C, pend_s, pend_a, states, actions, active, t, reward[t], own_r, hp,
            gamma, credit, last, terminal,
        )


@njit(cache=True, nogil=True)
def replay_choice_probs_batch(
    HP, GAMMA, credit, terminal, reset_each, shared, n_actions, S, A, kalman_n,
    episode, active, states, actions, reward, own_r, probs_out,
):
    """:func:`replay_choice_probs` for K parameter rows; ``probs_out`` is ``[K, T, C, A]``."""
    for k in range(HP.shape[0]):
        replay_choice_probs(
            HP[k], GAMMA[k], credit, terminal, reset_each, shared, n_actions, S, A, kalman_n,
            episode, active, states, actions, reward, own_r, probs_out[k],
        )
