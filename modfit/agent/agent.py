"""The learning modular agent: its tables and the compiled steps that update them."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from modfit.agent.config import HP_TAU, AgentConfig
from modfit.agent.spec import ModuleSpec
from modfit.errors import ModelSpecError
from modfit.kernels import agent as kernels

KALMAN_MAX_ENTRIES = 6000


def table_shape(modules: Sequence[ModuleSpec]) -> tuple[int, int, int]:
    """``(M, S, A)``: module count and the largest state and action counts."""
    return (
        len(modules),
        max(m.n_states for m in modules),
        max(m.n_actions for m in modules),
    )


def kalman_size(modules: Sequence[ModuleSpec], credit: str) -> int:
    """Side of the full Kalman covariance (1 when the rule is not ``kalman``)."""
    if credit != "kalman":
        return 1
    M, S, A = table_shape(modules)
    n = M * S * A
    if n > KALMAN_MAX_ENTRIES:
        raise ModelSpecError(
            f"the full Kalman filter needs a {n} x {n} covariance for these modules; "
            f"it is supported up to {KALMAN_MAX_ENTRIES} reward entries (use credit='variance')"
        )
    return n


class ModularAgent:
    """Tabular modules acting through one body and learning from one summed reward.

    Parameters
    ----------
    config : AgentConfig
        Learning rates, temperature, discounts, credit rule, scheduler.
    modules : sequence of ModuleSpec
        The modules' state and action counts.
    shared_actions : bool
        One action for the agent (eq. 10) or one per module.

    Attributes
    ----------
    Q, R, P : ndarray [M, S, A]
        Action values, reward estimates (``rhat``) and their variances.
    """

    def __init__(self, config: AgentConfig, modules: Sequence[ModuleSpec], shared_actions: bool):
        self.config = config
        self.modules = tuple(modules)
        self.shared = bool(shared_actions)
        if self.shared and len({m.n_actions for m in self.modules}) != 1:
            raise ModelSpecError("modules of a shared action space must have equal n_actions")
        self.M, self.S, self.A = table_shape(self.modules)
        self.n_actions = np.array([m.n_actions for m in self.modules], dtype=np.int64)
        self.n_states = np.array([m.n_states for m in self.modules], dtype=np.int64)
        self.hp = config.packed()
        self.gamma = config.gammas(self.M)
        self.credit = config.credit_code
        self.terminal = bool(config.terminal_code)
        self.timeout = config.timeout
        n = kalman_size(self.modules, config.credit)
        self.Q = np.empty((self.M, self.S, self.A))
        self.R = np.empty_like(self.Q)
        self.P = np.empty_like(self.Q)
        self.C = np.empty((n, n))
        self.pend_s = np.empty(self.M, dtype=np.int64)
        self.pend_a = np.empty(self.M, dtype=np.int64)
        self._work = np.empty(self.A)
        self._actions = np.empty(self.M, dtype=np.int64)
        self._nan_rewards = np.full(self.M, np.nan)
        self.reset()

    def reset(self) -> None:
        """Initial values everywhere, nothing pending."""
        kernels.init_state(
            self.Q, self.R, self.P, self.C, self.pend_s, self.pend_a, self.hp, self.credit
        )

    def scheduler_temperature(self, episode: int, n_episodes: int) -> float:
        """T of eq. 13, annealed geometrically from start to end.

        Over ``config.sched_anneal_episodes`` episodes (then held at the end
        value), or over the whole run of ``n_episodes`` when that is None.
        """
        c = self.config
        length = n_episodes if c.sched_anneal_episodes is None else int(c.sched_anneal_episodes)
        if length <= 1:
            return c.sched_temp_start if episode < 1 else c.sched_temp_end
        frac = min(1.0, episode / (length - 1))
        return float(c.sched_temp_start * (c.sched_temp_end / c.sched_temp_start) ** frac)

    def begin_episode(self, obs, info: dict, episode: int, n_episodes: int, rng) -> np.ndarray:
        """Choose the episode's active modules (MODEL.md 3) and return the mask."""
        c = self.config
        if c.reset_each_episode and episode > 0:
            self.reset()
        states = np.asarray(obs, dtype=np.int64)
        if c.scheduler == "given":
            given = info.get("given_active")
            mask = info["relevant"] if given is None else given
            return np.asarray(mask, dtype=bool).copy()
        if c.scheduler == "oracle":
            return np.asarray(info["relevant"], dtype=bool).copy()
        n = c.n_active or int(np.sum(info["relevant"]))
        mask = np.zeros(self.M, dtype=bool)
        if c.scheduler == "random":
            kernels.schedule_softmax(np.zeros(self.M), n, 1.0, rng, mask)
        else:
            V = kernels.initial_values(self.Q, states, self.n_actions)
            temp = self.scheduler_temperature(episode, n_episodes)
            kernels.schedule_softmax(V, n, temp, rng, mask)
        return mask

    def act(self, obs, active, rng) -> tuple[np.ndarray, float]:
        """Sample the step's action(s) (eq. 10); return them and their log-probability."""
        logp = kernels.act(
            self.Q, np.asarray(obs, dtype=np.int64), active, self.n_actions,
            self.hp[HP_TAU], self.shared, rng, self._actions, self._work,
        )
        return self._actions.copy(), logp

    def learn(
        self,
        obs,
        actions,
        active,
        G: float,
        own_rewards=None,
        last_step: bool = False,
        next_obs: np.ndarray | Sequence[int] | None = None,
    ) -> None:
        """Learn from the step's outcome (eqs. 14-20, 17-18).

        ``next_obs``: under ``episode_end="timeout"``, the observed final
        state of an episode that ended at its step limit (its last
        transitions bootstrap on it); None at a terminal state of the task.
        Other rules ignore it.
        """
        own = self._nan_rewards if own_rewards is None else np.asarray(own_rewards, float)
        last_step = bool(last_step)
        bootstrap = self.timeout and last_step and next_obs is not None
        ends_here = self.terminal or (self.timeout and last_step and next_obs is None)
        kernels.learn_step(
            self.Q, self.R, self.P, self.C, self.pend_s, self.pend_a,
            np.asarray(obs, dtype=np.int64), actions, active, float(G), own, self.hp,
            self.gamma, self.credit, last_step, ends_here,
        )
        if bootstrap:
            kernels.timeout_update(
                self.Q, self.R, self.pend_s, self.pend_a,
                np.asarray(next_obs, dtype=np.int64), active, self.n_actions, self.hp,
                self.gamma,
            )

    def values(self) -> list[np.ndarray]:
        """Each module's Q table, cut to its own state and action counts."""
        return [self.Q[i, : m.n_states, : m.n_actions].copy() for i, m in enumerate(self.modules)]

    def reward_estimates(self) -> list[np.ndarray]:
        """Each module's reward-estimate table ``rhat_i(s, a)``."""
        return [self.R[i, : m.n_states, : m.n_actions].copy() for i, m in enumerate(self.modules)]
