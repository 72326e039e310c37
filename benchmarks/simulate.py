"""Simulation speed per task: the compiled episode loop against the plain-Python loops.

For each task, steps per second of

1. ``reference``: the plain-Python Gymnasium loop
   (:func:`modfit.kernels.reference.episode.play`) with the plain-Python
   reference agent (:class:`modfit.kernels.reference.agent.ReferenceAgent`);
2. ``gym loop``: the same Python loop with modfit's compiled agent kernels
   (what a Gymnasium user stepping ``env.step`` gets);
3. ``run_agent``: :func:`modfit.simulate.run_agent`, every step recorded,
   on the one compiled episode loop (:func:`modfit.kernels.episode.episode_loop`);
4. ``run_fast``: the chapter studies' driver (``sims/fast_loop.py``), the
   same compiled loop without step records.

Ratios are against (1), measured in one run. Run from a checkout:
``python benchmarks/simulate.py [--quick]``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # this checkout's modfit and sims

from modfit.agent.agent import ModularAgent  # noqa: E402
from modfit.kernels.reference import episode as reference_episode  # noqa: E402
from modfit.kernels.reference.agent import ReferenceAgent  # noqa: E402
from modfit.models.registry import get_model  # noqa: E402
from modfit.simulate import TASK_AGENT_DEFAULTS, run_agent  # noqa: E402
from modfit.tasks.registry import make_task  # noqa: E402
from sims.fast_loop import run_fast  # noqa: E402


class ReferenceStepAgent:
    """``ModularAgent``'s episode interface over :class:`ReferenceAgent` (the plain step)."""

    def __init__(self, config, modules, shared):
        self.inner = ReferenceAgent(config, [m.n_states for m in modules],
                                    [m.n_actions for m in modules], shared)

    def begin_episode(self, obs, info, episode, n_episodes, rng):
        given = info.get("given_active")
        return np.asarray(info["relevant"] if given is None else given, dtype=bool)

    def act(self, obs, active, rng):
        return self.inner.act(np.asarray(obs), active, rng)

    def learn(self, obs, actions, active, G, own_rewards=None, last_step=False):
        self.inner.learn(np.asarray(obs), actions, active, G, own_rewards, last_step)


def config_for(task_name):
    values = {**TASK_AGENT_DEFAULTS[task_name]}
    if values.get("scheduler") in ("softmax", "random"):
        values["scheduler"] = "oracle"  # the reference agent has no scheduler
    return get_model("modular").config(values)


def rate(run, n_episodes) -> float:
    run(1)  # compile or load the cached kernels
    t0 = time.perf_counter()
    steps = run(n_episodes)
    return steps / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    scale = 1 if args.quick else 5
    episodes = {"gridworld": 40, "foraging": 40, "walkway": 4, "bimanual": 2, "bandit": 10}
    print("steps per second (ratio to the plain-Python reference), measured in this run")
    print(f"{'task':10s} {'reference':>10s} {'gym loop':>16s} {'run_agent':>16s} "
          f"{'run_fast':>16s}")
    for name, n in episodes.items():
        cfg = config_for(name)

        def python_loop(k, agent_class, name=name, cfg=cfg):
            task = make_task(name)
            agent = agent_class(cfg, task.modules, task.shared_actions)
            return len(reference_episode.play(task, agent, k, 1))

        slow = rate(lambda k: python_loop(k, ReferenceStepAgent), max(1, n * scale // 5))
        gym = rate(lambda k: python_loop(k, ModularAgent), n * scale)
        compiled = rate(
            lambda k, name=name, cfg=cfg: run_agent(make_task(name), cfg, k, 1).data.n_steps,
            n * scale * 5,
        )
        fast = rate(
            lambda k, name=name, cfg=cfg: int(run_fast(make_task(name), cfg, k, 1).steps.sum()),
            n * scale * 5,
        )
        cells = [f"{r:9.0f} ({r / slow:4.1f}x)" for r in (gym, compiled, fast)]
        print(f"{name:10s} {slow:10.0f} " + " ".join(f"{c:>16s}" for c in cells))


if __name__ == "__main__":
    main()
