"""The convex solver's verdict: accept an optimum, warn on an inaccurate one, else raise."""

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
