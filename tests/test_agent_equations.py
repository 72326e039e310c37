"""The agent's equations against hand-worked steps (MODEL.md 2-5)."""

import math

import numpy as np
import pytest

from modfit.agent.agent import ModularAgent
from modfit.agent.config import AgentConfig
from modfit.agent.spec import ModuleSpec
from modfit.errors import ModelSpecError

TWO = [ModuleSpec("a", 2, 2), ModuleSpec("b", 2, 2)]
BOTH = np.array([True, True])


def agent(**kw):
    shared = kw.pop("shared", True)
    modules = kw.pop("modules", TWO)
    return ModularAgent(AgentConfig(**kw), modules, shared)


def test_eq10_shared_softmax_sums_module_values():
    ag = agent(tau=0.5)
    ag.Q[0, 1] = [1.0, 0.0]
    ag.Q[1, 0] = [0.0, 0.5]
    # summed Q = [1.0, 0.5]; / tau = [2, 1]; P(a=0) = e^2 / (e^2 + e^1)
    expected = math.log(math.exp(2) / (math.exp(2) + math.exp(1)))
    from modfit.kernels import agent as kernels

    work = np.empty(2)
    lp = kernels.action_logprob(
        ag.Q, np.array([1, 0]), np.array([0, 0]), BOTH, ag.n_actions, 0.5, True, work
    )
    assert lp == pytest.approx(expected, abs=1e-12)


def test_eq10_separate_actions_factorise():
    ag = agent(tau=1.0, shared=False)
    ag.Q[0, 0] = [1.0, 0.0]
    ag.Q[1, 0] = [0.0, 2.0]
    from modfit.kernels import agent as kernels

    lp = kernels.action_logprob(
        ag.Q, np.array([0, 0]), np.array([0, 1]), BOTH, ag.n_actions, 1.0, False, np.empty(2)
    )
    p0 = math.exp(1) / (math.exp(1) + 1)
    p1 = math.exp(2) / (math.exp(2) + 1)
    assert lp == pytest.approx(math.log(p0) + math.log(p1), abs=1e-12)


def test_eq14_16_fixed_beta_jacobi_step():
    ag = agent(beta=0.1, alpha=0.0, gamma=0.0)
    ag.R[0, 0, 1] = 1.0
    ag.R[1, 1, 1] = 2.0
    ag.learn([0, 1], np.array([1, 1]), BOTH, G=5.0)
    # delta = 5 - (1 + 2) = 2, both modules use the same delta
    assert ag.R[0, 0, 1] == pytest.approx(1.2)
    assert ag.R[1, 1, 1] == pytest.approx(2.2)


def test_eq20_variance_weighted_beta_and_variance_update():
    ag = agent(credit="variance", sigma_obs2=1.0, q=0.05, alpha=0.0, gamma=0.0)
    ag.R[0, 0, 0], ag.R[1, 0, 0] = 1.0, 2.0
    ag.P[0, 0, 0], ag.P[1, 0, 0] = 1.0, 3.0
    ag.learn([0, 0], np.array([0, 0]), BOTH, G=5.0)
    # beta_a = 1 / (1 + 3 + 1) = 0.2, beta_b = 0.6, delta = 2
    assert ag.R[0, 0, 0] == pytest.approx(1.4)
    assert ag.R[1, 0, 0] == pytest.approx(3.2)
    assert ag.P[0, 0, 0] == pytest.approx(0.8 * 1.0 + 0.05)
    assert ag.P[1, 0, 0] == pytest.approx(0.4 * 3.0 + 0.05)


def test_noise_model_treats_G_as_own_reward():
    ag = agent(credit="noise", beta=0.5, alpha=0.0, gamma=0.0)
    ag.R[0, 0, 0], ag.R[1, 0, 0] = 1.0, 2.0
    ag.learn([0, 0], np.array([0, 0]), BOTH, G=4.0)
    assert ag.R[0, 0, 0] == pytest.approx(2.5)
    assert ag.R[1, 0, 0] == pytest.approx(3.0)


def test_oracle_learns_own_rewards():
    ag = agent(credit="oracle", beta=0.5, alpha=0.0, gamma=0.0)
    ag.learn([0, 0], np.array([0, 0]), BOTH, G=4.0, own_rewards=[1.0, 3.0])
    assert ag.R[0, 0, 0] == pytest.approx(0.5)
    assert ag.R[1, 0, 0] == pytest.approx(1.5)


def test_kalman_single_entry_is_scalar_filter():
    one = [ModuleSpec("a", 1, 1)]
    ag = agent(credit="kalman", p0=1.0, sigma_obs2=1.0, q=0.0, alpha=0.0, modules=one)
    ag.learn([0], np.array([0]), np.array([True]), G=2.0)
    assert ag.R[0, 0, 0] == pytest.approx(1.0)  # gain 1 / (1 + 1)
    assert ag.C[0, 0] == pytest.approx(0.5)


