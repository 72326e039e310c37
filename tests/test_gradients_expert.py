"""Exact gradients of the expert walkers: compiled kernels against the numpy reference,
and every expert model's ``loglik_grad`` against finite differences of its ``loglik``."""

import zlib
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from modfit.kernels import expert as kernels
from modfit.kernels import expert_grad as grad_kernels
from modfit.kernels.reference import expert_grad as ref
from modfit.models.expert import EXPERT_MODELS, ExpertData, module_sign

VR = Path(__file__).resolve().parents[2] / "shared" / "data" / "walkway-vr"
MODULES = ("target", "obstacle", "path")
TURNS = np.arange(-7, 9) * 22.5


def toy_data(seed: int, T: int = 48, tabular: bool = False) -> ExpertData:
    """Random distances (some objects absent), active sets, actions and 4 episodes."""
    rng = np.random.default_rng(seed)
    M, A = len(MODULES), len(TURNS)
    D = rng.uniform(0, 4, size=(T, M, A))
    D[rng.random((T, M)) < 0.1] = np.nan
    active = rng.random((T, M)) < 0.7
    data = ExpertData(
        D=D,
        active=active,
        actions=rng.integers(A, size=T),
        episode=np.repeat(np.arange(4), T // 4).astype(np.int64),
        turns=TURNS,
        modules=MODULES,
        instructed=active,
    )
    if tabular:
        from modfit.models.expert_mdp import module_mdp
        from modfit.tasks import walkway_geometry as wg

        mdps = [
            module_mdp(tuple(TURNS), 0.2, 0.4 if m == "path" else 0.2, m == "path")
            for m in MODULES
        ]
        data.mdp_next, data.mdp_reach, data.mdp_terminal = (
            np.stack([mdp[i] for mdp in mdps]) for i in range(3)
        )
        data.tab_states = rng.integers(wg.N_STATES, size=(T, M))
    return data


def random_theta(spec, rng) -> np.ndarray:
    """An interior point: weights 0.5-5, discounts 0.2-0.9, kappa 0.5-4, nu 1-10."""
    theta = np.empty(len(spec.names))
    for i, name in enumerate(spec.names):
        low, high = {"w": (0.5, 5.0), "gamma": (0.2, 0.9), "kappa": (0.5, 4.0), "nu": (1.0, 10.0)}[
            name.split("_")[0]
        ]
        theta[i] = rng.uniform(low, high)
    return theta


def central_difference(f, theta, which) -> np.ndarray:
    """Fourth-order central differences of ``f`` at ``theta`` along ``theta[which]``."""
    out = np.empty(len(which))
    for j, i in enumerate(which):
        h = 1e-4 * max(abs(theta[i]), 0.1)
        values = []
        for step in (2, 1, -1, -2):
            x = theta.copy()
            x[i] += step * h
            values.append(f(x))
        out[j] = (-values[0] + 8 * values[1] - 8 * values[2] + values[3]) / (12 * h)
    return out


def assert_gradient_close(grad, fd, rtol=1e-6):
    scale = np.maximum(np.abs(fd), 1e-3 * np.abs(fd).max())
    rel = np.abs(grad - fd) / scale
    assert rel.max() < rtol, f"relative error {rel.max():.2e}: exact {grad}, differences {fd}"


def free_sets(spec) -> list[np.ndarray]:
    """Every parameter; weights only (discounts held); discounts and kappa; one parameter."""
    names = spec.names
    pick = lambda keep: np.array([i for i, n in enumerate(names) if keep(n)], dtype=np.int64)  # noqa: E731
    return [
        np.arange(len(names), dtype=np.int64),
        pick(lambda n: n.startswith("w_")),
        pick(lambda n: n.startswith("gamma_") or n in ("kappa", "nu")),
        np.array([len(names) - 1], dtype=np.int64),
    ]


SIGN = np.array([module_sign(m) for m in MODULES])


def powers(gamma, D) -> np.ndarray:
    G = np.empty(D.shape)
    kernels.module_powers(np.log(gamma), D, G)
    return G


def test_module_powers_match_reference():
    data = toy_data(9)
    g = np.array([0.3, 0.6, 0.95])
    expected = np.where(np.isnan(data.D), 0.0, np.power(g[None, :, None], data.D))
    np.testing.assert_allclose(powers(g, data.D), expected, rtol=1e-14)


@pytest.mark.parametrize("nu", [None, 6.0])
def test_closed_form_kernel_matches_reference(nu):
    data = toy_data(0)
    w, g, kappa = np.array([2.0, 1.5, 3.0]), np.array([0.4, 0.6, 0.8]), 1.7
    c = np.cos(np.radians(TURNS))
    cost, dcost = (c, np.zeros_like(c)) if nu is None else (
        np.exp(nu * (c - 1)), (c - 1) * np.exp(nu * (c - 1))
    )
    need = np.ones(7 if nu is None else 8, dtype=np.bool_)
    ll, grad = grad_kernels.expert_loglik_grad(
        w, np.log(g), SIGN, kappa, data.D, powers(g, data.D), data.active, cost, dcost,
        data.actions, data.episode, 4, need,
    )
    ll_ref, grad_ref = ref.loglik_grad(
        w, g, SIGN, kappa, data.D, data.active, TURNS, data.actions, nu
    )
    assert ll == pytest.approx(ll_ref, abs=1e-10)
    np.testing.assert_allclose(grad, grad_ref, rtol=1e-10, atol=1e-10)
    # the value is the one of the value-only kernel
    value = kernels.expert_step_logp(
        w, np.log(g), SIGN, kappa, data.D, data.active, cost, data.actions, np.empty(48)
    )
    assert ll == pytest.approx(value, abs=1e-12)


def test_closed_form_kernel_computes_only_what_is_needed():
    data = toy_data(1)
    w, lg, c = np.array([2.0, 1.5, 3.0]), np.log([0.4, 0.6, 0.8]), np.cos(np.radians(TURNS))
    G = powers(np.exp(lg), data.D)
    args = (w, lg, SIGN, 1.2, data.D, G, data.active, c, np.zeros(16), data.actions,
            data.episode, 4)
    _, full = grad_kernels.expert_loglik_grad(*args, np.ones(7, dtype=np.bool_))
    need = np.array([0, 1, 0, 1, 0, 0, 1], dtype=np.bool_)
    _, part = grad_kernels.expert_loglik_grad(*args, need)
    np.testing.assert_allclose(part[need], full[need], rtol=1e-13)
    assert (part[~need] == 0).all()


def test_latent_kernel_matches_reference():
    data = toy_data(2)
    w, g, kappa = np.array([2.0, 1.5, 3.0]), np.array([0.4, 0.6, 0.8]), 0.9
    sets = EXPERT_MODELS["walkway-expert-latent"].candidate_sets(MODULES)
    log_prior = np.log(np.array([0.1, 0.2, 0.3, 0.4]))
    c = np.cos(np.radians(TURNS))
    ll, grad = grad_kernels.latent_loglik_grad(
        w, np.log(g), SIGN, kappa, data.D, powers(g, data.D), sets, c, np.zeros(16),
        data.actions, data.episode, 4, log_prior, np.ones(7, dtype=np.bool_),
    )
    ll_ref, grad_ref = ref.latent_loglik_grad(
        w, g, SIGN, kappa, data.D, sets, TURNS, data.actions, data.episode, log_prior
    )
    assert ll == pytest.approx(ll_ref, abs=1e-10)
    np.testing.assert_allclose(grad, grad_ref, rtol=1e-10, atol=1e-10)


def test_latent_gradient_is_stable_when_one_set_dominates():
    # huge weights: episode log-likelihoods of -1e4 and beyond; the posterior must not underflow
    data = toy_data(3)
    w, lg = np.array([400.0, 300.0, 500.0]), np.log([0.4, 0.6, 0.8])
    sets = EXPERT_MODELS["walkway-expert-latent"].candidate_sets(MODULES)
    ll, grad = grad_kernels.latent_loglik_grad(
        w, lg, SIGN, 1.0, data.D, powers(np.exp(lg), data.D), sets, np.cos(np.radians(TURNS)),
        np.zeros(16), data.actions, data.episode, 4, np.full(4, -np.log(4)),
        np.ones(7, dtype=np.bool_),
    )
    assert ll < -1e3 and np.isfinite(grad).all()


@pytest.mark.parametrize("gamma", [0.3, 0.85])
@pytest.mark.parametrize("path", [False, True])
def test_value_iteration_sensitivity_matches_reference_and_bellman(gamma, path):
    from modfit.models.expert_mdp import module_mdp

    nxt, reach, term = module_mdp((-45.0, -22.5, 0.0, 22.5, 45.0), 0.2, 0.3, path)
    Q, dQ = grad_kernels.unit_values_grad(nxt, reach, term, gamma, 1e-12, 5000)
    np.testing.assert_array_equal(Q, kernels.unit_values(nxt, reach, term, gamma, 1e-12, 5000))
    Q_ref, dQ_ref = ref.unit_values_grad(nxt, reach, term, gamma, tol=1e-12, max_iter=5000)
    np.testing.assert_allclose(Q, Q_ref, atol=1e-12)
    np.testing.assert_allclose(dQ, dQ_ref, atol=1e-9)
    # the derivative of the Bellman fixed point: dQ = (1 - term) (V[next] + gamma dV[next])
    best = Q.argmax(axis=1)
    V, dV = Q[np.arange(len(Q)), best], dQ[np.arange(len(Q)), best]
    np.testing.assert_allclose(dQ, np.where(term, 0.0, V[nxt] + gamma * dV[nxt]), atol=1e-8)
    assert np.abs(dQ).max() > 0


def test_table_kernel_matches_reference():
    rng = np.random.default_rng(5)
    T, M, S, A = 50, 3, 442, 4
    Qunit, dQunit = rng.normal(size=(M, S, A)), rng.normal(size=(M, S, A))
    states = rng.integers(S, size=(T, M))
    active = rng.random((T, M)) < 0.7
    actions = rng.integers(A, size=T)
    turns = np.array([-45.0, 0.0, 45.0, 90.0])
    w = np.array([1.0, 2.0, 0.5])
    ll, grad = grad_kernels.expert_table_loglik_grad(
        w, SIGN, 0.7, Qunit, dQunit, states, active, np.cos(np.radians(turns)), np.zeros(A),
        actions, np.ones(7, dtype=np.bool_),
    )
    ll_ref, grad_ref = ref.table_loglik_grad(
        w, SIGN, 0.7, Qunit, dQunit, states, active, turns, actions
    )
    assert ll == pytest.approx(ll_ref, abs=1e-10)
    np.testing.assert_allclose(grad, grad_ref, rtol=1e-10, atol=1e-10)


def test_gradient_kernels_release_the_gil():
    for kernel in (
        grad_kernels.expert_loglik_grad,
        grad_kernels.latent_loglik_grad,
        grad_kernels.unit_values_grad,
        grad_kernels.expert_table_loglik_grad,
        kernels.module_powers,
        kernels.powers_step_logp,
        kernels.expert_step_logp,
        kernels.unit_values,
    ):
        assert kernel.targetoptions.get("nogil") is True, kernel.__name__


@pytest.mark.parametrize("name", [n for n, m in EXPERT_MODELS.items() if m.kind == "expert"])
def test_every_expert_model_gradient_matches_finite_differences(name):
    model = EXPERT_MODELS[name]
    spec = model.spec(SimpleNamespace(module_names=MODULES))
    assert spec.loglik_grad is not None
    data = toy_data(10, T=32, tabular=model.values == "value-iteration")
    rng = np.random.default_rng(zlib.crc32(name.encode()))
    for which in free_sets(spec):
        theta = random_theta(spec, rng)
        ll, grad = spec.loglik_grad(theta, data, which)
        assert ll == pytest.approx(spec.loglik(theta, data), abs=1e-10)
        assert grad.shape == which.shape
        fd = central_difference(lambda x: spec.loglik(x, data), theta, which)
        assert_gradient_close(grad, fd)


def test_free_params_view_uses_the_exact_gradient():
    spec = EXPERT_MODELS["walkway-expert"].spec(SimpleNamespace(module_names=MODULES))
    view = spec.select(free=["w_target", "w_obstacle", "kappa"], fixed={"gamma_path": 0.7})
    data = toy_data(11)
    assert view.has_gradient
    x = np.array([1.0, 2.0, 1.5])
    ll, grad = view.loglik_grad(x, data)
    fd = central_difference(lambda z: view.loglik(z, data), x, np.arange(3))
    assert ll == pytest.approx(view.loglik(x, data))
    assert_gradient_close(grad, fd)


@pytest.mark.parametrize("name", ["walkway-expert", "walkway-expert-latent", "walkway-expert-vi"])
def test_non_finite_parameters_give_a_non_finite_value_not_a_crash(name):
    model = EXPERT_MODELS[name]
    spec = model.spec(SimpleNamespace(module_names=MODULES))
    data = toy_data(12, T=16, tabular=model.values == "value-iteration")
    theta = spec.defaults.copy()
    theta[0] = np.nan
    view = spec.select()
    ll, grad = view.loglik_grad(theta, data)
    assert ll == -np.inf and grad.shape == (len(spec.names),)


@pytest.mark.skipif(not VR.exists(), reason=f"walkway VR data not found at {VR}")
@pytest.mark.parametrize(
    "name", ["walkway-expert", "walkway-expert-vm", "walkway-expert-latent", "walkway-expert-vi"]
)
def test_gradient_on_a_real_walkway_subject(name):
    from modfit.formats.walkway_vr import read_walkway_vr

    log = read_walkway_vr(VR / "subj31")
    model = EXPERT_MODELS[name]
    data = model.prepare(log, "31")
    spec = model.spec(log.meta)
    theta = random_theta(spec, np.random.default_rng(7))
    which = np.arange(len(spec.names), dtype=np.int64)
    _, grad = spec.loglik_grad(theta, data, which)
    assert_gradient_close(grad, central_difference(lambda x: spec.loglik(x, data), theta, which))


@pytest.mark.parametrize("name", ["walkway-expert", "walkway-expert-latent", "walkway-expert-vi"])
def test_cached_intermediates_follow_the_parameters(name):
    import dataclasses
    import pickle

    model = EXPERT_MODELS[name]
    spec = model.spec(SimpleNamespace(module_names=MODULES))
    tabular = model.values == "value-iteration"
    data = toy_data(13, T=24, tabular=tabular)
    rng = np.random.default_rng(13)
    thetas = [random_theta(spec, rng) for _ in range(2)]
    every = np.arange(len(spec.names), dtype=np.int64)
    weights = np.arange(3, dtype=np.int64)
    # value at theta 0, gradient at theta 1, value and full gradient at theta 0 again
    calls = [(thetas[0], None), (thetas[1], every), (thetas[0], weights), (thetas[0], every)]
    for theta, which in calls:
        fresh = toy_data(13, T=24, tabular=tabular)
        if which is None:
            assert spec.loglik(theta, data) == spec.loglik(theta, fresh)
        else:
            ll, g = spec.loglik_grad(theta, data, which)
            ll_fresh, g_fresh = spec.loglik_grad(theta, fresh, which)
            assert ll == ll_fresh
            np.testing.assert_array_equal(g, g_fresh)
    assert data.cache
    # a subset of the steps starts with its own cache; a pickled copy carries none
    half = dataclasses.replace(data, D=np.ascontiguousarray(data.D[:12]),
                               active=data.active[:12], actions=data.actions[:12],
                               episode=data.episode[:12], instructed=data.instructed[:12])
    if tabular:
        half.tab_states = data.tab_states[:12]
    assert not half.cache
    assert spec.loglik(thetas[0], half) < 0
    assert not pickle.loads(pickle.dumps(data)).cache


@pytest.mark.parametrize("name", ["walkway-expert", "walkway-expert-vi"])
def test_threads_sharing_one_subject_get_their_own_gradients(name):
    from concurrent.futures import ThreadPoolExecutor

    model = EXPERT_MODELS[name]
    spec = model.spec(SimpleNamespace(module_names=MODULES))
    data = toy_data(14, T=24, tabular=model.values == "value-iteration")
    rng = np.random.default_rng(14)
    thetas = [random_theta(spec, rng) for _ in range(6)]
    every = np.arange(len(spec.names), dtype=np.int64)
    serial = [spec.loglik_grad(t, toy_data(14, T=24, tabular=data.tab_states is not None), every)
              for t in thetas]
    with ThreadPoolExecutor(3) as pool:
        threaded = list(pool.map(lambda t: spec.loglik_grad(t, data, every), thetas * 3))
    for (ll, g), (ll_s, g_s) in zip(threaded, serial * 3, strict=True):
        assert ll == ll_s
        np.testing.assert_array_equal(g, g_s)
