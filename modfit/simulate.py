"""Run a modular agent in a task and record its behaviour.

:func:`run_agent` is the generative model's loop: scheduler, action choice and
learning are the compiled kernels the likelihood replays, so a simulated log
scored at its generating parameters gives back the log-probabilities recorded
here (``info_logp``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np
import pandas as pd

from modfit.agent.adapters import SameModules
from modfit.agent.agent import ModularAgent
from modfit.agent.config import AgentConfig
from modfit.agent.spec import ReplayData, index_within_runs
from modfit.errors import ModelSpecError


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
    agent : ModularAgent
        The agent after the run (its tables).
    """

    data: ReplayData
    logp: np.ndarray
    raw: dict = field(default_factory=dict)
    agent: ModularAgent | None = None


def child_seeds(seed, n: int) -> list[np.random.SeedSequence]:
    """Independent child seeds: ``SeedSequence(seed).spawn(n)`` (or ``seed.spawn(n)``)."""
    if isinstance(seed, np.random.SeedSequence):
        return seed.spawn(n)
    return np.random.SeedSequence(seed).spawn(n)


def _as_int_seed(seq: np.random.SeedSequence) -> int:
    return int(seq.generate_state(1, dtype=np.uint32)[0])


@dataclass
class EpisodeBuffers:
    """Where :class:`EpisodeRunner` writes: per-step records and per-entry statistics.

    Attributes
    ----------
    record : tuple or None
        ``(states, actions, reward, module_rewards, logp, raw)`` arrays of
        :func:`modfit.kernels.episode.episode_loop` with room for every step,
        or None to keep no steps.
    stats : tuple
        ``(episode_module_reward [M], visits, reward_sum, reward_sq)``.
    keep_stats : bool
        Update the ``[M, S, A]`` statistics (``visits`` ...).
    """

    record: tuple | None
    stats: tuple
    keep_stats: bool

    @classmethod
    def make(cls, task, agent, n_steps: int, *, keep_stats: bool = False) -> EpisodeBuffers:
        """Buffers for ``n_steps`` recorded steps (0: record nothing) of ``task``."""
        K = task.n_modules
        n_raw = len(task.raw_field_kinds)
        record = None
        if n_steps > 0:
            record = (
                np.empty((n_steps, K), dtype=np.int64), np.empty((n_steps, K), dtype=np.int64),
                np.empty(n_steps), np.empty((n_steps, K)), np.empty(n_steps),
                np.empty((n_steps, n_raw)),
            )
        shape = agent.Q.shape if keep_stats else (0, 0, 0)
        stats = (
            np.zeros(K), np.zeros(shape, dtype=np.int64), np.zeros(shape), np.zeros(shape),
        )
        return cls(record, stats, keep_stats)


def _array_key(world: tuple) -> tuple:
    return tuple((a.dtype.str, a.ndim, a.flags.c_contiguous, a.flags.writeable) for a in world)


