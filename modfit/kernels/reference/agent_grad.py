"""Reference of :mod:`modfit.kernels.agent_grad`: the reference likelihood on dual numbers.

The plain-Python agent of :mod:`modfit.kernels.reference.agent` is run with the
requested settings replaced by :class:`~modfit.kernels.reference.dual.Dual`
numbers; the result carries the exact gradient. It also serves as the
reference of the specialised kernels of :mod:`modfit.kernels.agent_myopic`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from modfit.agent.config import AgentConfig
from modfit.kernels.reference.agent import NUMBERS, reference_loglik
from modfit.kernels.reference.dual import Dual, gradient, value


def reference_loglik_grad(
    config: AgentConfig, n_states, n_actions, shared: bool, data, wrt: Sequence[str]
) -> tuple[float, np.ndarray]:
    """Log-likelihood and its gradient with respect to the settings named in ``wrt``.

    ``gamma`` in ``wrt`` moves every module's discount together.
    """
    unknown = [w for w in wrt if w not in NUMBERS]
    if unknown:
        raise ValueError(f"no numeric setting {unknown}; settings are {NUMBERS}")
    numbers = {}
    for k, name in enumerate(wrt):
        start = float(np.ravel(config.gamma)[0]) if name == "gamma" else getattr(config, name)
        numbers[name] = Dual.seed(start, k, len(wrt))
    ll = reference_loglik(config, n_states, n_actions, shared, data, numbers)
    return value(ll), gradient(ll, len(wrt))
