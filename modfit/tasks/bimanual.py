"""Simultaneous two-hand choice with drifting payoffs (Gershman, Pesaran & Daw 2009).

After Gershman, Pesaran & Daw (2009), "Human reinforcement learning
subdivides structured action spaces by learning effector-specific values",
J. Neurosci. 29:13524. On each trial both hands choose at once, each between
its own two options (modules ``left`` and ``right``, 1 state and 2 actions
each, separate actions). Each of the four options pays 1 with probability
``p``; every trial each ``p`` takes a Gaussian random-walk step of s.d.
``drift_sd``, reflected into ``[p_low, p_high]``. One session of
``n_trials`` trials is one episode; every ``reset`` draws new initial
probabilities uniformly in the bounds.

``feedback="separate"``: the learner may see each hand's payoff
(``info["module_rewards"]``). ``feedback="summed"``: only the total ``G``
is shown; ``info["module_rewards"]`` still holds the truth for logging, and
a learner in this condition must not read it. ``G`` is the sum in both.

``info["raw"]`` holds the four probabilities that generated the step's
payoffs (``p_left0, p_left1, p_right0, p_right1``; at reset: the first
trial's).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from modfit.agent.spec import ModuleSpec
from modfit.kernels.tasks import payoff as payoff_kernels
from modfit.tasks.bandit import PAYOFF_KERNELS, check_walk
from modfit.tasks.base import ModularTask, check_choice, check_range

OPTION_NAMES = ("p_left0", "p_left1", "p_right0", "p_right1")


class BimanualTask(ModularTask):
    """Two hands choosing simultaneously, each between two drifting options.

    Parameters
    ----------
    n_trials : int
        Trials per session (``episode_len``); modfit default 300.
    drift_sd : float
        S.d. of each probability's random-walk step per trial; modfit
        default 0.025.
    p_low, p_high : float
        Reflecting bounds and the range of the initial uniform draw; modfit
        defaults 0.25 and 0.75.
    feedback : {"separate", "summed"}
        Whether the learner sees each hand's payoff or only their sum.
    """

    metadata: dict[str, Any] = {
        "default_model": "bimanual-decomposed",  # simulated unless a model is named
        "render_modes": [],
        "paper": "Gershman, Pesaran & Daw (2009) J. Neurosci. 29:13524",
        "chapter_settings": {
            "hands": 2,
            "options_per_hand": 2,
            "payoff": "Bernoulli, probabilities drifting as a Gaussian random walk",
            "feedback": "separate or summed (the paper's two conditions)",
        },
        "modfit_defaults": {
            "n_trials": 300,
            "drift_sd": 0.025,
            "p_low": 0.25,
            "p_high": 0.75,
            "initial_probs": "uniform in [p_low, p_high] at each session",
            "reflection": "mirror at each bound",
            "gamma": 0.0,
        },
    }
    shared_actions = False
    gamma = 0.0
    kernels = PAYOFF_KERNELS
    raw_state_fields = tuple((name, "f") for name in OPTION_NAMES)
    raw_step_fields = payoff_kernels.RAW_STEP

    def __init__(
        self,
        n_trials: int = 300,
        drift_sd: float = 0.025,
        p_low: float = 0.25,
        p_high: float = 0.75,
        feedback: str = "separate",
    ) -> None:
        super().__init__()
        check_range("n_trials", n_trials, 1, 10**9, integer=True)
        check_walk(drift_sd, p_low, p_high)
        check_choice("feedback", feedback, ("separate", "summed"))
        self.episode_len = int(n_trials)
        self.drift_sd = float(drift_sd)
        self.p_low = float(p_low)
        self.p_high = float(p_high)
        self.feedback = feedback
        self.settings = {
            "n_trials": self.episode_len,
            "drift_sd": self.drift_sd,
            "p_low": self.p_low,
            "p_high": self.p_high,
            "feedback": self.feedback,
        }
        self.modules = (ModuleSpec("left", 1, 2), ModuleSpec("right", 1, 2))
        self._p = np.zeros(4, dtype=np.float64)
        # hand j's option a is option 2 * j + a
        self._world = (
            self._p, np.array([0, 2], dtype=np.int64),
            np.array([self.drift_sd, self.p_low, self.p_high]),
        )

    @property
    def n_trials(self) -> int:
        """Trials per session (``episode_len``)."""
        return self.episode_len

    @property
    def p(self) -> np.ndarray:
        """The current probabilities ``[left0, left1, right0, right1]`` (a copy)."""
        return self._p.copy()

    def _reset_world(self, restart: bool) -> None:
        rng = self.np_random
        assert rng is not None
        self._p[:] = rng.uniform(self.p_low, self.p_high, size=4)

    def _relevant(self) -> np.ndarray:
        return np.ones(2, dtype=bool)

    def _given_active(self) -> np.ndarray:
        return np.ones(2, dtype=bool)

    def module_mdp(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Hand ``i``'s one-state MDP at the current probabilities.

        The probabilities drift, so this is the MDP of the current trial only.

        Returns
        -------
        P : float64 [1, 2, 1]
        R : float64 [1, 2]
            The hand's two current payoff probabilities.
        """
        if i not in (0, 1):
            raise ValueError(f"module_mdp: module index {i} out of range 0..1")
        return np.ones((1, 2, 1)), self._p[None, 2 * i : 2 * i + 2].copy()
