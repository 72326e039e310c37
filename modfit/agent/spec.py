"""Plain data shared by every layer: module specifications and step arrays."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ModuleSpec:
    """One module: a small MDP learner with its own state and action space.

    Parameters
    ----------
    name : str
        Identifier used in logs and parameter names (``w_<name>``).
    n_states : int
        Number of discrete states of the module's own view of the world.
    n_actions : int
        Number of actions (the agent's shared count for shared actions).
    """

    name: str
    n_states: int
    n_actions: int

    def __post_init__(self) -> None:
        if not self.name or not self.name.replace("_", "").isalnum():
            raise ValueError(f"module name {self.name!r}: expected letters, digits and '_'")
        if int(self.n_states) < 1 or int(self.n_actions) < 1:
            raise ValueError(
                f"module {self.name!r}: n_states and n_actions must be >= 1, "
                f"got {self.n_states} and {self.n_actions}"
            )


def index_within_runs(starts: np.ndarray) -> np.ndarray:
    """Position of each element within its run, runs beginning where ``starts`` is True.

    ``index_within_runs([True, False, False, True, False])`` is ``[0, 1, 2, 0, 1]``
    (the ``step`` of each row within its episode). ``starts[0]`` must be True.
    """
    starts = np.asarray(starts, dtype=bool)
    idx = np.arange(starts.shape[0])
    return idx - np.maximum.accumulate(np.where(starts, idx, 0))


@dataclass
class ReplayData:
    """One subject's steps as the arrays every kernel reads.

    Attributes
    ----------
    episode : int64 [T]
        Episode index of each step, non-decreasing.
    active : bool [T, M]
        Active modules, constant inside an episode.
    states : int64 [T, M]
        Each active module's state; -1 where inactive.
    actions : int64 [T, M]
        Each active module's action; -1 where inactive. With a shared action
        space every active module holds the same action.
    reward : float64 [T]
        The global reward ``G_t``.
    module_rewards : float64 [T, M]
        Each module's own reward where the task gives it; NaN elsewhere.
    """

    episode: np.ndarray
    active: np.ndarray
    states: np.ndarray
    actions: np.ndarray
    reward: np.ndarray
    module_rewards: np.ndarray

    @property
    def n_steps(self) -> int:
        return int(self.episode.shape[0])

    @property
    def n_modules(self) -> int:
        return int(self.active.shape[1])

    def episode_starts(self) -> np.ndarray:
        """Boolean [T]: True at the first step of each episode."""
        starts = np.ones(self.n_steps, dtype=bool)
        starts[1:] = self.episode[1:] != self.episode[:-1]
        return starts
