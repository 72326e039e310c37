"""The specialised myopic (gamma = 0) kernels against the generic kernel and the reference."""


import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_agent_kernels_vs_reference import random_log

from modfit.agent.agent import table_shape
from modfit.agent.config import AgentConfig
from modfit.agent.spec import ModuleSpec
from modfit.kernels import agent_grad, agent_myopic
from modfit.kernels.reference.agent import NUMBERS, reference_loglik
from modfit.kernels.reference.agent_grad import reference_loglik_grad

ORDER = {name: j for j, name in enumerate(NUMBERS)}
HP_ORDER = ["alpha", "beta", "tau", "sigma_obs2", "q", "p0", "q0", "r0", "gamma"]
LAYOUT = np.array([ORDER[n] for n in HP_ORDER], dtype=np.int64)

MODULE_SETS = {
    "bandit": ([ModuleSpec("choice", 1, 2)], True),
    "hands": ([ModuleSpec("left", 1, 2), ModuleSpec("right", 1, 2)], False),
    "three-two-choice": ([ModuleSpec("a", 2, 2), ModuleSpec("b", 1, 2), ModuleSpec("c", 3, 2)],
                         False),
    "joint": ([ModuleSpec("joint", 1, 4)], True),
    "separate-three": ([ModuleSpec("a", 3, 3), ModuleSpec("b", 2, 3)], False),
    "shared-three": ([ModuleSpec("a", 3, 3), ModuleSpec("b", 2, 3), ModuleSpec("c", 2, 3)], True),
    "separate-mixed": ([ModuleSpec("a", 3, 2), ModuleSpec("b", 4, 3)], False),
}


def packed(cfg, modules, shared, d):
    M, S, A = table_shape(modules)
    steps, rewards, n_rows = agent_grad.pack_steps(d, A)
    theta = np.array([float(np.ravel(getattr(cfg, n))[0]) for n in NUMBERS])
    dims = agent_grad.make_dims(cfg.credit_code, shared, True, cfg.reset_each_episode, n_rows, A,
                                [m.n_actions for m in modules])
    return theta, dims, steps, rewards


configs = st.builds(
    AgentConfig,
    alpha=st.floats(0.0, 1.0),
    beta=st.floats(0.0, 0.3),  # larger fixed-rule steps diverge with three modules
    tau=st.sampled_from([0.1, 0.3, 1.0, 4.0]),
    gamma=st.just(0.0),
    credit=st.sampled_from(["fixed", "noise", "oracle"]),
    q0=st.floats(-1, 1),
    r0=st.floats(-1, 1),
    reset_each_episode=st.booleans(),
)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    cfg=configs,
    case=st.sampled_from(sorted(MODULE_SETS)),
    seed=st.integers(0, 2**31),
    wrt=st.lists(st.sampled_from(["alpha", "beta", "tau", "q0", "r0", "gamma", "p0"]),
                 min_size=1, max_size=4, unique=True),
)
def test_myopic_kernels_equal_the_generic_kernel_and_the_reference(cfg, case, seed, wrt):
    modules, shared = MODULE_SETS[case]
    d = random_log(np.random.default_rng(seed), modules, shared, T=80)
    theta, dims, steps, rewards = packed(cfg, modules, shared, d)
    which = np.array([ORDER[n] for n in wrt], dtype=np.int64)
    T, K = d.n_steps, len(wrt)
    g_gen, g_my = np.empty(K), np.empty(K)
    lp_gen, lp_my = np.empty(T), np.empty(T)
    ll_gen = agent_grad.replay_loglik_grad(theta, which, LAYOUT, theta, dims, steps, rewards,
                                           lp_gen, g_gen)
    ll_my = agent_myopic.myopic_loglik_grad(theta, which, LAYOUT, theta, dims, steps, rewards,
                                            lp_my, g_my)
    value = agent_myopic.myopic_loglik(theta, LAYOUT, theta, dims, steps, rewards)
    sizes = ([m.n_states for m in modules], [m.n_actions for m in modules])
    ref = reference_loglik(cfg, *sizes, shared, d)
    tol = 1e-10 * max(1.0, abs(ref))
    assert abs(ll_gen - ref) <= tol and abs(ll_my - ref) <= tol and abs(value - ref) <= tol
    # the value kernel of A > 2 actions scores from a table of exps: equal to rounding
    assert value == pytest.approx(ll_my, rel=1e-12, abs=1e-12)
    np.testing.assert_allclose(lp_my, lp_gen, atol=1e-10)
    np.testing.assert_allclose(g_my, g_gen, rtol=1e-9, atol=1e-9)
    _, g_ref = reference_loglik_grad(cfg, *sizes, shared, d, wrt)
    np.testing.assert_allclose(g_my, g_ref, rtol=1e-8, atol=1e-8)


