"""Foraging among foods and predators with one shared action (MODEL.md 7.2).

After Singh & Cohn (1998), as extended by the chapter: one agent on a 5x5
grid moves in the 8 compass directions (action 0 = N, then clockwise: NE,
E, SE, S, SW, W, NW); a move that would leave the grid leaves the agent in
place. There are 15 food types and 5 predator types (modules
``food0..food14``, ``predator0..predator4``); each episode holds 3 foods
and 1 predator drawn uniformly, placed with the agent on distinct random
cells.

Each step, in this order:

1. the agent moves;
2. on every ``predator_period``-th step of the episode (the 2nd, 4th, ...)
   each predator steps toward the agent: along the axis with the larger
   difference, or diagonally when both differences are equal;
3. a food on the agent's cell pays its module ``food_reward`` (1) and
   reappears on a uniformly random empty cell (not the agent's, not another
   object's);
4. a predator not on the agent's cell pays its module ``safe_reward``
   (0.5); one on the agent's cell (a collision) pays 0 and is moved to a
   uniformly random cell at Chebyshev distance >= ``predator_respawn_dist``
   (2) from the agent, not holding a food.

A present module's state is ``agent_cell * 25 + object_cell`` (625 states);
a module whose object is not in the episode observes the extra "absent"
state 625, so ``n_states = 626``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from modfit.agent.spec import ModuleSpec
from modfit.kernels.tasks import foraging as forage_kernels
from modfit.kernels.tasks.foraging import (
    ABSENT,
    MOVES,
    N_CELLS,
    N_PAIR_STATES,
    SIZE,
    chase,
    chebyshev,
    forage_transition,
    move_agent,
)
from modfit.tasks.base import ModularTask, TaskKernels, check_range

__all__ = [
    "ABSENT",
    "ACTION_NAMES",
    "MOVES",
    "N_CELLS",
    "N_PAIR_STATES",
    "SIZE",
    "ForagingTask",
    "chase",
    "chebyshev",
    "forage_transition",
    "move_agent",
]

ACTION_NAMES = ("N", "NE", "E", "SE", "S", "SW", "W", "NW")


class ForagingTask(ModularTask):
    """One agent foraging among foods and predators; modules share the action.

    Parameters
    ----------
    n_food_types, n_predator_types : int
        Module counts; chapter: 15 and 5.
    n_foods, n_predators : int
        Objects present per episode (types drawn uniformly without
        replacement); chapter: 3 and 1.
    episode_len : int
        Steps per episode; modfit default 40 (the chapter leaves it open).
    food_reward : float
        Reward of eating a food; chapter (Singh & Cohn): 1.
    safe_reward : float
        Reward of a step without collision with a predator; chapter: 0.5.
    predator_period : int
        The predators move on every ``predator_period``-th step; chapter: 2.
    predator_respawn_dist : int
        Chebyshev distance from the agent at which a predator reappears after
        a collision; modfit default 2.
    gamma : float
        Recommended module discount; modfit default 0.9 (the chapter's value
        for the gridworld; it gives none here).
    """

    metadata: dict[str, Any] = {
        "default_model": "modular",  # simulated unless a model is named
        "render_modes": [],
        "paper": "Rothkopf & Ballard (2013) sec. 6.2, after Singh & Cohn (1998)",
        "chapter_settings": {
            "grid": "5x5",
            "moves": "8 compass moves, off-grid moves stay",
            "n_food_types": 15,
            "n_predator_types": 5,
            "n_foods": 3,
            "n_predators": 1,
            "food_reward": 1.0,
            "safe_reward": 0.5,
            "predator_period": 2,
            "food_respawn": "random empty cell",
            "module_state": "(agent cell, object cell): 625 states",
        },
        "modfit_defaults": {
            "episode_len": 40,
            "absent_state": "one extra state (625) for a module whose object is absent",
            "predator_move": "along the larger axis difference, diagonal on ties",
            "predator_on_collision": "0 reward, moved to a random cell at distance >= 2",
            "predator_respawn_dist": 2,
            "placement": "agent and objects on distinct uniform cells at each reset",
            "gamma": 0.9,
            "module_mdp_predator": "moves with probability 1/predator_period each step",
        },
    }
    shared_actions = True
    kernels = TaskKernels.of(forage_kernels)
    raw_step_fields = forage_kernels.RAW_STEP

    def __init__(
        self,
        n_food_types: int = 15,
        n_predator_types: int = 5,
        n_foods: int = 3,
        n_predators: int = 1,
        episode_len: int = 40,
        food_reward: float = 1.0,
        safe_reward: float = 0.5,
        predator_period: int = 2,
        predator_respawn_dist: int = 2,
        gamma: float = 0.9,
    ) -> None:
        super().__init__()
        check_range("n_food_types", n_food_types, 0, 1000, integer=True)
        check_range("n_predator_types", n_predator_types, 0, 1000, integer=True)
        check_range("n_foods", n_foods, 0, n_food_types, integer=True)
        check_range("n_predators", n_predators, 0, n_predator_types, integer=True)
        check_range("n_foods + n_predators", n_foods + n_predators, 1, 15, integer=True)
        check_range("episode_len", episode_len, 1, 10**9, integer=True)
        check_range("predator_period", predator_period, 1, 10**6, integer=True)
        check_range("predator_respawn_dist", predator_respawn_dist, 0, 3, integer=True)
        check_range("gamma", gamma, 0.0, 0.999999)
        self.n_food_types = int(n_food_types)
        self.n_predator_types = int(n_predator_types)
        self.n_foods = int(n_foods)
        self.n_predators = int(n_predators)
        self.episode_len = int(episode_len)
        self.food_reward = float(food_reward)
        self.safe_reward = float(safe_reward)
        self.predator_period = int(predator_period)
        self.predator_respawn_dist = int(predator_respawn_dist)
        self.gamma = float(gamma)
        self.settings = {
            "n_food_types": self.n_food_types,
            "n_predator_types": self.n_predator_types,
            "n_foods": self.n_foods,
            "n_predators": self.n_predators,
            "episode_len": self.episode_len,
            "food_reward": self.food_reward,
            "safe_reward": self.safe_reward,
            "predator_period": self.predator_period,
            "predator_respawn_dist": self.predator_respawn_dist,
            "gamma": self.gamma,
        }
        self.modules = tuple(
            [ModuleSpec(f"food{i}", N_PAIR_STATES + 1, 8) for i in range(self.n_food_types)]
            + [
                ModuleSpec(f"predator{i}", N_PAIR_STATES + 1, 8)
                for i in range(self.n_predator_types)
            ]
        )
        k = self.n_foods + self.n_predators
        # agent cell, predator period, respawn distance
        self._ints = np.array([0, self.predator_period, self.predator_respawn_dist], np.int64)
        self._objects = np.zeros(k, dtype=np.int64)  # cells of the present objects
        self._object_module = np.zeros(k, dtype=np.int64)  # their module indices
        self._is_pred = np.array([False] * self.n_foods + [True] * self.n_predators)
        self._world = (
            self._ints, self._objects, self._is_pred, self._object_module,
            np.array([self.food_reward, self.safe_reward]),
        )
        self.raw_state_fields = forage_kernels.raw_state_fields(k)
        self._mdp_cache: dict[str, tuple[np.ndarray, np.ndarray]] = {}

    def is_predator(self, i: int) -> bool:
        """True when module ``i`` is a predator module."""
        return i >= self.n_food_types

    # ------------------------------------------------------------- the world
    def _reset_world(self, restart: bool) -> None:
        rng = self.np_random
        assert rng is not None
        foods = rng.choice(self.n_food_types, size=self.n_foods, replace=False)
        preds = self.n_food_types + rng.choice(
            self.n_predator_types, size=self.n_predators, replace=False
        )
        self._object_module[:] = np.concatenate([np.sort(foods), np.sort(preds)])
        cells = rng.choice(N_CELLS, size=len(self._objects) + 1, replace=False)
        self._ints[0] = cells[0]
        self._objects[:] = cells[1:]

    def _relevant(self) -> np.ndarray:
        rel = np.zeros(self.n_modules, dtype=bool)
        rel[self._object_module] = True
        return rel

    # ------------------------------------------------------------ module MDP
    def module_mdp(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Module ``i``'s own MDP over its 626 states (the absent state loops).

        Food module: the agent moves; stepping onto the food pays
        ``food_reward`` and the food reappears uniformly on one of the 24
        cells other than the agent's (the module does not see other
        objects). Predator module: the predator's every-other-step motion is
        approximated by a move toward the agent with probability
        ``1 / predator_period`` each step; a collision pays 0 and moves the
        predator uniformly to a cell at distance >= ``predator_respawn_dist``;
        otherwise the step pays ``safe_reward`` (``R`` is the expectation).

        Returns
        -------
        P : float64 [626, 8, 626]
        R : float64 [626, 8]
        """
        if not 0 <= i < self.n_modules:
            raise ValueError(f"module_mdp: module index {i} out of range 0..{self.n_modules - 1}")
        kind = "predator" if self.is_predator(i) else "food"
        if kind not in self._mdp_cache:
            build = self._predator_mdp if kind == "predator" else self._food_mdp
            self._mdp_cache[kind] = build()
        P, R = self._mdp_cache[kind]
        return P.copy(), R.copy()

    def _food_mdp(self) -> tuple[np.ndarray, np.ndarray]:
        S = N_PAIR_STATES + 1
        P = np.zeros((S, 8, S))
        R = np.zeros((S, 8))
        cells = np.arange(N_CELLS)
        for a_cell in range(N_CELLS):
            for f in range(N_CELLS):
                s = a_cell * N_CELLS + f
                for act in range(8):
                    a2 = move_agent(a_cell, act)
                    if a2 == f:
                        R[s, act] = self.food_reward
                        others = cells[cells != a2]
                        P[s, act, a2 * N_CELLS + others] = 1.0 / len(others)
                    else:
                        P[s, act, a2 * N_CELLS + f] = 1.0
        P[ABSENT, :, ABSENT] = 1.0
        return P, R

    def _predator_mdp(self) -> tuple[np.ndarray, np.ndarray]:
        S = N_PAIR_STATES + 1
        P = np.zeros((S, 8, S))
        R = np.zeros((S, 8))
        q = 1.0 / self.predator_period
        cells = np.arange(N_CELLS)
        rows, cols = cells // SIZE, cells % SIZE
        for a_cell in range(N_CELLS):
            for p in range(N_CELLS):
                s = a_cell * N_CELLS + p
                for act in range(8):
                    a2 = move_agent(a_cell, act)
                    for prob, p2 in ((1.0 - q, p), (q, chase(p, a2))):
                        if prob == 0.0:
                            continue
                        if p2 == a2:
                            dist = np.maximum(np.abs(rows - a2 // SIZE), np.abs(cols - a2 % SIZE))
                            far = cells[dist >= self.predator_respawn_dist]
                            P[s, act, a2 * N_CELLS + far] += prob / len(far)
                        else:
                            R[s, act] += prob * self.safe_reward
                            P[s, act, a2 * N_CELLS + p2] += prob
        P[ABSENT, :, ABSENT] = 1.0
        return P, R
