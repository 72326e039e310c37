"""The myopic learner kernels timed as the compiled optimiser calls them: from compiled code.

A call from Python pays numba's dispatch (unboxing each array argument, about
0.6 us for the kernels' seven); the compiled optimiser
(:mod:`modfit.kernels.learner_fit`) calls the kernels from inside numba and
pays none. These loops call a kernel ``n`` times from compiled code, so that
``per_call`` over them measures the kernel itself.
"""

from __future__ import annotations

import functools

import numpy as np
from numba import njit

from benchmarks.timing import per_call
from modfit.kernels import agent_myopic
from modfit.kernels.learner_fit import KERNEL_MYOPIC


@njit
def _value_calls(kernel, n, theta, layout, base, dims, steps, rewards):
    total = 0.0
    for _ in range(n):
        total += kernel(theta, layout, base, dims, steps, rewards)
    return total


@njit
def _value_grad_calls(kernel, n, theta, which, layout, base, dims, steps, rewards, grad, k_size):
    total, no_logp = 0.0, np.empty(0)
    for _ in range(n):
        total += kernel(theta, which, layout, base, dims, steps, rewards, no_logp, grad, k_size)
    return total


def kernel_seconds(spec, theta, data, which, t_min: float, n: int = 200):
    """``(value, value + gradient)`` seconds per call from compiled code, or ``None``.

    ``None`` when the model's compiled likelihood is not the myopic kernel.
    """
    compiled = spec.compiled
    if compiled is None or compiled.kernel(theta, which) != KERNEL_MYOPIC:
        return None
    arrays = compiled.arrays(data)
    variant = data.myopic_variant  # the kernel the optimiser's entry point for these data runs
    value = functools.partial(_value_calls, agent_myopic.VALUE_KERNELS[variant], n, theta,
                              *arrays)
    grad = functools.partial(_value_grad_calls, agent_myopic.GRAD_KERNELS[variant], n, theta,
                             which, *arrays, np.empty(which.shape[0]),
                             agent_myopic.k_size_for(len(which)))
    return per_call(value, t_min) / n, per_call(grad, t_min) / n
