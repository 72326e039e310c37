"""Walkway navigation: follow a path, avoid obstacles, pick up litter (MODEL.md 7.3).

After Sprague, Ballard & Robinson (2007) as modified by Rothkopf & Ballard
(2013, sec. 6.3): a walker on a continuous 2-D floor, three modules sharing
one action,

- ``path``: state = (edge distance to the walkway, signed angle to the point
  ``path_lookahead`` metres further along it, full circle); 0.8 for each step
  that ends on the walkway;
- ``obstacle``: state = (edge distance, signed angle) of the nearest
  obstacle; 1 for each step that does not touch an obstacle;
- ``litter``: state = (edge distance, signed angle) of the nearest litter
  object; 4 for each litter object the step touches, which then disappears.

Each state is a cell of the 21 x 21 (distance, angle) grid of
:mod:`modfit.tasks.walkway_geometry`, or ``ABSENT_STATE`` (441) once no
object is left. An action steers by -15, -7.5, 0, 7.5 or 15 degrees plus
Gaussian noise of variance 1 degree^2 and then moves ``step_len`` metres in
the new heading.

Geometry conventions (heading counter-clockwise from ``+x``, positive angles
to the left, edge distances) are those of
:mod:`modfit.tasks.walkway_geometry`. ``docs/walkway.md`` lists which
settings are the chapter's and which are ours.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from modfit.agent.spec import ModuleSpec
from modfit.kernels.tasks import walkway as walk_kernels
from modfit.kernels.tasks.walkway import observe_kernel, walk_step_kernel
from modfit.tasks.base import ModularTask, TaskKernels, TaskSettingError, check_range
from modfit.tasks.walkway_geometry import N_STATES

__all__ = [
    "MODULE_NAMES",
    "OBSTACLE_RADIUS",
    "PATH_WIDTH",
    "TARGET_RADIUS",
    "TURNS_DEG",
    "WalkwayLayout",
    "WalkwayTask",
    "observe_kernel",
    "walk_step_kernel",
]

MODULE_NAMES = ("path", "obstacle", "litter")
TURNS_DEG = (-15.0, -7.5, 0.0, 7.5, 15.0)
"""The chapter's five steering angles (degrees; positive = left)."""
OBSTACLE_RADIUS = 0.1753
"""Obstacle radius of the VR study (Zhang et al. 2018), metres."""
TARGET_RADIUS = 0.2134
"""Target (litter) radius incl. trigger distance of the VR study, metres."""
PATH_WIDTH = 0.8
"""Walkway width, metres (ours: 95% of the VR walkers' samples in the
path-only condition lie within 0.39 m of the path's centre line)."""


@dataclass(frozen=True, eq=False)
class WalkwayLayout:
    """A fixed scene: the walkway, the objects and where the walker starts.

    Parameters
    ----------
    waypoints : array_like [N, 2]
        The walkway's centre line, in walking order (``N >= 2``).
    obstacles : array_like [K, 2]
        Obstacle centres (``K`` may be 0).
    targets : array_like [K, 2]
        Litter (target) centres (``K`` may be 0).
    start_pos : array_like [2]
        The walker's start ``(x, z)``.
    start_heading : float
        Start heading, degrees counter-clockwise from ``+x``.
    obstacle_radius, target_radius : float
        Object radii in metres (defaults: the VR study's).
    path_width : float
        Walkway width in metres (ours).
    """

    waypoints: np.ndarray
    obstacles: np.ndarray
    targets: np.ndarray
    start_pos: np.ndarray
    start_heading: float
    obstacle_radius: float = OBSTACLE_RADIUS
    target_radius: float = TARGET_RADIUS
    path_width: float = PATH_WIDTH

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        for name, min_rows in (("waypoints", 2), ("obstacles", 0), ("targets", 0)):
            a = np.asarray(getattr(self, name), dtype=np.float64)
            if a.size == 0:
                a = a.reshape(0, 2)
            if a.ndim != 2 or a.shape[1] != 2 or a.shape[0] < min_rows:
                raise TaskSettingError(
                    f"WalkwayLayout.{name}: expected an array of shape (n, 2) with "
                    f"n >= {min_rows}, got shape {a.shape}"
                )
            if not np.all(np.isfinite(a)):
                raise TaskSettingError(f"WalkwayLayout.{name}: coordinates must be finite")
            a = np.ascontiguousarray(a)
            a.setflags(write=False)
            set_(self, name, a)
        p = np.asarray(self.start_pos, dtype=np.float64).reshape(-1)
        if p.shape != (2,) or not np.all(np.isfinite(p)):
            raise TaskSettingError(
                f"WalkwayLayout.start_pos: expected (x, z), got {self.start_pos!r}"
            )
        p.setflags(write=False)
        set_(self, "start_pos", p)
        set_(self, "start_heading", float(self.start_heading))
        for name in ("obstacle_radius", "target_radius", "path_width"):
            v = float(getattr(self, name))
            if not v > 0.0:
                raise TaskSettingError(f"WalkwayLayout.{name}={v!r}: expected a positive number")
            set_(self, name, v)

    @property
    def path_length(self) -> float:
        """Length of the centre line in metres."""
        return float(np.hypot(*np.diff(self.waypoints, axis=0).T).sum())


