"""Learning modular-agent models, declared as data.

Each :class:`AgentModel` names the agent's credit rule, how its modules map
onto the log's (an adapter), its parameters with bounds and priors, which of
them are free by default, and the agent settings the model itself fixes. The
same declaration builds the simulator's :class:`~modfit.agent.AgentConfig` and
the likelihood, so the two cannot drift apart.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from modfit.agent.adapters import JointModule, SameModules
from modfit.agent.agent import kalman_size, table_shape
from modfit.agent.config import (
    EPISODE_END_RULES,
    HP_ALPHA,
    HP_BETA,
    HP_P0,
    HP_Q,
    HP_Q0,
    HP_R0,
    HP_SIGMA_OBS2,
    HP_TAU,
    N_HP,
    AgentConfig,
)
from modfit.agent.spec import ReplayData
from modfit.errors import ModelSpecError
from modfit.kernels import agent as kernels
from modfit.kernels import agent_grad, agent_myopic, learner_fit
from modfit.models.parameters import Parameter
from modfit.models.spec import CompiledLikelihood, ModelSpec
from modfit.trajectory import Trajectory

_INT64, _FLOAT64 = np.dtype(np.int64), np.dtype(np.float64)

HP_INDEX = {
    "alpha": HP_ALPHA,
    "beta": HP_BETA,
    "tau": HP_TAU,
    "sigma_obs2": HP_SIGMA_OBS2,
    "q": HP_Q,
    "p0": HP_P0,
    "q0": HP_Q0,
    "r0": HP_R0,
}

PARAMETERS = {
    "alpha": Parameter("alpha", 0.0, 1.0, 0.1, "beta(1.1, 1.1)", "value learning rate (eq. 17)"),
    "beta": Parameter("beta", 0.0, 1.0, 0.1, "beta(1.1, 1.1)", "credit-assignment rate (eq. 16)"),
    "tau": Parameter("tau", 1e-3, 100.0, 1.0, "lognormal(0, 1.5)", "softmax temperature (eq. 10)"),
    "gamma": Parameter("gamma", 0.0, 1.0, 0.9, "beta(2, 2)", "discount (eq. 18)"),
    "sigma_obs2": Parameter(
        "sigma_obs2", 1e-6, 100.0, 1.0, "lognormal(0, 1.5)", "observation noise of G (eq. 20)"
    ),
    "p0": Parameter("p0", 1e-6, 100.0, 1.0, "lognormal(0, 1.5)", "initial reward variance"),
    "q": Parameter("q", 0.0, 10.0, 0.0, "halfnormal(0.1)", "process noise of reward variance"),
    "q0": Parameter("q0", -50.0, 50.0, 0.0, "normal(0, 5)", "initial action values"),
    "r0": Parameter("r0", -50.0, 50.0, 0.0, "normal(0, 5)", "initial reward estimates"),
}


def recorded_episode_end(meta, subject: str | None = None) -> str | None:
    """The episode-end rule a log records (None when it records none).

    Looked up in the subject's facts, then the generating agent's settings
    (``generator["agent"]``, written by ``modfit simulate``), then the task
    settings.
    """
    facts = (meta.subjects or {}).get(subject, {}) if subject is not None else {}
    agent = (meta.generator or {}).get("agent") or {}
    for where, source in (
        (f"subject {subject!r}", facts),
        ("generator.agent", agent),
        ("settings", meta.settings or {}),
    ):
        rule = source.get("episode_end") if isinstance(source, dict) else None
        if rule is None:
            continue
        if rule not in EPISODE_END_RULES:
            raise ModelSpecError(
                f"the log's {where} records episode_end={rule!r}; "
                f"expected one of {EPISODE_END_RULES}"
            )
        return str(rule)
    return None


@dataclass
class AgentData:
    """One subject's steps, in the model's view, with what the kernels need.

    ``episode_end`` is the rule the likelihood replays (the log's, see
    :meth:`AgentModel.episode_end_for`); ``dims``, ``steps`` and ``rewards``
    are the packed arrays of :mod:`modfit.kernels.agent_grad`.
    """

    replay: ReplayData
    n_actions: np.ndarray
    S: int
    A: int
    kalman_n: int
    shared: bool
    subject: str = ""
    episode_end: str = "terminal"
    dims: np.ndarray | None = None
    steps: np.ndarray | None = None
    rewards: np.ndarray | None = None

    @property
    def terminal(self) -> bool:
        return self.episode_end == "terminal"

    @functools.cached_property
    def myopic_variant(self) -> int:
        """Which myopic kernel fits these data (see ``agent_myopic.myopic_variant``)."""
        assert self.dims is not None and self.steps is not None
        return int(agent_myopic.myopic_variant(self.dims, (self.steps.shape[1] - 1) // 2))

    @property
    def n_obs(self) -> int:
        return self.replay.n_steps

    def episode_index(self) -> np.ndarray:
        return self.replay.episode

    def logp_buffer(self) -> np.ndarray:
        """Scratch for the per-step log-probabilities (reused between evaluations)."""
        buf = self.__dict__.get("_logp")
        if buf is None:
            buf = self.__dict__["_logp"] = np.empty(self.replay.n_steps)
        return buf


@dataclass(frozen=True)
class AgentModel:
    """A learning modular-agent model.

    Parameters
    ----------
    name : str
        Model name used on the command line and in result tables.
    description : str
        One line.
    credit : str
        The credit rule (see :class:`~modfit.agent.AgentConfig`).
    default_free : tuple of str
        Parameters fitted unless ``--free`` says otherwise.
    settings : dict
        Agent settings the model fixes (e.g. ``beta=1`` for a delta rule). An
        ``episode_end`` here makes the model refuse logs recorded with another
        rule; without it the model replays the log's rule.
    adapter : callable
        Builds the adapter between the log's modules and the agent's.
    tasks : tuple of str or None
        Log tasks the model applies to (None: any modular log).
    needs_module_rewards : bool
        The model reads each module's own reward (separate feedback).
    """

    name: str
    description: str
    credit: str
    default_free: tuple[str, ...]
    settings: dict = field(default_factory=dict)
    adapter: Callable = SameModules
    tasks: tuple[str, ...] | None = None
    needs_module_rewards: bool = False
    kind: str = "learner"

    @property
    def parameter_names(self) -> tuple[str, ...]:
        names = ["alpha", "beta", "tau", "gamma", "q0", "r0"]
        if self.credit in ("variance", "kalman"):
            names += ["sigma_obs2", "p0", "q"]
        return tuple(names)

    def parameters(self) -> tuple[Parameter, ...]:
        out = []
        for n in self.parameter_names:
            p = PARAMETERS[n]
            if n in self.settings:
                v = float(self.settings[n])
                p = Parameter(p.name, p.lower, p.upper, v, p.prior, p.description)
            out.append(p)
        return tuple(out)

    def config(self, params: dict | None = None, **extra) -> AgentConfig:
        """The agent's settings at ``params`` (model settings, then params, then extra)."""
        values = {p.name: p.default for p in self.parameters()}
        values.update(self.settings)
        values.update(params or {})
        values.update(extra)
        values["credit"] = self.credit
        known = set(AgentConfig.__dataclass_fields__)
        return AgentConfig(**{k: v for k, v in values.items() if k in known})

    def make_adapter(self):
        return self.adapter()

    def episode_end_for(self, log, subject: str | None = None) -> str:
        """The episode-end rule to replay ``log`` (or one subject of it) with.

        The log's recorded rule (:func:`recorded_episode_end`); a model that
        declares its own rule (``settings["episode_end"]``) refuses a log that
        records another. Neither: modfit's default, ``"terminal"``.
        """
        recorded = recorded_episode_end(log.meta, subject)
        declared = self.settings.get("episode_end")
        if declared is not None and recorded is not None and declared != recorded:
            raise ModelSpecError(
                f"model {self.name!r} replays episode ends with the {declared!r} rule, "
                f"but {log.path} was recorded with episode_end={recorded!r}; "
                f"use a model with the log's rule"
            )
        return declared or recorded or "terminal"

    def check_log(self, log) -> None:
        """Refuse a log this model cannot score, saying what is missing."""
        self.episode_end_for(log)
        meta = log.meta
        if meta.settings.get("rewards_observed", True) is False:
            raise ModelSpecError(
                f"model {self.name!r} learns from rewards, but {log.path} records none "
                f"({meta.task} log); fit an expert model instead"
            )
        if self.tasks is not None and meta.task not in self.tasks:
            raise ModelSpecError(
                f"model {self.name!r} is for {', '.join(self.tasks)} logs; "
                f"{log.path} holds a {meta.task!r} log"
            )

    def prepare(self, log, subject: str) -> AgentData:
        """One subject's data in the agent's view (done once per subject per fit)."""
        adapter = self.make_adapter()
        modules, shared = adapter.agent_modules(log.meta.modules, log.meta.shared_actions)
        replay = adapter.replay(log.replay_data(subject))
        if self.needs_module_rewards and isinstance(adapter, SameModules):
            own = replay.module_rewards
            if np.isnan(own[replay.active]).any():
                raise ModelSpecError(
                    f"model {self.name!r} needs each active module's own reward; "
                    f"subject {subject!r} of {log.path} lacks some reward_<module> values"
                )
        M, S, A = table_shape(modules)
        n_actions = np.array([m.n_actions for m in modules], dtype=np.int64)
        rule = self.episode_end_for(log, subject)
        cfg = self.config()
        steps, rewards, n_rows = agent_grad.pack_steps(replay, A)
        return AgentData(
            replay=replay,
            n_actions=n_actions,
            S=S,
            A=A,
            kalman_n=kalman_size(modules, self.credit),
            shared=shared,
            subject=subject,
            episode_end=rule,
            dims=agent_grad.make_dims(
                cfg.credit_code, shared, rule == "terminal", cfg.reset_each_episode, n_rows, A,
                n_actions,
            ),
            steps=steps,
            rewards=rewards,
        )

    def default_free_for(self, meta=None) -> tuple[str, ...]:
        return self.default_free

    def settings_layout(self) -> tuple[np.ndarray, np.ndarray]:
        """``layout, base`` of :mod:`modfit.kernels.agent_grad` for this model's parameters."""
        names = list(self.parameter_names)
        cfg = self.config()
        layout = np.full(agent_grad.N_SETTINGS, -1, dtype=np.int64)
        for name, j in HP_INDEX.items():
            if name in names:
                layout[j] = names.index(name)
        layout[agent_grad.GAMMA] = names.index("gamma")
        base = np.empty(agent_grad.N_SETTINGS)
        base[:N_HP] = cfg.packed()
        base[agent_grad.GAMMA] = float(cfg.gammas(1)[0])
        return layout, base

    def spec(self, meta=None) -> ModelSpec:
        """The likelihood as a :class:`~modfit.models.ModelSpec` (any log's modules).

        ``loglik_grad`` gives the exact gradient (forward-mode sensitivities,
        :mod:`modfit.kernels.agent_grad`) for every credit rule but ``kalman``,
        whose spec has none (fitters then use finite differences). The
        episode-end rule is the one the data was prepared with (the log's).
        """
        params = self.parameters()
        names = [p.name for p in params]
        base_cfg = self.config()
        base_hp = base_cfg.packed()
        hp_cols = np.array([HP_INDEX.get(n, -1) for n in names])
        gamma_col = names.index("gamma")
        credit = base_cfg.credit_code
        reset_each = base_cfg.reset_each_episode
        layout, base = self.settings_layout()
        no_logp = np.empty(0)
        # every rule but kalman: agent_grad's kernels; with gamma = 0 and no
        # variances, the specialised ones of agent_myopic
        exact = self.credit != "kalman"
        myopic_rule = self.credit in ("fixed", "noise", "oracle")

        myopic_values, myopic_grads = agent_myopic.VALUE_KERNELS, agent_myopic.GRAD_KERNELS
        k_sizes = [agent_myopic.k_size_for(k) for k in range(len(params) + 1)]
        replay_grad = agent_grad.replay_loglik_grad
        theta_cols = np.flatnonzero(hp_cols >= 0)
        hp_targets = hp_cols[theta_cols]

        def pack(theta: np.ndarray, M: int) -> tuple[np.ndarray, np.ndarray]:
            theta = np.atleast_2d(theta)
            HP = np.repeat(base_hp[None, :], theta.shape[0], axis=0)
            HP[:, hp_targets] = theta[:, theta_cols]
            GAM = np.repeat(theta[:, gamma_col : gamma_col + 1], M, axis=1)
            return HP, GAM

        def loglik(theta: np.ndarray, data: AgentData) -> float:
            if myopic_rule and theta[gamma_col] == 0.0:
                return myopic_values[data.myopic_variant](theta, layout, base, data.dims,
                                                          data.steps, data.rewards)
            if exact:
                return agent_grad.replay_loglik_rows(
                    np.asarray(theta, dtype=np.float64)[None, :], layout, base, data.dims,
                    data.steps, data.rewards,
                )[0]
            d = data.replay
            hp = base_hp.copy()
            hp[hp_targets] = theta[theta_cols]
            gamma = np.full(d.n_modules, theta[gamma_col])
            return kernels.replay_loglik(
                hp, gamma, credit, data.terminal, reset_each, data.shared, data.n_actions,
                data.S, data.A, data.kalman_n, d.episode, d.active, d.states, d.actions,
                d.reward, d.module_rewards, data.logp_buffer(),
            )

        def loglik_batch(thetas: np.ndarray, data: AgentData) -> np.ndarray:
            thetas = np.ascontiguousarray(np.atleast_2d(thetas), dtype=np.float64)
            if myopic_rule and (thetas[:, gamma_col] == 0.0).all():
                return agent_myopic.myopic_loglik_batch(
                    thetas, layout, base, data.dims, data.steps, data.rewards
                )
            if exact:
                return agent_grad.replay_loglik_rows(
                    thetas, layout, base, data.dims, data.steps, data.rewards
                )
            d = data.replay
            HP, GAM = pack(thetas, d.n_modules)
            return kernels.replay_loglik_batch(
                HP, GAM, credit, data.terminal, reset_each, data.shared, data.n_actions,
                data.S, data.A, data.kalman_n, d.episode, d.active, d.states, d.actions,
                d.reward, d.module_rewards,
            )

        def loglik_grad(
            theta: np.ndarray, data: AgentData, which: np.ndarray
        ) -> tuple[float, np.ndarray]:
            # the conversions only where needed: each costs ~0.15 us of a ~1.5 us call
            if type(which) is not np.ndarray or which.dtype is not _INT64:
                which = np.asarray(which, dtype=np.int64)
            if type(theta) is not np.ndarray or theta.dtype is not _FLOAT64:
                theta = np.asarray(theta, dtype=np.float64)
            grad = np.empty(which.shape[0])
            args = (theta, which, layout, base, data.dims, data.steps, data.rewards, no_logp, grad)
            if myopic_rule and theta.item(gamma_col) == 0.0:
                ll = myopic_grads[data.myopic_variant](*args, k_sizes[which.shape[0]])
            else:
                ll = replay_grad(*args)
            return ll, grad

        def compiled_kernel(theta: np.ndarray, which: np.ndarray) -> int | None:
            if myopic_rule and gamma_col not in which and theta[gamma_col] == 0.0:
                return learner_fit.KERNEL_MYOPIC
            return learner_fit.KERNEL_REPLAY

        def kernel_arrays(data: AgentData) -> tuple[np.ndarray, ...]:
            assert data.dims is not None and data.steps is not None and data.rewards is not None
            return layout, base, data.dims, data.steps, data.rewards

        return ModelSpec(
            name=self.name,
            parameters=params,
            loglik=loglik,
            loglik_batch=loglik_batch,
            description=self.description,
            n_obs=lambda data: data.n_obs,
            loglik_grad=None if self.credit == "kalman" else loglik_grad,
            compiled=CompiledLikelihood(compiled_kernel, kernel_arrays) if exact else None,
        )

    def step_logprobs(self, params: dict, data: AgentData) -> np.ndarray:
        """Per-step log-probability of the observed action(s) at ``params``."""
        cfg = self.config(params, episode_end=data.episode_end)
        d = data.replay
        logp = np.empty(d.n_steps)
        kernels.replay_loglik(
            cfg.packed(), cfg.gammas(d.n_modules), cfg.credit_code, cfg.terminal_code == 1,
            cfg.reset_each_episode, data.shared, data.n_actions, data.S, data.A,
            data.kalman_n, d.episode, d.active, d.states, d.actions, d.reward,
            d.module_rewards, logp,
        )
        return logp

    def choosers(self, meta) -> tuple[str, ...]:
        """Who makes each step's choice(s), in the order of :meth:`choice_probs`: the
        module with a shared action space (``"action"`` when several share it), else
        each of the agent's modules."""
        modules, shared = self.make_adapter().agent_modules(meta.modules, meta.shared_actions)
        if shared:
            return (modules[0].name,) if len(modules) == 1 else ("action",)
        return tuple(m.name for m in modules)

    def choice_probs(self, thetas: np.ndarray, data: AgentData) -> np.ndarray:
        """Every step's choice probabilities (eq. 10) given the observed history.

        Parameters
        ----------
        thetas : array ``[K, P]``
            Full natural-scale parameter vectors, in ``spec().names`` order.
        data : AgentData

        Returns
        -------
        array ``[K, T, C, A]``
            ``[k, t, c, a]``: the probability that chooser ``c`` (:meth:`choosers`)
            takes action ``a`` at step ``t`` at ``thetas[k]``, after learning from the
            steps before ``t`` as observed (the one-step-ahead predictive, the
            probabilities the likelihood scores); NaN for an inactive module or an
            action it does not have.
        """
        from modfit.kernels.agent_predictive import replay_choice_probs_batch

        thetas = np.atleast_2d(np.asarray(thetas, dtype=np.float64))
        d = data.replay
        names = self.parameter_names
        cfgs = [self.config(dict(zip(names, map(float, row), strict=True)),
                            episode_end=data.episode_end) for row in thetas]
        HP = np.array([c.packed() for c in cfgs]).reshape(len(cfgs), -1)
        GAM = np.array([c.gammas(d.n_modules) for c in cfgs]).reshape(len(cfgs), -1)
        cfg = self.config(episode_end=data.episode_end)
        out = np.empty((len(cfgs), d.n_steps, 1 if data.shared else d.n_modules, data.A))
        replay_choice_probs_batch(
            HP, GAM, cfg.credit_code, cfg.terminal_code == 1, cfg.reset_each_episode,
            data.shared, data.n_actions, data.S, data.A, data.kalman_n, d.episode, d.active,
            d.states, d.actions, d.reward, d.module_rewards, out,
        )
        return out

    # -- the model protocol (modfit.protocol.Model) -----------------------------
    @property
    def fit_by_condition(self) -> bool:
        """Learners fit all of a subject's steps at once."""
        return False

    def parameters_for(self, meta=None) -> tuple[Parameter, ...]:
        """The declared parameters (the same for every log)."""
        return self.parameters()

    def simulation_values(self, task_name: str, task, params: dict) -> dict:
        """The task's agent defaults (``TASK_AGENT_DEFAULTS``) where the model
        fixes no setting of its own, then ``params``.

        Raises
        ------
        ModelSpecError
            A name that is neither a parameter nor an agent setting.
        """
        from modfit.simulate import TASK_AGENT_DEFAULTS

        known = set(self.parameter_names) | (set(AgentConfig.__dataclass_fields__) - {"extra"})
        unknown = sorted(set(params) - known)
        if unknown:
            raise ModelSpecError(
                f"model {self.name!r} has no setting {', '.join(map(repr, unknown))}; "
                f"its settings: {', '.join(sorted(known))}"
            )
        task_defaults = TASK_AGENT_DEFAULTS.get(task_name, {})
        return {**{k: v for k, v in task_defaults.items() if k not in self.settings}, **params}

    def simulate(self, task, values: dict, n_episodes: int, seed) -> Trajectory:
        """One learning subject in ``task`` (:func:`modfit.simulate.run_agent`)."""
        from modfit.simulate import run_agent

        return run_agent(task, self.config(values), n_episodes, seed, adapter=self.make_adapter())

    def simulated_params(self, values: dict) -> dict:
        """Every parameter's value in a simulation at ``values`` (defaults filled in)."""
        cfg = self.config(values)
        return {p: getattr(cfg, p) for p in self.parameter_names}

    def simulation_record(self, values: dict) -> dict:
        """The agent's full settings at ``values``, for the log's generator record."""
        return self.config(values).as_dict()


