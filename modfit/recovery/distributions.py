"""Generating distributions of recovery studies: where each subject's true parameters come from.

A recovery study draws every simulated subject's free parameters from a
distribution per parameter, written as prior text
(:func:`modfit.models.priors.parse_prior`: ``"beta(2, 3)"``,
``"lognormal(-1.6, 0.5)"``, ``"uniform(0.05, 0.9)"``, ...). The defaults below
are modfit's choices (not the chapter's): wide enough to span behaviour from
near-random to near-greedy, centred on the agent settings each task simulates
by default (``modfit.simulate.TASK_AGENT_DEFAULTS``). Override any of them
with ``--param-dist NAME=DIST``.

Draws outside the parameter's declared bounds are redrawn (up to 1000 times)
and then clipped to the bounds, so a study never simulates an impossible value.

Which parameters are free by default: the model's ``default_free``, except
where :data:`TASK_DEFAULT_FREE` says otherwise for a task (foraging fits
``beta`` and ``tau``, holding ``alpha`` at its default).

Parameters that are neither free nor fixed are held at one value in the
simulation *and* the fit: the task's simulation default if it has one
(``TASK_AGENT_DEFAULTS``), else the model's declared default. The fit
therefore never holds a parameter at a value the data were not generated
with.
"""

from __future__ import annotations

import fnmatch
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np

from modfit.errors import ModelSpecError, UserError
from modfit.models.priors import Prior, parse_prior

__all__ = [
    "DEFAULT_DISTRIBUTIONS",
    "TASK_BETA",
    "TASK_TAU",
    "TASK_DEFAULT_FREE",
    "ParameterSpace",
    "parameter_space",
    "default_distribution",
    "draw_parameters",
]

#: Task -> generating distribution of the softmax temperature ``tau`` (median
#: at the task's simulation default, ``TASK_AGENT_DEFAULTS``).
TASK_TAU = {
    "bimanual": "lognormal(-1.6, 0.5)",  # median 0.2, 95% in [0.08, 0.53]
    "bandit": "lognormal(-1.6, 0.5)",
    "foraging": "lognormal(-1.6, 0.4)",  # median 0.2
    "walkway": "lognormal(-0.7, 0.4)",  # median 0.5
    "gridworld": "lognormal(-0.7, 0.4)",
}

#: Task -> generating distribution of ``beta`` where the task needs its own:
#: with 4 co-active foraging modules the credit-assignment step diverges for
#: beta >= 2/4 (the chapter's beta = 0.5 does not converge), and a diverging
#: learner's likelihood is a needle no optimiser finds.
TASK_BETA = {
    "foraging": "uniform(0.02, 0.3)",
}

_LEARNER = {"alpha": "beta(2, 3)", "beta": "uniform(0.05, 0.9)", "tau": "lognormal(-1.6, 0.5)"}
_EXPERT = {"w_*": "uniform(0.5, 10)", "gamma_*": "uniform(0.2, 0.9)", "kappa": "uniform(0, 4)"}

#: Model -> ``{parameter or glob pattern: distribution}``; ``tau`` is replaced
#: by the task's entry of :data:`TASK_TAU` when there is one.
DEFAULT_DISTRIBUTIONS: dict[str, dict[str, str]] = {
    "modular": dict(_LEARNER),
    "modular-noise": dict(_LEARNER),
    "modular-variance": {**_LEARNER, "sigma_obs2": "lognormal(0, 0.5)"},
    "bimanual-decomposed": dict(_LEARNER),
    "bimanual-joint": dict(_LEARNER),
    "bimanual-credit": dict(_LEARNER),
    "bandit": dict(_LEARNER),
    # the bandit variants (docs/bandit-variants.md): the extra option over a plausible range
    "bandit-gainloss": {"alpha_pos": "beta(2, 3)", "alpha_neg": "beta(2, 3)"},
    "bandit-forget": {"alpha": "beta(2, 3)", "phi": "uniform(0, 0.6)"},
    "bandit-sticky": {"alpha": "beta(2, 3)", "kappa": "uniform(-1, 1.5)"},
    "bandit-lapse": {"alpha": "beta(2, 3)", "eps": "uniform(0, 0.3)"},
    "bandit-pearcehall": {"alpha": "beta(2, 3)", "eta": "uniform(0, 0.8)"},
    "bandit-gainloss-sticky": {"alpha_pos": "beta(2, 3)", "alpha_neg": "beta(2, 3)",
                               "kappa": "uniform(-1, 1.5)"},
    "walkway-expert": dict(_EXPERT),
    "walkway-expert-zhang": dict(_EXPERT),
    "walkway-expert-latent": dict(_EXPERT),
}