def test_batch_equals_one_at_a_time():
    modules, shared = MODULE_SETS["hands"]
    d = random_log(np.random.default_rng(1), modules, shared)
    theta, dims, steps, rewards = packed(AgentConfig(gamma=0.0), modules, shared, d)
    thetas = np.repeat(theta[None, :], 3, axis=0)
    thetas[:, ORDER["alpha"]] = [0.1, 0.5, 0.9]
    batch = agent_myopic.myopic_loglik_batch(thetas, LAYOUT, theta, dims, steps, rewards)
    one = [agent_myopic.myopic_loglik(t, LAYOUT, theta, dims, steps, rewards) for t in thetas]
    np.testing.assert_array_equal(batch, one)


@pytest.mark.parametrize("case", ["bandit", "hands", "joint", "shared-three"])
def test_nearly_impossible_choices_stay_finite(case):
    """Probabilities far below 1e-300: the overflow-free branch, against the generic kernel."""
    modules, shared = MODULE_SETS[case]
    d = random_log(np.random.default_rng(2), modules, shared, T=200)
    d.reward[:] = 50.0 * np.sign(d.reward)
    d.module_rewards[:] = d.reward[:, None]
    cfg = AgentConfig(alpha=0.9, beta=1.0, tau=0.001, gamma=0.0, credit="oracle")
    theta, dims, steps, rewards = packed(cfg, modules, shared, d)
    which = np.array([ORDER["alpha"], ORDER["tau"]], dtype=np.int64)
    g_gen, g_my = np.empty(2), np.empty(2)
    value = agent_myopic.myopic_loglik(theta, LAYOUT, theta, dims, steps, rewards)
    ll_my = agent_myopic.myopic_loglik_grad(theta, which, LAYOUT, theta, dims, steps, rewards,
                                            np.empty(0), g_my)
    ll_gen = agent_grad.replay_loglik_grad(theta, which, LAYOUT, theta, dims, steps, rewards,
                                           np.empty(0), g_gen)
    assert np.isfinite(value) and value < -1e4
    assert value == pytest.approx(ll_gen, rel=1e-12) and ll_my == value
    np.testing.assert_allclose(g_my, g_gen, rtol=1e-9)


@pytest.mark.parametrize("case", ["three-two-choice", "separate-three"])
def test_module_sets_take_their_variant(case):
    modules, shared = MODULE_SETS[case]
    d = random_log(np.random.default_rng(7), modules, shared, T=20)
    _, dims, _, _ = packed(AgentConfig(gamma=0.0), modules, shared, d)
    expected = {"three-two-choice": agent_myopic.TWO_CHOICE, "separate-three": agent_myopic.ROWS}
    assert agent_myopic.myopic_variant(dims, len(modules)) == expected[case]


