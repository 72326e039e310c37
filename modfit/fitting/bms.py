"""Random-effects Bayesian model selection (Stephan et al. 2009; Rigoux et al. 2014).

From log model evidences ``lme[subject, model]``: the variational Dirichlet
posterior over model frequencies ``alpha``, expected frequencies, exceedance
probabilities, the Bayesian omnibus risk (BOR: the posterior probability that
all models are equally frequent) and protected exceedance probabilities
``pxp = (1 - BOR) xp + BOR / K``. Follows SPM's ``spm_BMS`` and mfit's ``bms.m``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from modfit.errors import ModelSpecError

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["BMSResult", "bms", "exceedance"]


@dataclass
class BMSResult:
    """Result of :func:`bms`.

    Attributes
    ----------
    models : list of str
    alpha : ndarray (K,)
        Dirichlet posterior over model frequencies.
    exp_r : ndarray (K,)
        Expected model frequencies ``alpha / sum(alpha)``.
    xp : ndarray (K,)
        Exceedance probabilities ``P(r_k > r_j for all j != k)``.
    bor : float
        Bayesian omnibus risk.
    pxp : ndarray (K,)
        Protected exceedance probabilities.
    g : ndarray (N, K)
        Posterior probability that model k generated subject n's data.
    F1, F0 : float
        Free energy of the random-effects model and of the null (equal
        frequencies).
    n_iter : int
        VB iterations.
    """

    models: list[str]
    alpha: np.ndarray
    exp_r: np.ndarray
    xp: np.ndarray
    bor: float
    pxp: np.ndarray
    g: np.ndarray
    F1: float
    F0: float
    n_iter: int

    def to_frame(self) -> pd.DataFrame:
        """One row per model: ``alpha, exp_r, xp, pxp`` (``bor`` in ``attrs``)."""
        import pandas as pd

        df = pd.DataFrame(
            {"alpha": self.alpha, "exp_r": self.exp_r, "xp": self.xp, "pxp": self.pxp},
            index=pd.Index(self.models, name="model"),
        )
        df.attrs["bor"] = self.bor
        return df


def exceedance(
    alpha: np.ndarray, *, n_samples: int = 1_000_000, seed: int | None = 0
) -> np.ndarray:
    """Exceedance probabilities of a Dirichlet(``alpha``).

    Exact for two models (``P(r_1 > 1/2)``, a regularised incomplete beta);
    by ``n_samples`` draws (in blocks, seeded) otherwise.
    """
    alpha = np.asarray(alpha, dtype=float)
    K = alpha.shape[0]
    if K == 1:
        return np.ones(1)
    if K == 2:
        from scipy import special

        x1 = special.betainc(alpha[1], alpha[0], 0.5)  # P(r_1 > 0.5)
        return np.array([x1, 1.0 - x1])
    rng = np.random.default_rng(seed)
    counts = np.zeros(K)
    block = 100_000
    done = 0
    while done < n_samples:
        m = min(block, n_samples - done)
        r = rng.gamma(alpha, 1.0, size=(m, K))
        counts += np.bincount(np.argmax(r, axis=1), minlength=K)
        done += m
    return counts / n_samples


def _free_energy(L: np.ndarray, alpha: np.ndarray, g: np.ndarray, alpha0: np.ndarray) -> float:
    """F1 of Rigoux et al. (2014), eq. A.20 (as VBA_groupBMC / spm_BMS)."""
    from scipy import special

    elogr = special.digamma(alpha) - special.digamma(alpha.sum())
    sqf = special.gammaln(alpha).sum() - special.gammaln(alpha.sum()) - ((alpha - 1) * elogr).sum()
    sqm = -float(np.sum(special.xlogy(g, g)))
    elj = (special.gammaln(alpha0.sum()) - special.gammaln(alpha0).sum()
           + ((alpha0 - 1) * elogr).sum())
    elj += float(np.sum(g * (elogr[None, :] + L)))
    return float(elj + sqf + sqm)


def _free_energy_null(L: np.ndarray) -> float:
    """F0: log evidence of equal model frequencies (eq. A.17), exact."""
    from scipy import special

    K = L.shape[1]
    return float(np.sum(special.logsumexp(L, axis=1) - np.log(K)))


def bms(
    lme: np.ndarray | pd.DataFrame,
    *,
    models: Sequence[str] | None = None,
    alpha0: float | np.ndarray = 1.0,
    tol: float = 1e-6,
    max_iter: int = 10_000,
    n_samples: int = 1_000_000,
    seed: int | None = 0,
) -> BMSResult:
    """Random-effects Bayesian model selection.

    Parameters
    ----------
    lme : array_like or DataFrame, shape (N subjects, K models)
        Log model evidences (e.g. Laplace LMEs, or ``-BIC/2``). A DataFrame's
        columns name the models.
    models : sequence of str, optional
        Model names (default: DataFrame columns or ``m0, m1, ...``).
    alpha0 : float or array
        Dirichlet prior counts (default 1: uniform).
    tol : float
        Stop VB when ``||alpha - alpha_prev|| < tol``.
    max_iter : int
        At most this many VB iterations.
    n_samples : int
        Dirichlet draws for exceedance probabilities when K > 2.
    seed : int, optional
        Seed of those draws.

    Returns
    -------
    BMSResult

    Raises
    ------
    ModelSpecError
        For a matrix that is not 2-D, has fewer than 2 models, or holds a
        non-finite value.
    """
    import pandas as pd
    from scipy import special

    if isinstance(lme, pd.DataFrame):
        if models is None:
            models = [str(c) for c in lme.columns]
        L = lme.to_numpy(dtype=float)
    else:
        L = np.asarray(lme, dtype=float)
    if L.ndim != 2 or L.shape[1] < 2 or L.shape[0] < 1:
        raise ModelSpecError(
            f"bms needs an LME matrix [subjects, models] with >= 2 models, got shape {L.shape}"
        )
    if not np.all(np.isfinite(L)):
        bad = sorted({int(i) for i in np.argwhere(~np.isfinite(L))[:, 0]})
        raise ModelSpecError(
            f"bms: non-finite log evidence for subject row(s) {bad}; drop them or use -BIC/2"
        )
    N, K = L.shape
    models = list(models) if models is not None else [f"m{k}" for k in range(K)]
    if len(models) != K:
        raise ModelSpecError(f"bms: {len(models)} model names for {K} columns")
    a0 = np.broadcast_to(np.asarray(alpha0, dtype=float), (K,)).copy()
    alpha = a0.copy()
    g = np.full((N, K), 1.0 / K)
    n_iter = 0
    for n_iter in range(1, max_iter + 1):  # noqa: B007
        log_u = L + special.digamma(alpha)[None, :] - special.digamma(alpha.sum())
        g = np.exp(log_u - special.logsumexp(log_u, axis=1, keepdims=True))
        prev = alpha
        alpha = a0 + g.sum(axis=0)
        if np.linalg.norm(alpha - prev) < tol:
            break
    exp_r = alpha / alpha.sum()
    xp = exceedance(alpha, n_samples=n_samples, seed=seed)
    F1 = _free_energy(L, alpha, g, a0)
    F0 = _free_energy_null(L)
    bor = float(special.expit(F0 - F1))  # 1 / (1 + exp(F1 - F0))
    pxp = (1.0 - bor) * xp + bor / K
    return BMSResult(models, alpha, exp_r, xp, bor, pxp, g, F1, F0, n_iter)
