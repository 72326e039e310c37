"""Posterior predictive checks of NUTS fits (issue 22, item 15): ``modfit.ppc``, its
figure and ``modfit predict --posterior-predictive``."""

from __future__ import annotations

import hashlib
import json
import warnings

import numpy as np
import pytest

pytest.importorskip("nutpie")

import arviz as az  # noqa: E402

import modfit  # noqa: E402
from modfit import ppc_plot  # noqa: E402
from modfit.cli.main import main  # noqa: E402
from modfit.errors import UserError  # noqa: E402
from modfit.kernels.reference.agent_predictive import reference_choice_probs  # noqa: E402
from modfit.models.registry import get_model  # noqa: E402
from modfit.ppc import posterior_predictive, read_posterior  # noqa: E402


@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    """A tiny per-subject NUTS fit of the bandit: 3 subjects x 2 blocks x 25 trials, 2 chains x
    60 draws; the log as CSV, the fit as f.csv and f.nc."""
    d = tmp_path_factory.mktemp("ppc")
    log = modfit.simulate_log("bandit", "bandit", n_subjects=3, seed=3, n_episodes=2,
                              task_settings={"n_trials": 25})
    modfit.write_log(log, d / "b.csv")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = modfit.fit(log, model="bandit", sampler="nuts", chains=2, draws=60, tune=60,
                         seed=1, progress=False)
    res.to_csv(d / "f.csv")
    return d, log, read_posterior(d / "f.nc")


@pytest.fixture(scope="module")
def checked(fitted):
    _, log, idata = fitted
    return posterior_predictive(log, idata, draws=40, seed=5)


def test_groups_dims_and_shapes_follow_arviz(fitted, checked):
    _, log, idata = fitted
    pp, od = checked.posterior_predictive, checked.observed_data
    n = 3 * 2 * 25
    assert pp["y"].dims == ("chain", "draw", "obs") and pp["y"].shape == (2, 20, n)
    assert pp["p_choice"].dims == ("chain", "draw", "obs", "option")
    assert pp["p_choice"].shape == (2, 20, n, 2)
    assert od["y"].dims == ("obs",) and od["n_obs"].dims == ("subject",)  # n_obs kept
    assert set(pp["draw"].values) <= set(idata.posterior["draw"].values)
    # obs in the log-likelihood group's order, and the observed choices are the log's
    assert (pp["obs_subject"].values == idata.log_likelihood["obs_subject"].values).all()
    assert (od["y"].values == log.steps["action"].to_numpy()).all()
    for g in ("posterior", "log_likelihood", "sample_stats"):
        assert g in checked.groups()


def test_probabilities_are_the_likelihood_kernels_at_a_draw(fitted, checked):
    _, log, idata = fitted
    p = checked.posterior_predictive["p_choice"]
    assert float(p.min()) >= 0.0 and float(p.max()) <= 1.0
    np.testing.assert_allclose(p.sum("option").values, 1.0, rtol=0, atol=1e-12)
    m = get_model("bandit")
    chain, draw = 1, int(p["draw"].values[7])
    ll = idata.log_likelihood["y"].sel(chain=chain, draw=draw).values  # sampled fit, float32
    for s in ("s01", "s03"):
        params = {n: float(idata.posterior[n].sel(chain=chain, draw=draw, subject=s))
                  for n in ("alpha", "tau")}
        params.update(beta=1.0, gamma=0.0, q0=0.0, r0=0.0)  # the bandit's held values
        data = m.prepare(log, s)
        at = (checked.posterior_predictive["obs_subject"] == s).values
        got = p.sel(chain=chain, draw=draw).values[at]
        seen = got[np.arange(at.sum()), data.replay.actions[:, 0]]
        # the likelihood kernel (replay_loglik), the fit's stored log-likelihood, and the
        # plain-Python reference agent's whole softmax
        np.testing.assert_allclose(np.log(seen), m.step_logprobs(params, data), atol=1e-12)
        np.testing.assert_allclose(np.log(seen), ll[at], atol=2e-6)
        ref = reference_choice_probs(m.config(params), [1], [2], True, data.replay)
        np.testing.assert_allclose(got, ref[:, 0, :], atol=1e-12)


def test_simulated_choices_follow_the_probabilities(checked):
    pp = checked.posterior_predictive
    y, p1 = pp["y"].values, pp["p_choice"].values[..., 1]
    assert set(np.unique(y)) <= {0, 1}
    se = np.sqrt((p1 * (1 - p1)).sum()) / p1.size
    assert abs(y.mean() - p1.mean()) < 4 * se


def test_same_seed_same_choices(fitted, checked):
    _, log, idata = fitted
    again = posterior_predictive(log, idata, draws=40, seed=5)
    assert (again.posterior_predictive["y"].values == checked.posterior_predictive["y"]
            .values).all()
    other = posterior_predictive(log, idata, draws=40, seed=6)
    assert (other.posterior_predictive["y"].values != checked.posterior_predictive["y"]
            .values).any()