class EpisodeRunner:
    """Plays episodes of one task with one agent in the compiled loop.

    The one act -> step -> learn loop,
    :func:`modfit.kernels.episode.episode_loop`, on the task's compiled world
    (through the task's cached ``kernels.run_episode``).
    The runner resolves the loop's compiled version once (numba's argument
    typing costs milliseconds a call, the loop itself microseconds) and again
    only when the world's array types change.

    Parameters
    ----------
    task : ModularTask
        The task.
    agent : ModularAgent
        The agent (its tables are updated in place).
    adapter : SameModules or JointModule
        How the agent's modules map onto the task's.
    buffers : EpisodeBuffers
        Where steps and statistics are written.
    """

    def __init__(self, task, agent, adapter, buffers: EpisodeBuffers) -> None:
        from modfit.kernels.episode import JOINT_MODULE, SAME_MODULES

        self.task = task
        self.buffers = buffers
        feedback_separate = task.settings.get("feedback", "separate") == "separate"
        probe = np.zeros(task.n_modules)
        own_is_global = bool(np.all(adapter.own_rewards(1.0, probe, feedback_separate) == 1.0))
        record = buffers.record
        if record is None:
            n_raw = len(task.raw_field_kinds)
            record = (
                np.empty((0, 0), np.int64), np.empty((0, 0), np.int64), np.empty(0),
                np.empty((0, 0)), np.empty(0), np.empty((0, n_raw)),
            )
        self._agent = (agent.Q, agent.R, agent.P, agent.C, agent.pend_s, agent.pend_a, agent.hp,
                       agent.gamma, agent.n_actions)
        self._flags = np.array([
            agent.credit, agent.terminal, agent.shared,
            SAME_MODULES if adapter.name == "same" else JOINT_MODULE, own_is_global,
            0, buffers.record is not None, 0, len(task.raw_state_fields), buffers.keep_stats,
        ], dtype=np.int64)
        self._n_actions = np.array([m.n_actions for m in task.modules], dtype=np.int64)
        self._record = record
        self._loop = task.kernels.run_episode
        self._entry = None
        self._world: tuple | None = None
        self._key: tuple | None = None

    def play(self, rng, agent_active, task_active, offset: int = 0) -> tuple[float, int]:
        """Play the task's current episode (after ``reset`` and ``activate``) to its end.

        Returns
        -------
        total : float
            The episode's summed ``G``.
        steps : int
            Steps taken; step ``t`` is written to row ``offset + t``.
        """
        task = self.task
        world = task.world
        self._flags[5] = task.episode_len - task.t
        self._flags[7] = offset
        args = (
            self._agent, self._flags, rng, task.np_random, world,
            np.asarray(agent_active, dtype=np.bool_), np.asarray(task_active, dtype=np.bool_),
            self._n_actions, self._record, self.buffers.stats,
        )
        if world is not self._world:  # a new world (the walkway's scenes): check its types
            key = _array_key(world)
            if key != self._key:
                self._entry = None
            self._world, self._key = world, key
        if self._entry is None:
            total, steps, ended = self._loop(*args)
            signature = tuple(self._loop.typeof_pyval(a) for a in args)
            self._entry = self._loop.overloads[signature].entry_point
        else:
            total, steps, ended = self._entry(*args)
        task.advance(steps, ended)
        return float(total), int(steps)


def play_episodes(task, agent, adapter, runner: EpisodeRunner, rng, task_seq, n_episodes: int):
    """Play ``n_episodes`` episodes; yield ``(episode, info, task_active, total, steps, offset)``.

    Each episode: ``task.reset`` (seeded from ``task_seq`` at the first
    reset only), the agent's scheduler (eq. 13), ``task.activate`` and the
    compiled steps (``runner.play``), written from row ``offset`` of the
    runner's records. The episode driver of :func:`run_agent` and of the
    chapter studies (``sims/fast_loop.py``).
    """
    M = len(task.modules)
    offset = 0
    for e in range(n_episodes):
        obs, info = task.reset(seed=_as_int_seed(task_seq) if e == 0 else None)
        agent_active = agent.begin_episode(
            adapter.agent_obs(obs), _agent_info(info, adapter), e, n_episodes, rng
        )
        task_active = agent_active if adapter.name == "same" else np.ones(M, dtype=bool)
        task.activate(task_active)
        total, steps = runner.play(rng, agent_active, task_active, offset)
        yield e, info, task_active, total, steps, offset
        if runner.buffers.record is not None:
            offset += steps


