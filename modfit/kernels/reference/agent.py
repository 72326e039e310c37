"""Plain-Python reference of the modular agent: the equations, written to be read.

Each function mirrors a compiled kernel of :mod:`modfit.kernels.agent`, step for
step and random draw for random draw, without numba and without the packed
arrays: module tables are separate arrays held in lists, and the equations keep
the chapter's numbers. Tests compare the two value for value.
"""

from __future__ import annotations

import math

import numpy as np

from modfit.agent.config import AgentConfig
from modfit.kernels.reference import dual

#: The agent's numeric settings; ``ReferenceAgent(numbers=...)`` may replace any of them.
NUMBERS = ("alpha", "beta", "tau", "gamma", "sigma_obs2", "q", "p0", "q0", "r0")


class ReferenceAgent:
    """The learning modular agent (MODEL.md 2-5), one readable step at a time.

    Parameters
    ----------
    config : AgentConfig
        The agent's settings.
    n_states, n_actions : sequence of int
        Each module's state and action counts.
    shared : bool
        Shared action space (eq. 10) or separate action spaces.
    numbers : dict, optional
        Values replacing the config's numeric settings (``NUMBERS``), e.g.
        :class:`~modfit.kernels.reference.dual.Dual` numbers to differentiate
        the likelihood (``gamma`` then applies to every module).
    """

    def __init__(self, config: AgentConfig, n_states, n_actions, shared: bool, numbers=None):
        self.config = config
        self.n_states = [int(s) for s in n_states]
        self.n_actions = [int(a) for a in n_actions]
        self.shared = shared
        self.M = len(self.n_states)
        self.num = {name: getattr(config, name) for name in NUMBERS}
        self.num.update(numbers or {})
        if numbers and "gamma" in numbers:
            self.gamma = [numbers["gamma"]] * self.M
        else:
            self.gamma = list(config.gammas(self.M))
        plain = all(isinstance(v, (int, float)) for v in (numbers or {}).values())
        self._dtype = float if plain else object
        self.reset()

    def _table(self, value) -> list[np.ndarray]:
        return [
            np.full((s, a), value, dtype=self._dtype)
            for s, a in zip(self.n_states, self.n_actions, strict=True)
        ]

    def reset(self) -> None:
        c = self.config
        self.Q = self._table(self.num["q0"])
        self.rhat = self._table(self.num["r0"])
        self.var = self._table(self.num["p0"])
        self.entries = [
            (i, s, a)
            for i in range(self.M)
            for s in range(self.n_states[i])
            for a in range(self.n_actions[i])
        ]
        if c.credit == "kalman":
            self.cov = np.eye(len(self.entries)) * c.p0
        self.pending: list[tuple[int, int] | None] = [None] * self.M

    # eq. 10 -----------------------------------------------------------------
    def action_utilities(self, states, active) -> list[list[float]]:
        """Per active module (separate) or once (shared): the softmax's utilities ``Q / tau``."""
        tau = self.num["tau"]
        if self.shared:
            mods = [i for i in range(self.M) if active[i]]
            n = self.n_actions[mods[0]]
            return [[sum(self.Q[i][states[i], a] for i in mods) / tau for a in range(n)]]
        return [[self.Q[i][states[i], a] / tau for a in range(self.n_actions[i])]
                for i in range(self.M) if active[i]]

    def action_probabilities(self, states, active) -> list[list[float]]:
        """Per active module (separate) or once (shared): softmax probabilities."""
        return [_softmax(u) for u in self.action_utilities(states, active)]

    def logprob(self, states, actions, active) -> float:
        """The actions' log-probability, as ``u - log sum exp u`` (no log of an underflowed
        probability)."""
        logp = [_log_softmax(u) for u in self.action_utilities(states, active)]
        if self.shared:
            first = next(i for i in range(self.M) if active[i])
            return logp[0][actions[first]]
        mods = [i for i in range(self.M) if active[i]]
        return sum(lp[actions[i]] for lp, i in zip(logp, mods, strict=True))

    def act(self, states, active, rng) -> tuple[np.ndarray, float]:
        """Sample the action(s): one ``rng.random()`` per softmax, as the kernel."""
        actions = np.full(self.M, -1, dtype=np.int64)
        probs = self.action_probabilities(states, active)
        mods = [i for i in range(self.M) if active[i]]
        if not mods:
            return actions, 0.0
        if self.shared:
            a = _draw(probs[0], rng.random())
            actions[mods] = a
            return actions, math.log(probs[0][a])
        logp = 0.0
        for p, i in zip(probs, mods, strict=True):
            a = _draw(p, rng.random())
            actions[i] = a
            logp += math.log(p[a])
        return actions, logp

    # eqs. 14-20 and 17-18 ------------------------------------------------------
    def learn(
        self, states, actions, active, G, own_rewards, last_step: bool, next_states=None
    ) -> None:
        """One step's learning. Under ``episode_end="timeout"``, ``next_states`` is
        the observed final state of an episode that ended at its step limit
        (None: it ended at a terminal state of the task)."""
        c = self.config
        alpha = self.num["alpha"]
        mods = [i for i in range(self.M) if active[i]]
        # SARSA for the previous transition: (s', a') are this step's.
        for i in mods:
            if self.pending[i] is not None:
                ps, pa = self.pending[i]
                dq = (
                    self.rhat[i][ps, pa]
                    + self.gamma[i] * self.Q[i][states[i], actions[i]]
                    - self.Q[i][ps, pa]
                )
                self.Q[i][ps, pa] += alpha * dq
                self.pending[i] = None
        self._credit(mods, states, actions, G, own_rewards)
        timed_out = last_step and c.episode_end == "timeout" and next_states is not None
        ends = last_step and (
            c.episode_end == "terminal" or (c.episode_end == "timeout" and next_states is None)
        )
        for i in mods:
            s, a = states[i], actions[i]
            if self.gamma[i] == 0.0 or ends:
                self.Q[i][s, a] += alpha * (self.rhat[i][s, a] - self.Q[i][s, a])
            elif timed_out:  # Pardo et al. (2018): bootstrap on the final state s'
                v_next = self.Q[i][next_states[i]].max()
                dq = self.rhat[i][s, a] + self.gamma[i] * v_next - self.Q[i][s, a]
                self.Q[i][s, a] += alpha * dq
            else:
                self.pending[i] = (s, a)

    def _credit(self, mods, states, actions, G, own_rewards) -> None:
        c = self.config
        beta, sigma_obs2, q = self.num["beta"], self.num["sigma_obs2"], self.num["q"]
        here = {i: (states[i], actions[i]) for i in mods}
        if c.credit in ("fixed", "variance"):
            delta = G - sum(self.rhat[i][here[i]] for i in mods)  # eq. 15
            total_var = sum(self.var[i][here[i]] for i in mods)
            for i in mods:
                if c.credit == "fixed":
                    self.rhat[i][here[i]] += beta * delta  # eqs. 14, 16
                else:
                    denom = total_var + sigma_obs2
                    b = self.var[i][here[i]] / denom if denom > 0 else 0.0  # eq. 20
                    self.rhat[i][here[i]] += b * delta
                    self.var[i][here[i]] = (1 - b) * self.var[i][here[i]] + q
        elif c.credit == "noise":
            for i in mods:
                self.rhat[i][here[i]] += beta * (G - self.rhat[i][here[i]])
        elif c.credit == "oracle":
            for i in mods:
                self.rhat[i][here[i]] += beta * (own_rewards[i] - self.rhat[i][here[i]])
        else:
            self._kalman(mods, here, G)

    def _kalman(self, mods, here, G) -> None:
        c = self.config
        r = np.array([self.rhat[i][s, a] for i, s, a in self.entries])
        h = np.zeros(len(self.entries))
        for i in mods:
            h[self.entries.index((i, *here[i]))] = 1.0
        ph = self.cov @ h
        s_innov = h @ ph + c.sigma_obs2
        if s_innov <= 0:
            return
        gain = ph / s_innov
        r = r + gain * (G - h @ r)
        self.cov = self.cov - np.outer(gain, ph)
        self.cov[np.diag_indices_from(self.cov)] += c.q * h
        for k, (i, s, a) in enumerate(self.entries):
            self.rhat[i][s, a] = r[k]

    # eq. 13 ------------------------------------------------------------------
    def initial_values(self, states) -> np.ndarray:
        return np.array([self.Q[i][states[i]].max() for i in range(self.M)])


