"""Expert (non-learning) modular models of walking: modular inverse RL, MODEL.md section 6.

People who already know the task are modelled by fixed module values
``Q(s, a) = sum_m w_m * u_m * gamma_m ** d_m(s, a)`` (Rothkopf & Ballard 2013,
Biol. Cybern.; Zhang et al. 2018), with ``d_m(s, a)`` the module's distance to
its object after candidate action ``a`` (law of cosines from the distance and
angle in the log), ``u = -1`` for obstacles and ``+1`` otherwise. modfit adds
a heading-persistence weight ``kappa`` (utility ``kappa * cos(turn)``): walking
samples are ~0.2 m apart, so a model without it cannot beat "keep going".
``turn_cost="vonmises"`` (model ``walkway-expert-vm``) replaces ``cos(turn)`` by
a von Mises bump with its own concentration ``nu``,
``kappa * exp(nu * (cos(turn) - 1))`` (peak ``kappa`` at no turn; ``nu -> 0``
recovers ``kappa * nu * cos(turn)`` up to a constant): a sharp preference for
going straight with flat tails, as the heavy-tailed human turns need.

Identifiability convention: the softmax temperature is fixed at 1, so the
weights are in units of the temperature.

Which modules are active:

- ``modules="all"`` (default, as Zhang et al.): every module with an object in
  the scene contributes, in every condition, and the weights are fitted per
  subject and condition (the weights show what the instruction changes);
- ``latent=True``: the active set of each episode (trial) is not given but
  inferred, from the sets containing the path module, under a uniform prior;
  one fit per subject over all its trials, with the posterior over sets per
  trial reported (:func:`latent_posteriors`).
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass
from itertools import combinations
from types import SimpleNamespace
from typing import TYPE_CHECKING

import numpy as np

from modfit.errors import ModelSpecError
from modfit.kernels import expert as kernels
from modfit.models.expert_data import ExpertData
from modfit.models.expert_likelihood import ExpertLikelihood, tabular_unit_values
from modfit.models.parameters import Parameter
from modfit.models.spec import ModelSpec
from modfit.trajectory import Trajectory

if TYPE_CHECKING:
    import pandas as pd

DEFAULT_RADII = {"obstacle": 0.1753, "target": 0.2134, "litter": 0.2134}
DEFAULT_PATH_WIDTH = 0.8
DEFAULT_LOOKAHEAD = 0.5


def module_sign(name: str) -> float:
    """``u_m``: -1 for modules that avoid their object, +1 for those that approach it."""
    return -1.0 if name.startswith("obstacle") else 1.0


def distances_after_turns(
    d_edge,
    angle_deg,
    turns_deg,
    step_len,
    *,
    radius=0.0,
    path=False,
    half_width=DEFAULT_PATH_WIDTH / 2,
    lookahead=DEFAULT_LOOKAHEAD,
):
    """``D[T, A]``: edge distance to a module's object after each candidate turn.

    The object is a point at polar ``(centre distance, angle)`` from the walker
    (angle relative to the walking direction). For an object of radius ``r``
    the centre distance is ``d_edge + r``; for the path module it is the
    distance to the look-ahead point, ``sqrt((d_edge + half_width)^2 +
    lookahead^2)`` (the nearest path point is ``d_edge + half_width`` to the
    side, the look-ahead point ``lookahead`` further along). After a step of
    ``step_len`` in direction ``turn`` the distance follows the law of cosines;
    it is floored at 0. NaN (no object) stays NaN.
    """
    from modfit.tasks.walkway_geometry import distance_after_move

    d_edge = np.asarray(d_edge, dtype=float)[:, None]
    if path:
        centre = np.sqrt(np.maximum(d_edge + half_width, 0.0) ** 2 + lookahead**2)
        r = 0.0
    else:
        centre = np.maximum(d_edge + radius, 0.0)
        r = radius
    after = distance_after_move(centre, np.asarray(angle_deg, dtype=float)[:, None],
                                np.asarray(turns_deg, dtype=float)[None, :], step_len)
    return np.maximum(after - r, 0.0)


def geometry_settings(meta) -> dict:
    s = dict(meta.settings)
    turns = s.get("candidate_turns_deg", s.get("turns"))
    if turns is None:
        raise ModelSpecError(
            "the expert model needs the candidate turns in the log's settings "
            "('candidate_turns_deg' or 'turns')"
        )
    step = s.get("step_len", 0.2)
    if isinstance(step, dict):
        step = step.get("median", 0.2)
    return {
        "turns": np.asarray(turns, dtype=float),
        "step_len": float(step),
        "half_width": float(s.get("path_width", DEFAULT_PATH_WIDTH)) / 2,
        "lookahead": float(s.get("path_lookahead", DEFAULT_LOOKAHEAD)),
        "radii": {
            "obstacle": float(s.get("obstacle_radius", DEFAULT_RADII["obstacle"])),
            "target": float(s.get("target_radius", DEFAULT_RADII["target"])),
            "litter": float(s.get("target_radius", DEFAULT_RADII["litter"])),
        },
    }


def features(frame: pd.DataFrame, modules, geo: dict) -> np.ndarray:
    """``D[T, M, A]`` from the log's ``info_d_<m>`` and ``info_angle_<m>`` columns."""
    T, A = len(frame), len(geo["turns"])
    D = np.full((T, len(modules), A), np.nan)
    for j, m in enumerate(modules):
        dcol, acol = f"info_d_{m}", f"info_angle_{m}"
        if dcol not in frame or acol not in frame:
            raise ModelSpecError(
                f"the expert model needs columns {dcol} and {acol} (distance and angle to the "
                f"nearest {m} object)"
            )
        D[:, j, :] = distances_after_turns(
            frame[dcol].to_numpy(float),
            frame[acol].to_numpy(float),
            geo["turns"],
            geo["step_len"],
            radius=geo["radii"].get(m, 0.0),
            path=(m == "path"),
            half_width=geo["half_width"],
            lookahead=geo["lookahead"],
        )
    return D


