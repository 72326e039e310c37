"""The parts every modfit task shares: seeding, the active set, action checks.

Every task is a ``gymnasium.Env`` (``reset`` / ``step``, ``observation_space``
and ``action_space``) plus the modular extras of ``docs/architecture.md``
("Tasks"): ``modules``, ``shared_actions``, ``episode_len``, ``metadata``,
``settings``, ``activate`` and the ``info`` keys ``relevant``,
``given_active``, ``module_rewards`` and ``raw``.

A task's world is a tuple of arrays (``_world``) moved by the compiled
kernels of :mod:`modfit.kernels.tasks` (class attribute ``kernels``):
``step`` here and :func:`modfit.kernels.episode.episode_loop` call the same
functions on the same arrays. Subclasses implement ``_reset_world(restart)``
(place the world at the start of an episode, drawing from ``np_random``),
``_relevant()`` and ``_given_active()``, and declare ``raw_state_fields``
and ``raw_step_fields``.
"""

from __future__ import annotations

from typing import Any, ClassVar, NamedTuple

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding

from modfit.agent.spec import ModuleSpec
from modfit.errors import UserError


class TaskKernels(NamedTuple):
    """A task's compiled kernels (:mod:`modfit.kernels.tasks`).

    ``observe``, ``step`` and ``raw_state`` of the common interface, and
    ``run_episode``, the one episode loop on them.
    """

    observe: Any
    step: Any
    raw_state: Any
    run_episode: Any

    @classmethod
    def of(cls, module: Any) -> TaskKernels:
        """The kernels of a module of :mod:`modfit.kernels.tasks`."""
        return cls(module.observe, module.step, module.raw_state, module.run_episode)


def raw_value(value: float, kind: str) -> float | int | bool:
    """A raw field's value as its kind: ``"f"`` float, ``"i"`` int, ``"b"`` bool."""
    if kind == "i":
        return int(value)
    if kind == "b":
        return bool(value)
    return float(value)


class TaskSettingError(UserError, ValueError):
    """A task setting with a value the task cannot use."""