def schedule_softmax(V, n_choose: int, temp: float, rng) -> np.ndarray:
    """Eq. 13: choose modules one at a time by softmax over V / T, without replacement."""
    chosen = np.zeros(len(V), dtype=bool)
    for _ in range(min(n_choose, len(V))):
        remaining = [i for i in range(len(V)) if not chosen[i]]
        top = max(V[i] / temp for i in remaining)
        weights = [math.exp(V[i] / temp - top) for i in remaining]
        u = rng.random() * sum(weights)
        acc = 0.0
        for i, w in zip(remaining, weights, strict=True):
            pick = i
            acc += w
            if u < acc:
                break
        chosen[pick] = True
    return chosen


def reference_loglik(
    config: AgentConfig, n_states, n_actions, shared: bool, data, numbers=None
):
    """Log-likelihood of a subject's actions (``ReplayData``), the slow, plain way.

    With ``numbers`` (see :class:`ReferenceAgent`) the result is of their type,
    e.g. a Dual holding the gradient.
    """
    agent = ReferenceAgent(config, n_states, n_actions, shared, numbers)
    total = 0.0
    T = data.n_steps
    for t in range(T):
        if t > 0 and config.reset_each_episode and data.episode[t] != data.episode[t - 1]:
            agent.reset()
        last = t == T - 1 or data.episode[t + 1] != data.episode[t]
        total += agent.logprob(data.states[t], data.actions[t], data.active[t])
        agent.learn(
            data.states[t],
            data.actions[t],
            data.active[t],
            data.reward[t],
            data.module_rewards[t],
            last,
        )
    return total


def _softmax(u: list) -> list:
    top = max(u)
    e = [dual.exp(x - top) for x in u]
    z = sum(e)
    return [x / z for x in e]


def _log_softmax(u: list) -> list:
    top = max(u)
    lse = top + dual.log(sum(dual.exp(x - top) for x in u))
    return [x - lse for x in u]


def _draw(p: list[float], u: float) -> int:
    acc = 0.0
    for a, pa in enumerate(p):
        acc += pa
        if u < acc:
            return a
    return len(p) - 1
