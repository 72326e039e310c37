"""Simulate the expert (non-learning) modular walker in the walkway task.

The walker chooses each step's turn by the softmax of the expert utilities of
:mod:`modfit.models.expert`, computed by the same kernel the likelihood uses,
from the task's distances and angles; so a simulated log scored at its
generating parameters gives back the recorded log-probabilities.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from modfit.agent.spec import ReplayData
from modfit.kernels import expert as kernels
from modfit.models.expert import distances_after_turns, geometry_settings, module_sign
from modfit.simulate import Trajectory


def run_expert(task, model, params: dict, n_episodes: int, seed) -> Trajectory:
    """One subject's walk: ``n_episodes`` episodes of ``task`` under ``params``."""
    seq = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    task_seq, agent_seq = seq.spawn(2)
    rng = np.random.default_rng(agent_seq)
    names = [m.name for m in task.modules]
    w, g, kappa = model._arrays(params, names)
    log_g = np.log(g)
    sign = np.array([module_sign(m) for m in names])
    s = task.settings
    turns = np.asarray(s["turns"], dtype=float)
    costurn = np.cos(np.radians(turns))
    geo = geometry_settings(SimpleNamespace(settings=s))
    radii = geo["radii"]
    M, A = len(names), len(turns)
    rows = {k: [] for k in ("episode", "active", "states", "actions", "reward", "own", "logp")}
    raw: dict[str, list] = {}
    u = np.empty(A)
    for e in range(n_episodes):
        obs, info = task.reset(seed=int(task_seq.generate_state(1)[0]) if e == 0 else None)
        task.activate(np.ones(M, dtype=bool))
        for _ in range(task.episode_len):
            fields = task.raw_fields()
            D = np.empty((1, M, A))
            for j, m in enumerate(names):
                D[0, j] = distances_after_turns(
                    [fields[f"d_{m}"]],
                    [fields[f"angle_{m}"]],
                    turns,
                    s["step_len"],
                    radius=radii.get(m, 0.0),
                    path=(m == "path"),
                    half_width=s["path_width"] / 2,
                    lookahead=s["path_lookahead"],
                )[0]
            present = ~np.isnan(D[0, :, 0])
            kernels.expert_utilities(w, log_g, sign, kappa, D, present, costurn, 0, u)
            logp = u - (u.max() + np.log(np.exp(u - u.max()).sum()))
            a = int(np.searchsorted(np.cumsum(np.exp(logp)), rng.random()))
            a = min(a, A - 1)
            obs_next, G, terminated, truncated, step_info = task.step(a)
            rows["episode"].append(e)
            rows["active"].append(np.ones(M, dtype=bool))
            rows["states"].append(np.asarray(obs, dtype=np.int64))
            rows["actions"].append(np.full(M, a, dtype=np.int64))
            rows["reward"].append(G)
            rows["own"].append(np.asarray(step_info["module_rewards"], dtype=float))
            rows["logp"].append(logp[a])
            for key, value in step_info.get("raw", {}).items():
                raw.setdefault(key, []).append(value)
            obs = obs_next
            if terminated or truncated:
                break
    data = ReplayData(
        episode=np.asarray(rows["episode"], dtype=np.int64),
        active=np.asarray(rows["active"]),
        states=np.asarray(rows["states"]),
        actions=np.asarray(rows["actions"]),
        reward=np.asarray(rows["reward"], dtype=float),
        module_rewards=np.asarray(rows["own"]),
    )
    return Trajectory(
        data=data, logp=np.asarray(rows["logp"]), raw={k: np.asarray(v) for k, v in raw.items()}
    )
