"""Plain-Python reference of :mod:`modfit.kernels.bandit_variants`: the rule, written to be read.

One subject's blocks of choices and rewards, replayed one trial at a time on
plain lists, with every option a number that may be a
:class:`~modfit.kernels.reference.dual.Dual`: run on dual numbers, the
log-likelihood carries its exact gradient (the reference of the compiled
gradient, differentiated by the rules of arithmetic).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from modfit.kernels.reference import dual

#: The options and their neutral values (the base delta rule, ``q0 = 0``).
NEUTRAL = {"phi": 0.0, "kappa": 0.0, "eps": 0.0, "q0": 0.0, "eta": 0.0}


def _logaddexp(a, b):
    top = a if a >= b else b
    return top + dual.log(dual.exp(a - top) + dual.exp(b - top))


def trial_logp(Q: list, last: int, c: int, opt: Mapping):
    """``log P(c)``: softmax of ``Q / tau + kappa [b == last]``, mixed with a lapse ``eps``."""
    u = [q / opt["tau"] + (opt["kappa"] if b == last else 0.0) for b, q in enumerate(Q)]
    top = max(u, key=dual.value)
    lse = top + dual.log(sum(dual.exp(x - top) for x in u))
    log_soft = u[c] - lse
    eps = opt["eps"]
    if dual.value(eps) <= 0.0:
        return log_soft
    return _logaddexp(dual.log(1.0 - eps) + log_soft, dual.log(eps / len(Q)))


def trial_learn(Q: list, G: list, c: int, r: float, opt: Mapping) -> None:
    """The chosen arm's delta rule (its rate by the error's sign, times its associability
    ``G``, which then moves toward ``|delta|``); the others forget."""
    delta = r - Q[c]
    rate = opt["alpha_pos"] if dual.value(delta) >= 0.0 else opt["alpha_neg"]
    Q[c] = Q[c] + rate * G[c] * delta
    v = dual.value(delta)
    size = delta if v > 0.0 else (-delta if v < 0.0 else 0.0 * delta)  # |delta|, flat at 0
    G[c] = G[c] + opt["eta"] * (size - G[c])
    for b in range(len(Q)):
        if b != c:
            Q[b] = Q[b] + opt["phi"] * (opt["q0"] - Q[b])


def reference_logps(options: Mapping, n_arms: int, block_start: Sequence[bool],
                    choices: Sequence[int], rewards: Sequence[float]) -> list:
    """Each trial's ``log P(choice)``; values (and ``last``) reset where a block starts.

    ``options``: ``alpha_pos``, ``alpha_neg``, ``tau`` and any of ``phi``,
    ``kappa``, ``eps``, ``q0``, ``eta`` (missing ones at :data:`NEUTRAL`).
    """
    opt = {**NEUTRAL, **options}
    out, Q, G, last = [], [], [], -1
    for t, (new, c, r) in enumerate(zip(block_start, choices, rewards, strict=True)):
        if new or t == 0:
            Q, G, last = [opt["q0"]] * n_arms, [1.0] * n_arms, -1
        out.append(trial_logp(Q, last, int(c), opt))
        trial_learn(Q, G, int(c), float(r), opt)
        last = int(c)
    return out


def reference_loglik_grad(options: Mapping[str, float], wrt: Sequence[str], n_arms: int,
                          block_start, choices, rewards):
    """The log-likelihood and its gradient with respect to the options named in ``wrt``.

    A name in ``wrt`` may be ``alpha``: one learning rate for ``alpha_pos`` and
    ``alpha_neg`` together.
    """
    opts: dict[str, Any] = dict(options)
    if "alpha" in opts:
        opts["alpha_pos"] = opts["alpha_neg"] = opts.pop("alpha")
    for k, name in enumerate(wrt):
        start = float(options[name])
        d = dual.Dual.seed(start, k, len(wrt))
        if name == "alpha":
            opts["alpha_pos"] = opts["alpha_neg"] = d
        else:
            opts[name] = d
    ll = sum(reference_logps(opts, n_arms, block_start, choices, rewards))
    return dual.value(ll), dual.gradient(ll, len(wrt))
