"""The time-out episode end (Pardo et al. 2018), eq. 20 without sigma_obs^2 and the
scheduler's anneal length: hand-worked steps, kernel against reference, refusals."""

import numpy as np
import pytest

from modfit.agent.agent import ModularAgent
from modfit.agent.config import CREDIT_RULES, AgentConfig
from modfit.agent.spec import ModuleSpec
from modfit.errors import ModelSpecError, UserError
from modfit.kernels.reference.agent import ReferenceAgent

TWO = [ModuleSpec("a", 2, 2), ModuleSpec("b", 2, 2)]
ONE = np.array([True, False])


def agent(**kw):
    return ModularAgent(AgentConfig(**kw), TWO, True)


# ---------------------------------------------------------------- time-out rule


def test_timeout_bootstraps_on_the_observed_final_state():
    ag = agent(alpha=0.5, beta=0.0, gamma=0.9, episode_end="timeout")
    ag.R[0, 1, 1] = 2.0
    ag.Q[0, 1, 1] = 1.0
    ag.Q[0, 0] = [3.0, 0.5]  # final state s' = 0: max_a Q(s', a) = 3
    ag.learn([1, 0], np.array([1, -1]), ONE, G=0.0, last_step=True, next_obs=[0, 1])
    # 1 + 0.5 * (2 + 0.9 * 3 - 1) = 2.85
    assert ag.Q[0, 1, 1] == pytest.approx(2.85)
    assert ag.pend_s[0] == -1 and ag.pend_a[0] == -1
    assert ag.Q[1].sum() == 0.0  # inactive module untouched


def test_timeout_at_a_terminal_state_has_no_bootstrap():
    ag = agent(alpha=0.5, beta=0.0, gamma=0.9, episode_end="timeout")
    ag.R[0, 1, 1] = 2.0
    ag.Q[0, 1, 1] = 1.0
    ag.Q[0, 0] = [3.0, 0.5]
    ag.learn([1, 0], np.array([1, -1]), ONE, G=0.0, last_step=True, next_obs=None)
    assert ag.Q[0, 1, 1] == pytest.approx(1.0 + 0.5 * (2.0 - 1.0))
    assert ag.pend_s[0] == -1


def test_timeout_uses_the_rhat_of_the_step_just_credited():
    # beta = 0.5, G = 4, rhat 0 -> 2; target 2 + 0.9 * max(1, -1) = 2.9; Q 0 -> 0.29
    ag = agent(alpha=0.1, beta=0.5, gamma=0.9, episode_end="timeout")
    ag.Q[0, 1] = [1.0, -1.0]
    ag.learn([0, 0], np.array([0, -1]), ONE, G=4.0, last_step=True, next_obs=[1, 0])
    assert ag.R[0, 0, 0] == pytest.approx(2.0)
    assert ag.Q[0, 0, 0] == pytest.approx(0.29)


def test_steps_before_the_last_are_plain_sarsa_under_timeout():
    ag = agent(alpha=0.1, beta=0.0, gamma=0.9, episode_end="timeout")
    ag.Q[0, 0, 1] = 0.5
    ag.R[0, 0, 1] = 1.0
    ag.Q[0, 1, 0] = 2.0
    ag.learn([0, 0], np.array([1, -1]), ONE, G=0.0, next_obs=[1, 0])  # not last: ignored
    assert ag.Q[0, 0, 1] == 0.5 and ag.pend_s[0] == 0
    ag.learn([1, 0], np.array([0, -1]), ONE, G=0.0)
    assert ag.Q[0, 0, 1] == pytest.approx(0.73)


