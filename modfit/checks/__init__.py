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

from modfit.checks.decompose import Decomposition, decompose, online_estimates
from modfit.checks.identifiability import Identifiability, analyse_design, build_design
from modfit.checks.softmax_certify import (
    Certificate,
    certification_gap,
    certify_softmax_weights,
    softmax_loglik,
)
from modfit.checks.status import SolverStatusError, check_status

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
