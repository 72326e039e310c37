"""The data the expert models' likelihood reads: one subject's (or subject-condition's) steps.

Its own module so that the model (:mod:`modfit.models.expert`) and its likelihood
(:mod:`modfit.models.expert_likelihood`) both import it, and neither the other.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import pandas as pd


@dataclass
class ExpertData:
    """One subject's (or subject-condition's) steps as the expert kernels read them."""

    D: np.ndarray  # [T, M, A]
    active: np.ndarray  # [T, M] bool
    actions: np.ndarray  # [T] int64
    episode: np.ndarray  # [T] int64, 0.. within this data
    turns: np.ndarray  # [A] degrees
    modules: tuple[str, ...]
    instructed: np.ndarray  # [T, M] bool: the log's active sets
    subject: str = ""
    frame: pd.DataFrame | None = field(default=None, repr=False)
    # value-iteration variant: each module's state bin and its MDP ([M, S, A])
    tab_states: np.ndarray | None = field(default=None, repr=False)
    mdp_next: np.ndarray | None = field(default=None, repr=False)
    mdp_reach: np.ndarray | None = field(default=None, repr=False)
    mdp_terminal: np.ndarray | None = field(default=None, repr=False)
    # the likelihood's intermediates at their last parameters: fresh in every new
    # ExpertData (also from dataclasses.replace), not pickled; arrays are read-only once prepared
    cache: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    @property
    def n_obs(self) -> int:
        return int(self.actions.shape[0])

    def episode_index(self) -> np.ndarray:
        return self.episode

    def __getstate__(self) -> dict:
        return {**self.__dict__, "cache": {}}
