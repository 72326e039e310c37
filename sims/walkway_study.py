"""Study 3 of the chapter (sec. 6.3, figs. 9-10): walkway navigation.

Three modules (follow the walkway, avoid obstacles, pick up litter) share
five steering actions and see only the summed reward of the active ones
(true rewards 0.8 per step on the walkway, 1 per step touching no
obstacle, 4 per litter object touched). Tables start from random values, as
in the chapter.

Credit assignment needs changing active sets (the rank condition of sec.
5.1: modules that are always active together cannot be told apart), so
modfit activates a uniformly random pair of the three modules each episode
(``scheduler="random"``, ``n_active=2``); pairs {path, obstacle}, {path,
litter}, {obstacle, litter} determine all three rewards.

Recorded per repetition: the initial and final tables ``rhat``, ``Q`` of
every module, snapshots of ``rhat`` every ``checkpoint_every`` episodes,
and per ``(s, a)`` entry the visits and the sum and sum of squares of the
module's true reward while it was active (the "truth" a module's reward
estimates are compared with).
"""

from __future__ import annotations

import numpy as np

from modfit.agent.config import AgentConfig
from modfit.tasks.registry import make_task
from sims.common import study_runner

#: Version of the per-repetition result format (part of each job's fingerprint).
RESULT_VERSION = 1

#: The study's settings: the chapter's values, modfit's choices, quick overrides.
SETTINGS: dict[str, dict] = {
    "chapter": {
        "modules": ["path", "obstacle", "litter"],
        "state_grid": "21 log distance bins x 21 angle bins (|angle| < 50 deg; path: full circle)",
        "turns": [-15.0, -7.5, 0.0, 7.5, 15.0],
        "noise_var": 1.0,
        "rewards": [0.8, 1.0, 4.0],
        "alpha": 0.1,
        "init": "random initial values",
        "n_episodes": 20_000,
    },
    "modfit": {
        "scheduler": "random",
        "n_active": 2,
        "beta": 0.2,
        "tau": 0.5,
        "gamma": 0.9,
        "episode_end": "terminal",
        "episode_len": 150,
        "step_len": 0.2,
        "init_low": 0.0,
        "init_high": 1.0,
        "n_reps": 3,
        "checkpoint_every": 500,
        "min_visits": 20,
        "workers": 2,
    },
    "quick": {
        "n_episodes": 3000,
        "n_reps": 2,
        "checkpoint_every": 100,
        "workers": 1,
    },
}


def make_study_task(s: dict):
    """The walkway task with the study's settings (random scenes each episode)."""
    return make_task(
        "walkway",
        episode_len=s["episode_len"],
        step_len=s["step_len"],
        turns=tuple(s["turns"]),
        noise_var=s["noise_var"],
        rewards=tuple(s["rewards"]),
        gamma=s["gamma"],
    )


def agent_config(s: dict) -> AgentConfig:
    """The study's AgentConfig."""
    return AgentConfig(
        alpha=s["alpha"],
        beta=s["beta"],
        tau=s["tau"],
        gamma=s["gamma"],
        credit="fixed",
        episode_end=s["episode_end"],
        scheduler=s["scheduler"],
        n_active=s["n_active"],
    )


def simulate(
    settings: dict, seed: int, rep: int, version: int = RESULT_VERSION
) -> dict[str, np.ndarray]:
    """One repetition (a job of :func:`run`; ``version`` only fingerprints)."""
    from sims.fast_loop import run_fast

    s = settings
    task = make_study_task(s)
    seq = np.random.SeedSequence(seed, spawn_key=(rep,))
    init_seq = seq.spawn(3)[2]  # children 0 and 1 are run_fast's task and agent seeds
    init = {}

    def init_tables(agent):
        rng = np.random.default_rng(init_seq)
        agent.R[:] = rng.uniform(s["init_low"], s["init_high"], size=agent.R.shape)
        agent.Q[:] = rng.uniform(s["init_low"], s["init_high"], size=agent.Q.shape)
        init["R"] = agent.R.copy()
        init["Q"] = agent.Q.copy()

    ckpt, snaps = [], []

    def on_checkpoint(episode, agent, visits):
        ckpt.append(episode)
        snaps.append(agent.R.astype(np.float32))

    run = run_fast(
        task, agent_config(s), s["n_episodes"], seq, checkpoint_every=s["checkpoint_every"],
        on_checkpoint=on_checkpoint, init_tables=init_tables,
    )
    return {
        "reward": run.reward,
        "steps": run.steps,
        "module_reward": run.module_reward,
        "active": run.active,
        "R0": init["R"],
        "Q0": init["Q"],
        "R": run.agent.R.copy(),
        "Q": run.agent.Q.copy(),
        "checkpoints": np.asarray(ckpt),
        "R_snapshots": np.stack(snaps),
        "visits": run.visits,
        "reward_sum": run.reward_sum,
        "reward_sq": run.reward_sq,
    }


