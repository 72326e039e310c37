"""Plain-Python foraging world, written from the task's rules (Singh & Cohn 1998, the chapter).

Cells are (row, col) pairs on the 5x5 grid here; the kernels use ``row * 5 + col``.
"""

from __future__ import annotations

COMPASS = {  # action -> (row change, column change); row 0 is north
    0: (-1, 0), 1: (-1, 1), 2: (0, 1), 3: (1, 1), 4: (1, 0), 5: (1, -1), 6: (0, -1), 7: (-1, -1),
}


def on_grid(row: int, col: int) -> bool:
    """True for a cell of the 5x5 grid."""
    return 0 <= row < 5 and 0 <= col < 5


def move_agent(cell: tuple[int, int], action: int) -> tuple[int, int]:
    """A compass move; a move off the grid stays."""
    d_row, d_col = COMPASS[action]
    target = (cell[0] + d_row, cell[1] + d_col)
    return target if on_grid(*target) else cell


def sign(v: int) -> int:
    """-1, 0 or 1."""
    return (v > 0) - (v < 0)


def chase(pred: tuple[int, int], agent: tuple[int, int]) -> tuple[int, int]:
    """One predator step toward the agent: along the longer axis, diagonal on a tie."""
    d_row, d_col = agent[0] - pred[0], agent[1] - pred[1]
    if abs(d_row) > abs(d_col):
        return pred[0] + sign(d_row), pred[1]
    if abs(d_col) > abs(d_row):
        return pred[0], pred[1] + sign(d_col)
    return pred[0] + sign(d_row), pred[1] + sign(d_col)


def chebyshev(a: tuple[int, int], b: tuple[int, int]) -> int:
    """King-move distance."""
    return max(abs(a[0] - b[0]), abs(a[1] - b[1]))


def step(rng, agent, objects, is_pred, action, move_pred, food_reward, safe_reward, respawn_dist):
    """One step: returns ``(agent, objects, rewards)`` (new lists; inputs are not changed).

    The agent moves; then (if ``move_pred``) each predator steps toward it;
    then each food (in order) on the agent's cell pays and reappears on a
    uniform cell (row-major order, one ``rng.random()`` draw) that holds
    neither the agent nor another object; then each predator not on the
    agent's cell pays ``safe_reward``, and one on it pays 0 and reappears on
    a uniform cell at king distance >= ``respawn_dist`` holding no food (if
    no cell is that far: at the largest distance there is).
    """
    objects = list(objects)
    agent = move_agent(agent, action)
    if move_pred:
        objects = [chase(o, agent) if p else o for o, p in zip(objects, is_pred, strict=True)]
    cells = [(r, c) for r in range(5) for c in range(5)]
    rewards = [0.0] * len(objects)
    for k, is_predator in enumerate(is_pred):
        if is_predator or objects[k] != agent:
            continue
        rewards[k] = food_reward
        others = {o for j, o in enumerate(objects) if j != k}
        free = [c for c in cells if c != agent and c not in others]
        objects[k] = free[int(rng.random() * len(free))]
    for k, is_predator in enumerate(is_pred):
        if not is_predator:
            continue
        if objects[k] != agent:
            rewards[k] = safe_reward
            continue
        foods = {o for o, p in zip(objects, is_pred, strict=True) if not p}
        open_cells = [c for c in cells if c not in foods]
        need = min(respawn_dist, max(chebyshev(c, agent) for c in open_cells))
        free = [c for c in open_cells if chebyshev(c, agent) >= need]
        objects[k] = free[int(rng.random() * len(free))]
    return agent, objects, rewards
