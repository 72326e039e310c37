"""Simulation speed per task: compiled agent step against the plain-Python reference.

For each task, steps per second of (1) the simulator ``run_agent`` (Python
loop over the compiled agent kernels and the task's compiled dynamics), (2) the
same loop with the plain-Python reference agent, and (3) where a study needs
it, the fully compiled study loop of ``sims/fast_loop.py``; ratios measured in
one run. Run: ``python benchmarks/simulate.py [--quick]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from modfit.kernels.reference.agent import ReferenceAgent
from modfit.models.registry import get_model
from modfit.simulate import TASK_AGENT_DEFAULTS, run_agent
from modfit.tasks.registry import make_task


class ReferenceStepAgent:
    """``ModularAgent``'s interface over :class:`ReferenceAgent` (the slow, plain step)."""

    def __init__(self, inner: ReferenceAgent):
        self.inner = inner

    def begin_episode(self, obs, info, episode, n_episodes, rng):
        given = info.get("given_active")
        return np.asarray(info["relevant"] if given is None else given, dtype=bool)

    def act(self, obs, active, rng):
        return self.inner.act(np.asarray(obs), active, rng)

    def learn(self, obs, actions, active, G, own_rewards=None, last_step=False):
        own = np.full(self.inner.M, np.nan) if own_rewards is None else own_rewards
        self.inner.learn(np.asarray(obs), actions, active, G, own, last_step)


def steps_per_second(task_name, n_episodes, agent_factory=None, fast=False):
    model = get_model("modular")
    values = {**TASK_AGENT_DEFAULTS[task_name]}
    if values.get("scheduler") in ("softmax", "random"):
        values["scheduler"] = "oracle"  # the reference loop has no scheduler
    cfg = model.config(values)
    task = make_task(task_name)
    if fast:
        from sims.fast_loop import run_fast

        run_fast(task, cfg, 1, 0)
        t0 = time.perf_counter()
        out = run_fast(task, cfg, n_episodes, 1)
        steps = int(np.sum(out.steps))
        return steps / (time.perf_counter() - t0)
    if agent_factory is not None:
        import importlib

        sim = importlib.import_module("modfit.simulate")

        original = sim.ModularAgent
        sim.ModularAgent = lambda c, mods, shared: agent_factory(c, mods, shared)
        try:
            t0 = time.perf_counter()
            traj = run_agent(task, cfg, n_episodes, 1)
        finally:
            sim.ModularAgent = original
    else:
        run_agent(task, cfg, 1, 0)
        t0 = time.perf_counter()
        traj = run_agent(task, cfg, n_episodes, 1)
    return traj.data.n_steps / (time.perf_counter() - t0)


def reference_agent(cfg, modules, shared):
    inner = ReferenceAgent(cfg, [m.n_states for m in modules], [m.n_actions for m in modules],
                           shared)
    return ReferenceStepAgent(inner)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    scale = 1 if args.quick else 5
    episodes = {"gridworld": 40, "foraging": 40, "walkway": 4, "bimanual": 2, "bandit": 10}
    print("steps per second; 'loop' = the compiled study loop of sims/fast_loop.py")
    print(f"{'task':10s} {'reference':>10s} {'run_agent':>10s} {'ratio':>7s} {'loop':>10s}"
          f" {'ratio':>7s}")
    for task, n in episodes.items():
        fast = steps_per_second(task, n * scale)
        slow = steps_per_second(task, max(1, n * scale // 5), reference_agent)
        loop = ""
        if task in ("gridworld", "foraging", "walkway"):
            rate = steps_per_second(task, n * scale * 5, fast=True)
            loop = f"{rate:10.0f} {rate / slow:6.1f}x"
        print(f"{task:10s} {slow:10.0f} {fast:10.0f} {fast / slow:6.1f}x {loop}")


if __name__ == "__main__":
    main()