@dataclass(frozen=True)
class ExpertModel:
    """An expert modular model of walking, declared as data."""

    name: str
    description: str
    persistence: bool = True
    latent: bool = False
    modules: str = "all"
    turn_cost: str = "cos"
    values: str = "closed-form"
    kind: str = "expert"
    tasks: tuple[str, ...] = ("walkway", "walkway-vr")

    @property
    def fit_by_condition(self) -> bool:
        return not self.latent

    def module_names(self, meta) -> tuple[str, ...]:
        return tuple(meta.module_names)

    def parameters_for(self, meta) -> tuple[Parameter, ...]:
        params = []
        for m in self.module_names(meta):
            params.append(
                Parameter(f"w_{m}", 0.0, 50.0, 1.0, "gamma(2, 2)", f"reward weight of {m}")
            )
        for m in self.module_names(meta):
            params.append(
                Parameter(f"gamma_{m}", 0.01, 0.99, 0.5, "beta(2, 2)", f"discount of {m}")
            )
        default_kappa = 1.0 if self.persistence else 0.0
        params.append(
            Parameter("kappa", 0.0, 50.0, default_kappa, "gamma(2, 2)", "heading persistence")
        )
        if self.turn_cost == "vonmises":
            params.append(
                Parameter("nu", 0.0, 200.0, 5.0, "gamma(2, 0.2)", "turning-cost concentration")
            )
        elif self.turn_cost != "cos":
            raise ModelSpecError(
                f"model {self.name!r}: turn_cost must be 'cos' or 'vonmises', "
                f"got {self.turn_cost!r}"
            )
        return tuple(params)

    def turn_utility(self, turns_deg, nu: float | None = None) -> np.ndarray:
        """The persistence term per unit ``kappa``: ``cos(turn)`` or the von Mises bump.

        Parameters
        ----------
        turns_deg : array_like
            Candidate turns in degrees.
        nu : float, optional
            Concentration of the von Mises bump (``turn_cost="vonmises"`` only).

        Returns
        -------
        ndarray
            ``cos(turn)``, or ``exp(nu * (cos(turn) - 1))``.
        """
        c = np.cos(np.radians(np.asarray(turns_deg, dtype=float)))
        if self.turn_cost == "vonmises":
            return np.exp(float(nu) * (c - 1.0))
        return c

    def default_free_for(self, meta) -> tuple[str, ...]:
        names = [p.name for p in self.parameters_for(meta)]
        return tuple(n for n in names if self.persistence or n != "kappa")

    def check_log(self, log) -> None:
        if log.meta.task not in self.tasks:
            raise ModelSpecError(
                f"model {self.name!r} is for walkway logs; {log.path} holds a {log.meta.task!r} log"
            )

    def candidate_sets(self, modules) -> np.ndarray:
        """Active sets the latent model considers: every set holding the path module."""
        others = [m for m in modules if m != "path"]
        sets = []
        for k in range(len(others) + 1):
            for combo in combinations(others, k):
                sets.append([m == "path" or m in combo for m in modules])
        return np.array(sets, dtype=bool)

    def prepare(self, log, subject: str) -> ExpertData:
        frame = log.steps[log.steps["subject"].astype(str) == str(subject)].reset_index(drop=True)
        if frame.empty:
            raise ModelSpecError(f"{log.path}: subject {subject!r} has no steps")
        modules = self.module_names(log.meta)
        geo = geometry_settings(log.meta)
        D = features(frame, modules, geo)
        instructed = np.array(
            [[m in str(a).split("|") for m in modules] for a in frame["active"]], dtype=bool
        )
        present = ~np.isnan(D[:, :, 0])
        active = present if self.modules == "all" else instructed & present
        ep = frame["episode"].to_numpy()
        _, episode = np.unique(ep, return_inverse=True)
        data = ExpertData(
            D=np.ascontiguousarray(D),
            active=active,
            actions=frame["action"].to_numpy(np.int64),
            episode=episode.astype(np.int64),
            turns=geo["turns"],
            modules=modules,
            instructed=instructed,
            subject=str(subject),
            frame=frame,
        )
        if self.values == "value-iteration":
            _add_module_mdps(data, frame, geo)
        return data

    def spec(self, meta=None) -> ModelSpec:
        if meta is None:
            raise ModelSpecError(f"model {self.name!r} needs the log's modules to declare itself")
        tabular = self.values == "value-iteration"
        if tabular and self.latent:
            raise ModelSpecError("value-iteration module values support given active sets only")
        likelihood = ExpertLikelihood(
            sign=np.array([module_sign(m) for m in self.module_names(meta)]),
            vonmises=self.turn_cost == "vonmises",
            latent=self.latent,
            tabular=tabular,
            candidate_sets=self.candidate_sets,
        )
        return ModelSpec(
            name=self.name,
            parameters=self.parameters_for(meta),
            loglik=likelihood.loglik,
            description=self.description,
            n_obs=lambda data: data.n_obs,
            loglik_grad=likelihood.loglik_grad,
        )

    # -- predictions -----------------------------------------------------------
    def step_probabilities(self, params: dict, data: ExpertData) -> np.ndarray:
        """``P[T, A]``: the model's probability of each candidate turn at each step."""
        from scipy.special import softmax

        w, g, kappa = self._arrays(params, data.modules)
        sign = np.array([module_sign(m) for m in data.modules])
        costurn = self.turn_utility(data.turns, params.get("nu"))
        active = data.active
        if self.values == "value-iteration":
            Qunit = tabular_unit_values(data, g)
            U = np.broadcast_to(kappa * costurn, (data.n_obs, len(costurn))).copy()
            for m in range(len(data.modules)):
                U += (w[m] * sign[m] * active[:, m])[:, None] * Qunit[m][data.tab_states[:, m]]
            return softmax(U, axis=1)
        if self.latent:
            post = latent_posteriors(self, params, data)
            sets = self.candidate_sets(data.modules)
            P = np.zeros((data.n_obs, len(data.turns)))
            for z, s in enumerate(sets):
                U = _utilities(w, g, sign, kappa, data.D, np.broadcast_to(s, active.shape), costurn)
                P += post[data.episode, z][:, None] * softmax(U, axis=1)
            return P
        return softmax(_utilities(w, g, sign, kappa, data.D, active, costurn), axis=1)

    def step_logprobs(self, params: dict, data: ExpertData) -> np.ndarray:
        P = self.step_probabilities(params, data)
        return np.log(P[np.arange(data.n_obs), data.actions])

    def _arrays(self, params: dict, modules):
        w = np.array([float(params[f"w_{m}"]) for m in modules])
        g = np.array([float(params[f"gamma_{m}"]) for m in modules])
        return w, g, float(params.get("kappa", 0.0))

    # -- the model protocol (modfit.protocol.Model) -----------------------------
    def simulation_values(self, task_name: str, task, params: dict) -> dict:
        """The declared defaults for ``task``'s modules, then ``params``.

        Raises
        ------
        ModelSpecError
            Another task than the walkway, or a name that is not a parameter.
        """
        if task_name != "walkway":
            raise ModelSpecError(f"model {self.name!r} simulates the walkway task only")
        if self.values == "value-iteration":
            raise ModelSpecError(
                f"model {self.name!r} cannot be simulated yet (its value-iteration module "
                "values are a likelihood only); simulate 'walkway-expert' instead"
            )
        declared = self.parameters_for(task)
        values = {p.name: p.default for p in declared}
        unknown = sorted(set(params) - set(values))
        if unknown:
            raise ModelSpecError(
                f"model {self.name!r} has no parameter {unknown}; "
                f"its parameters: {', '.join(p.name for p in declared)}"
            )
        for name, value in params.items():
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise ModelSpecError(f"{name}={value}: expected a number, got {value!r}")
        values.update(params)
        return values

    def turn_logprobs(
        self, values: dict, modules: tuple[str, ...], fields: dict, settings: dict
    ) -> np.ndarray:
        """Log-probability of each candidate turn in one scene, as the likelihood scores it.

        Parameters
        ----------
        values : dict
            Every parameter's value (:meth:`simulation_values`).
        modules : tuple of str
            The walkway's module names.
        fields : dict
            The scene: ``d_<module>`` and ``angle_<module>`` of each module
            (the walkway task's ``raw_fields()``).
        settings : dict
            The walkway's settings (turns, step length, radii, path width).

        Returns
        -------
        ndarray [A]
        """
        names = list(modules)
        w, g, kappa = self._arrays(values, names)
        geo = geometry_settings(SimpleNamespace(settings=settings))
        turns = geo["turns"]
        D = np.empty((1, len(names), len(turns)))
        for j, m in enumerate(names):
            D[0, j] = distances_after_turns(
                [fields[f"d_{m}"]],
                [fields[f"angle_{m}"]],
                turns,
                geo["step_len"],
                radius=geo["radii"].get(m, 0.0),
                path=(m == "path"),
                half_width=geo["half_width"],
                lookahead=geo["lookahead"],
            )[0]
        present = ~np.isnan(D[0, :, 0])
        sign = np.array([module_sign(m) for m in names])
        u = np.empty(len(turns))
        kernels.expert_utilities(
            w, np.log(g), sign, kappa, D, present, self.turn_utility(turns, values.get("nu")),
            0, u,
        )
        return u - (u.max() + np.log(np.exp(u - u.max()).sum()))

    def simulate(self, task, values: dict, n_episodes: int, seed) -> Trajectory:
        """One expert walker in ``task`` (:func:`modfit.simulate_expert.run_expert`)."""
        from modfit.simulate_expert import run_expert

        return run_expert(task, self, values, n_episodes, seed)

    def simulated_params(self, values: dict) -> dict:
        """The parameter values of a simulation (all of them are given)."""
        return dict(values)

    def simulation_record(self, values: dict) -> None:
        """Expert walkers have no agent settings beyond their parameters."""
        return None