BANDIT_SETTINGS = {"beta": 1.0, "gamma": 0.0}

AGENT_MODELS = {
    m.name: m
    for m in [
        AgentModel(
            "modular",
            "learning modular agent, fixed credit-assignment rate beta (eqs. 10, 16-18)",
            credit="fixed",
            default_free=("alpha", "beta", "tau"),
        ),
        AgentModel(
            "modular-variance",
            "learning modular agent, variance-weighted credit assignment (eq. 20)",
            credit="variance",
            default_free=("alpha", "tau", "sigma_obs2"),
        ),
        AgentModel(
            "modular-noise",
            "learning modular agent, each module treats G as its own reward (Chang et al. 2004)",
            credit="noise",
            default_free=("alpha", "beta", "tau"),
        ),
        AgentModel(
            "bimanual-decomposed",
            "one delta-rule learner per hand, each from its own hand's reward "
            "(from G when feedback is summed)",
            credit="oracle",
            default_free=("alpha", "tau"),
            settings=BANDIT_SETTINGS,
            adapter=lambda: SameModules(own_reward="module_or_global"),
            tasks=("bimanual",),
        ),
        AgentModel(
            "bimanual-joint",
            "one delta-rule learner over the four joint actions, from the total reward",
            credit="fixed",
            default_free=("alpha", "tau"),
            settings=BANDIT_SETTINGS,
            adapter=JointModule,
            tasks=("bimanual",),
        ),
        AgentModel(
            "bimanual-credit",
            "one learner per hand, summed feedback only, credit assignment with beta",
            credit="fixed",
            default_free=("alpha", "beta", "tau"),
            settings={"gamma": 0.0},
            tasks=("bimanual",),
        ),
        AgentModel(
            "bandit",
            "single-module Q-learner (delta rule), values reset at each episode/block",
            credit="oracle",
            default_free=("alpha", "tau"),
            settings={**BANDIT_SETTINGS, "reset_each_episode": True},
            adapter=lambda: SameModules(own_reward="module_or_global"),
        ),
    ]
}

BIMANUAL_VARIANTS = {
    "decomposed": "bimanual-decomposed",
    "joint": "bimanual-joint",
    "credit": "bimanual-credit",
}
