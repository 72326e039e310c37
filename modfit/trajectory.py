"""One simulated subject's steps, as every simulator returns them."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from modfit.agent.spec import ReplayData


@dataclass
class Trajectory:
    """One simulated subject: the steps, in the task's view of the modules.

    Attributes
    ----------
    data : ReplayData
        Episodes, active sets, states, actions, rewards (per-module truth).
    logp : ndarray [T]
        Log-probability of each step's action(s) when it was chosen.
    raw : dict of ndarray [T]
        Raw task fields (``info["raw"]``) per step.
    agent : optional
        The learning agent after the run (its tables); ``None`` for models
        that do not learn.
    """

    data: ReplayData
    logp: np.ndarray
    raw: dict = field(default_factory=dict)
    agent: Any = None
