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
        A Gymnasium-shaped modular task.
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
    """
    adapter = adapter or SameModules()
    seq = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    task_seq, agent_seq = seq.spawn(2)
    rng = np.random.default_rng(agent_seq)
    modules, shared = adapter.agent_modules(task.modules, task.shared_actions)
    agent = ModularAgent(config, modules, shared)
    feedback_separate = task.settings.get("feedback", "separate") == "separate"

    M = len(task.modules)
    cap = n_episodes * task.episode_len if record else 0
    episode = np.empty(cap, dtype=np.int64)
    active_log = np.empty((cap, M), dtype=bool)
    states_log = np.empty((cap, M), dtype=np.int64)
    actions_log = np.empty((cap, M), dtype=np.int64)
    reward_log = np.empty(cap)
    own_log = np.empty((cap, M))
    logp_log = np.empty(cap)
    raw: dict[str, list] = {}
    t_all = 0

    for e in range(n_episodes):
        obs, info = task.reset(seed=_as_int_seed(task_seq) if e == 0 else None)
        agent_active = agent.begin_episode(
            adapter.agent_obs(obs), _agent_info(info, adapter), e, n_episodes, rng
        )
        task_active = agent_active if adapter.name == "same" else np.ones(M, dtype=bool)
        task.activate(task_active)
        ep_reward = 0.0
        ep_module = np.zeros(M)
        for t in range(task.episode_len):
            agent_obs = adapter.agent_obs(obs)
            agent_actions, logp = agent.act(agent_obs, agent_active, rng)
            step_arg, logged_actions = adapter.task_action(agent_actions, task_active, shared)
            next_obs, G, terminated, truncated, step_info = task.step(step_arg)
            last = bool(terminated or truncated or t == task.episode_len - 1)
            module_rewards = np.asarray(step_info["module_rewards"], dtype=float)
            own = adapter.own_rewards(G, module_rewards, feedback_separate)
            agent.learn(agent_obs, agent_actions, agent_active, G, own, last)
            ep_reward += G
            ep_module += module_rewards
            if record:
                episode[t_all] = e
                active_log[t_all] = task_active
                states_log[t_all] = np.where(task_active, obs, -1)
                actions_log[t_all] = np.where(task_active, logged_actions, -1)
                reward_log[t_all] = G
                own_log[t_all] = module_rewards
                logp_log[t_all] = logp
                for key, value in step_info.get("raw", {}).items():
                    raw.setdefault(key, []).append(value)
                t_all += 1
            obs = next_obs
            if last:
                break
        if on_episode is not None:
            on_episode(
                e,
                agent,
                {
                    "reward": ep_reward,
                    "module_rewards": ep_module,
                    "active": task_active,
                    "relevant": np.asarray(info["relevant"], dtype=bool),
                    "steps": t + 1,
                },
            )

    data = ReplayData(
        episode=episode[:t_all],
        active=active_log[:t_all],
        states=states_log[:t_all],
        actions=actions_log[:t_all],
        reward=reward_log[:t_all],
        module_rewards=own_log[:t_all],
    )
    raw_arrays = {k: np.asarray(v) for k, v in raw.items()}
    return Trajectory(data=data, logp=logp_log[:t_all], raw=raw_arrays, agent=agent)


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
