"""Helpers shared by the walker's tests."""

import dataclasses

import numpy as np


def later_samples_scrambled(trial, origin: int, seed: int = 3):
    """``trial`` with every sample after ``origin`` replaced: random positions and headings,
    and its targets and obstacles moved 70 m away (what a causal prediction must not see)."""
    rng = np.random.default_rng(seed)
    N = trial.n_samples
    later = np.arange(N) > origin
    far = np.array([[50.0, 50.0]])
    return dataclasses.replace(
        trial,
        xy=np.where(later[:, None], rng.normal(0.0, 3.0, trial.xy.shape), trial.xy),
        heading=np.where(later, rng.uniform(-180, 180, N), trial.heading),
        targets=tuple(far if t > origin else a for t, a in enumerate(trial.targets)),
        obstacles=tuple(far if t > origin else a for t, a in enumerate(trial.obstacles)))
