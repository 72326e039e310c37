"""Compiled kernels against the plain-Python reference, value for value."""

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from modfit.agent.agent import ModularAgent, kalman_size, table_shape
from modfit.agent.config import CREDIT_RULES, AgentConfig
from modfit.agent.spec import ModuleSpec, ReplayData
from modfit.kernels import agent as kernels
from modfit.kernels.reference.agent import ReferenceAgent, reference_loglik, schedule_softmax


def random_log(rng, modules, shared, T=120, episode_len=10):
    M = len(modules)
    episode = np.arange(T) // episode_len
    active = np.zeros((T, M), bool)
    for e in np.unique(episode):
        mask = rng.random(M) < 0.6
        mask[rng.integers(M)] = True
        active[episode == e] = mask
    states = np.full((T, M), -1, np.int64)
    actions = np.full((T, M), -1, np.int64)
    for t in range(T):
        shared_a = rng.integers(modules[0].n_actions)
        for i, m in enumerate(modules):
            if active[t, i]:
                states[t, i] = rng.integers(m.n_states)
                actions[t, i] = shared_a if shared else rng.integers(m.n_actions)
    reward = rng.normal(size=T) * 3
    own = rng.normal(size=(T, M))
    return ReplayData(episode, active, states, actions, reward, own)


def compiled_loglik(cfg, modules, shared, d):
    M, S, A = table_shape(modules)
    logp = np.empty(d.n_steps)
    n_act = np.array([m.n_actions for m in modules], np.int64)
    return kernels.replay_loglik(
        cfg.packed(), cfg.gammas(M), cfg.credit_code, cfg.terminal_code == 1,
        cfg.reset_each_episode, shared, n_act, S, A, kalman_size(modules, cfg.credit),
        d.episode, d.active, d.states, d.actions, d.reward, d.module_rewards, logp,
    )


configs = st.builds(
    AgentConfig,
    alpha=st.floats(0.0, 1.0),
    beta=st.floats(0.0, 1.0),
    tau=st.floats(0.05, 5.0),
    gamma=st.tuples(st.floats(0, 1), st.floats(0, 1), st.sampled_from([0.0, 0.5])),
    credit=st.sampled_from(CREDIT_RULES),
    p0=st.floats(0.01, 5.0),
    sigma_obs2=st.floats(0.01, 3.0),
    q=st.floats(0.0, 0.5),
    q0=st.floats(-1, 1),
    r0=st.floats(-1, 1),
    episode_end=st.sampled_from(["terminal", "truncate"]),
    reset_each_episode=st.booleans(),
)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cfg=configs, shared=st.booleans(), seed=st.integers(0, 2**31))
def test_replay_loglik_matches_reference(cfg, shared, seed):
    rng = np.random.default_rng(seed)
    n_act = 3 if shared else None
    modules = [
        ModuleSpec("a", 3, n_act or 2),
        ModuleSpec("b", 4, n_act or 3),
        ModuleSpec("c", 2, n_act or 2),
    ]
    d = random_log(rng, modules, shared)
    fast = compiled_loglik(cfg, modules, shared, d)
    slow = reference_loglik(
        cfg, [m.n_states for m in modules], [m.n_actions for m in modules], shared, d
    )
    assert abs(fast - slow) <= 1e-9 * max(1.0, abs(slow))


@settings(max_examples=25, deadline=None)
@given(cfg=configs, shared=st.booleans(), seed=st.integers(0, 2**31))
def test_acting_and_learning_match_reference_draw_for_draw(cfg, shared, seed):
    modules = [ModuleSpec("a", 3, 2), ModuleSpec("b", 4, 2), ModuleSpec("c", 2, 2)]
    fast = ModularAgent(cfg, modules, shared)
    slow = ReferenceAgent(cfg, [3, 4, 2], [2, 2, 2], shared)
    rng_f, rng_s, env = (np.random.default_rng(seed) for _ in range(3))
    for t in range(60):
        active = env.random(3) < 0.7
        active[t % 3] = True
        states = np.array([env.integers(m.n_states) for m in modules])
        a_f, lp_f = fast.act(states, active, rng_f)
        a_s, lp_s = slow.act(states, active, rng_s)
        np.testing.assert_array_equal(a_f, a_s)
        assert abs(lp_f - lp_s) < 1e-9
        G, own = env.normal(), env.normal(size=3)
        last = t % 7 == 6
        fast.learn(states, a_f, active, G, own, last)
        slow.learn(states, a_s, active, G, own, last)
    for i in range(3):
        np.testing.assert_allclose(fast.values()[i], slow.Q[i], atol=1e-9)
        np.testing.assert_allclose(fast.reward_estimates()[i], slow.rhat[i], atol=1e-9)


@settings(max_examples=40, deadline=None)
@given(
    V=st.lists(st.floats(-5, 5), min_size=2, max_size=8),
    n=st.integers(1, 4),
    temp=st.floats(0.01, 5.0),
    seed=st.integers(0, 2**31),
)
def test_scheduler_matches_reference(V, n, temp, seed):
    V = np.array(V)
    out = np.zeros(len(V), bool)
    kernels.schedule_softmax(V, n, temp, np.random.default_rng(seed), out)
    ref = schedule_softmax(V, n, temp, np.random.default_rng(seed))
    np.testing.assert_array_equal(out, ref)
    assert out.sum() == min(n, len(V))


def test_batch_loglik_equals_rowwise():
    rng = np.random.default_rng(3)
    modules = [ModuleSpec("a", 3, 2), ModuleSpec("b", 4, 2)]
    d = random_log(rng, modules, True)
    cfgs = [AgentConfig(alpha=a, beta=0.2, tau=0.5, gamma=0.8) for a in (0.1, 0.3, 0.7)]
    M, S, A = table_shape(modules)
    HP = np.stack([c.packed() for c in cfgs])
    GAM = np.stack([c.gammas(M) for c in cfgs])
    n_act = np.array([2, 2], np.int64)
    batch = kernels.replay_loglik_batch(
        HP, GAM, 0, True, False, True, n_act, S, A, 1,
        d.episode, d.active, d.states, d.actions, d.reward, d.module_rewards,
    )
    rows = [compiled_loglik(c, modules, True, d) for c in cfgs]
    np.testing.assert_allclose(batch, rows, atol=1e-12)