def run_agent(
    task,
    config: AgentConfig,
    n_episodes: int,
    seed: np.random.SeedSequence | int | None,
    *,
    adapter=None,
    record: bool = True,
    on_episode: Callable | None = None,
) -> Trajectory:
    """Simulate one subject for ``n_episodes`` episodes of ``task``.

    Parameters
    ----------
    task : ModularTask
        A modular task (a ``gymnasium.Env`` with compiled kernels).
    config : AgentConfig
        The agent's settings.
    n_episodes : int
        Episodes to run (each at most ``task.episode_len`` steps).
    seed : SeedSequence or int
        Seeds the task and the agent through two child seeds.
    adapter : optional
        Maps the task's modules to the agent's (default: the same modules).
    record : bool
        Keep every step (False for long studies that only need ``on_episode``).
    on_episode : callable, optional
        ``on_episode(episode, agent, summary)`` after each episode, with
        ``summary`` a dict of the episode's total and per-module rewards, the
        active mask and the relevant mask.

    Notes
    -----
    Episodes are played by :func:`play_episodes`: each episode's steps run
    in :class:`EpisodeRunner` (compiled); episode starts are ``task.reset``
    (the task seeded once, at the first reset, from the first child seed),
    the agent's scheduler (eq. 13) and ``task.activate``.
    """
    adapter = adapter or SameModules()
    seq = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    task_seq, agent_seq = seq.spawn(2)
    rng = np.random.default_rng(agent_seq)
    modules, shared = adapter.agent_modules(task.modules, task.shared_actions)
    agent = ModularAgent(config, modules, shared)

    M = len(task.modules)
    cap = n_episodes * task.episode_len if record else 0
    buffers = EpisodeBuffers.make(task, agent, cap)
    runner = EpisodeRunner(task, agent, adapter, buffers)
    episode = np.empty(cap, dtype=np.int64)
    active_log = np.empty((cap, M), dtype=bool)

    n_steps = 0
    for e, info, task_active, ep_reward, steps, t_all in play_episodes(
        task, agent, adapter, runner, rng, task_seq, n_episodes
    ):
        n_steps += steps
        if record:
            episode[t_all : t_all + steps] = e
            active_log[t_all : t_all + steps] = task_active
        if on_episode is not None:
            on_episode(
                e,
                agent,
                {
                    "reward": ep_reward,
                    "module_rewards": buffers.stats[0].copy(),
                    "active": task_active,
                    "relevant": np.asarray(info["relevant"], dtype=bool),
                    "steps": steps,
                },
            )

    if buffers.record is None:
        states = actions = np.empty((0, M), dtype=np.int64)
        reward, own, logp, raw_rows = np.empty(0), np.empty((0, M)), np.empty(0), None
    else:
        states, actions, reward, own, logp, raw_rows = (a[:n_steps] for a in buffers.record)
    data = ReplayData(
        episode=episode[: len(reward)],
        active=active_log[: len(reward)],
        states=states,
        actions=actions,
        reward=reward,
        module_rewards=own,
    )
    raw_arrays = {}
    if raw_rows is not None:
        for f, (name, kind) in enumerate(task.raw_field_kinds):
            raw_arrays[name] = raw_rows[:, f].astype({"f": float, "i": np.int64, "b": bool}[kind])
    return Trajectory(data=data, logp=logp, raw=raw_arrays, agent=agent)


def _agent_info(info: dict, adapter) -> dict:
    if adapter.name == "same":
        return info
    return {"relevant": np.ones(1, dtype=bool), "given_active": np.ones(1, dtype=bool)}