def test_kalman_splits_reward_between_two_coactive_entries():
    one_each = [ModuleSpec("a", 1, 1), ModuleSpec("b", 1, 1)]
    ag = agent(credit="kalman", p0=1.0, sigma_obs2=0.0, q=0.0, alpha=0.0, modules=one_each)
    ag.learn([0, 0], np.array([0, 0]), BOTH, G=2.0)
    # prior N(0, I), exact observation r_a + r_b = 2 -> posterior mean (1, 1)
    assert ag.R[0, 0, 0] == pytest.approx(1.0)
    assert ag.R[1, 0, 0] == pytest.approx(1.0)
    # posterior covariance of (r_a, r_b): [[0.5, -0.5], [-0.5, 0.5]]
    ia, ib = 0, ag.S * ag.A
    assert ag.C[ia, ib] == pytest.approx(-0.5)


def test_eq17_18_sarsa_bootstraps_on_next_state_and_action():
    ag = agent(alpha=0.1, beta=0.0, gamma=0.9)
    one = np.array([True, False])
    ag.Q[0, 0, 1] = 0.5
    ag.R[0, 0, 1] = 1.0
    ag.Q[0, 1, 0] = 2.0
    ag.learn([0, 0], np.array([1, -1]), one, G=0.0)
    assert ag.Q[0, 0, 1] == 0.5  # pending until a' is known
    ag.learn([1, 0], np.array([0, -1]), one, G=0.0)
    # 0.5 + 0.1 * (1 + 0.9 * 2 - 0.5) = 0.73
    assert ag.Q[0, 0, 1] == pytest.approx(0.73)


def test_terminal_episode_end_has_no_bootstrap():
    ag = agent(alpha=0.5, beta=0.0, gamma=0.9, episode_end="terminal")
    one = np.array([True, False])
    ag.R[0, 1, 1] = 2.0
    ag.Q[0, 1, 1] = 1.0
    ag.learn([1, 0], np.array([1, -1]), one, G=0.0, last_step=True)
    assert ag.Q[0, 1, 1] == pytest.approx(1.0 + 0.5 * (2.0 - 1.0))
    assert ag.pend_s[0] == -1


def test_truncated_episode_end_completes_at_next_activation():
    ag = agent(alpha=0.5, beta=0.0, gamma=0.9, episode_end="truncate")
    one = np.array([True, False])
    ag.R[0, 1, 1] = 2.0
    ag.Q[0, 1, 1] = 1.0
    ag.Q[0, 0, 0] = 3.0
    ag.learn([1, 0], np.array([1, -1]), one, G=0.0, last_step=True)
    assert ag.Q[0, 1, 1] == 1.0 and ag.pend_s[0] == 1
    # module b alone in the next episode: a's transition stays pending
    ag.learn([0, 0], np.array([-1, 0]), np.array([False, True]), G=0.0)
    assert ag.pend_s[0] == 1
    ag.learn([0, 0], np.array([0, -1]), one, G=0.0)
    assert ag.Q[0, 1, 1] == pytest.approx(1.0 + 0.5 * (2.0 + 0.9 * 3.0 - 1.0))


def test_zero_discount_updates_at_once_like_a_delta_rule():
    bandit = [ModuleSpec("choice", 1, 2)]
    ag = agent(alpha=0.3, beta=1.0, gamma=0.0, modules=bandit)
    ag.learn([0], np.array([1]), np.array([True]), G=1.0)
    assert ag.Q[0, 0, 1] == pytest.approx(0.3)  # Q <- Q + alpha * (r - Q)


def test_eq13_scheduler_picks_by_softmax_over_initial_values():
    mods = [ModuleSpec(f"m{i}", 1, 1) for i in range(3)]
    ag = ModularAgent(AgentConfig(scheduler="softmax", n_active=1), mods, True)
    ag.Q[:, 0, 0] = [0.0, 1.0, 2.0]
    rng = np.random.default_rng(0)
    counts = np.zeros(3)
    info = {"relevant": np.ones(3, bool), "given_active": None}
    for _ in range(20000):
        counts += ag.begin_episode([0, 0, 0], info, 0, 1, rng)
    p = np.exp([0.0, 1.0 / 3, 2.0 / 3])  # temperature 3 at the first episode
    np.testing.assert_allclose(counts / counts.sum(), p / p.sum(), atol=0.01)


def test_scheduler_temperature_anneals_from_start_to_end():
    ag = agent(scheduler="softmax", sched_temp_start=3.0, sched_temp_end=0.01)
    assert ag.scheduler_temperature(0, 100) == pytest.approx(3.0)
    assert ag.scheduler_temperature(99, 100) == pytest.approx(0.01)


@pytest.mark.parametrize(
    "kw",
    [{"alpha": 1.5}, {"tau": 0.0}, {"credit": "bogus"}, {"gamma": -0.1}, {"beta": -1}],
)
def test_impossible_settings_are_refused(kw):
    with pytest.raises(ModelSpecError):
        AgentConfig(**kw)


def test_kalman_refuses_huge_tables():
    big = [ModuleSpec(f"m{i}", 626, 8) for i in range(20)]
    with pytest.raises(ModelSpecError, match="Kalman"):
        ModularAgent(AgentConfig(credit="kalman"), big, True)
