"""Settings of the learning modular agent (MODEL.md sections 2-5), as data."""

from __future__ import annotations

import numbers
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from modfit.errors import ModelSpecError

CREDIT_RULES = ("fixed", "variance", "noise", "oracle", "kalman")
EPISODE_END_RULES = ("terminal", "truncate", "timeout")
#: Settings that must be numbers (a ``True`` given for one is refused, not read as 1).
NUMERIC_FIELDS = ("alpha", "beta", "tau", "gamma", "p0", "sigma_obs2", "q", "q0", "r0",
                  "n_active", "sched_temp_start", "sched_temp_end", "sched_anneal_episodes")
SCHEDULERS = ("softmax", "random", "given", "oracle")

# Indices into the packed float vector the kernels read (``AgentConfig.packed``).
HP_ALPHA, HP_BETA, HP_TAU, HP_SIGMA_OBS2, HP_Q, HP_P0, HP_Q0, HP_R0 = range(8)
N_HP = 8


@dataclass(frozen=True)
class AgentConfig:
    """Every setting of the learning modular agent.

    Defaults marked (chapter) are Rothkopf & Ballard's; the others are modfit's.

    Parameters
    ----------
    alpha : float
        Value learning rate of SARSA, eq. 17 (chapter: 0.1).
    beta : float
        Credit-assignment rate, eqs. 14-16 (chapter: 0.01 to 0.8; default 0.1).
    tau : float
        Softmax temperature of action selection, eq. 10 (modfit default 1.0).
    gamma : float or sequence of float
        Discount, one per module or one for all (chapter gridworld: 0.9).
    credit : str
        ``"fixed"`` (eq. 16), ``"variance"`` (eq. 20), ``"noise"`` (Chang et
        al. 2004: each module treats G as its own reward), ``"oracle"`` (each
        module learns from its own reward), ``"kalman"`` (one filter over all
        modules' stacked reward entries with full covariance).
    p0, sigma_obs2, q : float
        Variance weighting (eq. 20): initial variance of every reward entry,
        observation noise variance of G, and the process noise added to an
        entry's variance after each of its updates (modfit defaults 1.0, 1.0,
        0.0; the chapter leaves them unstated).
    q0, r0 : float
        Initial action values and reward estimates (modfit default 0).
    episode_end : str
        ``"terminal"``: at an episode's last step each active module's SARSA
        target has no bootstrap term; ``"truncate"``: the last transition is
        completed the next time the module is active, bootstrapping on the
        state and action it then has; ``"timeout"`` (Pardo et al. 2018): an
        episode that ends at its step limit is a time-out, not a terminal
        state, and each active module's last transition bootstraps on the
        observed final state, ``rhat + gamma * max_a Q(s', a)``, while an
        episode that ends at a terminal state of the task (the walkway's end)
        has no bootstrap term (modfit default ``"terminal"``). ``"timeout"``
        is for simulation only: logs do not record each episode's final
        state, so ``modfit fit`` refuses logs made under it. A simulated log
        records the rule; its likelihood replays it
        (:meth:`modfit.models.agent_models.AgentModel.episode_end_for`).
    reset_each_episode : bool
        Reset Q, reward estimates and variances at every episode (a bandit
        block design); default False (the chapter's agent keeps learning).
    scheduler : str
        Module activation at an episode's start (simulation only; a likelihood
        takes the active sets from the log): ``"softmax"`` (eq. 13),
        ``"random"`` (uniform), ``"given"`` (the task's or the log's set),
        ``"oracle"`` (the task's relevant modules).
    n_active : int or None
        How many modules the softmax and random schedulers choose (foraging: 4).
    sched_temp_start, sched_temp_end : float
        Scheduler temperature T of eq. 13, annealed geometrically from start to
        end over the episodes of a run (chapter foraging: 3 to 0.01).
    sched_anneal_episodes : int or None
        Episodes over which T anneals from start to end; later episodes keep
        ``sched_temp_end``. None (modfit default): the whole run, so the run
        length sets the schedule.
    """

    alpha: float = 0.1
    beta: float = 0.1
    tau: float = 1.0
    gamma: float | tuple[float, ...] = 0.9
    credit: str = "fixed"
    p0: float = 1.0
    sigma_obs2: float = 1.0
    q: float = 0.0
    q0: float = 0.0
    r0: float = 0.0
    episode_end: str = "terminal"
    reset_each_episode: bool = False
    scheduler: str = "given"
    n_active: int | None = None
    sched_temp_start: float = 3.0
    sched_temp_end: float = 0.01
    sched_anneal_episodes: int | None = None
    extra: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.credit not in CREDIT_RULES:
            raise ModelSpecError(f"credit={self.credit!r}: expected one of {CREDIT_RULES}")
        if self.episode_end not in EPISODE_END_RULES:
            raise ModelSpecError(
                f"episode_end={self.episode_end!r}: expected one of {EPISODE_END_RULES}"
            )
        if self.scheduler not in SCHEDULERS:
            raise ModelSpecError(f"scheduler={self.scheduler!r}: expected one of {SCHEDULERS}")
        for name in NUMERIC_FIELDS:
            value = getattr(self, name)
            many = name == "gamma" and isinstance(value, tuple | list | np.ndarray)
            values = list(np.ravel(value)) if many else [value]
            for v in values:
                if v is None and name in ("n_active", "sched_anneal_episodes"):
                    continue
                if isinstance(v, bool) or not isinstance(v, numbers.Real):
                    raise ModelSpecError(f"{name}={v}: expected a number, got {v!r}")
        if not isinstance(self.reset_each_episode, bool | np.bool_):
            raise ModelSpecError(
                f"reset_each_episode={self.reset_each_episode!r}: expected true or false"
            )
        checks = {
            "alpha": (self.alpha, 0.0, 1.0),
            "beta": (self.beta, 0.0, 1.0),
            "p0": (self.p0, 0.0, np.inf),
            "sigma_obs2": (self.sigma_obs2, 0.0, np.inf),
            "q": (self.q, 0.0, np.inf),
        }
        for name, (value, lo, hi) in checks.items():
            if not (lo <= float(value) <= hi):
                raise ModelSpecError(f"{name}={value}: expected a value in [{lo}, {hi}]")
        if not float(self.tau) > 0.0:
            raise ModelSpecError(f"tau={self.tau}: expected a positive temperature")
        for g in np.atleast_1d(self.gamma):
            if not 0.0 <= float(g) <= 1.0:
                raise ModelSpecError(f"gamma={g}: expected a discount in [0, 1]")
        if self.sched_anneal_episodes is not None and not int(self.sched_anneal_episodes) >= 1:
            raise ModelSpecError(
                f"sched_anneal_episodes={self.sched_anneal_episodes}: expected at least 1 episode"
            )
        if self.credit == "variance" and self.sigma_obs2 <= 0 and self.p0 <= 0:
            raise ModelSpecError("variance weighting needs p0 > 0 or sigma_obs2 > 0")

    def gammas(self, n_modules: int) -> np.ndarray:
        """One discount per module as a float64 array."""
        g = np.asarray(self.gamma, dtype=np.float64).ravel()
        if g.size == 1:
            return np.full(n_modules, float(g[0]))
        if g.size != n_modules:
            raise ModelSpecError(f"gamma has {g.size} values for {n_modules} modules")
        return g.copy()

    def packed(self) -> np.ndarray:
        """The float settings in the order the kernels read them."""
        hp = np.empty(N_HP)
        hp[HP_ALPHA] = self.alpha
        hp[HP_BETA] = self.beta
        hp[HP_TAU] = self.tau
        hp[HP_SIGMA_OBS2] = self.sigma_obs2
        hp[HP_Q] = self.q
        hp[HP_P0] = self.p0
        hp[HP_Q0] = self.q0
        hp[HP_R0] = self.r0
        return hp

    @property
    def credit_code(self) -> int:
        return CREDIT_RULES.index(self.credit)

    @property
    def terminal_code(self) -> int:
        """1 when every episode end is terminal (the replay kernels' flag)."""
        return 1 if self.episode_end == "terminal" else 0

    @property
    def timeout(self) -> bool:
        """Episodes ending at their step limit bootstrap on the final state."""
        return self.episode_end == "timeout"

    def with_params(self, **params) -> AgentConfig:
        """A copy with some settings replaced (used by the fitters)."""
        return replace(self, **params)

    def as_dict(self) -> dict:
        """The settings as plain data (a log's generator record).

        ``sched_anneal_episodes`` is left out at its default (None), so the
        records of logs written before it existed stay byte for byte the same;
        ``AgentConfig(**d)`` gives the same config either way.
        """
        d = asdict(self)
        if d["sched_anneal_episodes"] is None:
            del d["sched_anneal_episodes"]
        if isinstance(d["gamma"], tuple):
            d["gamma"] = list(d["gamma"])
        return d