def _add_module_mdps(data: ExpertData, frame: pd.DataFrame, geo: dict) -> None:
    """State bins of every module and each module's discretised MDP (value iteration)."""
    from modfit.models.expert_mdp import module_mdp
    from modfit.tasks import walkway_geometry as wg

    M = len(data.modules)
    T = data.n_obs
    states = np.empty((T, M), dtype=np.int64)
    nxt, reach, term = [], [], []
    for j, m in enumerate(data.modules):
        path = m == "path"
        half = wg.PATH_ANGLE_HALF_DEG if path else wg.FOV_HALF_DEG
        states[:, j] = wg.state_index(
            frame[f"info_d_{m}"].to_numpy(float), frame[f"info_angle_{m}"].to_numpy(float), half
        )
        radius = geo["half_width"] if path else geo["radii"].get(m, 0.0)
        n, r, t = module_mdp(tuple(float(x) for x in geo["turns"]), geo["step_len"], radius, path)
        nxt.append(n)
        reach.append(r)
        term.append(t)
    data.tab_states = states
    data.mdp_next = np.stack(nxt)
    data.mdp_reach = np.stack(reach)
    data.mdp_terminal = np.stack(term)


def _utilities(w, g, sign, kappa, D, active, costurn) -> np.ndarray:
    T, A = D.shape[0], D.shape[2]
    U = np.empty((T, A))
    act = np.ascontiguousarray(active)
    for t in range(T):
        kernels.expert_utilities(w, np.log(g), sign, kappa, D, act[t], costurn, t, U[t])
    return U


