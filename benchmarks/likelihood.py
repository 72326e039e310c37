"""Speed of the likelihood kernels against their plain-Python references, in one run.

Prints nanoseconds per step of each compiled kernel, the reference's, and the
ratio; then the whole job of fitting a 50-subject, 300-trial bimanual log with
5 starts each, on 1 and 2 processes. Run: ``python benchmarks/likelihood.py``
(``--quick`` for fewer repetitions).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from modfit.fit import fit
from modfit.kernels.reference import expert as expert_reference
from modfit.kernels.reference.agent import reference_loglik
from modfit.models.registry import get_model
from modfit.simulation import simulate_log

VR = Path(__file__).resolve().parents[2] / "shared" / "data" / "walkway-vr"


def per_call(fn, min_time: float) -> float:
    fn()  # compile / warm up
    n, t0 = 0, time.perf_counter()
    while True:
        fn()
        n += 1
        elapsed = time.perf_counter() - t0
        if elapsed >= min_time:
            return elapsed / n


def learner_case(task, model_name, settings=None, n_episodes=None, params=None):
    log = simulate_log(task, model_name, n_subjects=1, seed=1, n_episodes=n_episodes,
                       task_settings=settings, params=params)
    m = get_model(model_name)
    data = m.prepare(log, log.subjects[0])
    spec = m.spec(log.meta)
    theta = spec.defaults
    cfg = m.config(dict(zip(spec.names, theta, strict=True)))
    mods = m.make_adapter().agent_modules(log.meta.modules, log.meta.shared_actions)[0]
    n_states = [x.n_states for x in mods]
    n_actions = [x.n_actions for x in mods]

    def fast():
        spec.loglik(theta, data)

    def slow():
        reference_loglik(cfg, n_states, n_actions, data.shared, data.replay)

    return data.n_obs, fast, slow


def expert_case(log_path):
    from modfit.formats.walkway_vr import read_walkway_vr

    log = read_walkway_vr(log_path)
    m = get_model("walkway-expert")
    spec = m.spec(log.meta)
    data = m.prepare(log, log.subjects[0])
    theta = spec.defaults
    M = len(data.modules)
    w, g, kappa = theta[:M], theta[M:2 * M], theta[2 * M]
    sign = np.array([-1.0 if n == "obstacle" else 1.0 for n in data.modules])

    def fast():
        spec.loglik(theta, data)

    def slow():
        expert_reference.step_logp(w, g, sign, kappa, data.D, data.active, data.turns,
                                   data.actions)

    return data.n_obs, fast, slow


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    t_min = 0.2 if args.quick else 1.0
    cases = {
        "bimanual-decomposed (300 trials)": learner_case("bimanual", "bimanual-decomposed"),
        "bimanual-joint (300 trials)": learner_case("bimanual", "bimanual-joint"),
        "bimanual-credit (300 trials)": learner_case(
            "bimanual", "bimanual-credit", {"feedback": "summed"}
        ),
        "bandit (4 x 100 trials)": learner_case("bandit", "bandit"),
        "walkway learner (modular)": learner_case("walkway", "modular", n_episodes=3),
    }
    if VR.exists():
        cases["walkway expert (VR subject 31)"] = expert_case(VR / "subj31")
    print(f"{'kernel':36s} {'steps':>6s} {'compiled ns/step':>17s} "
          f"{'reference ns/step':>18s} {'ratio':>8s}")
    for name, (steps, fast, slow) in cases.items():
        tf = per_call(fast, t_min) / steps * 1e9
        ts = per_call(slow, t_min / 2) / steps * 1e9
        print(f"{name:36s} {steps:6d} {tf:17.1f} {ts:18.1f} {ts / tf:8.1f}x")

    n_subjects = 10 if args.quick else 50
    log = simulate_log("bimanual", "bimanual-credit", n_subjects=n_subjects, seed=7,
                       task_settings={"feedback": "summed"})
    fit(log, "bimanual-decomposed", subjects=log.subjects[:1], progress=False, starts=1)
    print(f"\nwhole job: fit {n_subjects} subjects x 300 trials, 5 starts each")
    times = {}
    for model in ("bimanual-decomposed", "bimanual-credit"):
        for workers in (1, 2):
            t0 = time.perf_counter()
            fit(log, model, starts=5, progress=False, workers=workers)
            times[model, workers] = time.perf_counter() - t0
            print(f"  {model:22s} {workers} worker(s): {times[model, workers]:7.2f} s")
        print(f"  {model:22s} speed-up on 2 workers: "
              f"{times[model, 1] / times[model, 2]:.2f}x")


if __name__ == "__main__":
    main()
