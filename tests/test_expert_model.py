"""The expert walkway model: compiled kernels against the numpy reference, features by hand."""

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from modfit.kernels import expert as kernels
from modfit.kernels.reference import expert as ref
from modfit.models.expert import distances_after_turns

VR = Path(__file__).resolve().parents[2] / "shared" / "data" / "walkway-vr"


def random_problem(rng, T=40, M=3, A=5):
    D = rng.uniform(0, 4, size=(T, M, A))
    D[rng.random((T, M)) < 0.1] = np.nan
    active = rng.random((T, M)) < 0.7
    actions = rng.integers(A, size=T)
    turns = np.linspace(-30, 30, A)
    episode = np.repeat(np.arange(4), T // 4)
    return D, active, actions, turns, episode


@settings(max_examples=40, deadline=None)
@given(
    w=st.lists(st.floats(0, 20), min_size=3, max_size=3),
    g=st.lists(st.floats(0.01, 0.99), min_size=3, max_size=3),
    kappa=st.floats(0, 10),
    seed=st.integers(0, 2**31),
)
def test_step_logp_matches_reference(w, g, kappa, seed):
    D, active, actions, turns, _ = random_problem(np.random.default_rng(seed))
    w, g = np.array(w), np.array(g)
    sign = np.array([1.0, -1.0, 1.0])
    out = np.empty(len(actions))
    total = kernels.expert_step_logp(
        w, np.log(g), sign, kappa, D, active, np.cos(np.radians(turns)), actions, out
    )
    expected = ref.step_logp(w, g, sign, kappa, D, active, turns, actions)
    np.testing.assert_allclose(out, expected, atol=1e-9)
    assert total == pytest.approx(expected.sum(), abs=1e-9)


def test_latent_episode_loglik_matches_reference():
    D, _, actions, turns, episode = random_problem(np.random.default_rng(1))
    w, g, sign = np.array([2.0, 3.0, 1.0]), np.array([0.3, 0.6, 0.9]), np.array([1.0, -1.0, 1.0])
    sets = np.array([[1, 0, 0], [1, 1, 0], [1, 0, 1], [1, 1, 1]], dtype=bool)
    L = kernels.latent_episode_loglik(
        w, np.log(g), sign, 0.5, D, sets, np.cos(np.radians(turns)), actions, episode, 4
    )
    np.testing.assert_allclose(
        L, ref.latent_episode_loglik(w, g, sign, 0.5, D, sets, turns, actions, episode), atol=1e-9
    )
    total, post = kernels.latent_loglik(L, np.log(np.full(4, 0.25)))
    np.testing.assert_allclose(post.sum(axis=1), 1.0)
    assert total <= L.max(axis=1).sum()


def test_distance_after_turn_by_hand():
    # object 1 m straight ahead (edge distance 0.8, radius 0.2); a 0.2 m step
    straight, sideways = distances_after_turns([0.8], [0.0], [0.0, 90.0], 0.2, radius=0.2)[0]
    assert straight == pytest.approx(0.6)  # 1 - 0.2 - 0.2
    assert sideways == pytest.approx(np.sqrt(1 + 0.04) - 0.2)


def test_path_distance_uses_lookahead_point():
    # on the centre line (edge distance -half width), look-ahead 0.5 m straight ahead
    d = distances_after_turns([-0.4], [0.0], [0.0], 0.2, path=True, half_width=0.4, lookahead=0.5)
    assert d[0, 0] == pytest.approx(0.3)


@pytest.mark.skipif(not VR.exists(), reason=f"walkway VR data not found at {VR}")
def test_expert_fit_on_real_walkway_trials_runs_per_condition():
    from modfit.fit import fit
    from modfit.formats.walkway_vr import read_walkway_vr

    log = read_walkway_vr(VR / "subj31")
    result = fit(log, "walkway-expert", starts=2, progress=False)
    table = result.subjects_
    assert sorted(table["condition"]) == ["both", "none", "obst", "targ"]
    assert table["converged"].all()
    assert (table["loglik"] / table["n_obs"] > -np.log(16)).all()  # beats uniform choice


def _toy_data(rng, modules=("target", "obstacle", "path"), T=32):
    from modfit.models.expert import ExpertData

    D, active, actions, _, episode = random_problem(rng, T=T, M=len(modules), A=16)
    turns = np.arange(-7, 9) * 22.5
    return ExpertData(
        D=D, active=active, actions=actions, episode=episode.astype(np.int64), turns=turns,
        modules=modules, instructed=active,
    )


def test_vonmises_turn_cost_matches_reference_and_probabilities():
    from types import SimpleNamespace

    from modfit.models.expert import EXPERT_MODELS, module_sign

    model = EXPERT_MODELS["walkway-expert-vm"]
    data = _toy_data(np.random.default_rng(3), T=32)
    meta = SimpleNamespace(module_names=data.modules)
    spec = model.spec(meta)
    assert spec.names[-1] == "nu"
    theta = np.array([2.0, 1.5, 3.0, 0.4, 0.6, 0.8, 4.0, 12.0])
    sign = np.array([module_sign(m) for m in data.modules])
    expected = ref.step_logp(
        theta[:3], theta[3:6], sign, 4.0, data.D, data.active, data.turns, data.actions, nu=12.0
    )
    assert spec.loglik(theta, data) == pytest.approx(expected.sum(), abs=1e-9)
    params = dict(zip(spec.names, theta, strict=True))
    np.testing.assert_allclose(model.step_logprobs(params, data), expected, atol=1e-9)
    # the bump peaks at no turn and is flat far from it
    u = model.turn_utility(data.turns, 12.0)
    assert u.argmax() == 7 and u.max() == pytest.approx(1.0) and u.min() < 1e-9


def test_vonmises_small_concentration_is_the_cosine_term():
    from modfit.models.expert import EXPERT_MODELS

    vm, cos = EXPERT_MODELS["walkway-expert-vm"], EXPERT_MODELS["walkway-expert"]
    data = _toy_data(np.random.default_rng(4), T=32)
    base = {"w_target": 1.0, "w_obstacle": 2.0, "w_path": 1.0,
            "gamma_target": 0.5, "gamma_obstacle": 0.5, "gamma_path": 0.5}
    nu = 1e-6
    p_vm = vm.step_probabilities({**base, "kappa": 3.0 / nu, "nu": nu}, data)
    p_cos = cos.step_probabilities({**base, "kappa": 3.0}, data)
    np.testing.assert_allclose(p_vm, p_cos, atol=1e-5)


@pytest.mark.skipif(not VR.exists(), reason=f"walkway VR data not found at {VR}")
def test_certify_flag_reports_a_zero_gap_at_the_optimum(tmp_path):
    import pandas as pd

    from modfit.cli.main import main

    out = tmp_path / "fits.csv"
    code = main(["fit", str(VR / "subj32"), "--model", "walkway-expert", "--certify",
                 "--starts", "3", "--out", str(out), "--no-progress"])
    assert code == 0
    table = pd.read_csv(out)
    assert (table["cert_status"] == "optimal").all()
    # the optimiser's weights are within a hair of the certified maximum
    assert table["cert_gap"].abs().max() < 1e-3


def test_certify_refuses_the_latent_model():
    from modfit.checks.expert_certify import certify_result
    from modfit.errors import UserError
    from modfit.models.registry import get_model

    with pytest.raises(UserError, match="--certify"):
        certify_result(None, None, get_model("walkway-expert-latent"))


def test_value_iteration_kernel_matches_reference_and_bellman():
    from modfit.models.expert_mdp import module_mdp

    nxt, reach, term = module_mdp((-22.5, 0.0, 22.5), 0.2, 0.2, False)
    fast = kernels.unit_values(nxt, reach, term, 0.8, 1e-12, 5000)
    slow = ref.unit_values(nxt, reach, term, 0.8, tol=1e-12)
    np.testing.assert_allclose(fast, slow, atol=1e-9)
    V = fast.max(axis=1)
    np.testing.assert_allclose(fast, reach + 0.8 * np.where(term, 0.0, V[nxt]), atol=1e-9)


def test_module_mdp_by_hand():
    from modfit.models.expert_mdp import module_mdp
    from modfit.tasks import walkway_geometry as wg

    nxt, reach, term = module_mdp((-90.0, 0.0, 90.0), 0.2, 0.2, False)
    ahead = wg.N_ANGLE_BINS // 2
    far = 10 * wg.N_ANGLE_BINS + ahead  # object straight ahead, distance bin 10
    # walking straight at it brings it nearer (a lower distance bin), straight ahead still
    assert nxt[far, 1] // wg.N_ANGLE_BINS < 10 and nxt[far, 1] % wg.N_ANGLE_BINS == ahead
    # stepping sideways leaves it behind to the side: the angle bin leaves the centre
    assert nxt[far, 0] % wg.N_ANGLE_BINS != ahead
    # the absent state goes nowhere and pays nothing
    assert (nxt[wg.ABSENT_STATE] == wg.ABSENT_STATE).all() and reach[wg.ABSENT_STATE].sum() == 0
    # an object at the edge bin is reached by walking on, which ends the module's task
    near = (wg.EDGE_BIN) * wg.N_ANGLE_BINS + ahead
    assert reach[near, 1] == 1.0 and term[near, 1]


def test_tabular_logp_matches_reference():
    rng = np.random.default_rng(5)
    T, M, S, A = 50, 3, 442, 4
    Qunit = rng.normal(size=(M, S, A))
    states = rng.integers(S, size=(T, M))
    active = rng.random((T, M)) < 0.7
    actions = rng.integers(A, size=T)
    turns = np.array([-45.0, 0.0, 45.0, 90.0])
    w, sign = np.array([1.0, 2.0, 0.5]), np.array([1.0, -1.0, 1.0])
    out = np.empty(T)
    kernels.expert_table_logp(w, sign, 0.7, Qunit, states, active, np.cos(np.radians(turns)),
                              actions, out)
    np.testing.assert_allclose(
        out, ref.table_step_logp(w, sign, 0.7, Qunit, states, active, turns, actions), atol=1e-9
    )


@pytest.mark.skipif(not VR.exists(), reason=f"walkway VR data not found at {VR}")
def test_value_iteration_variant_fits_real_trials():
    from modfit.fit import fit
    from modfit.formats.walkway_vr import read_walkway_vr

    log = read_walkway_vr(VR / "subj33")
    result = fit(log, "walkway-expert-vi", starts=2, progress=False)
    table = result.subjects_
    assert len(table) == 4 and table["converged"].all()
    assert (table["loglik"] / table["n_obs"] > -np.log(16)).all()