# ---------------------------------------------------------------------------
# the task
# ---------------------------------------------------------------------------


class WalkwayTask(ModularTask):
    """The chapter's walkway task: path, obstacle and litter modules, shared actions.

    Parameters
    ----------
    episode_len : int
        Steps before truncation (ours: 150).
    step_len : float
        Metres per step (ours: 0.2, about the VR data's sample spacing).
    turns : sequence of float
        Steering angles of the actions in degrees (chapter: -15, -7.5, 0, 7.5, 15).
    noise_var : float
        Variance (degrees^2) of the Gaussian steering noise (chapter: 1).
    rewards : tuple of 3 floats
        Per-step rewards of path, obstacle, litter (chapter: 0.8, 1, 4).
    layout : WalkwayLayout, optional
        Fixed scene for every episode; ``reset(options={"layout": ...})``
        overrides it for one episode. Without one, a scene is drawn at random
        each episode (see ``n_obstacles`` .. ``max_bend_deg``).
    n_obstacles, n_targets : int
        Objects of a random scene (ours: 8 and 8).
    path_length : float
        Centre-line length of a random scene, metres (ours: 12).
    segment_len : float
        Waypoint spacing of a random scene, metres (ours: 1).
    max_bend_deg : float
        A random scene turns by up to this at each waypoint (ours: 30).
    scatter : float
        Objects of a random scene lie within this lateral distance of the
        centre line (ours: 0.8 m), beyond ``clear_start`` metres of path.
    clear_start : float
        No object of a random scene is placed within this arc length of the
        start (ours: 1 m).
    path_width : float
        Walkway width of random scenes (ours: 0.8 m); a layout has its own.
    path_lookahead : float
        The path module's angle is to the centre-line point this far ahead
        of the nearest one (ours: 0.5 m).
    end_radius : float, optional
        The episode terminates when the walker comes within this distance of
        the last waypoint; default ``max(path_width / 2, step_len)`` (ours).
    remove_hit_obstacles : bool
        Remove an obstacle once touched, as the VR study's scene did (ours:
        False, obstacles stay).
    active : sequence of str or bool mask, optional
        A fixed active set reported as ``info["given_active"]`` (and used as
        the default active set); None (default) imposes none.
    gamma : float
        Recommended module discount (ours: 0.9; the chapter does not say).
    """

    metadata: dict[str, Any] = {
        "default_model": "modular",  # simulated unless a model is named
        "render_modes": [],
        "paper": (
            "Rothkopf & Ballard (2013) sec. 6.3, after Sprague, Ballard & Robinson (2007), "
            "ACM Trans. Appl. Percept. 4(2)"
        ),
        "chapter_settings": {
            "modules": list(MODULE_NAMES),
            "state": "21 log-scaled distance bins x 21 angle bins (|angle| < 50 deg)",
            "distance_range": "object edge between the first and second bin .. 4 m and beyond",
            "path_angle": "full circle (all walking directions)",
            "turns_deg": list(TURNS_DEG),
            "noise_var_deg2": 1.0,
            "rewards": {"path": 0.8, "obstacle": 1.0, "litter": 4.0},
            "alpha": 0.1,
        },
        "modfit_defaults": {
            "step_len": 0.2,
            "episode_len": 150,
            "path_width": PATH_WIDTH,
            "obstacle_radius": OBSTACLE_RADIUS,
            "target_radius": TARGET_RADIUS,
            "path_lookahead": 0.5,
            "distance_bins": "bin 0 inside (d < 0), bin 1 [0, 0.05 m), bins 2..19 geometric "
            "0.05..4 m, distances from the object's edge",
            "absent_state": 441,
            "scene": "random winding path 12 m (1 m segments, bends <= 30 deg), "
            "8 obstacles and 8 litter within 0.8 m of it, none in the first 1 m",
            "start": "first waypoint, heading along the first segment",
            "rewards_rule": "path: step ends on the walkway; obstacle/litter: the straight "
            "step segment touches the object's disc; 4 per litter object touched",
            "termination": "within end_radius of the last waypoint (terminated=True)",
            "remove_hit_obstacles": False,
            "gamma": 0.9,
        },
    }
    shared_actions = True
    kernels = TaskKernels.of(walk_kernels)
    raw_state_fields = walk_kernels.RAW_STATE
    raw_step_fields = walk_kernels.RAW_STEP

    def __init__(
        self,
        episode_len: int = 150,
        step_len: float = 0.2,
        turns: tuple[float, ...] = TURNS_DEG,
        noise_var: float = 1.0,
        rewards: tuple[float, float, float] = (0.8, 1.0, 4.0),
        layout: WalkwayLayout | None = None,
        n_obstacles: int = 8,
        n_targets: int = 8,
        path_length: float = 12.0,
        segment_len: float = 1.0,
        max_bend_deg: float = 30.0,
        scatter: float = 0.8,
        clear_start: float = 1.0,
        path_width: float = PATH_WIDTH,
        path_lookahead: float = 0.5,
        end_radius: float | None = None,
        remove_hit_obstacles: bool = False,
        active: Any = None,
        gamma: float = 0.9,
    ) -> None:
        super().__init__()
        check_range("episode_len", episode_len, 1, 10**9, integer=True)
        check_range("step_len", step_len, 1e-6, 100.0)
        check_range("noise_var", noise_var, 0.0, 1e4)
        check_range("n_obstacles", n_obstacles, 0, 10**6, integer=True)
        check_range("n_targets", n_targets, 0, 10**6, integer=True)
        check_range("path_length", path_length, 1e-3, 1e6)
        check_range("segment_len", segment_len, 1e-3, 1e6)
        check_range("max_bend_deg", max_bend_deg, 0.0, 180.0)
        check_range("scatter", scatter, 0.0, 1e6)
        check_range("clear_start", clear_start, 0.0, 1e6)
        check_range("path_width", path_width, 1e-6, 1e6)
        check_range("path_lookahead", path_lookahead, 0.0, 1e6)
        check_range("gamma", gamma, 0.0, 0.999999)
        if layout is not None and not isinstance(layout, WalkwayLayout):
            raise TaskSettingError(f"layout: expected a WalkwayLayout, got {type(layout).__name__}")
        turns_arr = np.asarray(turns, dtype=np.float64).reshape(-1)
        if turns_arr.size < 1 or not np.all(np.isfinite(turns_arr)):
            raise TaskSettingError(f"turns={turns!r}: expected finite angles in degrees")
        rew = np.asarray(rewards, dtype=np.float64).reshape(-1)
        if rew.shape != (3,):
            raise TaskSettingError(f"rewards={rewards!r}: expected (path, obstacle, litter)")
        self.episode_len = int(episode_len)
        self.step_len = float(step_len)
        self.turns = turns_arr
        self.noise_var = float(noise_var)
        self.rewards = rew
        self.layout = layout
        self.n_obstacles = int(n_obstacles)
        self.n_targets = int(n_targets)
        self.path_length = float(path_length)
        self.segment_len = float(segment_len)
        self.max_bend_deg = float(max_bend_deg)
        self.scatter = float(scatter)
        self.clear_start = float(clear_start)
        self.path_width = float(path_width)
        self.path_lookahead = float(path_lookahead)
        self.end_radius = None if end_radius is None else float(end_radius)
        self.remove_hit_obstacles = bool(remove_hit_obstacles)
        self.gamma = float(gamma)
        n_a = int(turns_arr.size)
        self.modules = tuple(ModuleSpec(name, N_STATES, n_a) for name in MODULE_NAMES)
        self._given = self._parse_active(active)
        self.settings = {
            "episode_len": self.episode_len,
            "step_len": self.step_len,
            "turns": self.turns.tolist(),
            "noise_var": self.noise_var,
            "rewards": dict(zip(MODULE_NAMES, self.rewards.tolist(), strict=True)),
            "layout": None if layout is None else "given",
            "n_obstacles": self.n_obstacles,
            "n_targets": self.n_targets,
            "path_length": self.path_length,
            "segment_len": self.segment_len,
            "max_bend_deg": self.max_bend_deg,
            "scatter": self.scatter,
            "clear_start": self.clear_start,
            "path_width": self.path_width,
            "path_lookahead": self.path_lookahead,
            "end_radius": self.end_radius,
            "remove_hit_obstacles": self.remove_hit_obstacles,
            "active": None
            if self._given is None
            else [n for n, a in zip(MODULE_NAMES, self._given, strict=True) if a],
            "gamma": self.gamma,
        }
        self._next_layout: WalkwayLayout | None = None
        self.scene: WalkwayLayout | None = None
        self._pose = np.zeros(3)  # x, z, heading
        self._obstacle_alive = np.zeros(0, dtype=bool)
        self._target_alive = np.zeros(0, dtype=bool)

    def _parse_active(self, active: Any) -> np.ndarray | None:
        if active is None:
            return None
        vals = list(active)
        if all(isinstance(v, str) for v in vals):
            unknown = [v for v in vals if v not in MODULE_NAMES]
            if unknown:
                raise TaskSettingError(
                    f"active={active!r}: unknown modules {unknown}; known: {list(MODULE_NAMES)}"
                )
            return np.array([n in vals for n in MODULE_NAMES], dtype=bool)
        m = np.asarray(vals)
        if m.shape != (3,) or not np.all((m == 0) | (m == 1)):
            raise TaskSettingError(
                f"active={active!r}: expected module names or a bool mask of 3 entries"
            )
        return m.astype(bool)

    # ------------------------------------------------------------- gym API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode (Gymnasium's ``reset``).

        Parameters
        ----------
        seed : int, optional
            Seeds the task's only generator.
        options : dict, optional
            ``{"layout": WalkwayLayout}`` plays that scene in this episode
            (e.g. a recorded human trial); otherwise the constructor's
            layout, otherwise a random scene.

        Returns
        -------
        obs : int64 ndarray [3]
            States of path, obstacle, litter.
        info : dict
            ``relevant``, ``given_active``, ``raw``.

        Notes
        -----
        ``step`` ends an episode with ``terminated=True`` when the walker
        reaches the end of the walkway (within ``end_radius`` of the last
        waypoint) and with ``truncated=True`` at the ``episode_len``-th step.
        ``info["raw"]`` holds the fields before the step (``x``, ``z``,
        ``heading``, ``d_<module>``, ``angle_<module>``, ``arc_length``,
        objects left) and what the step did (``turn`` incl. noise,
        ``n_obstacles_hit``, ``n_litter_picked``, ``on_path``).
        """
        options = dict(options or {})
        layout = options.pop("layout", None)
        if layout is not None and not isinstance(layout, WalkwayLayout):
            raise TaskSettingError(
                f"reset(options={{'layout': ...}}): expected a WalkwayLayout, got "
                f"{type(layout).__name__}"
            )
        self._next_layout = layout
        return super().reset(seed=seed, options=options)

    # ------------------------------------------------------------- the world
    def random_layout(self, rng: np.random.Generator) -> WalkwayLayout:
        """Draw a random scene (the default each episode).

        Parameters
        ----------
        rng : numpy.random.Generator
            Source of randomness (the task passes its own ``np_random``).

        Returns
        -------
        WalkwayLayout
            A winding path from ``(0, 0)`` with a uniform random initial
            direction, bending by up to ``max_bend_deg`` at each waypoint,
            and obstacles and litter at uniform arc lengths past
            ``clear_start`` and uniform lateral offsets within ``scatter``.
        """
        n_seg = max(1, int(math.ceil(self.path_length / self.segment_len)))
        seg = self.path_length / n_seg
        direction = rng.uniform(-180.0, 180.0)
        pts = [np.zeros(2)]
        for k in range(n_seg):
            if k > 0:
                direction += rng.uniform(-self.max_bend_deg, self.max_bend_deg)
            r = math.radians(direction)
            pts.append(pts[-1] + seg * np.array([math.cos(r), math.sin(r)]))
        wp = np.array(pts)
        start_heading = math.degrees(math.atan2(wp[1, 1] - wp[0, 1], wp[1, 0] - wp[0, 0]))

        def scatter_objects(n: int) -> np.ndarray:
            lo = min(self.clear_start, self.path_length)
            s = rng.uniform(lo, self.path_length, size=n)
            off = rng.uniform(-self.scatter, self.scatter, size=n)
            out = np.empty((n, 2))
            for j in range(n):
                k = min(int(s[j] // seg), n_seg - 1)
                t = (s[j] - k * seg) / seg
                a, b = wp[k], wp[k + 1]
                tangent = (b - a) / seg
                normal = np.array([-tangent[1], tangent[0]])
                out[j] = a + t * (b - a) + off[j] * normal
            return out

        return WalkwayLayout(
            waypoints=wp,
            obstacles=scatter_objects(self.n_obstacles),
            targets=scatter_objects(self.n_targets),
            start_pos=wp[0],
            start_heading=start_heading,
            path_width=self.path_width,
        )

    def _reset_world(self, restart: bool) -> None:
        rng = self.np_random
        assert rng is not None
        if self._next_layout is not None:
            scene = self._next_layout
        elif self.layout is not None:
            scene = self.layout
        else:
            scene = self.random_layout(rng)
        self._next_layout = None
        self.scene = scene
        self._pose[:] = (scene.start_pos[0], scene.start_pos[1], scene.start_heading)
        self._obstacle_alive = np.ones(scene.obstacles.shape[0], dtype=bool)
        self._target_alive = np.ones(scene.targets.shape[0], dtype=bool)
        end_radius = (
            max(scene.path_width / 2.0, self.step_len)
            if self.end_radius is None
            else self.end_radius
        )
        floats = np.zeros(walk_kernels.N_FLOATS)
        floats[walk_kernels.F_HALF_WIDTH] = scene.path_width / 2.0
        floats[walk_kernels.F_LOOKAHEAD] = self.path_lookahead
        floats[walk_kernels.F_OBSTACLE_RADIUS] = scene.obstacle_radius
        floats[walk_kernels.F_TARGET_RADIUS] = scene.target_radius
        floats[walk_kernels.F_NOISE_SD] = math.sqrt(self.noise_var)
        floats[walk_kernels.F_STEP_LEN] = self.step_len
        floats[walk_kernels.F_END_X] = scene.waypoints[-1, 0]
        floats[walk_kernels.F_END_Z] = scene.waypoints[-1, 1]
        floats[walk_kernels.F_END_RADIUS] = end_radius
        floats[walk_kernels.F_REMOVE_HIT] = float(self.remove_hit_obstacles)
        floats[walk_kernels.F_REWARD_PATH : walk_kernels.F_REWARD_LITTER + 1] = self.rewards
        self._world = (
            self._pose, scene.obstacles, self._obstacle_alive, scene.targets, self._target_alive,
            scene.waypoints, self.turns, floats,
        )

    def _relevant(self) -> np.ndarray:
        return np.ones(3, dtype=bool)

    def _given_active(self) -> np.ndarray | None:
        return None if self._given is None else self._given.copy()

    # ------------------------------------------------------------- helpers
    @property
    def position(self) -> tuple[float, float, float]:
        """The walker's ``(x, z, heading)``."""
        x, z, h = self._pose
        return float(x), float(z), float(h)

    @property
    def litter_left(self) -> np.ndarray:
        """Bool [K]: litter objects still in the scene (a copy)."""
        return self._target_alive.copy()

    @property
    def obstacles_left(self) -> np.ndarray:
        """Bool [K]: obstacles still in the scene (a copy)."""
        return self._obstacle_alive.copy()
