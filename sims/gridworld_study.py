"""Study 1 of the chapter (sec. 6.1, figs. 3-4): ten gridworld agents, separate actions.

Ten agents, each on its own 5x5 grid (Sutton & Barto's example 3.5 with
rewards 20 and 10), see only the summed reward of the 3 to 7 agents active in
each 30-step episode. Compared: fixed credit-assignment rates ``beta``, the
variance-weighted rate (eq. 20, ``credit="variance"``) with modfit's
observation-noise term ``sigma_obs2`` in its denominator (``variance``) and as
the chapter writes it, ``sum_j P_j`` alone (``variance_eq20``,
``sigma_obs2 = 0``), and the full Kalman filter over all agents' reward
entries (``credit="kalman"``).

Recorded per repetition: every episode's summed reward and per-agent reward
and active set; the RMS error between each agent's learned ``Q`` and the
optimal ``Q*`` of its own MDP (value iteration on ``task.module_mdp``) and
between its ``rhat`` and the MDP's true rewards, every ``checkpoint_every``
episodes, over all 100 entries and weighted by the agent's visits in the
last checkpoint interval (the learned policy keeps to a few cells; entries
it never visits keep their initial values).
"""

from __future__ import annotations

import numpy as np

from modfit.agent.config import AgentConfig
from modfit.tasks.registry import make_task
from modfit.tasks.value_iteration import value_iteration
from sims.common import study_runner

#: Version of the per-repetition result format (part of each job's fingerprint,
#: so runs saved by older code are recomputed, not loaded).
RESULT_VERSION = 3

#: The study's settings: the chapter's values, modfit's choices, quick overrides.
SETTINGS: dict[str, dict] = {
    "chapter": {
        "n_agents": 10,
        "grid": "5x5, moves N/E/S/W, wall -1, special cells 20 and 10",
        "reward_a": 20.0,
        "reward_b": 10.0,
        "wall_penalty": -1.0,
        "episode_len": 30,
        "min_active": 3,
        "max_active": 7,
        "gamma": 0.9,
        "alpha": 0.1,
        "betas": [0.01, 0.1, 0.2, 0.4, 0.8],
        "credit_rules": ["fixed", "variance", "kalman"],
        "eq20_sigma_obs2": 0.0,
    },
    "modfit": {
        "tau": 0.5,
        "episode_end": "truncate",
        "q0": 0.0,
        "r0": 0.0,
        "variance_p0": 10.0,
        "variance_sigma_obs2": 1.0,
        "variance_q": 0.01,
        "kalman_p0": 10.0,
        "kalman_sigma_obs2": 1.0,
        "kalman_q": 0.0,
        "n_episodes": 3000,
        "n_reps": 10,
        "checkpoint_every": 50,
        "workers": 2,
    },
    "quick": {
        "n_episodes": 300,
        "n_reps": 2,
        "checkpoint_every": 25,
        "workers": 1,
    },
}


def conditions(s: dict) -> list[tuple[str, dict]]:
    """``(name, agent settings)`` of every compared learner."""
    out = [(f"beta{b:g}", {"credit": "fixed", "beta": float(b)}) for b in s["betas"]]
    if "variance" in s["credit_rules"]:
        out.append(
            (
                "variance",
                {
                    "credit": "variance",
                    "p0": s["variance_p0"],
                    "sigma_obs2": s["variance_sigma_obs2"],
                    "q": s["variance_q"],
                },
            )
        )
        out.append(
            (
                "variance_eq20",
                {
                    "credit": "variance",
                    "p0": s["variance_p0"],
                    "sigma_obs2": s["eq20_sigma_obs2"],
                    "q": s["variance_q"],
                },
            )
        )
    if "kalman" in s["credit_rules"]:
        out.append(
            (
                "kalman",
                {
                    "credit": "kalman",
                    "p0": s["kalman_p0"],
                    "sigma_obs2": s["kalman_sigma_obs2"],
                    "q": s["kalman_q"],
                },
            )
        )
    return out


def make_study_task(s: dict):
    """The gridworld with the study's settings."""
    return make_task(
        "gridworld",
        n_agents=s["n_agents"],
        episode_len=s["episode_len"],
        min_active=s["min_active"],
        max_active=s["max_active"],
        reward_a=s["reward_a"],
        reward_b=s["reward_b"],
        wall_penalty=s["wall_penalty"],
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
        scheduler="given",
        **agent,
    )


def simulate(
    settings: dict, agent: dict, seed: int, rep: int, version: int = RESULT_VERSION
) -> dict[str, np.ndarray]:
    """One repetition of one condition (a job of :func:`run`; ``version`` only fingerprints)."""
    from sims.fast_loop import run_fast

    s = settings
    task = make_study_task(s)
    P, R = task.module_mdp(0)
    q_star = value_iteration(P, R, s["gamma"])
    ckpt, q_rms, r_rms, q_vis, r_vis = [], [], [], [], []
    seen = {"prev": None}

    def on_checkpoint(episode, ag, visits):
        Q = ag.Q[:, :25, :4]
        Rh = ag.R[:, :25, :4]
        now = visits[:, :25, :4].astype(float)
        w = now - (seen["prev"] if seen["prev"] is not None else 0.0)
        seen["prev"] = now
        w[w.sum(axis=(1, 2)) == 0] = 1.0  # nothing visited (yet): all entries
        w = w / w.sum(axis=(1, 2), keepdims=True)
        ckpt.append(episode)
        with np.errstate(over="ignore", invalid="ignore"):  # diverging large betas
            dq = (Q - q_star) ** 2
            dr = (Rh - R) ** 2
            q_rms.append(np.sqrt(dq.mean(axis=(1, 2))))
            r_rms.append(np.sqrt(dr.mean(axis=(1, 2))))
            q_vis.append(np.sqrt((w * dq).sum(axis=(1, 2))))
            r_vis.append(np.sqrt((w * dr).sum(axis=(1, 2))))

    seq = np.random.SeedSequence(seed, spawn_key=(rep,))
    run = run_fast(
        task, agent_config(s, agent), s["n_episodes"], seq,
        checkpoint_every=s["checkpoint_every"], on_checkpoint=on_checkpoint,
    )
    return {
        "reward": run.reward,
        "module_reward": run.module_reward,
        "active": run.active,
        "steps": run.steps,
        "checkpoints": np.asarray(ckpt),
        "q_rms": np.asarray(q_rms),
        "r_rms": np.asarray(r_rms),
        "q_rms_visited": np.asarray(q_vis),
        "r_rms_visited": np.asarray(r_vis),
        "q_star_max": np.asarray(q_star.max()),
    }


#: Runs (or resumes) the study: ``run(settings=None, out_dir=".", quick=False, seed=0,
#: progress=True)`` (:func:`sims.common.study_runner`).
run = study_runner("gridworld", simulate, SETTINGS, RESULT_VERSION, conditions)
