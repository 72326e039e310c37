"""Plain-Python walkway step, written from the task's rules (the chapter, sec. 6.3)."""

from __future__ import annotations

import math
from collections.abc import Sequence

from modfit.kernels.reference.tasks.geometry import nearest_path, segment_hits, wrap_deg

Point = tuple[float, float]


def step(pose: tuple[float, float, float], turn: float, step_len: float,
         obstacles: Sequence[Point], obstacle_alive: list[bool], targets: Sequence[Point],
         target_alive: list[bool], waypoints: Sequence[Point], half_width: float,
         obstacle_radius: float, target_radius: float, remove_hit: bool,
         rewards: tuple[float, float, float]):
    """One step: ``(new pose, module rewards, n_hit, n_got, on_path, alive masks)``.

    Turn by ``turn`` degrees, walk ``step_len`` in the new heading; the path
    pays when the new position is on the walkway, the obstacle module when
    the step touches no obstacle, the litter module per litter disc touched
    (which then disappears; a touched obstacle disappears only if
    ``remove_hit``).
    """
    x, z, heading = pose
    h = heading + turn
    new = (x + step_len * math.cos(math.radians(h)), z + step_len * math.sin(math.radians(h)))
    hit = segment_hits((x, z), new, obstacles, obstacle_alive, obstacle_radius)
    got = segment_hits((x, z), new, targets, target_alive, target_radius)
    obstacle_alive = [a and not (remove_hit and k) for a, k in zip(obstacle_alive, hit,
                                                                   strict=True)]
    target_alive = [a and not k for a, k in zip(target_alive, got, strict=True)]
    on_path = nearest_path(new, h, waypoints, half_width, 0.0)[2] <= 0.0
    n_hit, n_got = sum(hit), sum(got)
    own = (rewards[0] if on_path else 0.0, rewards[1] if n_hit == 0 else 0.0, rewards[2] * n_got)
    return (new[0], new[1], wrap_deg(h)), own, n_hit, n_got, on_path, obstacle_alive, target_alive