@pytest.mark.parametrize("case", ["bandit", "hands", "joint", "separate-mixed"])
def test_copies_compiled_for_the_parameter_count_equal_the_run_time_count(case):
    modules, shared = MODULE_SETS[case]
    d = random_log(np.random.default_rng(3), modules, shared, T=120)
    cfg = AgentConfig(alpha=0.3, beta=0.2, tau=0.7, gamma=0.0, credit="fixed", q0=0.1, r0=-0.2)
    theta, dims, steps, rewards = packed(cfg, modules, shared, d)
    names = ["alpha", "beta", "tau", "q0", "r0"]
    for K in range(1, len(names) + 1):
        which = np.array([ORDER[n] for n in names[:K]], dtype=np.int64)
        g_any, g_sized = np.empty(K), np.empty(K)
        lp_any, lp_sized = np.empty(d.n_steps), np.empty(d.n_steps)
        k_size = agent_myopic.k_size_for(K)
        assert len(k_size) == (K if K <= agent_myopic.MAX_SIZED else 0)
        ll_any = agent_myopic.myopic_loglik_grad(theta, which, LAYOUT, theta, dims, steps,
                                                 rewards, lp_any, g_any)
        ll_sized = agent_myopic.myopic_loglik_grad_sized(theta, which, LAYOUT, theta, dims, steps,
                                                         rewards, lp_sized, g_sized, k_size)
        assert ll_sized == pytest.approx(ll_any, rel=1e-14)
        np.testing.assert_allclose(g_sized, g_any, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(lp_sized, lp_any, rtol=1e-14, atol=1e-14)


@pytest.mark.parametrize("case", ["joint", "separate-three"])
@pytest.mark.parametrize("tau", [1e-3, 0.02, 0.5, 3.0])
def test_rows_value_from_the_table_of_exps_equals_the_offsets(case, tau):
    """``rows_loglik`` scores from ``exp((Q - q0) / tau)``; past ``Y_RANGE`` it uses the offsets."""
    modules, shared = MODULE_SETS[case]
    d = random_log(np.random.default_rng(4), modules, shared, T=150)
    cfg = AgentConfig(alpha=0.6, beta=0.5, tau=tau, gamma=0.0, credit="noise", q0=0.3, r0=0.0,
                      reset_each_episode=True)
    theta, dims, steps, rewards = packed(cfg, modules, shared, d)
    assert agent_myopic.myopic_variant(dims, len(modules)) == agent_myopic.ROWS
    table = agent_myopic.rows_loglik(theta, LAYOUT, theta, dims, steps, rewards)
    offsets = agent_myopic.rows_loglik_grad(theta, np.empty(0, dtype=np.int64), LAYOUT, theta,
                                            dims, steps, rewards, np.empty(0), np.empty(0), ())
    assert np.isfinite(table)
    assert table == pytest.approx(offsets, rel=1e-12)
    generic = agent_grad.replay_loglik_grad(theta, np.empty(0, dtype=np.int64), LAYOUT, theta,
                                            dims, steps, rewards, np.empty(0), np.empty(0))
    assert table == pytest.approx(generic, rel=1e-12)
    if tau >= 0.02:  # the plain reference's softmax underflows below
        sizes = ([m.n_states for m in modules], [m.n_actions for m in modules])
        assert table == pytest.approx(reference_loglik(cfg, *sizes, shared, d), rel=1e-10)


def test_rows_value_hand_worked():
    """One module, three actions, two choices: at equal values, then after one update."""
    modules, shared = [ModuleSpec("joint", 1, 3)], True
    d = random_log(np.random.default_rng(5), modules, shared, T=2)
    d.actions[:, 0] = [1, 1]
    d.reward[:] = [1.0, 0.0]
    d.module_rewards[:] = d.reward[:, None]
    cfg = AgentConfig(alpha=0.5, beta=1.0, tau=0.5, gamma=0.0, credit="noise", q0=0.0, r0=0.0)
    theta, dims, steps, rewards = packed(cfg, modules, shared, d)
    # choice 1: log(1/3); then rhat = 1, Q_1 = 0.5; choice 2: exp(1) / (2 + exp(1))
    expected = np.log(1 / 3) + np.log(np.e / (2 + np.e))
    value = agent_myopic.rows_loglik(theta, LAYOUT, theta, dims, steps, rewards)
    assert value == pytest.approx(expected, rel=1e-14)


def test_rows_value_is_nan_for_a_nan_parameter():
    modules, shared = MODULE_SETS["joint"]
    d = random_log(np.random.default_rng(6), modules, shared, T=40)
    theta, dims, steps, rewards = packed(AgentConfig(gamma=0.0), modules, shared, d)
    theta[ORDER["alpha"]] = np.nan
    assert np.isnan(agent_myopic.rows_loglik(theta, LAYOUT, theta, dims, steps, rewards))


def test_rows_value_of_choices_near_the_table_range_stays_finite():
    """Two modules' choices of probability ~e^-90 a step: the product is folded per choice."""
    modules, shared = [ModuleSpec("a", 1, 3), ModuleSpec("b", 1, 3)], False
    d = random_log(np.random.default_rng(8), modules, shared, T=60, episode_len=1000)
    d.active[:] = True
    d.states[:] = 0
    d.actions[:10] = 0
    d.actions[10:] = 1
    d.module_rewards[:10] = 45.0
    d.module_rewards[10:] = -45.0
    cfg = AgentConfig(alpha=1.0, beta=1.0, tau=1.0, gamma=0.0, credit="oracle", q0=0.0, r0=0.0)
    theta, dims, steps, rewards = packed(cfg, modules, shared, d)
    table = agent_myopic.rows_loglik(theta, LAYOUT, theta, dims, steps, rewards)
    offsets = agent_myopic.rows_loglik_grad(theta, np.empty(0, dtype=np.int64), LAYOUT, theta,
                                            dims, steps, rewards, np.empty(0), np.empty(0), ())
    assert np.isfinite(table) and table < -8000
    assert table == pytest.approx(offsets, rel=1e-12)
