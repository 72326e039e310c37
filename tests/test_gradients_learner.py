"""Exact gradients of the learner likelihood: the dual-number reference, finite differences."""

import functools
import zlib

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_agent_kernels_vs_reference import random_log

from modfit.agent.agent import table_shape
from modfit.agent.config import AgentConfig
from modfit.agent.spec import ModuleSpec
from modfit.kernels import agent_grad
from modfit.kernels.reference.agent import NUMBERS, reference_loglik
from modfit.kernels.reference.agent_grad import reference_loglik_grad
from modfit.kernels.reference.dual import Dual, exp, log
from modfit.models.agent_models import AGENT_MODELS, AgentModel
from modfit.simulation import simulate_log

#: The layout of a theta that holds every setting in ``NUMBERS`` order.
ORDER = {name: j for j, name in enumerate(NUMBERS)}
HP_ORDER = ["alpha", "beta", "tau", "sigma_obs2", "q", "p0", "q0", "r0", "gamma"]
LAYOUT = np.array([ORDER[n] for n in HP_ORDER], dtype=np.int64)

#: Where random interior points are drawn for each parameter.
INTERIOR = {
    "alpha": (0.05, 0.9), "beta": (0.05, 0.9), "tau": (0.2, 2.0), "gamma": (0.2, 0.95),
    "q0": (-1.0, 1.0), "r0": (-1.0, 1.0), "sigma_obs2": (0.2, 3.0), "p0": (0.2, 3.0),
    "q": (0.01, 0.5),
}

#: A small log of each learner model's task (simulated once per test session).
MODEL_TASKS = {
    "modular": ("gridworld", 4, {}),
    "modular-variance": ("walkway", 3, {}),
    "modular-noise": ("foraging", 2, {}),
    "bimanual-decomposed": ("bimanual", 1, {}),
    "bimanual-joint": ("bimanual", 1, {}),
    "bimanual-credit": ("bimanual", 1, {"feedback": "summed"}),
    "bandit": ("bandit", 3, {}),
}


def kernel_grad(cfg, modules, shared, d, wrt):
    M, S, A = table_shape(modules)
    steps, rewards, n_rows = agent_grad.pack_steps(d, A)
    theta = np.array([float(np.ravel(getattr(cfg, n))[0]) for n in NUMBERS])
    dims = agent_grad.make_dims(
        cfg.credit_code, shared, cfg.episode_end == "terminal", cfg.reset_each_episode, n_rows, A,
        [m.n_actions for m in modules],
    )
    which = np.array([ORDER[n] for n in wrt], dtype=np.int64)
    grad = np.empty(len(wrt))
    ll = agent_grad.replay_loglik_grad(
        theta, which, LAYOUT, theta.copy(), dims, steps, rewards, np.empty(0), grad
    )
    return ll, grad


def central_difference(f, x, j):
    """Central difference in ``x[j]``, Richardson-extrapolated (error O(h^4))."""
    h = 1e-3 * max(abs(x[j]), 0.05)

    def d(step):
        up, down = x.copy(), x.copy()
        up[j] += step
        down[j] -= step
        return (f(up) - f(down)) / (2 * step)

    return (4 * d(h / 2) - d(h)) / 3


def assert_close_to_differences(grad, fd):
    err = np.abs(grad - fd) / np.maximum(np.abs(fd), 1.0)
    assert err.max() < 1e-6, f"gradient {grad} vs finite differences {fd}"


def test_dual_numbers_differentiate_by_the_rules():
    x = Dual.seed(0.7, 0, 2)
    y = Dual.seed(-1.3, 1, 2)
    f = log(exp(x * y) + 2.0) / (1.0 - y) - 3.0 * x
    u = np.exp(0.7 * -1.3)
    df_dx = (-1.3 * u / (u + 2.0)) / 2.3 - 3.0
    df_dy = (0.7 * u / (u + 2.0)) / 2.3 + np.log(u + 2.0) / 2.3**2
    np.testing.assert_allclose(f.grad, [df_dx, df_dy], rtol=1e-13)
    assert (x > y) and (y < 0.0) and x == 0.7


