"""Study 2 of the chapter (sec. 6.2, figs. 5-7): foraging with a shared action.

One agent on a 5x5 grid; each episode holds 3 of 15 food types and 1 of 5
predator types. Four of the 20 modules are activated per episode by the
softmax scheduler of eq. 13 (temperature annealed 3 -> 0.01 over
``sched_anneal_episodes``, by default the whole run),
or uniformly at random (the chapter's "random" learner, ``beta = 0.2``).
Modules see only the summed reward of the active ones.

Recorded per repetition: each episode's reward per step, the number of
correctly chosen modules (active and present), the active and present
masks (fig. 7's raster), and every ``checkpoint_every`` episodes the RMS
error of all modules' ``Q`` against ``Q*`` of their own MDPs
(``task.module_mdp`` + value iteration) and of their reward estimates
``rhat`` against the MDPs' true expected rewards, over all entries and
weighted by the active modules' visits in the last checkpoint interval
(``*_visited``: where the agent is at that point of learning).
"""

from __future__ import annotations

import numpy as np

from modfit.agent.config import AgentConfig
from modfit.tasks.registry import make_task
from modfit.tasks.value_iteration import value_iteration
from sims.common import study_runner

#: Version of the per-repetition result format (part of each job's fingerprint,
#: so runs saved by older code are recomputed, not loaded).
RESULT_VERSION = 4

#: The study's settings: the chapter's values, modfit's choices, quick overrides.
SETTINGS: dict[str, dict] = {
    "chapter": {
        "grid": "5x5, 8 compass moves, off-grid moves stay",
        "n_food_types": 15,
        "n_predator_types": 5,
        "n_foods": 3,
        "n_predators": 1,
        "food_reward": 1.0,
        "safe_reward": 0.5,
        "predator_period": 2,
        "n_active": 4,
        "sched_temp_start": 3.0,
        "sched_temp_end": 0.01,
        "betas": [0.01, 0.1, 0.2, 0.5],
        "random_beta": 0.2,
        "alpha": 0.1,
        "n_episodes": 200_000,
    },
    "modfit": {
        "episode_len": 40,
        "predator_respawn_dist": 2,
        "gamma": 0.9,
        "tau": 0.2,
        "episode_end": "timeout",
        "sched_anneal_episodes": None,
        "q0": 0.0,
        "r0": 0.0,
        "n_reps": 3,
        "checkpoint_every": 1000,
        "workers": 2,
    },
    "quick": {
        "n_episodes": 4000,
        "n_reps": 2,
        "checkpoint_every": 200,
        "workers": 1,
    },
}


def conditions(s: dict) -> list[tuple[str, dict]]:
    """``(name, agent settings)`` of every compared learner."""
    out = [
        (f"beta{b:g}", {"credit": "fixed", "beta": float(b), "scheduler": "softmax"})
        for b in s["betas"]
    ]
    out.append(("random", {"credit": "fixed", "beta": float(s["random_beta"]),
                           "scheduler": "random"}))
    return out


def make_study_task(s: dict):
    """The foraging task with the study's settings."""
    return make_task(
        "foraging",
        n_food_types=s["n_food_types"],
        n_predator_types=s["n_predator_types"],
        n_foods=s["n_foods"],
        n_predators=s["n_predators"],
        episode_len=s["episode_len"],
        food_reward=s["food_reward"],
        safe_reward=s["safe_reward"],
        predator_period=s["predator_period"],
        predator_respawn_dist=s["predator_respawn_dist"],
        gamma=s["gamma"],
    )


def agent_config(s: dict, agent: dict) -> AgentConfig:
    """The study's AgentConfig for one condition."""
    return AgentConfig(
        alpha=s["alpha"],
        tau=s["tau"],
        gamma=s["gamma"],
        episode_end=s["episode_end"],
        q0=s["q0"],
        r0=s["r0"],
        n_active=s["n_active"],
        sched_temp_start=s["sched_temp_start"],
        sched_temp_end=s["sched_temp_end"],
        sched_anneal_episodes=s["sched_anneal_episodes"],
        **agent,
    )


_TRUE_CACHE: dict = {}


def true_tables(task, gamma: float) -> tuple[np.ndarray, np.ndarray]:
    """``(Q*, R)`` of every module, ``[M, 626, 8]``, from the modules' own MDPs.

    Cached per process (value iteration on the 626-state MDPs takes a second).
    """
    key = (tuple(sorted(task.settings.items())), float(gamma))
    if key in _TRUE_CACHE:
        return _TRUE_CACHE[key]
    cache = {}
    Qs, Rs = [], []
    for i in range(task.n_modules):
        kind = task.is_predator(i)
        if kind not in cache:
            P, R = task.module_mdp(i)
            cache[kind] = (value_iteration(P, R, gamma), R)
        Qs.append(cache[kind][0])
        Rs.append(cache[kind][1])
    _TRUE_CACHE[key] = (np.stack(Qs), np.stack(Rs))
    return _TRUE_CACHE[key]


def simulate(
    settings: dict, agent: dict, seed: int, rep: int, version: int = RESULT_VERSION
) -> dict[str, np.ndarray]:
    """One repetition of one condition (a job of :func:`run`; ``version`` only fingerprints)."""
    from sims.fast_loop import run_fast

    s = settings
    task = make_study_task(s)
    q_star, r_true = true_tables(task, s["gamma"])
    is_pred = np.array([task.is_predator(i) for i in range(task.n_modules)])
    ckpt, q_rms, r_rms, r_food, r_pred, q_vis, r_vis = [], [], [], [], [], [], []

    seen = {"prev": None}

    def on_checkpoint(episode, ag, visits):
        now = visits.astype(float)
        w = now - (seen["prev"] if seen["prev"] is not None else 0.0)
        seen["prev"] = now
        if w.sum() == 0:  # nothing visited (yet): all entries
            w[:] = 1.0
        w = w / w.sum()
        with np.errstate(over="ignore", invalid="ignore"):  # beta = 0.5 may diverge
            dq = (ag.Q - q_star) ** 2
            dr = (ag.R - r_true) ** 2
            ckpt.append(episode)
            q_rms.append(np.sqrt(dq.mean()))
            r_rms.append(np.sqrt(dr.mean()))
            q_vis.append(np.sqrt((w * dq).sum()))
            r_vis.append(np.sqrt((w * dr).sum()))
            r_food.append(np.sqrt(dr[~is_pred].mean()))
            r_pred.append(np.sqrt(dr[is_pred].mean()))

    seq = np.random.SeedSequence(seed, spawn_key=(rep,))
    run = run_fast(
        task, agent_config(s, agent), s["n_episodes"], seq,
        checkpoint_every=s["checkpoint_every"], on_checkpoint=on_checkpoint,
    )
    correct = (run.active & run.relevant).sum(axis=1).astype(np.int8)
    return {
        "reward_per_step": run.reward / run.steps,
        "correct": correct,
        "active": run.active,
        "relevant": run.relevant,
        "checkpoints": np.asarray(ckpt),
        "q_rms": np.asarray(q_rms),
        "r_rms": np.asarray(r_rms),
        "q_rms_visited": np.asarray(q_vis),
        "r_rms_visited": np.asarray(r_vis),
        "r_rms_food": np.asarray(r_food),
        "r_rms_predator": np.asarray(r_pred),
    }


#: Runs (or resumes) the study: ``run(settings=None, out_dir=".", quick=False, seed=0,
#: progress=True)`` (:func:`sims.common.study_runner`).
run = study_runner("foraging", simulate, SETTINGS, RESULT_VERSION, conditions)