def trajectory_frame(
    traj: Trajectory,
    module_names,
    shared: bool,
    subject: str,
    *,
    condition: str | None = None,
    module_rewards: bool = True,
) -> pd.DataFrame:
    """A simulated subject's steps as canonical log columns (``docs/log-format.md``)."""
    d = traj.data
    T = d.n_steps
    names = list(module_names)
    step = index_within_runs(d.episode_starts())
    active_str = np.array(
        ["|".join(n for n, a in zip(names, row, strict=True) if a) for row in d.active]
    )
    cols: dict[str, object] = {
        "subject": np.full(T, str(subject), dtype=object),
        "episode": d.episode,
        "step": step,
    }
    if condition is not None:
        cols["condition"] = np.full(T, condition, dtype=object)
    cols["active"] = active_str
    if shared:
        first = np.argmax(d.active, axis=1)
        cols["action"] = d.actions[np.arange(T), first]
    cols["reward"] = d.reward
    for i, n in enumerate(names):
        cols[f"state_{n}"] = pd.array(np.where(d.active[:, i], d.states[:, i], 0), dtype="Int64")
        cols[f"state_{n}"][~d.active[:, i]] = pd.NA
        if not shared:
            a = pd.array(np.where(d.active[:, i], d.actions[:, i], 0), dtype="Int64")
            a[~d.active[:, i]] = pd.NA
            cols[f"action_{n}"] = a
        if module_rewards:
            cols[f"reward_{n}"] = d.module_rewards[:, i]
    cols["info_logp"] = traj.logp
    for key, values in traj.raw.items():
        cols[f"info_{key}"] = values
    return pd.DataFrame(cols)


#: Agent settings each task's simulations use unless a parameter overrides them
#: (modfit's defaults; the chapter's studies in ``sims/`` set their own).
TASK_AGENT_DEFAULTS = {
    "gridworld": {"gamma": 0.9, "scheduler": "given", "tau": 0.5},
    "foraging": {"gamma": 0.9, "scheduler": "softmax", "n_active": 4, "tau": 0.2},
    "walkway": {"gamma": 0.9, "scheduler": "random", "n_active": 2, "tau": 0.5},
    "bimanual": {"scheduler": "given", "tau": 0.2, "alpha": 0.3},
    "bandit": {"scheduler": "given", "tau": 0.2, "alpha": 0.3},
}

#: Episodes per simulated subject unless ``n_episodes`` is given.
TASK_EPISODES = {"gridworld": 100, "foraging": 200, "walkway": 50, "bimanual": 1, "bandit": 4}