@pytest.mark.parametrize("task, model, settings", [
    ("bimanual", "bimanual-credit", {"feedback": "summed"}),  # separate actions, credit
    ("gridworld", "modular-variance", {}),  # several modules, discounting, variance credit
])
def test_the_kernel_is_its_reference(task, model, settings):
    log = modfit.simulate_log(task, model, n_subjects=1, seed=4, n_episodes=3,
                              task_settings=settings)
    m = get_model(model)
    data = m.prepare(log, log.subjects[0])
    spec = m.spec(log.meta)
    theta = np.array([p.default for p in spec.parameters])
    for name, value in (("alpha", 0.3), ("beta", 0.4), ("tau", 0.7), ("gamma", 0.8)):
        if name in spec.names and name not in m.settings:
            theta[spec.names.index(name)] = value
    got = m.choice_probs(theta, data)[0]
    modules, shared = m.make_adapter().agent_modules(log.meta.modules, log.meta.shared_actions)
    params = dict(zip(spec.names, theta, strict=True))
    ref = reference_choice_probs(m.config(params, episode_end=data.episode_end),
                                 [u.n_states for u in modules], data.n_actions, shared,
                                 data.replay)
    assert got.shape == ref.shape and (np.isnan(got) == np.isnan(ref)).all()
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-15)


def test_a_step_is_predicted_from_the_steps_before_it_only(fitted):
    _, log, _ = fitted
    m = get_model("bandit")
    data = m.prepare(log, "s02")
    theta = np.array([[0.4, 1.0, 0.5, 0.0, 0.0, 0.0]])  # alpha, beta, tau, gamma, q0, r0
    before = m.choice_probs(theta, data)[0]
    data.replay.actions[10] = 1 - data.replay.actions[10]
    data.replay.reward[10] = 1.0 - data.replay.reward[10]
    after = m.choice_probs(theta, data)[0]
    assert (after[:11] == before[:11]).all() and (after[11] != before[11]).any()


def test_several_choosers_get_their_own_dim():
    # a bimanual learner (one choice per hand), on a posterior written by hand
    log = modfit.simulate_log("bimanual", "bimanual-decomposed", n_subjects=2, seed=1,
                              n_episodes=1, task_settings={"n_trials": 30})
    rng = np.random.default_rng(0)
    post = {"alpha": rng.uniform(0.1, 0.9, (1, 4, 2)), "tau": rng.uniform(0.2, 1.0, (1, 4, 2))}
    idata = az.from_dict(posterior=post, coords={"subject": ["s01", "s02"]},
                         dims={"alpha": ["subject"], "tau": ["subject"]})
    idata.posterior.attrs["modfit_model"] = "bimanual-decomposed"
    m = get_model("bimanual-decomposed")
    held = {p.name: p.default for p in m.parameters() if p.name not in ("alpha", "tau")}
    out = posterior_predictive(log, idata, draws=4, seed=0, held=held)
    pp = out.posterior_predictive
    assert pp["y"].dims == ("chain", "draw", "obs", "chooser")
    assert list(pp["chooser"].values) == ["left", "right"] and pp["p_choice"].shape[-2:] == (2, 2)
    data = m.prepare(log, "s02")
    params = {**held, "alpha": post["alpha"][0, 2, 1], "tau": post["tau"][0, 2, 1]}
    got = pp["p_choice"].sel(chain=0, draw=2).values[(pp["obs_subject"] == "s02").values]
    t = np.arange(30)
    a = data.replay.actions
    logp = np.log(got[t, 0, a[:, 0]]) + np.log(got[t, 1, a[:, 1]])
    np.testing.assert_allclose(logp, m.step_logprobs(params, data), atol=1e-12)


