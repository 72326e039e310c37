"""Convex checks: what a log identifies, certified by a convex solver (cvxpy).

- :func:`decompose`: least-squares decomposition of the global reward into each
  module's reward table, with the entries the log identifies
  (:mod:`modfit.checks.identifiability`) and distances to the truth and to an
  agent's online estimates (:func:`online_estimates`).
- :func:`certify_softmax_weights`: the certified maximum-likelihood weights of a
  softmax choice model linear in its weights (expert modules with fixed
  discounts), and :func:`certification_gap` of an optimiser's answer.

Reading the reports: ``docs/checks.md``.
"""

from __future__ import annotations

import warnings


class SolverStatusError(RuntimeError):
    """The convex solver did not certify an optimum (its status is in the message)."""


def check_status(status: str, what: str) -> None:
    """Accept ``optimal``; warn on ``optimal_inaccurate``; raise on anything else.

    Parameters
    ----------
    status : str
        ``cvxpy.Problem.status`` after ``solve``.
    what : str
        The problem, named in the warning or error.
    """
    if status == "optimal":
        return
    if status == "optimal_inaccurate":
        warnings.warn(
            f"{what}: the solver reports 'optimal_inaccurate'; the optimum is not certified "
            "to full accuracy",
            RuntimeWarning,
            stacklevel=3,
        )
        return
    raise SolverStatusError(f"{what}: the solver did not find an optimum (status {status!r})")


from modfit.checks.decompose import Decomposition, decompose, online_estimates  # noqa: E402
from modfit.checks.identifiability import Identifiability, analyse_design, build_design  # noqa: E402
from modfit.checks.softmax_certify import (  # noqa: E402
    Certificate,
    certification_gap,
    certify_softmax_weights,
    softmax_loglik,
)

__all__ = [
    "Certificate",
    "Decomposition",
    "Identifiability",
    "SolverStatusError",
    "analyse_design",
    "build_design",
    "certification_gap",
    "certify_softmax_weights",
    "check_status",
    "decompose",
    "online_estimates",
    "softmax_loglik",
]
