"""Plain-Python drifting Bernoulli payoffs, written from the rules of the restless bandit."""

from __future__ import annotations


def reflect(x: float, lo: float, hi: float) -> float:
    """Fold ``x`` back into ``[lo, hi]`` by mirroring at the bounds until it lies inside."""
    if hi <= lo:
        return lo
    while x < lo or x > hi:
        x = 2.0 * lo - x if x < lo else 2.0 * hi - x
    return x


def step(rng, probs: list[float], chosen: list[int], sd: float, lo: float, hi: float
         ) -> tuple[list[float], list[float]]:
    """``(payoffs, new probabilities)`` of one trial.

    Each chooser (in order) with an option (``>= 0``) draws ``u`` and is
    paid 1 when ``u < p`` of its option; then, if ``sd > 0``, every
    probability (in order) moves by ``sd`` times a standard normal draw and
    is reflected into the bounds.
    """
    payoffs = []
    for option in chosen:
        paid = option >= 0 and rng.random() < probs[option]
        payoffs.append(1.0 if paid else 0.0)
    if sd > 0.0:
        probs = [reflect(p + sd * rng.normal(), lo, hi) for p in probs]
    return payoffs, list(probs)
