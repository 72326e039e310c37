"""Posterior predictive checks of a NUTS fit: choices predicted from posterior draws.

:func:`posterior_predictive` takes the ArviZ posterior that ``modfit fit --sampler
nuts`` writes (``FITS.nc``) and the log it was fitted on. For a number of posterior
draws it replays each subject's observed history with the draw's parameters and
records, at every step, the model's probabilities of every option (the one-step-ahead
predictive: the probabilities the likelihood scores, each given the subject's own
past choices and rewards) and one choice drawn from them. It returns a new
``InferenceData``: the input's groups, a ``posterior_predictive`` group and the
observed choices in ``observed_data``, with ArviZ's dims ``(chain, draw, obs)``
(``obs`` in the order of the ``log_likelihood`` group: every subject's steps in turn).

Defined for models that give every option's probability at each step
(``choice_probs``: the learners: bandit, bimanual, modular); other models (the
walkway walkers and experts) are refused by name.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from modfit.agent.spec import index_within_runs
from modfit.errors import ModelSpecError, UserError
from modfit.formats.log import BehaviourLog

__all__ = ["posterior_predictive", "read_posterior", "held_values", "write_ppc",
           "DEFAULT_DRAWS", "HELD_ATTR", "PROB_DTYPE"]

DEFAULT_DRAWS = 200
"""Posterior draws used unless told otherwise (modfit's choice: enough for a 90% band)."""

PROB_DTYPE = "float32"
"""How :func:`write_ppc` stores ``p_choice`` (modfit's choice, as the log-likelihood: a
relative error below 6e-8; the choices are stored in the smallest integer type)."""

HELD_ATTR = "modfit_held"
"""``posterior`` attribute (JSON) with the values of the parameters the fit did not
sample (fixed, or held at the model's default)."""


def read_posterior(path: str | Path):
    """An ``InferenceData`` from a NUTS fit's netCDF file, refused clearly if it is not one.

    Raises
    ------
    modfit.errors.UserError
        A missing or unreadable file, or one without a ``posterior`` group written
        by ``modfit fit --sampler nuts`` (e.g. a FITS.csv of an MLE fit).
    """
    import arviz as az

    p = Path(path)
    if p.suffix.lower() == ".csv":
        nc = p.with_suffix(".nc")
        hint = f" (its posterior would be {nc.name}, written by --sampler nuts)" \
            if not nc.exists() else f" (pass its posterior, {nc})"
        raise UserError(f"--fits {path}: posterior predictive checks need the netCDF "
                        f"posterior of a NUTS fit, not a fits table{hint}")
    if not p.is_file():
        raise UserError(f"--fits {path}: no such file")
    try:
        idata = az.from_netcdf(p)
    except Exception as exc:  # h5netcdf/netCDF4 raise many kinds of errors
        raise UserError(f"--fits {path}: not a readable netCDF posterior "
                        f"({type(exc).__name__})") from None
    if "posterior" not in idata.groups() or "modfit_model" not in idata.posterior.attrs:
        raise UserError(f"--fits {path}: not a posterior of 'modfit fit --sampler nuts' "
                        "(no posterior group with modfit's model name)")
    return idata


def held_values(fits_nc: str | Path) -> dict[str, float] | None:
    """The values of the parameters a fit did not sample, from the JSON sidecar of the
    FITS.csv beside ``fits_nc`` (``settings.fixed`` and ``held_at_default``); None
    without one. For posterior files written before they recorded them."""
    sidecar = Path(f"{Path(fits_nc).with_suffix('.csv')}.json")
    if not sidecar.is_file():
        return None
    try:
        info = json.loads(sidecar.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError):
        return None
    settings = info.get("settings") if isinstance(info, dict) else None
    if not isinstance(settings, dict):
        return None
    out = dict(settings.get("held_at_default") or {})
    out.update(settings.get("fixed") or {})
    return {str(k): float(v) for k, v in out.items()}


def _model(idata, model: str | None, source: str):
    from modfit.models.registry import get_model

    name = model or idata.posterior.attrs.get("modfit_model")
    if not name:
        raise UserError(f"{source}: the posterior does not name its model; pass model=")
    m = get_model(name)  # an unknown name is refused with the known ones
    if not hasattr(m, "choice_probs"):
        raise UserError(
            f"{source}: model {m.name!r} gives no probability of every option at each step, "
            "so it has no posterior predictive check of choices (defined for the learners: "
            "bandit, bimanual and modular models)"
        )
    return m


def _thetas(idata, spec, subject: str, chain_idx, draw_idx, held: Mapping[str, float],
            source: str) -> np.ndarray:
    post = idata.posterior
    free = [n for n in spec.names if n in post.data_vars and "subject" in post[n].dims]
    missing = [n for n in spec.names if n not in free and n not in held]
    if missing:
        raise UserError(
            f"{source}: the posterior records neither draws nor a value of {missing} "
            f"(model {spec.name!r}); keep the FITS.csv and its JSON sidecar beside the .nc"
        )
    n = len(chain_idx) * len(draw_idx)
    theta = np.empty((n, len(spec.names)))
    for j, name in enumerate(spec.names):
        if name in free:
            v = post[name].sel(subject=subject).transpose("chain", "draw").values
            theta[:, j] = v[np.ix_(chain_idx, draw_idx)].ravel()
        else:
            theta[:, j] = held[name]
    return theta


def _datasets(m, log: BehaviourLog, subjects: list[str], source: str) -> dict:
    from modfit.fit import prepare_datasets

    by_condition = not all(s in log.subjects for s in subjects)
    names = list(dict.fromkeys(s.split("@")[0] for s in subjects)) if by_condition else subjects
    absent = [s for s in names if s not in log.subjects]
    if absent:
        raise UserError(f"{source}: subject(s) {absent[:10]} of the posterior are not in "
                        f"{log.path} (it has {log.subjects[:10]}); give the log the fit was "
                        "made on")
    datasets, _, failed = prepare_datasets(m, log, names, by_condition)
    lost = [s for s in subjects if s not in datasets]
    if lost:
        why = "; ".join(f"{k}: {failed[k]}" for k in lost if k in failed)
        raise UserError(f"{source}: subject(s) {lost[:10]} of the posterior cannot be "
                        f"replayed on {log.path}" + (f" ({why})" if why else ""))
    return datasets


def _choose_draws(n_chain: int, n_draw: int, draws: int, rng) -> np.ndarray:
    """The same ``draws // n_chain`` draw indices (at least one) of every chain, drawn
    without replacement and sorted."""
    if isinstance(draws, bool) or not isinstance(draws, int | np.integer) or draws < 1:
        raise UserError(f"--draws {draws!r}: expected a whole number >= 1")
    total = n_chain * n_draw
    if draws > total:
        raise UserError(f"--draws {draws}: the posterior has {n_chain} chain(s) x {n_draw} "
                        f"draws = {total}; ask for at most {total}")
    k = max(1, draws // n_chain)
    return np.sort(rng.choice(n_draw, size=k, replace=False))


def _sample_choices(p: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Inverse-CDF draws: ``p [..., A]`` (NaN for no such option), ``u [...]`` uniforms;
    -1 where a row has no options (an inactive module)."""
    valid = np.isfinite(p)
    cdf = np.cumsum(np.where(valid, p, 0.0), axis=-1)
    y = (cdf <= u[..., None]).sum(axis=-1)
    n_valid = valid.sum(axis=-1)
    y = np.minimum(y, n_valid - 1)
    return np.where(n_valid > 0, y, -1).astype(np.int64)


def _observed(data, shared: bool) -> np.ndarray:
    """Each step's observed choice per chooser (-1 where a module is inactive)."""
    acts, active = data.replay.actions, data.replay.active
    if shared:
        first = np.argmax(active, axis=1)
        y = acts[np.arange(acts.shape[0]), first]
        return np.where(active.any(axis=1), y, -1)[:, None].astype(np.int64)
    return np.where(active, acts, -1).astype(np.int64)


def posterior_predictive(
    log: BehaviourLog,
    posterior,
    *,
    draws: int = DEFAULT_DRAWS,
    seed: int | None = 0,
    model: str | None = None,
    held: Mapping[str, float] | None = None,
    source: str = "the posterior",
):
    """Posterior predictive choices of a NUTS fit on the log it was fitted on.

    Parameters
    ----------
    log : BehaviourLog
        The log the fit was made on (every subject of the posterior, same steps).
    posterior : arviz.InferenceData
        From ``modfit fit --sampler nuts`` (``FITS.nc``, :func:`read_posterior`) or
        ``PosteriorResult.posterior_``.
    draws : int
        Posterior draws to use: ``draws // chains`` (at least one) of each chain, the
        same draw indices in every chain, chosen at random without replacement.
    seed : int, optional
        Seeds the choice of draws and the simulated choices (same seed, same result).
    model : str, optional
        The model's name (default: the one the posterior records).
    held : mapping, optional
        Values of the parameters the fit did not sample, where the posterior does not
        record them (:func:`held_values` reads them from the FITS.csv sidecar).
    source : str
        Where the posterior came from, named in errors.

    Returns
    -------
    arviz.InferenceData
        The input's groups, plus ``posterior_predictive`` with ``y`` (simulated choice:
        the option's code, -1 for an inactive module) and ``p_choice`` (every option's
        probability), and ``observed_data`` with ``y`` (the observed choices) beside
        ``n_obs``. Dims: ``y`` is ``(chain, draw, obs)``, ``p_choice`` adds ``option``;
        a model with several choosing modules (bimanual hands) adds ``chooser`` before
        ``option``. Coordinates of ``obs``: ``obs_subject``, ``obs_episode`` and
        ``obs_step`` (step within the episode); ``draw`` keeps the posterior's draw
        numbers, so ``posterior.sel(chain=c, draw=d)`` gives a prediction's parameters.

    Raises
    ------
    modfit.errors.UserError
        A model without ``choice_probs`` (named), a log of another task or without the
        posterior's subjects or steps, a ``draws`` that is not between 1 and the
        posterior's draws, parameters the posterior does not record.
    """
    import arviz as az
    import xarray as xr

    m = _model(posterior, model, source)
    try:
        m.check_log(log)
    except ModelSpecError as exc:
        raise UserError(f"{source}: {exc}") from None
    spec = m.spec(log.meta)
    recorded = posterior.posterior.attrs.get(HELD_ATTR)
    held = dict(json.loads(recorded)) if recorded else dict(held or {})
    subjects = [str(s) for s in posterior.posterior["subject"].values]
    datasets = _datasets(m, log, subjects, source)
    if "observed_data" in posterior.groups() and "n_obs" in posterior.observed_data:
        n_obs = posterior.observed_data["n_obs"]
        for s in subjects:
            want, got = int(n_obs.sel(subject=s)), int(spec.n_obs(datasets[s]))
            if want != got:
                raise UserError(f"{source}: subject {s!r} was fitted on {want} steps; "
                                f"{log.path} has {got}: give the log the fit was made on")
    post = posterior.posterior
    C, D = post.sizes["chain"], post.sizes["draw"]
    seeds = np.random.SeedSequence(seed).spawn(1 + len(subjects))
    draw_idx = _choose_draws(C, D, draws, np.random.default_rng(seeds[0]))
    chain_idx = np.arange(C)
    K = len(draw_idx)
    choosers = m.choosers(log.meta)
    ys, ps, obs, subj, episode, step = [], [], [], [], [], []
    for i, s in enumerate(subjects):
        data = datasets[s]
        theta = _thetas(posterior, spec, s, chain_idx, draw_idx, held, source)
        p = m.choice_probs(theta, data)  # [C*K, T, n_choosers, A]
        u = np.random.default_rng(seeds[1 + i]).random(p.shape[:-1])
        ps.append(p.reshape(C, K, *p.shape[1:]))
        ys.append(_sample_choices(p, u).reshape(C, K, *p.shape[1:-1]))
        obs.append(_observed(data, data.shared))
        T = p.shape[1]
        subj += [s] * T
        ep = np.asarray(data.episode_index())
        episode.append(ep)
        step.append(index_within_runs(np.r_[True, ep[1:] != ep[:-1]]))
    y = np.concatenate(ys, axis=2)
    p = np.concatenate(ps, axis=2)
    y_obs = np.concatenate(obs, axis=0)
    N, n_ch, A = p.shape[2], p.shape[3], p.shape[4]
    labels = (log.meta.settings or {}).get("choice_labels")
    coords: dict[str, Any] = {
        "chain": post["chain"].values, "draw": post["draw"].values[draw_idx],
        "obs": np.arange(N), "option": np.arange(A),
        "obs_subject": ("obs", np.array(subj, dtype=str)),
        "obs_episode": ("obs", np.concatenate(episode).astype(np.int64)),
        "obs_step": ("obs", np.concatenate(step).astype(np.int64)),
    }
    y_dims: tuple[str, ...]
    p_dims: tuple[str, ...]
    if n_ch == 1:
        y_dims, p_dims = ("chain", "draw", "obs"), ("chain", "draw", "obs", "option")
        y, p, y_obs = y[..., 0], p[..., 0, :], y_obs[:, 0]
    else:
        y_dims = ("chain", "draw", "obs", "chooser")
        p_dims = ("chain", "draw", "obs", "chooser", "option")
        coords["chooser"] = list(choosers)
    attrs = {
        "modfit_model": m.name, "modfit_seed": -1 if seed is None else int(seed),
        "modfit_predictive": "one-step-ahead: each step's choice probabilities given the "
        "subject's observed history (those the likelihood scores), and one choice drawn "
        "from them",
        "modfit_draws": (f"all {D} draws of each of {C} chain(s)" if K == D else
                         f"{K} of {D} draws of each of {C} chain(s), chosen at random"),
        "modfit_choosers": json.dumps(list(choosers)),
    }
    if labels is not None and len(labels) == A and n_ch == 1:
        attrs["modfit_option_labels"] = json.dumps([str(x) for x in labels])
    pp_coords = {k: v for k, v in coords.items() if k != "chooser" or n_ch > 1}
    pp = xr.Dataset(
        {"y": xr.DataArray(y, dims=y_dims), "p_choice": xr.DataArray(p, dims=p_dims)},
        coords=pp_coords, attrs=attrs,
    )
    obs_coords = {k: v for k, v in pp_coords.items() if k not in ("chain", "draw", "option")}
    observed = xr.Dataset({"y": xr.DataArray(y_obs, dims=y_dims[2:])}, coords=obs_coords,
                          attrs={"modfit_model": m.name})
    if "observed_data" in posterior.groups():
        kept = posterior.observed_data.drop_vars(["y"], errors="ignore")
        observed = xr.merge([kept, observed], combine_attrs="override")
    groups = {g: getattr(posterior, g) for g in posterior.groups()
              if g not in ("posterior_predictive", "observed_data")}
    return az.InferenceData(**groups, posterior_predictive=pp, observed_data=observed)


def write_ppc(idata, path: str | Path) -> Path:
    """Write :func:`posterior_predictive`'s result to netCDF (compressed, atomically):
    ``p_choice`` as :data:`PROB_DTYPE`, the choices ``y`` as the smallest integer type
    that holds them."""
    from modfit.fitting.posterior import write_netcdf

    pp = idata.posterior_predictive
    n_options = pp.sizes["option"]
    int_type = next(t for t in (np.int8, np.int16, np.int32) if n_options <= np.iinfo(t).max)
    pp = pp.assign(y=pp["y"].astype(int_type), p_choice=pp["p_choice"].astype(PROB_DTYPE))
    od = idata.observed_data.assign(y=idata.observed_data["y"].astype(int_type))
    groups = {g: getattr(idata, g) for g in idata.groups()}
    groups.update(posterior_predictive=pp, observed_data=od)
    import arviz as az

    return write_netcdf(az.InferenceData(**groups), path)
