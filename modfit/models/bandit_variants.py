"""The catalogue of bandit variants, declared as data (``docs/bandit-variants.md``).

Each :class:`BanditVariant` names which options of the one variant rule
(:mod:`modfit.kernels.bandit_variants`) it frees, as parameters with bounds,
defaults and priors; every other option stays at its neutral value, so each
variant contains the base ``bandit`` model (a test checks the likelihoods
agree there). The same kernel functions simulate and score a variant, and its
exact gradient makes MLE, MAP, hierarchical EM and NUTS work alike.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import cast

import numpy as np

from modfit.agent.spec import ReplayData
from modfit.errors import ModelSpecError
from modfit.kernels import bandit_variants as kv
from modfit.kernels import learner_fit
from modfit.models.parameters import Parameter
from modfit.models.spec import CompiledLikelihood, ModelSpec
from modfit.trajectory import Trajectory

__all__ = ["BANDIT_VARIANTS", "NEUTRAL", "PARAMETERS", "BanditVariant"]

_INT64, _FLOAT64 = np.dtype(np.int64), np.dtype(np.float64)

#: Every parameter a variant may free (bounds, default, prior, meaning).
PARAMETERS = {
    "alpha": Parameter("alpha", 0.0, 1.0, 0.3, "beta(1.1, 1.1)",
                       "learning rate of the delta rule (gains and losses alike)"),
    "alpha_pos": Parameter("alpha_pos", 0.0, 1.0, 0.3, "beta(1.1, 1.1)",
                           "learning rate after a prediction error r - Q >= 0"),
    "alpha_neg": Parameter("alpha_neg", 0.0, 1.0, 0.3, "beta(1.1, 1.1)",
                           "learning rate after a negative prediction error r - Q < 0"),
    "tau": Parameter("tau", 1e-3, 100.0, 1.0, "lognormal(0, 1.5)",
                     "softmax temperature (higher: more random; 1/tau is an inverse temperature)"),
    "phi": Parameter("phi", 0.0, 1.0, 0.1, "beta(1.1, 1.1)",
                     "forgetting: each unchosen value moves this fraction of the way to q0 = 0"),
    "kappa": Parameter("kappa", -5.0, 5.0, 0.0, "normal(0, 1)",
                       "perseveration: logit bonus for repeating the previous choice (<0: "
                       "alternation)"),
    "eps": Parameter("eps", 0.0, 1.0, 0.05, "beta(1.1, 5)",
                     "lapse: probability of choosing uniformly at random"),
    "eta": Parameter("eta", 0.0, 1.0, 0.1, "beta(1.1, 1.1)",
                     "Pearce-Hall: rate at which the chosen arm's associability (1 at a block's "
                     "start; it multiplies alpha) tracks |r - Q|"),
}

#: The options' neutral values: with these a variant is the base ``bandit`` model.
NEUTRAL = {"phi": 0.0, "kappa": 0.0, "eps": 0.0, "q0": 0.0, "eta": 0.0}


@dataclass(frozen=True)
class BanditVariant:
    """One bandit variant: the options of the variant rule it frees.

    Parameters
    ----------
    name : str
        The model's name (``--model``).
    description : str
        One line.
    uses : tuple of str
        Its parameters, in declared order (keys of :data:`PARAMETERS`);
        ``alpha`` sets ``alpha_pos`` and ``alpha_neg`` together.
    """

    name: str
    description: str
    uses: tuple[str, ...]
    kind: str = "learner"

    # -- the declaration -------------------------------------------------------
    @property
    def parameter_names(self) -> tuple[str, ...]:
        return self.uses

    def parameters(self) -> tuple[Parameter, ...]:
        return tuple(PARAMETERS[n] for n in self.uses)

    def layout(self) -> tuple[np.ndarray, np.ndarray]:
        """``layout, base`` of the kernel: each option's position in ``theta`` (-1: held)."""
        layout = np.full(kv.N_SETTINGS, -1, dtype=np.int64)
        base = np.full(kv.N_SETTINGS, np.nan)
        for j, option in enumerate(kv.SETTING_NAMES):
            if option in self.uses:
                layout[j] = self.uses.index(option)
            elif option in ("alpha_pos", "alpha_neg") and "alpha" in self.uses:
                layout[j] = self.uses.index("alpha")
            else:
                base[j] = NEUTRAL.get(option, np.nan)
        missing = [o for j, o in enumerate(kv.SETTING_NAMES)
                   if layout[j] < 0 and np.isnan(base[j])]
        if missing:
            raise ModelSpecError(f"variant {self.name!r} sets no {', '.join(missing)}")
        return layout, base

    def theta(self, values: dict) -> np.ndarray:
        """The parameter vector (declared order) of ``values``, defaults filled in."""
        return np.array([float(values.get(p.name, p.default)) for p in self.parameters()])

    # -- the model protocol (modfit.protocol.Model) -----------------------------
    @property
    def fit_by_condition(self) -> bool:
        return False

    def parameters_for(self, meta=None) -> tuple[Parameter, ...]:
        return self.parameters()

    def default_free_for(self, meta=None) -> tuple[str, ...]:
        return self.uses

    def check_log(self, log) -> None:
        """The base bandit's checks, and one module choosing among its arms."""
        from modfit.models.agent_models import AGENT_MODELS

        AGENT_MODELS["bandit"].check_log(log)
        modules = log.meta.modules
        if len(modules) != 1 or modules[0].n_states != 1:
            raise ModelSpecError(
                f"model {self.name!r} is a bandit learner (one chooser, one state); "
                f"{log.path} has {len(modules)} module(s)"
                + (f" with {modules[0].n_states} states" if len(modules) == 1 else ""))

    def prepare(self, log, subject: str):
        """One subject's packed arrays, as the base bandit prepares them."""
        from modfit.models.agent_models import AGENT_MODELS

        return AGENT_MODELS["bandit"].prepare(log, subject)

    def spec(self, meta=None) -> ModelSpec:
        """The likelihood with its exact gradient and the compiled optimiser's kernel."""
        layout, base = self.layout()
        no_logp = np.empty(0)

        def loglik(theta, data) -> float:
            theta = np.asarray(theta, dtype=np.float64)
            grad = np.empty(0)
            return kv.variant_loglik_grad(theta, np.empty(0, dtype=np.int64), layout, base,
                                          data.dims, data.steps, data.rewards, no_logp, grad, 0)

        def loglik_batch(thetas, data) -> np.ndarray:
            thetas = np.ascontiguousarray(np.atleast_2d(thetas), dtype=np.float64)
            return kv.variant_loglik_rows(thetas, layout, base, data.dims, data.steps,
                                          data.rewards)

        def loglik_grad(theta, data, which) -> tuple[float, np.ndarray]:
            if type(which) is not np.ndarray or which.dtype is not _INT64:
                which = np.asarray(which, dtype=np.int64)
            if type(theta) is not np.ndarray or theta.dtype is not _FLOAT64:
                theta = np.asarray(theta, dtype=np.float64)
            grad = np.empty(which.shape[0])
            ll = kv.variant_loglik_grad(theta, which, layout, base, data.dims, data.steps,
                                        data.rewards, no_logp, grad, 0)
            return ll, grad

        return ModelSpec(
            name=self.name,
            parameters=self.parameters(),
            loglik=loglik,
            loglik_batch=loglik_batch,
            description=self.description,
            n_obs=lambda data: data.n_obs,
            loglik_grad=loglik_grad,
            compiled=CompiledLikelihood(lambda theta, which: learner_fit.KERNEL_VARIANT,
                                        lambda data: (layout, base, data.dims, data.steps,
                                                      data.rewards)),
        )

    def step_logprobs(self, params: dict, data) -> np.ndarray:
        """Per-trial log-probability of the observed choice at ``params``."""
        layout, base = self.layout()
        logp = np.empty(data.n_obs)
        kv.variant_loglik_grad(self.theta(params), np.empty(0, dtype=np.int64), layout, base,
                               data.dims, data.steps, data.rewards, logp, np.empty(0), 0)
        return logp

    def choosers(self, meta) -> tuple[str, ...]:
        return (meta.modules[0].name,)

    def choice_probs(self, thetas: np.ndarray, data) -> np.ndarray:
        """Every trial's arm probabilities, ``[K, T, 1, A]`` (see ``AgentModel.choice_probs``)."""
        layout, base = self.layout()
        thetas = np.ascontiguousarray(np.atleast_2d(thetas), dtype=np.float64)
        out = np.empty((thetas.shape[0], data.n_obs, 1, data.A))
        kv.variant_choice_probs(thetas, layout, base, data.dims, data.steps, data.rewards, out)
        return out

    def simulation_values(self, task_name: str, task, params: dict) -> dict:
        """The declared defaults, the task's ``alpha`` and ``tau`` (``TASK_AGENT_DEFAULTS``)
        where the variant has them, then ``params``.

        Raises
        ------
        ModelSpecError
            A name that is not a parameter, or a task with more than one chooser.
        """
        from modfit.simulate import TASK_AGENT_DEFAULTS

        unknown = sorted(set(params) - set(self.uses))
        if unknown:
            raise ModelSpecError(f"model {self.name!r} has no parameter "
                                 f"{', '.join(map(repr, unknown))}; its parameters: "
                                 f"{', '.join(self.uses)}")
        if len(task.modules) != 1 or task.modules[0].n_states != 1:
            raise ModelSpecError(f"model {self.name!r} simulates bandit tasks (one chooser, "
                                 f"one state); {task_name!r} has {len(task.modules)} modules")
        task_defaults = TASK_AGENT_DEFAULTS.get(task_name, {})
        values = {p.name: p.default for p in self.parameters()}
        for name in ("alpha", "alpha_pos", "alpha_neg", "tau"):
            if name in values:
                default = task_defaults.get(name.split("_")[0], values[name])
                values[name] = float(cast(float, default))
        return {**values, **{k: float(v) for k, v in params.items()}}

    def simulate(self, task, values: dict, n_episodes: int, seed) -> Trajectory:
        """One subject: each trial drawn from :func:`~modfit.kernels.bandit_variants.choice_probs`,
        learned by :func:`~modfit.kernels.bandit_variants.learn` (the likelihood's functions)."""
        layout, base = self.layout()
        s = kv.settings_from(self.theta(values), layout, base)
        seq = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
        task_seq, agent_seq = seq.spawn(2)
        rng = np.random.default_rng(agent_seq)
        nA = task.modules[0].n_actions
        cap = n_episodes * task.episode_len
        episode, actions = np.empty(cap, dtype=np.int64), np.empty(cap, dtype=np.int64)
        reward, own, logp = np.empty(cap), np.empty(cap), np.empty(cap)
        raw: dict[str, list] = {}
        Q, G, probs = np.empty(nA), np.empty(nA), np.empty(nA)
        t_all = 0
        for e in range(n_episodes):
            first = int(task_seq.generate_state(1, dtype=np.uint32)[0]) if e == 0 else None
            task.reset(seed=first)
            Q[:] = s[kv.S_Q0]
            G[:] = 1.0
            last = -1
            for _ in range(task.episode_len):
                kv.choice_probs(Q, 0, nA, last, s, probs)
                c = min(int(np.searchsorted(np.cumsum(probs), rng.random() * probs.sum(),
                                            side="right")), nA - 1)
                _, g, terminated, truncated, info = task.step(c)
                r = float(info["module_rewards"][0])
                episode[t_all], actions[t_all], reward[t_all], own[t_all] = e, c, g, r
                logp[t_all] = float(np.log(probs[c]))
                for key, value in info["raw"].items():
                    raw.setdefault(key, []).append(value)
                kv.learn(Q, G, 0, nA, c, r, s)
                last = c
                t_all += 1
                if terminated or truncated:
                    break
        data = ReplayData(
            episode=episode[:t_all], active=np.ones((t_all, 1), dtype=bool),
            states=np.zeros((t_all, 1), dtype=np.int64), actions=actions[:t_all, None].copy(),
            reward=reward[:t_all], module_rewards=own[:t_all, None].copy(),
        )
        return Trajectory(data=data, logp=logp[:t_all],
                          raw={k: np.asarray(v) for k, v in raw.items()})

    def simulated_params(self, values: dict) -> dict:
        return {n: float(values[n]) for n in self.uses}

    def simulation_record(self, values: dict) -> dict:
        """The variant's options at ``values`` (held ones at their neutral values)."""
        layout, base = self.layout()
        s = kv.settings_from(self.theta(values), layout, base)
        return {"variant": self.name, **{o: float(v) for o, v in
                                         zip(kv.SETTING_NAMES, s, strict=True)}}


BANDIT_VARIANTS = {
    m.name: m
    for m in [
        BanditVariant("bandit-gainloss",
                      "bandit delta rule, separate learning rates after positive and "
                      "negative prediction errors", ("alpha_pos", "alpha_neg", "tau")),
        BanditVariant("bandit-forget",
                      "bandit delta rule, unchosen values decay toward their initial value",
                      ("alpha", "tau", "phi")),
        BanditVariant("bandit-sticky",
                      "bandit delta rule, a logit bonus for repeating the previous choice",
                      ("alpha", "tau", "kappa")),
        BanditVariant("bandit-lapse",
                      "bandit delta rule, epsilon-softmax (a lapse rate of uniform choices)",
                      ("alpha", "tau", "eps")),
        BanditVariant("bandit-pearcehall",
                      "bandit delta rule with a Pearce-Hall associability: the chosen arm's "
                      "rate follows its recent |prediction error|", ("alpha", "tau", "eta")),
        BanditVariant("bandit-gainloss-sticky",
                      "bandit delta rule with gain/loss learning rates and perseveration",
                      ("alpha_pos", "alpha_neg", "tau", "kappa")),
    ]
}