class ModularTask(gymnasium.Env):
    """Base class of the modular tasks.

    Attributes
    ----------
    modules : tuple of ModuleSpec
        Every module the task knows, present in this episode or not.
    shared_actions : bool
        True when all modules act through one shared action (``step`` takes
        an int); False when each module has its own action (``step`` takes an
        int64 array ``[M]`` with -1 for inactive modules).
    episode_len : int
        Steps per episode; ``step`` returns ``truncated=True`` at the
        ``episode_len``-th step of an episode.
    gamma : float
        The task's recommended module discount.
    feedback : str
        ``"summed"`` when a learner may see only ``G`` (the chapter's
        condition), ``"separate"`` when the task gives each module its own
        reward. ``info["module_rewards"]`` always holds the true rewards, for
        logging and oracle baselines; a learner in the summed condition must
        not read it.
    metadata : dict
        ``paper``, ``chapter_settings`` (the source's values) and
        ``modfit_defaults`` (values the source leaves open, chosen by modfit).
    settings : dict
        This instance's settings, for the log metadata.
    np_random : numpy.random.Generator
        The task's only random generator, created by ``reset``.
    observation_space : gymnasium.spaces.MultiDiscrete
        One state per module (``n_states`` of each).
    action_space : gymnasium.spaces.Discrete or MultiDiscrete
        The shared action, or one action per module (an inactive module's
        entry is ignored; -1 is accepted for it too).
    """

    metadata: dict[str, Any] = {
        "render_modes": [],
        "paper": "",
        "chapter_settings": {},
        "modfit_defaults": {},
    }
    kernels: ClassVar[TaskKernels]
    #: ``(name, kind)`` of the raw fields of a state (before a step) and of what a
    #: step did; kinds ``"f"`` float, ``"i"`` int, ``"b"`` bool.
    raw_state_fields: tuple[tuple[str, str], ...] = ()
    raw_step_fields: tuple[tuple[str, str], ...] = ()
    modules: tuple[ModuleSpec, ...]
    shared_actions: bool
    episode_len: int
    gamma: float
    feedback: str = "summed"
    settings: dict[str, Any]

    def __init__(self) -> None:
        self._active: np.ndarray | None = None
        self._world: tuple = ()
        self._t = 0
        self._episode = -1
        self._needs_reset = True
        self._spaces: tuple[spaces.Space, spaces.Space] | None = None

    # --------------------------------------------------------------- spaces
    def _make_spaces(self) -> tuple[spaces.Space, spaces.Space]:
        if self._spaces is None:
            obs = spaces.MultiDiscrete([m.n_states for m in self.modules], dtype=np.int64)
            if self.shared_actions:
                act: spaces.Space = spaces.Discrete(self.modules[0].n_actions)
            else:
                act = spaces.MultiDiscrete([m.n_actions for m in self.modules], dtype=np.int64)
            self._spaces = (obs, act)
        return self._spaces

    @property
    def observation_space(self) -> spaces.Space:  # type: ignore[override]
        """``MultiDiscrete`` of the modules' state counts."""
        return self._make_spaces()[0]

    @property
    def action_space(self) -> spaces.Space:  # type: ignore[override]
        """``Discrete`` (shared action) or ``MultiDiscrete`` (one per module)."""
        return self._make_spaces()[1]

    @property
    def raw_field_kinds(self) -> tuple[tuple[str, str], ...]:
        """``(name, kind)`` of a step's raw fields: the state's (before the step), the step's."""
        return tuple(self.raw_state_fields) + tuple(self.raw_step_fields)

    def raw_fields(self) -> dict[str, float | int | bool]:
        """The raw fields of the current state (``info["raw"]`` before the next step)."""
        return self._raw()

    # ------------------------------------------------------------------ info
    @property
    def n_modules(self) -> int:
        """Number of modules ``M``."""
        return len(self.modules)

    @property
    def module_names(self) -> tuple[str, ...]:
        """The modules' names, in order."""
        return tuple(m.name for m in self.modules)

    @property
    def active(self) -> np.ndarray:
        """Bool ``[M]``: the current episode's active set (a copy)."""
        self._require_reset()
        assert self._active is not None
        return self._active.copy()

    @property
    def t(self) -> int:
        """Steps taken in the current episode."""
        return self._t

    # --------------------------------------------------------------- gym API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode.

        Parameters
        ----------
        seed : int, optional
            Seeds the task's generator ``np_random``. Without a seed the
            generator is kept; the very first reset without a seed draws
            fresh entropy.
        options : dict, optional
            ``{"restart": True}`` restarts the world even without a seed
            (only matters for tasks that continue across episodes, such as
            the gridworld). Other keys raise ``ValueError``.

        Returns
        -------
        obs : int64 ndarray [M]
            Every module's state.
        info : dict
            ``relevant``, ``given_active``, ``raw``.
        """
        options = dict(options or {})
        restart = bool(options.pop("restart", False))
        if options:
            raise ValueError(
                f"{type(self).__name__}.reset: unknown options {sorted(options)}; "
                "known: ['restart']"
            )
        if seed is not None or self._np_random is None:
            self._np_random, self._np_random_seed = seeding.np_random(seed)
            restart = True
        if self._episode < 0:
            restart = True
        self._reset_world(restart)
        self._t = 0
        self._episode += 1
        self._needs_reset = False
        given = self._given_active()
        self._active = (given if given is not None else self._relevant()).copy()
        info = {
            "relevant": self._relevant(),
            "given_active": given,
            "raw": self._raw(),
        }
        return self._obs(), info

    def activate(self, mask: Any) -> None:
        """Set the episode's active set (after ``reset``, before the first step).

        Parameters
        ----------
        mask : array-like of bool [M]
            True for active modules. Without a call, the active set is
            ``info["given_active"]`` if the task imposes one, else
            ``info["relevant"]``.
        """
        self._require_reset()
        if self._t != 0:
            raise ValueError(
                f"{type(self).__name__}.activate: the active set is fixed inside an episode; "
                f"call it after reset() and before the first step (step {self._t} taken)"
            )
        m = np.asarray(mask)
        if m.shape != (self.n_modules,):
            raise ValueError(
                f"{type(self).__name__}.activate: expected a bool mask of shape "
                f"({self.n_modules},), got shape {m.shape}"
            )
        if m.dtype != np.bool_:
            if not np.all((m == 0) | (m == 1)):
                raise ValueError(f"{type(self).__name__}.activate: mask must be boolean")
            m = m.astype(bool)
        self._active = m.copy()

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Take one step.

        Parameters
        ----------
        action : int or int64 array [M]
            Shared actions: one int (an array ``[M]`` whose active entries
            agree is accepted too). Separate actions: one action per module,
            -1 for inactive modules.

        Returns
        -------
        obs : int64 ndarray [M]
            Every module's state after the step.
        reward : float
            ``G``, the sum of the active modules' own rewards.
        terminated : bool
            True when the step reached a terminal state (the walkway's end;
            the other tasks have none).
        truncated : bool
            True at the episode's ``episode_len``-th step.
        info : dict
            ``relevant``, ``given_active``, ``module_rewards`` (float64
            ``[M]``, every module's own reward, 0 for absent modules), ``raw``.
        """
        self._require_reset()
        checked = self._check_action(action)
        assert self._active is not None
        if self.shared_actions:
            actions = np.full(self.n_modules, checked, dtype=np.int64)
        else:
            actions = np.asarray(checked, dtype=np.int64)
        raw = self._raw()
        module_rewards = np.zeros(self.n_modules, dtype=np.float64)
        after = np.zeros(len(self.raw_step_fields), dtype=np.float64)
        terminated = bool(
            self.kernels.step(
                self._world, actions, self._active, self._t, self._np_random, module_rewards,
                after,
            )
        )
        reward = float(module_rewards[self._active].sum())
        self._t += 1
        truncated = self._t >= self.episode_len
        if terminated or truncated:
            self._needs_reset = True
        for (name, kind), value in zip(self.raw_step_fields, after, strict=True):
            raw[name] = raw_value(value, kind)
        info = {
            "relevant": self._relevant(),
            "given_active": self._given_active(),
            "module_rewards": module_rewards,
            "raw": raw,
        }
        return self._obs(), reward, terminated, truncated, info

    def advance(self, steps: int, ended: bool) -> None:
        """Account for ``steps`` steps taken on ``_world`` by the compiled episode loop.

        :func:`modfit.kernels.episode.episode_loop` moves the world arrays in
        place; this keeps the step count (and the need for a ``reset`` once
        the episode ``ended``) as ``step`` would have.
        """
        self._require_reset()
        self._t += int(steps)
        if ended or self._t >= self.episode_len:
            self._needs_reset = True

    @property
    def world(self) -> tuple:
        """The world's arrays, as the compiled kernels take them (moved in place)."""
        self._require_reset()
        return self._world

    # --------------------------------------------------------------- helpers
    def _require_reset(self) -> None:
        if self._needs_reset or self._np_random is None or self._active is None:
            raise RuntimeError(
                f"{type(self).__name__}: call reset() first (at the start and after truncation)"
            )

    def _check_action(self, action: Any) -> int | np.ndarray:
        """Return a checked action: an int (shared) or an int64 array [M] (separate)."""
        assert self._active is not None
        if self.shared_actions:
            a = np.asarray(action)
            if a.ndim == 1 and a.shape[0] == self.n_modules:
                vals = np.unique(a[self._active])
                if vals.size != 1:
                    raise ValueError(
                        f"{type(self).__name__}.step: shared actions, but the active modules "
                        f"hold different actions {vals.tolist()}"
                    )
                a = vals[0]
            elif a.ndim != 0:
                raise ValueError(
                    f"{type(self).__name__}.step: shared actions take one int, got shape {a.shape}"
                )
            if not np.issubdtype(a.dtype, np.integer):
                raise ValueError(f"{type(self).__name__}.step: action must be an int, got {a!r}")
            n = self.modules[0].n_actions
            if not 0 <= int(a) < n:
                names = ", ".join(repr(n) for n in self.module_names)
                raise ValueError(
                    f"{type(self).__name__}.step: action {int(a)} out of range for the shared "
                    f"action of modules ({names}): expected 0..{n - 1}"
                )
            return int(a)
        a = np.asarray(action)
        if a.shape != (self.n_modules,) or not np.issubdtype(a.dtype, np.integer):
            raise ValueError(
                f"{type(self).__name__}.step: separate actions take an int array of shape "
                f"({self.n_modules},) with -1 for inactive modules, got {a!r}"
            )
        a = a.astype(np.int64)
        for i, spec in enumerate(self.modules):
            lo = 0 if self._active[i] else -1
            if not lo <= a[i] < spec.n_actions:
                state = "active" if self._active[i] else "inactive"
                extra = "" if self._active[i] else " or -1"
                raise ValueError(
                    f"{type(self).__name__}.step: action {int(a[i])} out of range for {state} "
                    f"module {spec.name!r}: expected 0..{spec.n_actions - 1}{extra}"
                )
        return a

    def _obs(self) -> np.ndarray:
        obs = np.empty(self.n_modules, dtype=np.int64)
        self.kernels.observe(self._world, obs)
        return obs

    def _raw(self) -> dict[str, float | int | bool]:
        """Raw fields of the current state (before a step, and at reset)."""
        fields = self.raw_state_fields
        values = np.zeros(len(fields), dtype=np.float64)
        self.kernels.raw_state(self._world, self._t, values)
        return {name: raw_value(v, kind) for (name, kind), v in zip(fields, values, strict=True)}

    # ------------------------------------------------- for subclasses to fill
    def _reset_world(self, restart: bool) -> None:
        raise NotImplementedError

    def _relevant(self) -> np.ndarray:
        raise NotImplementedError

    def _given_active(self) -> np.ndarray | None:
        return None


def check_choice(name: str, value: Any, choices: tuple[Any, ...]) -> None:
    """Raise ``TaskSettingError`` unless ``value`` is one of ``choices``."""
    if value not in choices:
        raise TaskSettingError(f"setting {name}={value!r}: expected one of {list(choices)}")


def check_range(name: str, value: float, lo: float, hi: float, *, integer: bool = False) -> None:
    """Raise ``TaskSettingError`` unless ``lo <= value <= hi`` (and integral if asked)."""
    if integer and (isinstance(value, bool) or int(value) != value):
        raise TaskSettingError(f"setting {name}={value!r}: expected an integer")
    if not lo <= value <= hi:
        raise TaskSettingError(f"setting {name}={value!r}: expected a value in [{lo}, {hi}]")