def simulate_log(
    task_name: str,
    model_name: str | None = None,
    *,
    n_subjects: int = 1,
    params: dict | None = None,
    subject_params: dict | None = None,
    seed: int | None = 0,
    n_episodes: int | None = None,
    task_settings: dict | None = None,
    progress: bool = False,
    subjects: list[str] | None = None,
):
    """Simulate ``n_subjects`` subjects and return their :class:`BehaviourLog`.

    Parameters
    ----------
    task_name : str
        A task of :mod:`modfit.tasks.registry`.
    model_name : str, optional
        A learning model of :mod:`modfit.models.agent_models` (default:
        ``"modular"``, or ``"bimanual-decomposed"`` for the bimanual task).
    n_subjects : int
        Subjects, each with its own child seed of ``seed``.
    params : dict, optional
        Agent settings for every subject (``alpha``, ``beta``, ``tau``, ...).
    subject_params : dict, optional
        ``{subject: {name: value}}``: per-subject values on top of ``params``.
    seed : int
        The root seed; same seed, same log.
    n_episodes : int, optional
        Episodes per subject (default from ``TASK_EPISODES``).
    task_settings : dict, optional
        Settings of the task (see ``modfit.tasks.registry.task_settings``).
    progress : bool
        Show a progress bar over subjects.
    subjects : list of str, optional
        Subject ids (default ``s01``, ``s02``, ...); sets ``n_subjects``.
    """
    from tqdm.auto import tqdm

    from modfit import __version__
    from modfit.formats.log import BehaviourLog, LogMeta
    from modfit.models.registry import get_model
    from modfit.tasks.registry import make_task

    if model_name is None:
        model_name = "bimanual-decomposed" if task_name == "bimanual" else "modular"
        if task_name == "bandit":
            model_name = "bandit"
    model = get_model(model_name)
    expert = model.kind == "expert"
    if expert and task_name != "walkway":
        raise ModelSpecError(f"model {model.name!r} simulates the walkway task only")
    if not expert:
        _check_param_names(model, params, subject_params)
    task_settings = dict(task_settings or {})
    n_episodes = int(n_episodes or TASK_EPISODES.get(task_name, 10))
    subject_params = subject_params or {}
    if subjects is None:
        width = max(2, len(str(n_subjects)))
        subjects = [f"s{i + 1:0{width}d}" for i in range(n_subjects)]
    n_subjects = len(subjects)
    frames, facts = [], {}
    seeds = child_seeds(seed, n_subjects)
    task = None
    for subject, seq in tqdm(
        list(zip(subjects, seeds, strict=True)), desc=f"simulate {task_name}", disable=not progress
    ):
        task = make_task(task_name, **task_settings)
        if expert:
            from modfit.simulate_expert import run_expert

            declared = model.parameters_for(SimpleNamespace(module_names=task.module_names))
            values = {p.name: p.default for p in declared}
            values.update(params or {})
            values.update(subject_params.get(subject, {}))
            unknown = sorted(set(values) - {p.name for p in declared})
            if unknown:
                raise ModelSpecError(
                    f"model {model.name!r} has no parameter {unknown}; "
                    f"its parameters: {', '.join(p.name for p in declared)}"
                )
            traj = run_expert(task, model, values, n_episodes, seq)
            frames.append(
                trajectory_frame(traj, task.module_names, True, subject, module_rewards=True)
            )
            facts[subject] = {"params": values, "seed_spawn_key": list(seq.spawn_key)}
            continue
        values = {**TASK_AGENT_DEFAULTS.get(task_name, {}), **(params or {})}
        values.update(subject_params.get(subject, {}))
        config = model.config(values)
        traj = run_agent(task, config, n_episodes, seq, adapter=model.make_adapter())
        summed = task.settings.get("feedback") == "summed"
        frame = trajectory_frame(
            traj,
            [m.name for m in task.modules],
            task.shared_actions,
            subject,
            condition=task.settings.get("feedback"),
            module_rewards=not summed,
        )
        if summed:
            for i, m in enumerate(task.modules):
                frame[f"info_true_reward_{m.name}"] = traj.data.module_rewards[:, i]
        frames.append(frame)
        facts[subject] = {
            "params": {p: values[p] for p in model.parameter_names if p in values}
            | {p: getattr(config, p) for p in model.parameter_names},
            "seed_spawn_key": list(seq.spawn_key),
        }
    meta = LogMeta(
        task=task_name,
        modules=tuple(task.modules),
        shared_actions=bool(task.shared_actions),
        settings=dict(task.settings),
        source="modfit simulate",
        generator={
            "model": model.name,
            "seed": _seed_record(seed),
            "n_episodes": n_episodes,
            "params": {k: v for k, v in (params or {}).items()},
            "agent": None
            if expert
            else model.config(
                {**TASK_AGENT_DEFAULTS.get(task_name, {}), **(params or {})}
            ).as_dict(),
        },
        subjects=facts,
        modfit_version=__version__,
    )
    steps = pd.concat(frames, ignore_index=True)
    return BehaviourLog(steps, meta)


def _check_param_names(model, params, subject_params) -> None:
    from modfit.agent.config import AgentConfig

    known = set(model.parameter_names) | (set(AgentConfig.__dataclass_fields__) - {"extra"})
    names = set(params or {})
    for values in (subject_params or {}).values():
        names |= set(values)
    unknown = sorted(names - known)
    if unknown:
        raise ModelSpecError(
            f"model {model.name!r} has no setting {', '.join(map(repr, unknown))}; "
            f"its settings: {', '.join(sorted(known))}"
        )


def _seed_record(seed):
    """A seed as JSON: an int, or a SeedSequence's entropy and spawn key."""
    if isinstance(seed, np.random.SeedSequence):
        return {"entropy": int(seed.entropy), "spawn_key": list(seed.spawn_key)}
    return seed
