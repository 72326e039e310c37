"""Plain-Python gridworld, written from the rules of Sutton & Barto's example 3.5."""

from __future__ import annotations

#: The moves by name, as (row change, column change); row 0 is north.
MOVE_BY_ACTION = {0: ("N", -1, 0), 1: ("E", 0, 1), 2: ("S", 1, 0), 3: ("W", 0, -1)}


def agent_step(cell: int, action: int, specials: dict[int, tuple[int, float]],
               wall_penalty: float) -> tuple[int, float]:
    """One agent's next cell and reward.

    ``specials`` maps a special cell to ``(target cell, reward)``: from it any
    action jumps to the target. Otherwise a move that would leave the 5x5
    board is a wall bump (stay, ``wall_penalty``), and any other move costs 0.
    """
    if cell in specials:
        return specials[cell]
    row, col = divmod(cell, 5)
    _, d_row, d_col = MOVE_BY_ACTION[action]
    new_row, new_col = row + d_row, col + d_col
    if not (0 <= new_row < 5 and 0 <= new_col < 5):
        return cell, wall_penalty
    return new_row * 5 + new_col, 0.0


def step(cells: list[int], actions: list[int], active: list[bool],
         specials: dict[int, tuple[int, float]], wall_penalty: float
         ) -> tuple[list[int], list[float]]:
    """Every agent's next cell and reward; inactive agents stay and earn 0."""
    new_cells, rewards = [], []
    for cell, action, on in zip(cells, actions, active, strict=True):
        if on:
            cell, reward = agent_step(cell, action, specials, wall_penalty)
        else:
            reward = 0.0
        new_cells.append(cell)
        rewards.append(reward)
    return new_cells, rewards