def latent_posteriors(model: ExpertModel, params: dict, data: ExpertData) -> np.ndarray:
    """Posterior ``[episodes, sets]`` over the active set of each episode."""
    w, g, kappa = model._arrays(params, data.modules)
    sign = np.array([module_sign(m) for m in data.modules])
    sets = model.candidate_sets(data.modules)
    L = kernels.latent_episode_loglik(
        w,
        np.log(g),
        sign,
        kappa,
        data.D,
        sets,
        model.turn_utility(data.turns, params.get("nu")),
        data.actions,
        data.episode,
        int(data.episode.max()) + 1,
    )
    return kernels.latent_loglik(L, np.full(len(sets), -np.log(len(sets))))[1]


def set_label(mask, modules) -> str:
    return "|".join(m for m, a in zip(modules, mask, strict=True) if a)


EXPERT_MODELS = {
    m.name: m
    for m in [
        ExpertModel(
            "walkway-expert",
            "expert modular walker: module weights and discounts, plus heading persistence",
        ),
        ExpertModel(
            "walkway-expert-zhang",
            "expert modular walker as Zhang et al. 2018: weights and discounts only",
            persistence=False,
        ),
        ExpertModel(
            "walkway-expert-vm",
            "expert modular walker with a von Mises turning cost (height kappa, concentration nu)",
            turn_cost="vonmises",
        ),
        ExpertModel(
            "walkway-expert-vi",
            "expert modular walker, module values by value iteration on each module's "
            "discretised (distance, angle) MDP, plus heading persistence",
            values="value-iteration",
        ),
        ExpertModel(
            "walkway-expert-latent",
            "expert modular walker with the active set of each trial inferred (latent)",
            latent=True,
        ),
    ]
}
