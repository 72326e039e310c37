"""Each walkway module's own discretised MDP, for expert values by value iteration.

The alternative to the closed form ``u * gamma ** d`` (MODEL.md 6): a module's
state is its (distance, angle) bin of the chapter's 21 x 21 grid
(:mod:`modfit.tasks.walkway_geometry`), plus the absent state. From a bin's
centre, a step of ``step_len`` in candidate direction ``turn`` gives the next
distance and angle (relative to the new walking direction), hence the next
bin: a deterministic transition. The unit reward is earned on reaching the
object (edge distance <= 0 after the step): for targets and obstacles that ends
the module's task (picked up, or hit); for the path module being on the path
pays at every step and does not end it. ``Qunit`` then comes from value
iteration with the module's discount (:func:`modfit.kernels.expert.unit_values`).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from modfit.tasks import walkway_geometry as geo


@lru_cache(maxsize=64)
def module_mdp(
    turns_deg: tuple[float, ...], step_len: float, radius: float, path: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(next_state[S, A], reach[S, A], terminal[S, A])`` of one module (S = 442)."""
    half = geo.PATH_ANGLE_HALF_DEG if path else geo.FOV_HALF_DEG
    angle_centres = geo.PATH_ANGLE_CENTRES if path else geo.ANGLE_CENTRES
    S, A = geo.N_STATES, len(turns_deg)
    next_state = np.full((S, A), geo.ABSENT_STATE, dtype=np.int64)
    reach = np.zeros((S, A))
    terminal = np.zeros((S, A), dtype=bool)
    for db, d_edge in enumerate(geo.DIST_CENTRES):
        for ab, angle in enumerate(angle_centres):
            s = db * geo.N_ANGLE_BINS + ab
            centre = max(float(d_edge) + radius, 0.0)
            ox = centre * math.cos(math.radians(angle))
            oz = centre * math.sin(math.radians(angle))
            for a, turn in enumerate(turns_deg):
                px = step_len * math.cos(math.radians(turn))
                pz = step_len * math.sin(math.radians(turn))
                vx, vz = ox - px, oz - pz
                new_edge = math.hypot(vx, vz) - radius
                new_angle = geo.wrap_deg_scalar(math.degrees(math.atan2(vz, vx)) - turn)
                next_state[s, a] = geo.state_index_scalar(new_edge, new_angle, half)
                if new_edge <= 0.0:
                    reach[s, a] = 1.0
                    terminal[s, a] = not path
    return next_state, reach, terminal
