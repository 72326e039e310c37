"""The log-likelihood of an expert walker and its exact gradient, as the fitters call them.

:class:`ExpertLikelihood` unpacks the natural-scale vector ``theta``
(``w_1..w_M, gamma_1..gamma_M, kappa[, nu]``, the order of
:meth:`modfit.models.expert.ExpertModel.parameters_for`) and calls the compiled
kernels: :mod:`modfit.kernels.expert` for the value alone,
:mod:`modfit.kernels.expert_grad` for the value and its gradient in one pass.
Only the requested derivatives are computed; for the value-iteration variant a
module's value iteration carries its discount sensitivity only when that
discount's derivative is requested.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from modfit.kernels import expert as kernels
from modfit.kernels import expert_grad as grad_kernels

if TYPE_CHECKING:
    from modfit.models.expert_data import ExpertData

VI_TOL = 1e-10  # modfit's value-iteration stopping rule: largest change of Qunit
VI_MAX_ITER = 2000


def tabular_unit_values(data: ExpertData, gamma: np.ndarray) -> np.ndarray:
    """``Qunit[M, S, A]`` of each module's MDP at its discount (value iteration)."""
    return tabular_unit_values_grad(data, gamma, np.zeros(len(data.modules), dtype=bool))[0]


def tabular_unit_values_grad(
    data: ExpertData, gamma: np.ndarray, need_gamma: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``(Qunit, dQunit/dgamma)``, each ``[M, S, A]``; zero sensitivity where not needed.

    Each module's result is kept in ``data.cache`` for its last discount, so a
    module whose discount did not change (held, or unchanged between calls) is
    not iterated again.
    """
    Q, dQ = [], []
    for m in range(len(data.modules)):
        g, with_grad = float(gamma[m]), bool(need_gamma[m])
        hit = data.cache.get(("unit_values", m))
        if hit is not None and hit[0] == g and (hit[2] is not None or not with_grad):
            q, dq = hit[1], hit[2]
        else:
            if data.mdp_next is None or data.mdp_reach is None or data.mdp_terminal is None:
                raise ValueError("value-iteration values need the data's module MDPs")
            args = (data.mdp_next[m], data.mdp_reach[m], data.mdp_terminal[m], g)
            if with_grad:
                q, dq = grad_kernels.unit_values_grad(*args, VI_TOL, VI_MAX_ITER)
            else:
                q, dq = kernels.unit_values(*args, VI_TOL, VI_MAX_ITER), None
            data.cache[("unit_values", m)] = (g, q, dq)
        Q.append(q)
        dQ.append(dq if with_grad else np.zeros_like(q))
    return np.stack(Q), np.stack(dQ)


def module_powers(data: ExpertData, log_gamma: np.ndarray) -> np.ndarray:
    """``G[T, M, A] = gamma ** D`` (0 where no object), kept in ``data.cache`` for its discounts.

    Computing the powers is most of a closed-form evaluation; fits that hold
    the discounts (or calls at the same discounts) reuse them.
    """
    key = log_gamma.tobytes()
    hit = data.cache.get("powers")
    if hit is not None and hit[0] == key and hit[2] is data.D:
        return hit[1]
    G = np.empty(data.D.shape)
    kernels.module_powers(log_gamma, data.D, G)
    data.cache["powers"] = (key, G, data.D)  # one assignment: safe for threads sharing data
    return G


@dataclass(frozen=True, eq=False)
class ExpertLikelihood:
    """Log-likelihood (and gradient) of one expert model over a given module list.

    Parameters
    ----------
    sign : ndarray
        ``u_m`` of each module (+1 approach, -1 avoid).
    vonmises : bool
        Persistence term ``exp(nu (cos(turn) - 1))`` (``theta`` ends with ``nu``)
        instead of ``cos(turn)``.
    latent : bool
        Marginalise each episode's active set over ``candidate_sets(modules)``
        under a uniform prior.
    tabular : bool
        Module values by value iteration on each module's MDP.
    candidate_sets : callable, optional
        ``candidate_sets(modules) -> bool[Z, M]``, for ``latent``.
    """

    sign: np.ndarray
    vonmises: bool = False
    latent: bool = False
    tabular: bool = False
    candidate_sets: Callable[[tuple[str, ...]], np.ndarray] | None = None
    _sets: dict = field(default_factory=dict, repr=False)

    @property
    def n_modules(self) -> int:
        return int(self.sign.shape[0])

    @property
    def n_params(self) -> int:
        return 2 * self.n_modules + 1 + int(self.vonmises)

    def unpack(self, theta: np.ndarray):
        """``(w, log_gamma, kappa, nu)`` from the full vector (``nu`` is None without it)."""
        theta = np.asarray(theta, dtype=float)
        M = self.n_modules
        nu = float(theta[2 * M + 1]) if self.vonmises else None
        return theta[:M], np.log(theta[M : 2 * M]), float(theta[2 * M]), nu

    def turn_terms(self, turns_deg: np.ndarray, nu: float | None):
        """Persistence per unit kappa ``h(turn)`` and its derivative by ``nu``."""
        c = np.cos(np.radians(turns_deg))
        if not self.vonmises:
            return c, np.zeros_like(c)
        h = np.exp(nu * (c - 1.0))
        return h, (c - 1.0) * h

    def sets_for(self, modules: tuple[str, ...]) -> np.ndarray:
        if modules not in self._sets:
            if self.candidate_sets is None:
                raise ValueError("a latent likelihood needs candidate_sets")
            self._sets[modules] = np.ascontiguousarray(self.candidate_sets(modules))
        return self._sets[modules]

    def loglik(self, theta: np.ndarray, data: ExpertData) -> float:
        """Log-likelihood of one subject's steps at the full natural-scale ``theta``."""
        w, lg, kappa, nu = self.unpack(theta)
        costurn, _ = self.turn_terms(data.turns, nu)
        logp = np.empty(data.n_obs)
        if self.tabular:
            Qunit = tabular_unit_values(data, np.exp(lg))
            return kernels.expert_table_logp(
                w, self.sign, kappa, Qunit, data.tab_states, data.active, costurn,
                data.actions, logp,
            )
        G = module_powers(data, lg)
        if not self.latent:
            return kernels.powers_step_logp(
                w, self.sign, kappa, G, data.active, costurn, data.actions, logp
            )
        sets = self.sets_for(data.modules)
        L = kernels.powers_episode_loglik(
            w, self.sign, kappa, G, sets, costurn, data.actions, data.episode,
            int(data.episode.max()) + 1,
        )
        return kernels.latent_loglik(L, np.full(len(sets), -np.log(len(sets))))[0]

    def loglik_grad(
        self, theta: np.ndarray, data: ExpertData, which: np.ndarray
    ) -> tuple[float, np.ndarray]:
        """Log-likelihood and its exact gradient with respect to ``theta[which]``, one pass."""
        which = np.asarray(which, dtype=np.int64)
        need = np.zeros(self.n_params, dtype=np.bool_)
        need[which] = True
        w, lg, kappa, nu = self.unpack(theta)
        costurn, dcost = self.turn_terms(data.turns, nu)
        M = self.n_modules
        if self.tabular:
            Qunit, dQunit = tabular_unit_values_grad(data, np.exp(lg), need[M : 2 * M])
            ll, g = grad_kernels.expert_table_loglik_grad(
                w, self.sign, kappa, Qunit, dQunit, data.tab_states, data.active, costurn,
                dcost, data.actions, need,
            )
            return float(ll), g[which]
        G = module_powers(data, lg)
        if not self.latent:
            ll, g = grad_kernels.expert_loglik_grad(
                w, lg, self.sign, kappa, data.D, G, data.active, costurn, dcost, data.actions,
                data.episode, int(data.episode.max()) + 1, need,
            )
        else:
            sets = self.sets_for(data.modules)
            ll, g = grad_kernels.latent_loglik_grad(
                w, lg, self.sign, kappa, data.D, G, sets, costurn, dcost, data.actions,
                data.episode, int(data.episode.max()) + 1,
                np.full(len(sets), -np.log(len(sets))), need,
            )
        return float(ll), g[which]
