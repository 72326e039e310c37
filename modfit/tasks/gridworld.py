"""Ten independent gridworld agents sharing one summed reward (MODEL.md 7.1).

After Chang, Ho & Kaelbling (2004), with the component task of Sutton &
Barto (1998, example 3.5): each agent lives on its own 5x5 grid and moves
N/E/S/W. A move into the wall gives -1 and leaves the agent in place; every
other move gives 0, except from the two special cells, which send the agent
to their target cell for any action: A = (0, 1) -> A' = (4, 1) and
B = (0, 3) -> B' = (2, 3). Sutton & Barto pay 10 and 5; the chapter pays 20
and 10 (our defaults). Every ``episode_len`` steps a new subset of 3 to 7
agents is active (size uniform in 3..7, then members uniform); inactive
agents do not move and earn 0.

The task is one continuing task cut into episodes: agents keep their cells
across ``reset()`` calls. A ``reset(seed=...)`` (and the first reset, or
``options={"restart": True}``) places every agent on a uniformly random cell.

A state is a cell index ``row * 5 + col`` (row 0 is the top/north row).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from modfit.agent.spec import ModuleSpec
from modfit.kernels.tasks import gridworld as grid_kernels
from modfit.kernels.tasks.gridworld import MOVES, SIZE, grid_transition
from modfit.tasks.base import ModularTask, TaskKernels, TaskSettingError, check_range

__all__ = ["ACTION_NAMES", "MOVES", "N_CELLS", "SIZE", "GridworldTask", "cell", "grid_transition"]

N_CELLS = SIZE * SIZE
ACTION_NAMES = ("N", "E", "S", "W")


def cell(row: int, col: int) -> int:
    """Cell index of (row, col) on the 5x5 grid."""
    return row * SIZE + col


class GridworldTask(ModularTask):
    """Ten agents, each on its own 5x5 gridworld, with separate actions.

    Parameters
    ----------
    n_agents : int
        Number of agents (modules ``agent0 .. agent{n-1}``); chapter: 10.
    episode_len : int
        Steps per episode (one active subset each); chapter: 30.
    min_active, max_active : int
        Bounds of the active subset's size; chapter: 3 and 7.
    reward_a, reward_b : float
        Rewards of the special cells A and B; chapter: 20 and 10 (Sutton &
        Barto: 10 and 5).
    wall_penalty : float
        Reward of a move into the wall; chapter: -1.
    gamma : float
        Recommended module discount; chapter: 0.9.
    """

    metadata: dict[str, Any] = {
        "default_model": "modular",  # simulated unless a model is named
        "render_modes": [],
        "paper": (
            "Rothkopf & Ballard (2013) sec. 6.1, after Chang, Ho & Kaelbling (2004) and "
            "Sutton & Barto (1998) example 3.5"
        ),
        "chapter_settings": {
            "n_agents": 10,
            "grid": "5x5",
            "moves": "N/E/S/W",
            "wall_penalty": -1.0,
            "reward_a": 20.0,
            "reward_b": 10.0,
            "gamma": 0.9,
            "episode_len": 30,
            "min_active": 3,
            "max_active": 7,
        },
        "modfit_defaults": {
            "special_cells": "A=(0,1)->A'=(4,1), B=(0,3)->B'=(2,3) (Sutton & Barto fig. 3.5)",
            "subset": "size uniform in min_active..max_active, then members uniform",
            "continuing": "agents keep their cells across episodes; reset(seed) re-places them",
            "start_cells": "uniform over the 25 cells, independently per agent",
        },
    }
    shared_actions = False
    kernels = TaskKernels.of(grid_kernels)
    raw_state_fields = grid_kernels.RAW_STATE
    raw_step_fields = grid_kernels.RAW_STEP

    def __init__(
        self,
        n_agents: int = 10,
        episode_len: int = 30,
        min_active: int = 3,
        max_active: int = 7,
        reward_a: float = 20.0,
        reward_b: float = 10.0,
        wall_penalty: float = -1.0,
        gamma: float = 0.9,
    ) -> None:
        super().__init__()
        check_range("n_agents", n_agents, 1, 10_000, integer=True)
        check_range("episode_len", episode_len, 1, 10**9, integer=True)
        check_range("min_active", min_active, 0, n_agents, integer=True)
        check_range("max_active", max_active, 0, n_agents, integer=True)
        if max_active < min_active:
            raise TaskSettingError(
                f"settings min_active={min_active}, max_active={max_active}: "
                "expected min_active <= max_active"
            )
        check_range("gamma", gamma, 0.0, 0.999999)
        self.n_agents = int(n_agents)
        self.episode_len = int(episode_len)
        self.min_active = int(min_active)
        self.max_active = int(max_active)
        self.reward_a = float(reward_a)
        self.reward_b = float(reward_b)
        self.wall_penalty = float(wall_penalty)
        self.gamma = float(gamma)
        self.settings = {
            "n_agents": self.n_agents,
            "episode_len": self.episode_len,
            "min_active": self.min_active,
            "max_active": self.max_active,
            "reward_a": self.reward_a,
            "reward_b": self.reward_b,
            "wall_penalty": self.wall_penalty,
            "gamma": self.gamma,
        }
        self.modules = tuple(ModuleSpec(f"agent{i}", N_CELLS, 4) for i in range(self.n_agents))
        self.special_from = np.array([cell(0, 1), cell(0, 3)], dtype=np.int64)
        self.special_to = np.array([cell(4, 1), cell(2, 3)], dtype=np.int64)
        self.special_reward = np.array([self.reward_a, self.reward_b], dtype=np.float64)
        self._pos = np.zeros(self.n_agents, dtype=np.int64)
        self._given = np.zeros(self.n_agents, dtype=bool)
        self._world = (
            self._pos, self._given, self.special_from, self.special_to, self.special_reward,
            np.array([self.wall_penalty]),
        )

    # ------------------------------------------------------------- the world
    def _reset_world(self, restart: bool) -> None:
        rng = self.np_random
        assert rng is not None
        if restart:
            self._pos[:] = rng.integers(0, N_CELLS, size=self.n_agents)
        k = int(rng.integers(self.min_active, self.max_active + 1))
        members = rng.choice(self.n_agents, size=k, replace=False)
        self._given[:] = False
        self._given[members] = True

    def _relevant(self) -> np.ndarray:
        return self._given.copy()

    def _given_active(self) -> np.ndarray:
        return self._given.copy()

    # ------------------------------------------------------------ module MDP
    def module_mdp(self, i: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """One agent's own MDP (every agent has the same one).

        Parameters
        ----------
        i : int
            Module index (checked, otherwise unused).

        Returns
        -------
        P : float64 [25, 4, 25]
            Deterministic transitions.
        R : float64 [25, 4]
            Rewards (special cells, wall penalty, 0 elsewhere).
        """
        if not 0 <= i < self.n_agents:
            raise ValueError(f"module_mdp: module index {i} out of range 0..{self.n_agents - 1}")
        P = np.zeros((N_CELLS, 4, N_CELLS))
        R = np.zeros((N_CELLS, 4))
        pos = np.zeros(1, dtype=np.int64)
        rew = np.zeros(1)
        act = np.ones(1, dtype=bool)
        for s in range(N_CELLS):
            for a in range(4):
                pos[0] = s
                grid_transition(
                    pos,
                    np.array([a], dtype=np.int64),
                    act,
                    self.special_from,
                    self.special_to,
                    self.special_reward,
                    self.wall_penalty,
                    rew,
                )
                P[s, a, pos[0]] = 1.0
                R[s, a] = rew[0]
        return P, R