configs = st.builds(
    AgentConfig,
    alpha=st.floats(0.0, 1.0),
    beta=st.floats(0.0, 1.0),
    tau=st.floats(0.05, 5.0),
    gamma=st.sampled_from([0.0, 0.5, 0.9]),
    credit=st.sampled_from(["fixed", "variance", "noise", "oracle"]),
    p0=st.floats(0.01, 5.0),
    sigma_obs2=st.floats(0.01, 3.0),
    q=st.floats(0.0, 0.5),
    q0=st.floats(-1, 1),
    r0=st.floats(-1, 1),
    episode_end=st.sampled_from(["terminal", "truncate"]),
    reset_each_episode=st.booleans(),
)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    cfg=configs,
    shared=st.booleans(),
    seed=st.integers(0, 2**31),
    wrt=st.lists(st.sampled_from(NUMBERS), min_size=1, max_size=9, unique=True),
)
def test_kernel_gradient_matches_the_dual_number_reference(cfg, shared, seed, wrt):
    rng = np.random.default_rng(seed)
    n_act = 3 if shared else None
    modules = [ModuleSpec("a", 3, n_act or 2), ModuleSpec("b", 4, n_act or 3),
               ModuleSpec("c", 2, n_act or 2)]
    d = random_log(rng, modules, shared, T=50)
    ll, grad = kernel_grad(cfg, modules, shared, d, wrt)
    sizes = ([m.n_states for m in modules], [m.n_actions for m in modules])
    ref_ll, ref_grad = reference_loglik_grad(cfg, *sizes, shared, d, wrt)
    assert ref_ll == pytest.approx(reference_loglik(cfg, *sizes, shared, d), abs=1e-12)
    assert ll == pytest.approx(ref_ll, rel=1e-10, abs=1e-10)
    np.testing.assert_allclose(grad, ref_grad, rtol=1e-8, atol=1e-8)


@functools.cache
def model_log(name):
    task, episodes, task_settings = MODEL_TASKS[name]
    return simulate_log(task, name, n_subjects=1, seed=11, n_episodes=episodes,
                        task_settings=task_settings)


def free_sets(model: AgentModel):
    names = model.parameter_names
    others = [n for n in names if n not in model.default_free]
    return [model.default_free, names, (*model.default_free[:1], *others[:2])]


@pytest.mark.parametrize("name", sorted(AGENT_MODELS))
def test_every_learner_model_gradient_matches_finite_differences(name):
    model = AGENT_MODELS[name]
    log = model_log(name)
    spec = model.spec(log.meta)
    data = model.prepare(log, log.subjects[0])
    rng = np.random.default_rng(zlib.crc32(name.encode()))  # the same in every process
    assert spec.loglik_grad is not None
    for free in free_sets(model):
        theta = spec.defaults.copy()
        for n in free:
            theta[spec.index(n)] = rng.uniform(*INTERIOR[n])
        which = np.array([spec.index(n) for n in free], dtype=np.int64)
        ll, grad = spec.loglik_grad(theta, data, which)
        assert ll == pytest.approx(spec.loglik(theta, data), abs=1e-9)
        fd = np.array([central_difference(lambda x: spec.loglik(x, data), theta, j)
                       for j in which])
        assert_close_to_differences(grad, fd)


def test_gradient_follows_the_order_of_which():
    model = AGENT_MODELS["modular"]
    log = model_log("modular")
    spec = model.spec(log.meta)
    data = model.prepare(log, log.subjects[0])
    theta = spec.defaults
    which = np.array([spec.index("tau"), spec.index("alpha")], dtype=np.int64)
    _, g = spec.loglik_grad(theta, data, which)
    _, g_rev = spec.loglik_grad(theta, data, which[::-1].copy())
    np.testing.assert_allclose(g, g_rev[::-1], rtol=1e-14)
    _, g_one = spec.loglik_grad(theta, data, which[:1])
    assert g_one[0] == pytest.approx(g[0], rel=1e-14)


def test_free_params_view_gives_the_gradient_of_its_free_values():
    model = AGENT_MODELS["bimanual-credit"]
    log = model_log("bimanual-credit")
    view = model.spec(log.meta).select(free=["alpha", "beta", "tau"])
    data = model.prepare(log, log.subjects[0])
    x = np.array([0.3, 0.4, 0.5])
    ll, g = view.loglik_grad(x, data)
    assert view.has_gradient and ll == pytest.approx(view.loglik(x, data), abs=1e-12)
    fd = np.array([central_difference(lambda y: view.loglik(y, data), x, j) for j in range(3)])
    assert_close_to_differences(g, fd)


@pytest.mark.parametrize("name", ["modular", "bandit"])
def test_a_position_outside_theta_is_refused(name):
    model = AGENT_MODELS[name]
    log = model_log(name)
    spec = model.spec(log.meta)
    data = model.prepare(log, log.subjects[0])
    bad = np.array([0, len(spec.names)], dtype=np.int64)
    with pytest.raises(ValueError, match="outside the parameter vector"):
        spec.loglik_grad(spec.defaults, data, bad)


def test_kalman_model_declares_no_exact_gradient():
    model = AgentModel("kalman-test", "full Kalman credit", credit="kalman",
                       default_free=("alpha", "tau"))
    spec = model.spec()
    assert spec.loglik_grad is None
    assert not spec.select(free=["alpha"]).has_gradient
