"""The bandit variants' kernel: reference, hand-worked steps, gradients, the base model.

Issue 22, item 7. Each variant of :mod:`modfit.models.bandit_variants` is
checked against the plain-Python reference (values and, on dual numbers,
gradients), against three trials worked by hand, against finite differences,
and at its neutral values against the base ``bandit`` model's likelihood.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from modfit.agent.spec import ReplayData
from modfit.kernels.agent_grad import CREDIT_ORACLE, make_dims, pack_steps
from modfit.kernels.reference.bandit_variants import reference_loglik_grad, reference_logps
from modfit.models.agent_models import AGENT_MODELS
from modfit.models.bandit_variants import BANDIT_VARIANTS
from modfit.simulation import simulate_log

VARIANTS = sorted(BANDIT_VARIANTS)


def packed(choices, rewards, starts, n_arms=2):
    """Hand-made trials as the kernels read them (what ``prepare`` gives)."""
    T = len(choices)
    d = ReplayData(
        episode=np.cumsum(starts) - 1, active=np.ones((T, 1), dtype=bool),
        states=np.zeros((T, 1), dtype=np.int64),
        actions=np.asarray(choices, dtype=np.int64)[:, None],
        reward=np.asarray(rewards, dtype=float),
        module_rewards=np.asarray(rewards, dtype=float)[:, None],
    )
    steps, rew, n_rows = pack_steps(d, n_arms)
    dims = make_dims(CREDIT_ORACLE, True, True, True, n_rows, n_arms, np.array([n_arms]))
    return SimpleNamespace(dims=dims, steps=steps, rewards=rew, n_obs=T, A=n_arms, replay=d)


@pytest.fixture(scope="module")
def logs():
    """Two small logs: two arms in 2 blocks of 40 trials, three arms in one of 60."""
    two = simulate_log("bandit", "bandit-gainloss-sticky", n_subjects=1, n_episodes=2, seed=3,
                       task_settings={"n_trials": 40},
                       params={"alpha_pos": 0.6, "alpha_neg": 0.2, "kappa": 0.8})
    three = simulate_log("bandit", "bandit-lapse", n_subjects=1, n_episodes=1, seed=4,
                         task_settings={"n_trials": 60, "n_arms": 3}, params={"eps": 0.1})
    return two, three


def interior_point(model, rng):
    draws = {"alpha": rng.uniform(0.1, 0.9), "alpha_pos": rng.uniform(0.1, 0.9),
             "alpha_neg": rng.uniform(0.1, 0.9), "tau": rng.uniform(0.15, 1.5),
             "phi": rng.uniform(0.05, 0.6), "kappa": rng.uniform(-1.5, 1.5),
             "eps": rng.uniform(0.02, 0.4), "eta": rng.uniform(0.05, 0.8)}
    return {n: draws[n] for n in model.uses}


def reference_inputs(data):
    d = data.replay
    return d.episode_starts(), d.actions[:, 0], d.module_rewards[:, 0]


# -- hand-worked: three trials of each variant --------------------------------------
# Trials: arm 0 rewarded, arm 0 unrewarded, arm 1 rewarded (forget: 0 r, 1 r, 0 none).
HAND = {
    "bandit-gainloss": (
        {"alpha_pos": 0.5, "alpha_neg": 0.25, "tau": 1.0}, [0, 0, 1], [1, 0, 1],
        # Q = (0, 0); Q0 += 0.5 (1 - 0) = 0.5; Q0 += 0.25 (0 - 0.5) = 0.375
        [math.log(0.5), 0.5 - math.log(math.exp(0.5) + 1), -math.log(math.exp(0.375) + 1)],
    ),
    "bandit-forget": (
        {"alpha": 0.5, "tau": 1.0, "phi": 0.5}, [0, 1, 0], [1, 1, 0],
        # Q = (0, 0) -> (0.5, 0); arm 1: Q1 = 0.5, Q0 forgets halfway to 0: 0.25
        [math.log(0.5), -math.log(math.exp(0.5) + 1),
         0.25 - math.log(math.exp(0.25) + math.exp(0.5))],
    ),
    "bandit-sticky": (
        {"alpha": 0.5, "tau": 0.5, "kappa": 1.0}, [0, 0, 1], [1, 0, 1],
        # u = Q / 0.5 + 1 on the last arm: (0, 0); (1 + 1, 0); Q0 = 0.25: (0.5 + 1, 0)
        [math.log(0.5), 2.0 - math.log(math.exp(2.0) + 1), -math.log(math.exp(1.5) + 1)],
    ),
    "bandit-lapse": (
        {"alpha": 0.5, "tau": 1.0, "eps": 0.2}, [0, 0, 1], [1, 0, 1],
        # P = 0.8 softmax + 0.1; Q = (0, 0), (0.5, 0), (0.25, 0)
        [math.log(0.5), math.log(0.8 * math.exp(0.5) / (math.exp(0.5) + 1) + 0.1),
         math.log(0.8 / (math.exp(0.25) + 1) + 0.1)],
    ),
    "bandit-pearcehall": (
        {"alpha": 0.5, "tau": 1.0, "eta": 0.5}, [0, 0, 1], [0, 1, 1],
        # delta = 0 halves G0 (1 + 0.5 (0 - 1)); then Q0 = 0.5 * 0.5 * (1 - 0) = 0.25
        [math.log(0.5), math.log(0.5), -math.log(math.exp(0.25) + 1)],
    ),
    "bandit-gainloss-sticky": (
        {"alpha_pos": 0.5, "alpha_neg": 0.25, "tau": 1.0, "kappa": 1.0}, [0, 0, 1], [1, 0, 1],
        # Q0 = 0.5, then 0.375; u = Q + 1 on the last arm
        [math.log(0.5), 1.5 - math.log(math.exp(1.5) + 1), -math.log(math.exp(1.375) + 1)],
    ),
}


@pytest.mark.parametrize("name", VARIANTS)
def test_three_trials_worked_by_hand(name):
    params, choices, rewards, expected = HAND[name]
    model = BANDIT_VARIANTS[name]
    data = packed(choices, rewards, [True, False, False])
    np.testing.assert_allclose(model.step_logprobs(params, data), expected, rtol=0, atol=1e-14)
    ref = reference_logps({**params, **({"alpha_pos": params["alpha"],
                                          "alpha_neg": params["alpha"]} if "alpha" in params
                                         else {})}, 2, [True, False, False], choices, rewards)
    np.testing.assert_allclose(ref, expected, rtol=0, atol=1e-14)


def test_a_new_block_starts_from_q0_with_no_previous_choice():
    model = BANDIT_VARIANTS["bandit-sticky"]
    params = {"alpha": 0.5, "tau": 1.0, "kappa": 2.0}
    one = model.step_logprobs(params, packed([0, 0, 1], [1, 0, 1], [True, False, True]))
    assert one[2] == pytest.approx(math.log(0.5), abs=1e-15)


# -- the kernel against its plain-Python reference -----------------------------------
@pytest.mark.parametrize("name", VARIANTS)
def test_kernel_matches_the_reference_in_values_and_gradients(name, logs):
    model = BANDIT_VARIANTS[name]
    spec = model.spec()
    rng = np.random.default_rng(len(name))
    for log in logs:
        data = model.prepare(log, log.subjects[0])
        n_arms = log.meta.modules[0].n_actions
        for _ in range(2):
            point = interior_point(model, rng)
            theta = model.theta(point)
            starts, choices, rewards = reference_inputs(data)
            ref = reference_logps(
                {**point, **({"alpha_pos": point["alpha"], "alpha_neg": point["alpha"]}
                             if "alpha" in point else {})}, n_arms, starts, choices, rewards)
            np.testing.assert_allclose(model.step_logprobs(point, data), ref, rtol=1e-12,
                                       atol=1e-12)
            which = np.arange(len(theta))
            ll, grad = spec.loglik_grad(theta, data, which)
            ref_ll, ref_grad = reference_loglik_grad(point, model.uses, n_arms, starts,
                                                     choices, rewards)
            assert ll == pytest.approx(ref_ll, rel=1e-12)
            np.testing.assert_allclose(grad, ref_grad, rtol=1e-10, atol=1e-10)
            # any subset of the parameters, in any order
            sub = which[::-1][:2]
            _, g_sub = spec.loglik_grad(theta, data, sub)
            np.testing.assert_allclose(g_sub, grad[sub], rtol=1e-12, atol=1e-12)


def _richardson(f, x, j):
    h = 1e-3 * max(abs(x[j]), 0.05)

    def d(step):
        up, down = x.copy(), x.copy()
        up[j] += step
        down[j] -= step
        return (f(up) - f(down)) / (2 * step)

    return (4 * d(h / 2) - d(h)) / 3


@pytest.mark.parametrize("name", VARIANTS)
def test_exact_gradient_matches_finite_differences(name, logs):
    model = BANDIT_VARIANTS[name]
    spec = model.spec()
    rng = np.random.default_rng(7 + len(name))
    for log in logs:
        data = model.prepare(log, log.subjects[0])
        for _ in range(3):
            theta = model.theta(interior_point(model, rng))
            _, grad = spec.loglik_grad(theta, data, np.arange(len(theta)))
            fd = np.array([_richardson(lambda x, d=data: spec.loglik(x, d), theta, j)
                           for j in range(len(theta))])
            err = np.abs(grad - fd) / np.maximum(np.abs(fd), 1.0)
            assert err.max() < 1e-6, (name, grad, fd)


def test_gradient_of_the_lapse_at_zero_is_the_one_sided_derivative():
    model = BANDIT_VARIANTS["bandit-lapse"]
    data = packed([0, 1, 1, 0], [1, 0, 1, 1], [True, False, False, False])
    theta = model.theta({"alpha": 0.4, "tau": 0.7, "eps": 0.0})
    _, grad = model.spec().loglik_grad(theta, data, np.array([2]))
    h = 1e-7
    up = theta.copy()
    up[2] = h
    forward = (model.spec().loglik(up, data) - model.spec().loglik(theta, data)) / h
    assert grad[0] == pytest.approx(forward, rel=1e-5)


# -- at the neutral values, the base bandit ------------------------------------------
NEUTRAL_EXTRA = {"phi": 0.0, "kappa": 0.0, "eps": 0.0, "eta": 0.0}


@pytest.mark.parametrize("name", VARIANTS)
def test_neutral_values_give_the_base_bandit_likelihood(name, logs):
    model = BANDIT_VARIANTS[name]
    base = AGENT_MODELS["bandit"]
    base_spec = base.spec()
    for log in logs:
        base_data = base.prepare(log, log.subjects[0])
        data = model.prepare(log, log.subjects[0])
        for alpha, tau in ((0.3, 0.2), (0.75, 1.3)):
            point = {"alpha": alpha, "alpha_pos": alpha, "alpha_neg": alpha, "tau": tau,
                     **NEUTRAL_EXTRA}
            point = {n: point[n] for n in model.uses}
            theta_base = np.array([alpha, 1.0, tau, 0.0, 0.0, 0.0])
            expected = base_spec.loglik(theta_base, base_data)
            np.testing.assert_allclose(model.spec().loglik(model.theta(point), data), expected,
                                       rtol=1e-13)
            np.testing.assert_allclose(model.step_logprobs(point, data),
                                       base.step_logprobs(dict(zip(base.parameter_names,
                                                                   theta_base, strict=True)),
                                                          base_data), rtol=1e-12, atol=1e-13)


# -- one definition: the simulator records what the likelihood gives ----------------
@pytest.mark.parametrize("name", VARIANTS)
def test_the_simulator_records_the_likelihoods_probabilities(name):
    model = BANDIT_VARIANTS[name]
    params = interior_point(model, np.random.default_rng(11))
    log = simulate_log("bandit", name, n_subjects=2, n_episodes=2, seed=5, params=params,
                       task_settings={"n_trials": 30})
    for subject in log.subjects:
        data = model.prepare(log, subject)
        recorded = log.steps.loc[log.steps["subject"] == subject, "info_logp"].to_numpy()
        values = log.meta.subjects[subject]["params"]
        np.testing.assert_allclose(model.step_logprobs(values, data), recorded, atol=1e-12)
        probs = model.choice_probs(model.theta(values)[None, :], data)
        chosen = probs[0, np.arange(data.n_obs), 0, data.replay.actions[:, 0]]
        np.testing.assert_allclose(np.log(chosen), recorded, atol=1e-12)
        np.testing.assert_allclose(probs.sum(axis=3), 1.0, atol=1e-12)


def test_a_variant_refuses_a_log_with_two_choosers():
    from modfit.errors import ModelSpecError
    from modfit.formats import read_log

    log = read_log("datasets/bimanual_credit_sim.csv")  # two hands: two choosers
    with pytest.raises(ModelSpecError, match="one chooser"):
        BANDIT_VARIANTS["bandit-sticky"].check_log(log)
    with pytest.raises(ModelSpecError, match="no parameter 'beta'"):
        simulate_log("bandit", "bandit-sticky", params={"beta": 0.5})