#: ``(task, model)`` -> parameters fitted by default when they differ from the
#: model's own ``default_free``.
TASK_DEFAULT_FREE: dict[tuple[str, str], tuple[str, ...]] = {
    ("foraging", "modular"): ("beta", "tau"),
}


def _task_and_meta(task: str, task_settings: Mapping | None):
    """The task, and what a model declaration reads of a log's meta, from the task itself."""
    from modfit.tasks.registry import make_task

    t = make_task(task, **dict(task_settings or {}))
    meta = SimpleNamespace(
        task=task,
        modules=tuple(t.modules),
        module_names=tuple(m.name for m in t.modules),
        shared_actions=bool(t.shared_actions),
        settings=dict(t.settings),
    )
    return t, meta


def default_distribution(model: str, task: str, name: str, prior: str | None) -> str | None:
    """The default generating distribution of parameter ``name`` (text), or ``None``.

    Looks up :data:`DEFAULT_DISTRIBUTIONS` (exact names first, then glob
    patterns such as ``w_*``), uses the task's ``tau`` of :data:`TASK_TAU`,
    and falls back to the parameter's declared prior.
    """
    if name == "tau" and task in TASK_TAU:
        return TASK_TAU[task]
    if name == "beta" and task in TASK_BETA and model in ("modular", "modular-noise"):
        return TASK_BETA[task]
    table = DEFAULT_DISTRIBUTIONS.get(model, {})
    if name in table:
        return table[name]
    for pattern, text in table.items():
        if fnmatch.fnmatchcase(name, pattern):
            return text
    return None if prior is None else str(prior)


@dataclass(frozen=True)
class ParameterSpace:
    """One model's parameters in one study: free, fixed, held, and their distributions.

    Attributes
    ----------
    model : str
        Model name.
    kind : str
        ``"learner"`` or ``"expert"``.
    names : tuple of str
        Every parameter of the model, declared order.
    bounds : dict
        ``{name: (lower, upper)}``.
    free : tuple of str
        Parameters drawn per subject and estimated.
    held : dict
        Every other parameter's value, the same in the simulation and the fit
        (``--fix`` values, else task or model defaults).
    distributions : dict
        ``{free name: distribution text}``.
    """

    model: str
    kind: str
    names: tuple[str, ...]
    bounds: dict
    free: tuple[str, ...]
    held: dict
    distributions: dict

    def priors(self) -> dict[str, Prior]:
        return {n: parse_prior(t) for n, t in self.distributions.items()}

    def record(self) -> dict:
        """JSON-ready settings."""
        return {
            "model": self.model,
            "free": list(self.free),
            "held": dict(self.held),
            "distributions": dict(self.distributions),
        }


