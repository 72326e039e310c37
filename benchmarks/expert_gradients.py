"""Speed of the expert walkers' log-likelihood, alone and with its exact gradient, in one run.

For every expert model on one walkway VR subject (all its steps), prints
nanoseconds per step (thread CPU time, so that other processes on the machine
disturb the figures less) of

- ``value``: the value alone (``spec.loglik``), every parameter changing
  between calls (no cached intermediates reused);
- ``+grad``: value + gradient for every parameter, likewise;
- ``held``: value + gradient for the weights and kappa with the discounts held
  (the convex-check free set), which reuses the cached ``gamma ** D`` (or
  ``Qunit``);
- ``ref``: value + full gradient by the plain-numpy reference;

and the ratios: exact gradient over value, a central finite-difference gradient
(``2k + 1`` values) over the exact one, and reference over compiled. Run:
``python -m benchmarks.expert_gradients`` (``--quick`` for shorter timings).
:func:`expert_cases` gives the same timed callables to other benchmarks.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from benchmarks.timing import per_call
from modfit.kernels.reference import expert_grad as reference
from modfit.models.expert import EXPERT_MODELS, module_sign

VR = Path(__file__).resolve().parents[2] / "shared" / "data" / "walkway-vr"


def _reference_grad(model, spec, data) -> Callable[[np.ndarray], object]:
    sign = np.array([module_sign(m) for m in data.modules])
    M = len(data.modules)

    def run(theta):
        w, g, kappa = theta[:M], theta[M : 2 * M], theta[2 * M]
        nu = theta[2 * M + 1] if model.turn_cost == "vonmises" else None
        if model.values == "value-iteration":
            vi = [
                reference.unit_values_grad(
                    data.mdp_next[m], data.mdp_reach[m], data.mdp_terminal[m], g[m],
                    tol=1e-10, max_iter=2000,
                )
                for m in range(M)
            ]
            return reference.table_loglik_grad(
                w, sign, kappa, np.stack([q for q, _ in vi]), np.stack([d for _, d in vi]),
                data.tab_states, data.active, data.turns, data.actions,
            )
        if model.latent:
            sets = model.candidate_sets(data.modules)
            return reference.latent_loglik_grad(
                w, g, sign, kappa, data.D, sets, data.turns, data.actions, data.episode,
                np.full(len(sets), -np.log(len(sets))), nu,
            )
        return reference.loglik_grad(
            w, g, sign, kappa, data.D, data.active, data.turns, data.actions, nu
        )

    return run


def _alternating(f: Callable[[np.ndarray], object], thetas: list[np.ndarray]):
    state = {"i": 0}

    def call():
        state["i"] ^= 1
        return f(thetas[state["i"]])

    return call


def expert_cases(log_path: Path) -> dict[str, dict]:
    """Per expert model: ``steps``, ``k`` (parameters) and callables ``value``, ``grad``,
    ``held`` and ``reference`` (see the module docstring), each alternating between two
    parameter vectors."""
    from modfit.formats.walkway_vr import read_walkway_vr

    log = read_walkway_vr(log_path)
    cases = {}
    for name, model in EXPERT_MODELS.items():
        spec = model.spec(log.meta)
        data = model.prepare(log, log.subjects[0])
        every = np.arange(len(spec.names), dtype=np.int64)
        held = np.array(
            [i for i, n in enumerate(spec.names) if not n.startswith("gamma_")], dtype=np.int64
        )
        base = spec.defaults.copy()
        base[spec.index("kappa")] = 1.0
        moved = base * 1.1  # every parameter changes
        moved_held = base.copy()
        moved_held[held] *= 1.1  # the discounts stay
        cases[name] = {
            "steps": data.n_obs,
            "k": len(every),
            "value": _alternating(lambda x, s=spec, d=data: s.loglik(x, d), [base, moved]),
            "grad": _alternating(
                lambda x, s=spec, d=data, e=every: s.loglik_grad(x, d, e), [base, moved]
            ),
            "held": _alternating(
                lambda x, s=spec, d=data, h=held: s.loglik_grad(x, d, h), [base, moved_held]
            ),
            "reference": _alternating(_reference_grad(model, spec, data), [base, moved]),
        }
    return cases


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="shorter timings")
    ap.add_argument("--subject", default="subj31", help="walkway VR subject folder")
    args = ap.parse_args()
    if not (VR / args.subject).exists():
        raise SystemExit(f"walkway VR data not found at {VR / args.subject}")
    t_min = 0.2 if args.quick else 1.0
    cases = expert_cases(VR / args.subject)
    print(f"expert walkers on {args.subject}: CPU ns per step")
    print(f"{'model':24s} {'steps':>5s} {'value':>8s} {'+grad':>8s} {'held':>8s} "
          f"{'ref':>9s} {'grad/value':>10s} {'FD/exact':>9s} {'ref/comp':>9s}")
    for name, c in cases.items():
        n = c["steps"]
        tv = per_call(c["value"], t_min, clock=time.thread_time) / n * 1e9
        tg = per_call(c["grad"], t_min, clock=time.thread_time) / n * 1e9
        th = per_call(c["held"], t_min, clock=time.thread_time) / n * 1e9
        tr = per_call(c["reference"], t_min / 2, clock=time.thread_time) / n * 1e9
        fd = (2 * c["k"] + 1) * tv
        print(f"{name:24s} {n:5d} {tv:8.1f} {tg:8.1f} {th:8.1f} {tr:9.1f} "
              f"{tg / tv:10.2f} {fd / tg:9.1f} {tr / tg:9.1f}")


if __name__ == "__main__":
    main()