@pytest.mark.parametrize("credit", [c for c in CREDIT_RULES if c != "kalman"] + ["kalman"])
@pytest.mark.parametrize("shared", [True, False])
def test_timeout_kernel_matches_reference(credit, shared):
    rng = np.random.default_rng(CREDIT_RULES.index(credit) + 10 * shared)
    n_act = 3 if shared else None
    modules = [ModuleSpec("a", 3, n_act or 2), ModuleSpec("b", 4, n_act or 3),
               ModuleSpec("c", 2, n_act or 2)]
    cfg = AgentConfig(alpha=0.3, beta=0.2, gamma=(0.9, 0.5, 0.0), credit=credit, p0=2.0,
                      q=0.05, episode_end="timeout")
    fast = ModularAgent(cfg, modules, shared)
    ref = ReferenceAgent(cfg, [m.n_states for m in modules], [m.n_actions for m in modules],
                         shared)
    for i, m in enumerate(modules):  # start away from the flat initial tables
        q = rng.normal(size=(m.n_states, m.n_actions))
        fast.Q[i, : m.n_states, : m.n_actions] = q
        ref.Q[i][:] = q
    for episode in range(8):
        active = rng.random(3) < 0.7
        active[rng.integers(3)] = True
        ends_terminal = episode % 3 == 2
        for t in range(5):
            states = np.array([rng.integers(m.n_states) for m in modules])
            a = rng.integers(modules[0].n_actions)
            actions = np.array([a if shared else rng.integers(m.n_actions) for m in modules])
            actions[~active] = -1
            G, own = float(rng.normal() * 2), rng.normal(size=3)
            last = t == 4
            final = None
            if last and not ends_terminal:
                final = np.array([rng.integers(m.n_states) for m in modules])
            fast.learn(states, actions, active, G, own, last, final)
            ref.learn(states, actions, active, G, own, last, final)
    for i, m in enumerate(modules):
        np.testing.assert_allclose(fast.Q[i, : m.n_states, : m.n_actions], ref.Q[i],
                                   rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(fast.R[i, : m.n_states, : m.n_actions], ref.rhat[i],
                                   rtol=1e-12, atol=1e-12)
    assert (fast.pend_s == -1).all()  # every episode ends with nothing pending


def test_fit_refuses_a_log_simulated_under_timeout():
    from modfit.fit import fit
    from modfit.simulation import simulate_log

    log = simulate_log("gridworld", "modular", params={"episode_end": "timeout"},
                       n_episodes=3, seed=1)
    with pytest.raises(UserError, match="episode_end='timeout'") as err:
        fit(log, "modular", progress=False, starts=1)
    assert "\n" not in str(err.value)


def test_modfit_fit_refuses_a_written_timeout_log_in_one_line(tmp_path, capsys):
    from modfit.cli.main import main
    from modfit.formats import write_log
    from modfit.simulation import simulate_log

    path = tmp_path / "timeout.csv"
    write_log(simulate_log("gridworld", "modular", params={"episode_end": "timeout"},
                           n_episodes=3, seed=1), path)
    out = tmp_path / "fits.csv"
    assert main(["fit", str(path), "--starts", "1", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "episode_end='timeout'" in err and str(path) in err
    assert len(err.splitlines()) == 1
    assert not out.exists()


def test_unknown_episode_end_is_refused():
    with pytest.raises(ModelSpecError, match="timeout"):
        AgentConfig(episode_end="time-limit")


# ---------------------------------------------------------------- eq. 20 as written


def test_eq20_without_sigma_obs2_explains_the_whole_error():
    # sigma_obs2 = 0: beta_i = P_i / sum_j P_j sums to 1 over the active modules
    ag = agent(credit="variance", p0=1.0, sigma_obs2=0.0, q=0.01, alpha=0.0)
    both = np.array([True, True])
    ag.P[0, 0, 1] = 3.0
    ag.P[1, 1, 1] = 1.0
    ag.R[0, 0, 1] = 0.5
    ag.learn([0, 1], np.array([1, 1]), both, G=2.5)
    # delta = 2.5 - 0.5 = 2; b = 3/4 and 1/4
    assert ag.R[0, 0, 1] == pytest.approx(0.5 + 0.75 * 2.0)
    assert ag.R[1, 1, 1] == pytest.approx(0.25 * 2.0)
    assert ag.R[0, 0, 1] + ag.R[1, 1, 1] == pytest.approx(2.5)
    # P <- (1 - b) P + q stays positive
    assert ag.P[0, 0, 1] == pytest.approx(0.25 * 3.0 + 0.01)
    assert ag.P[1, 1, 1] == pytest.approx(0.75 * 1.0 + 0.01)


def test_eq20_without_sigma_obs2_stays_well_defined():
    # a module alone gets b = 1 (P -> q); with q = 0 all variances can reach 0,
    # and then the rule stops (b = 0) instead of dividing by zero
    ag = agent(credit="variance", p0=1.0, sigma_obs2=0.0, q=0.0, alpha=0.0)
    ag.learn([0, 0], np.array([0, -1]), ONE, G=1.0)
    assert ag.R[0, 0, 0] == pytest.approx(1.0) and ag.P[0, 0, 0] == 0.0
    ag.learn([0, 0], np.array([0, -1]), ONE, G=5.0)
    assert ag.R[0, 0, 0] == pytest.approx(1.0) and ag.P[0, 0, 0] == 0.0
    rng = np.random.default_rng(0)
    ag = agent(credit="variance", p0=10.0, sigma_obs2=0.0, q=0.01, alpha=0.1)
    both = np.array([True, True])
    for _ in range(2000):
        s = rng.integers(2, size=2)
        a = int(rng.integers(2))
        ag.learn(s, np.array([a, a]), both if rng.random() < 0.7 else ONE,
                 G=float(rng.normal() + 1))
    assert np.isfinite(ag.R).all() and np.isfinite(ag.Q).all()
    assert (ag.P > 0).all()


# ---------------------------------------------------------------- anneal length


def test_scheduler_anneals_over_its_own_length_then_holds():
    ag = agent(sched_temp_start=3.0, sched_temp_end=0.03, sched_anneal_episodes=101)
    assert ag.scheduler_temperature(0, 1000) == pytest.approx(3.0)
    assert ag.scheduler_temperature(50, 1000) == pytest.approx(0.3)  # geometric midpoint
    assert ag.scheduler_temperature(100, 1000) == pytest.approx(0.03)
    assert ag.scheduler_temperature(900, 1000) == pytest.approx(0.03)
    whole = agent(sched_temp_start=3.0, sched_temp_end=0.03)  # None: the whole run
    assert whole.scheduler_temperature(50, 101) == pytest.approx(0.3)
    assert whole.scheduler_temperature(50, 1001) > 0.3


def test_anneal_length_must_be_positive():
    with pytest.raises(ModelSpecError, match="sched_anneal_episodes"):
        AgentConfig(sched_anneal_episodes=0)


def test_anneal_length_round_trips_through_the_generator_record():
    assert "sched_anneal_episodes" not in AgentConfig().as_dict()
    assert AgentConfig(**AgentConfig().as_dict()) == AgentConfig()
    cfg = AgentConfig(sched_anneal_episodes=500, episode_end="timeout")
    assert cfg.as_dict()["sched_anneal_episodes"] == 500
    assert AgentConfig(**cfg.as_dict()) == cfg