def reward_summary(
    res: dict, true_rewards, min_visits: int, min_rate: float = 0.25
) -> list[dict]:
    """How close each module's ``rhat`` is to its true reward, one repetition.

    Three summaries per module, over the entries visited at least
    ``min_visits`` times while the module was active:

    - ``paid``: entries whose true reward was the full reward on every visit
      (a constant 0.8 / 1 / 4): the visit-weighted mean of ``rhat`` there,
      to compare with the true value;
    - ``unpaid``: entries whose true reward was 0 on every visit: the mean
      ``rhat`` there (true value 0);
    - ``all``: visit-weighted mean ``rhat`` against the visit-weighted mean
      true reward, and the visit-weighted RMS error, over all such entries;
    - ``implied_reward``: ``sum(visits * rhat) / sum(rewarded events)`` over
      the entries rewarded on at least ``min_rate`` of their visits, with
      the events counted as ``reward_sum / r_true``:
      the reward per event the estimates imply, which equals ``r_true`` (0.8,
      1, 4) when ``rhat`` is the entries' mean true reward. It is the one
      summary that works for litter, whose entries are rewarded only on some
      visits.
    """
    out = []
    visits, rsum, rsq, R = res["visits"], res["reward_sum"], res["reward_sq"], res["R"]
    for i, r_true in enumerate(true_rewards):
        n = visits[i].astype(float)
        ok = n >= min_visits
        mean = np.divide(rsum[i], n, out=np.zeros_like(n), where=n > 0)
        var = np.divide(rsq[i], n, out=np.zeros_like(n), where=n > 0) - mean**2
        const = ok & (var < 1e-9)
        paid = const & np.isclose(mean, r_true)
        unpaid = const & np.isclose(mean, 0.0)
        w = n * ok

        def wmean(x, m, n=n):
            return float((x * n)[m].sum() / n[m].sum()) if m.any() else float("nan")

        events = rsum[i] / r_true
        rate = np.divide(events, n, out=np.zeros_like(n), where=n > 0)
        often = ok & (rate >= min_rate)

        out.append({
            "module": i,
            "true_reward": float(r_true),
            "paid_entries": int(paid.sum()),
            "paid_rhat_mean": wmean(R[i], paid),
            "unpaid_entries": int(unpaid.sum()),
            "unpaid_rhat_mean": wmean(R[i], unpaid),
            "visited_entries": int(ok.sum()),
            "visited_rhat_mean": wmean(R[i], ok),
            "visited_true_mean": wmean(mean, ok),
            "implied_entries": int(often.sum()),
            "implied_reward": float((n * R[i])[often].sum() / max(events[often].sum(), 1e-12))
            if often.any() else float("nan"),
            "rewarded_events": float(events[often].sum()),
            "visited_rms": float(np.sqrt((w * (R[i] - mean) ** 2).sum() / max(w.sum(), 1.0))),
        })
    return out


def rms_curves(res: dict, min_visits: int) -> np.ndarray:
    """Visit-weighted RMS error of ``rhat`` over learning, ``[checkpoints, M]``.

    The truth is each entry's mean true reward over the whole run; the
    weights are the run's final visit counts (entries visited at least
    ``min_visits`` times).
    """
    n = res["visits"].astype(float)
    mean = np.divide(res["reward_sum"], n, out=np.zeros_like(n), where=n > 0)
    w = n * (n >= min_visits)
    snaps = res["R_snapshots"].astype(float)
    err = (snaps - mean[None]) ** 2 * w[None]
    return np.sqrt(err.sum(axis=(2, 3)) / np.maximum(w.sum(axis=(1, 2)), 1.0)[None])


#: Runs (or resumes) the study: ``run(settings=None, out_dir=".", quick=False, seed=0,
#: progress=True)`` (:func:`sims.common.study_runner`).
run = study_runner("walkway", simulate, SETTINGS, RESULT_VERSION)