def parameter_space(
    task: str,
    model: str,
    *,
    free: Sequence[str] | None = None,
    fixed: Mapping[str, float] | None = None,
    param_dist: Mapping[str, str] | None = None,
    task_settings: Mapping | None = None,
    strict: bool = True,
) -> ParameterSpace:
    """Resolve a model's free, fixed and held parameters and their distributions.

    Parameters
    ----------
    task, model : str
        Task and model names.
    free : list of str, optional
        Parameters to draw and estimate (default: the model's default free
        parameters, see :data:`TASK_DEFAULT_FREE`, plus any named in
        ``param_dist``).
    fixed : dict, optional
        Parameters held at a value in both the simulation and the fit.
    param_dist : dict, optional
        ``{name: distribution text}`` overriding the defaults.
    task_settings : dict, optional
        The task's settings (the expert models' parameters depend on its modules).
    strict : bool
        Refuse names the model does not have (``False``: ignore them, for
        model-recovery studies where options apply to every model that has
        the parameter).

    Raises
    ------
    modfit.errors.UserError
        For a parameter the model does not have, a distribution that does not
        parse, a parameter both free and fixed, a distribution for a parameter
        that is not free, or a free parameter without any distribution.
    """
    from modfit.models.registry import get_model

    try:
        m = get_model(model)
    except ModelSpecError as exc:
        raise UserError(str(exc)) from exc
    task_obj, meta = _task_and_meta(task, task_settings)
    spec = m.spec(meta)
    params = {p.name: p for p in spec.parameters}
    names = tuple(params)
    fixed = dict(fixed or {})
    param_dist = dict(param_dist or {})

    def known(what: str, items) -> list[str]:
        bad = [n for n in items if n not in params]
        if bad and strict:
            raise UserError(
                f"{what} {', '.join(map(repr, bad))}: model {model!r} has no such parameter; "
                f"its parameters: {', '.join(names)}"
            )
        return [n for n in items if n in params]

    fixed = {n: fixed[n] for n in known("--fix", list(fixed))}
    param_dist = {n: param_dist[n] for n in known("--param-dist", list(param_dist))}
    if free is None:
        base = TASK_DEFAULT_FREE.get((task, model)) or m.default_free_for(meta)
        free_list = [n for n in base if n not in fixed]
        free_list += [n for n in param_dist if n not in free_list and n not in fixed]
    else:
        free_list = known("--free", list(free))
        both = [n for n in free_list if n in fixed]
        if both:
            raise UserError(f"{', '.join(both)}: both free (--free) and fixed (--fix)")
        not_free = [n for n in param_dist if n not in free_list]
        if not_free and strict:
            raise UserError(
                f"--param-dist {', '.join(not_free)}: not free in this study; add them to "
                f"--free (free: {', '.join(free_list) or 'none'}) or hold them with --fix"
            )
    if not free_list:
        raise UserError(f"model {model!r}: no free parameter left to recover")
    for n, v in fixed.items():
        p = params[n]
        if not (p.lower <= float(v) <= p.upper):
            raise UserError(f"--fix {n}={v}: outside the bounds [{p.lower:g}, {p.upper:g}]")

    dists = {}
    for n in free_list:
        text = param_dist.get(n) or default_distribution(model, task, n, params[n].prior)
        if text is None:
            raise UserError(
                f"parameter {n!r} of {model!r} has no default distribution; "
                f"give one with --param-dist {n}=DIST, e.g. {n}='uniform(0, 1)'"
            )
        try:
            prior = parse_prior(str(text))
        except ModelSpecError as exc:
            raise UserError(f"--param-dist {n}: {exc}") from exc
        dists[n] = str(prior)

    try:  # what a simulation of the task would use (a fit-only model: the declared defaults)
        simulated = m.simulation_values(task, task_obj, {})
    except ModelSpecError:
        simulated = {}
    held = {}
    for n, p in params.items():
        if n in free_list:
            continue
        if n in fixed:
            held[n] = float(fixed[n])
        elif n in simulated:
            held[n] = float(simulated[n])
        else:
            held[n] = float(p.default)
    return ParameterSpace(
        model=m.name,
        kind=m.kind,
        names=names,
        bounds={n: (float(p.lower), float(p.upper)) for n, p in params.items()},
        free=tuple(free_list),
        held=held,
        distributions=dists,
    )


def draw_parameters(space: ParameterSpace, rng: np.random.Generator) -> dict[str, float]:
    """One subject's free parameters, drawn from ``space.distributions`` inside the bounds.

    Parameters are drawn in ``space.free`` order from ``rng``; a draw outside
    the bounds is redrawn up to 1000 times, then clipped.
    """
    out = {}
    for n, prior in space.priors().items():
        lo, hi = space.bounds[n]
        for _ in range(1000):
            v = float(prior.sample(rng))
            if lo <= v <= hi:
                break
        out[n] = float(min(max(v, lo), hi))
    return out