def test_refusals(fitted, tmp_path, capsys):
    d, log, idata = fitted
    # a model with no probability of every option, named
    walker = az.InferenceData(posterior=idata.posterior.copy(deep=True))
    walker.posterior.attrs["modfit_model"] = "walkway-walker"
    with pytest.raises(UserError, match="model 'walkway-walker' gives no probability"):
        posterior_predictive(log, walker)
    with pytest.raises(UserError, match="--draws 121: .* at most 120"):
        posterior_predictive(log, idata, draws=121)
    # an MLE fit's table, and a netCDF file that is no NUTS posterior
    assert main(["fit", str(d / "b.csv"), "--starts", "1", "--optimizer", "scipy", "--out",
                 str(tmp_path / "mle.csv"), "--no-progress"]) == 0  # scipy: no compile here
    capsys.readouterr()
    base = ["predict", str(d / "b.csv"), "--posterior-predictive"]
    assert main([*base, "--fits", str(tmp_path / "mle.csv"), "--out",
                 str(tmp_path / "o.nc")]) == 2
    assert "need the netCDF posterior of a NUTS fit, not a fits table" in capsys.readouterr().err
    other = tmp_path / "other.nc"
    az.from_dict(posterior={"x": np.zeros((1, 5))}).to_netcdf(other)
    assert main([*base, "--fits", str(other), "--out", str(tmp_path / "o.nc")]) == 2
    assert "not a posterior of 'modfit fit --sampler nuts'" in capsys.readouterr().err
    nc = str(d / "f.nc")
    assert main([*base, "--fits", nc, "--model", "walkway-walker", "--out",
                 str(tmp_path / "o.nc")]) == 2
    assert "model 'walkway-walker'" in capsys.readouterr().err
    assert main([*base, "--fits", nc, "--out", nc, "--force"]) == 2
    assert "is the input --fits" in capsys.readouterr().err
    assert main(["predict", str(d / "b.csv"), "--fits", str(tmp_path / "mle.csv"), "--draws",
                 "5", "--out", str(tmp_path / "p.csv")]) == 2
    assert "--draws: for a posterior predictive check" in capsys.readouterr().err
    assert not (tmp_path / "o.nc").exists()


def test_cli_writes_a_new_file_and_the_figure(fitted, tmp_path, monkeypatch, capsys):
    d, _, _ = fitted
    seen = {}
    real = ppc_plot.save_png

    def keep(plt, fig, path, **kw):
        seen["fig"] = fig
        return real(plt, fig, path, **kw)

    monkeypatch.setattr(ppc_plot, "save_png", keep)
    before = hashlib.sha256((d / "f.nc").read_bytes()).hexdigest()
    out, png = tmp_path / "ppc.nc", tmp_path / "ppc.png"
    args = ["predict", str(d / "b.csv"), "--fits", str(d / "f.nc"), "--posterior-predictive",
            "--draws", "20", "--seed", "2", "--out", str(out), "--plot", str(png)]
    assert main(args) == 0
    assert f"wrote {out}: posterior predictive of 150 steps of 3 subject(s)" in \
        capsys.readouterr().out
    assert hashlib.sha256((d / "f.nc").read_bytes()).hexdigest() == before
    back = az.from_netcdf(out)
    assert back.posterior_predictive["y"].shape == (2, 10, 150)
    assert back.posterior_predictive["y"].dtype == np.int8  # as written by write_ppc
    assert back.posterior_predictive["p_choice"].dtype == np.float32
    assert json.loads(back.posterior.attrs["modfit_held"]) == {"beta": 1.0, "gamma": 0.0,
                                                                "q0": 0.0, "r0": 0.0}
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    group, *subjects = seen["fig"].axes
    assert len(subjects) == 3 and group.get_legend() is not None
    assert group.get_ylabel() == "rate of choosing option 1" and group.get_ylim() == (0, 1)
    assert [a.get_title() for a in subjects] == ["subject s01", "subject s02", "subject s03"]
    assert main(args) == 2  # never over an existing file without --force
    assert "exists; pass --force" in capsys.readouterr().err


def test_the_grid_is_capped_and_says_so(checked, tmp_path, monkeypatch):
    seen = {}
    monkeypatch.setattr(ppc_plot, "save_png", lambda plt, fig, path, **kw: seen.setdefault(
        "fig", fig))
    ppc_plot.plot_choice_rates(checked, tmp_path / "x.png", max_subjects=2)
    fig = seen["fig"]
    assert len(fig.axes) == 1 + 2
    assert "the first 2 of 3 in the posterior's order" in fig._suptitle.get_text()
    assert "all 3 subject(s)" in fig.axes[0].get_title()


def test_moving_rate_stays_within_blocks():
    x = np.array([1, 0, 1, 1, 0, 0, 1, 1], dtype=float)
    ep = np.array([0, 0, 0, 0, 1, 1, 1, 1])
    got = ppc_plot.moving_rate(x, ep, 3)
    np.testing.assert_allclose(got, [0.5, 2 / 3, 2 / 3, 1.0, 0.0, 1 / 3, 2 / 3, 1.0])


def test_the_docs_recipe_runs(fitted, checked, tmp_path):
    import re
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[1] / "docs" / "fitting.md").read_text()
    blocks = re.findall(r"^```python\n(.*?)^```", doc, flags=re.S | re.M)
    recipe = next(b for b in blocks if "az.plot_ppc" in b)
    nc = tmp_path / "PPC.nc"
    az.to_netcdf(checked, nc)
    env: dict = {}
    exec(f"import matplotlib\nmatplotlib.use('Agg')\nPPC = {str(nc)!r}\n" + recipe, env)
