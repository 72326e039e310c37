"""Speed of the learner likelihood: value alone and value + exact gradient, in one run.

For the plain bandit and bimanual models (and a gridworld learner for
context) prints nanoseconds per step of

- ``value``: ``spec.loglik(theta, data)`` on prepared data (what a fitter calls);
- ``value+grad``: ``spec.loglik_grad(theta, data, which)`` for two free parameters;
- ``kernel``: the compiled kernels themselves, without the Python call;
- ``fd-grad``: the value + gradient by central differences (``1 + 2 * 2`` values);
- ``reference``: the plain-Python reference likelihood,

and the ratios. Times are CPU time of this process (``time.process_time``), the
best of several repeats, so other processes on a shared machine inflate them
less than wall time would. Run from the root of a checkout:
``python -m benchmarks.learner_gradient`` (``--quick`` for fewer repeats).
"""

from __future__ import annotations

import argparse

import numpy as np

from benchmarks.timing import per_call
from modfit.kernels import agent_grad, agent_myopic
from modfit.kernels.reference.agent import reference_loglik
from modfit.models.registry import get_model
from modfit.simulation import simulate_log


def case(task, model_name, task_settings=None, n_episodes=None):
    """A simulated subject prepared for ``model_name``: ``(model, spec, data, theta, which)``."""
    log = simulate_log(task, model_name, n_subjects=1, seed=1, n_episodes=n_episodes,
                       task_settings=task_settings)
    model = get_model(model_name)
    spec = model.spec(log.meta)
    data = model.prepare(log, log.subjects[0])
    theta = np.array([log.meta.subjects[log.subjects[0]]["params"][n] for n in spec.names])
    which = np.array([spec.index(n) for n in model.default_free[:2]], dtype=np.int64)
    return model, spec, data, theta, which


def kernels_for(model, spec, data, theta, which):
    """The compiled value and value + gradient calls the spec dispatches to."""
    layout, base = model.settings_layout()
    myopic = model.credit in ("fixed", "noise", "oracle") and theta[spec.index("gamma")] == 0
    grad, no_logp = np.empty(which.shape[0]), np.empty(0)
    args = (layout, base, data.dims, data.steps, data.rewards)
    if myopic:
        value_kernel = agent_myopic.VALUE_KERNELS[data.myopic_variant]
        grad_kernel = agent_myopic.GRAD_KERNELS[data.myopic_variant]
        k_size = agent_myopic.k_size_for(len(which))

        def value():
            return value_kernel(theta, *args)

        def value_grad():
            return grad_kernel(theta, which, *args, no_logp, grad, k_size)
    else:
        rows = theta[None, :]

        def value():
            return agent_grad.replay_loglik_rows(rows, *args)

        def value_grad():
            return agent_grad.replay_loglik_grad(theta, which, *args, no_logp, grad)
    return value, value_grad


def fd_gradient(spec, data, theta, which):
    h = 1e-6
    ll = spec.loglik(theta, data)
    for j in which:
        up, down = theta.copy(), theta.copy()
        up[j] += h
        down[j] -= h
        spec.loglik(up, data)
        spec.loglik(down, data)
    return ll


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    repeats, t_min = (3, 0.05) if args.quick else (7, 0.2)
    cases = {
        "bandit (20 blocks x 10 trials)": ("bandit", "bandit", {"n_trials": 10}, 20),
        "bandit (4 blocks x 100 trials)": ("bandit", "bandit", None, None),
        "bimanual-decomposed (300 trials)": ("bimanual", "bimanual-decomposed", None, None),
        "bimanual-joint (300 trials)": ("bimanual", "bimanual-joint", None, None),
        "bimanual-credit (300 trials)": ("bimanual", "bimanual-credit",
                                         {"feedback": "summed"}, None),
        "gridworld modular (20 episodes)": ("gridworld", "modular", None, 20),
    }
    print(f"{'model':34s} {'steps':>5s} {'value':>7s} {'v+grad':>7s} {'kernel':>7s} "
          f"{'k+grad':>7s} {'fd-grad':>8s} {'reference':>10s} {'ref/value':>9s} "
          f"{'fd/grad':>8s}   (ns per step, CPU time)")
    for label, (task, name, settings, episodes) in cases.items():
        steps, ns = measure(task, name, settings, episodes, repeats, t_min)
        print(f"{label:34s} {steps:5d} {ns['value']:7.1f} {ns['v+grad']:7.1f} "
              f"{ns['kernel']:7.1f} {ns['k+grad']:7.1f} {ns['fd-grad']:8.1f} "
              f"{ns['reference']:10.0f} {ns['reference'] / ns['value']:8.0f}x "
              f"{ns['fd-grad'] / ns['v+grad']:7.1f}x")


def measure(task, name, settings, episodes, repeats, t_min) -> tuple[int, dict]:
    """Steps of one simulated subject and ns per step of each way to score it."""
    model, spec, data, theta, which = case(task, name, settings, episodes)
    value_k, grad_k = kernels_for(model, spec, data, theta, which)
    cfg = model.config(dict(zip(spec.names, theta, strict=True)), episode_end=data.episode_end)
    n_states = [int(s) for s in (data.replay.states.max(axis=0) + 1).clip(min=1)]
    n_actions = [int(a) for a in data.n_actions]
    t = {
        "value": per_call(lambda: spec.loglik(theta, data), t_min, repeats=repeats),
        "v+grad": per_call(lambda: spec.loglik_grad(theta, data, which), t_min, repeats=repeats),
        "kernel": per_call(value_k, t_min, repeats=repeats),
        "k+grad": per_call(grad_k, t_min, repeats=repeats),
        "fd-grad": per_call(lambda: fd_gradient(spec, data, theta, which), t_min, repeats=repeats),
        "reference": per_call(
            lambda: reference_loglik(cfg, n_states, n_actions, data.shared, data.replay),
            t_min, repeats=1,
        ),
    }
    return data.n_obs, {k: v / data.n_obs * 1e9 for k, v in t.items()}

if __name__ == "__main__":
    main()
