"""A k-armed Bernoulli bandit with drifting payoff probabilities (one module).

Each arm pays 1 with probability ``p``; every trial each ``p`` takes a
Gaussian random-walk step of s.d. ``drift_sd``, reflected into
``[p_low, p_high]``. With ``drift_sd=0`` the probabilities stay fixed. A
block of ``n_trials`` trials is one episode; every ``reset`` starts a block
with probabilities ``probs`` (if given) or drawn uniformly in the bounds.

Useful for the single-module Q-learner; the drift kernels
(:mod:`modfit.kernels.tasks.payoff`) are shared with the bimanual task.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from modfit.agent.spec import ModuleSpec
from modfit.kernels.tasks import payoff as payoff_kernels
from modfit.kernels.tasks.payoff import drift_payoff_step, reflect
from modfit.tasks.base import ModularTask, TaskKernels, TaskSettingError, check_range

__all__ = ["PAYOFF_KERNELS", "BanditTask", "check_walk", "drift_payoff_step", "reflect"]

#: The compiled kernels of drifting payoffs (shared with the bimanual task).
PAYOFF_KERNELS = TaskKernels.of(payoff_kernels)


def check_walk(drift_sd: float, p_low: float, p_high: float) -> None:
    """Check the random-walk settings shared by the bandit and bimanual tasks."""
    check_range("drift_sd", drift_sd, 0.0, 1.0)
    check_range("p_low", p_low, 0.0, 1.0)
    check_range("p_high", p_high, p_low, 1.0)


class BanditTask(ModularTask):
    """A k-armed Bernoulli bandit: one module ``choice`` with 1 state, k actions.

    Parameters
    ----------
    n_arms : int
        Number of arms ``k``; default 2.
    n_trials : int
        Trials per block (episode); default 100.
    drift_sd : float
        S.d. of each probability's random-walk step per trial; default 0.025.
    p_low, p_high : float
        Reflecting bounds of the walk (and of the uniform initial draw);
        default 0.25 and 0.75.
    probs : sequence of float, optional
        Probabilities at the start of every block instead of a uniform draw;
        with ``drift_sd=0`` a fixed-probability bandit.

    Notes
    -----
    All defaults are modfit's (no source paper fixes them). ``shared_actions``
    is True: ``step`` takes the chosen arm as an int.
    """

    metadata: dict[str, Any] = {
        "default_model": "bandit",  # simulated unless a model is named
        "render_modes": [],
        "paper": "k-armed Bernoulli bandit with restless (drifting) arms",
        "chapter_settings": {},
        "modfit_defaults": {
            "n_arms": 2,
            "n_trials": 100,
            "drift_sd": 0.025,
            "p_low": 0.25,
            "p_high": 0.75,
            "probs": "None: uniform in [p_low, p_high] at each block",
            "gamma": 0.0,
        },
    }
    shared_actions = True
    feedback = "separate"
    gamma = 0.0
    kernels = PAYOFF_KERNELS
    raw_step_fields = payoff_kernels.RAW_STEP

    def __init__(
        self,
        n_arms: int = 2,
        n_trials: int = 100,
        drift_sd: float = 0.025,
        p_low: float = 0.25,
        p_high: float = 0.75,
        probs: Sequence[float] | None = None,
    ) -> None:
        super().__init__()
        check_range("n_arms", n_arms, 2, 10_000, integer=True)
        check_range("n_trials", n_trials, 1, 10**9, integer=True)
        check_walk(drift_sd, p_low, p_high)
        self.n_arms = int(n_arms)
        self.episode_len = int(n_trials)
        self.drift_sd = float(drift_sd)
        self.p_low = float(p_low)
        self.p_high = float(p_high)
        self.probs = None if probs is None else tuple(float(p) for p in probs)
        if self.probs is not None:
            if len(self.probs) != self.n_arms:
                raise TaskSettingError(
                    f"setting probs={list(self.probs)}: expected {self.n_arms} probabilities"
                )
            lo, hi = (self.p_low, self.p_high) if self.drift_sd > 0 else (0.0, 1.0)
            if not all(lo <= p <= hi for p in self.probs):
                raise TaskSettingError(
                    f"setting probs={list(self.probs)}: expected values in [{lo}, {hi}]"
                )
        self.settings = {
            "n_arms": self.n_arms,
            "n_trials": self.episode_len,
            "drift_sd": self.drift_sd,
            "p_low": self.p_low,
            "p_high": self.p_high,
            "probs": None if self.probs is None else list(self.probs),
        }
        self.modules = (ModuleSpec("choice", 1, self.n_arms),)
        self._p = np.zeros(self.n_arms, dtype=np.float64)
        self._world = (
            self._p, np.zeros(1, dtype=np.int64),
            np.array([self.drift_sd, self.p_low, self.p_high]),
        )
        self.raw_state_fields = tuple((f"p{i}", "f") for i in range(self.n_arms))

    @property
    def n_trials(self) -> int:
        """Trials per block (``episode_len``)."""
        return self.episode_len

    @property
    def p(self) -> np.ndarray:
        """The current payoff probabilities (a copy)."""
        return self._p.copy()

    def _reset_world(self, restart: bool) -> None:
        rng = self.np_random
        assert rng is not None
        if self.probs is not None:
            self._p[:] = self.probs
        else:
            self._p[:] = rng.uniform(self.p_low, self.p_high, size=self.n_arms)

    def _relevant(self) -> np.ndarray:
        return np.ones(1, dtype=bool)

    def _given_active(self) -> np.ndarray:
        return np.ones(1, dtype=bool)

    def module_mdp(self, i: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """The one-state MDP at the current probabilities: ``P`` ones, ``R[0] = p``.

        The probabilities drift, so this is the MDP of the current trial only.
        """
        if i != 0:
            raise ValueError(f"module_mdp: module index {i} out of range 0..0")
        return np.ones((1, self.n_arms, 1)), self._p[None, :].copy()
