"""Recovery-study throughput on 1 and 2 local workers, and cvxpy certification vs the optimiser.

Run: ``python benchmarks/recovery.py [--quick]``. Prints (measured in this one
run, so the ratio is what to read; absolute numbers depend on the machine and
its load; on a busy machine the ratio is well below the worker count, and
"subjects running at once" shows whether the workers overlapped at all):

1. subjects simulated and fitted per second in a bimanual parameter-recovery
   study (model ``bimanual-decomposed``, 300 trials, 3 starts), serially and on
   2 worker processes, with the ratio; the tables of both runs are compared
   (they must be identical);
2. if ``modfit.checks.softmax_certify`` exists: for one simulated walkway
   expert subject, the optimiser's fit time (all parameters; and weights
   only, discounts held at the fitted values) against the cvxpy certification
   of the weights with the discounts held at the same values, and the
   log-likelihood gap.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np


def throughput(n_subjects: int, n_trials: int) -> None:
    from modfit.recovery import parameter_recovery
    from modfit.recovery.executors import ProcessExecutor, SerialExecutor

    common = dict(n_subjects=n_subjects, n_trials=n_trials, starts=3, seed=0, progress=False,
                  plots=False)
    # warm the numba cache once, outside the timings
    parameter_recovery("bimanual", "bimanual-decomposed", **{**common, "n_subjects": 1})
    rates = {}
    with tempfile.TemporaryDirectory() as tmp:
        for label, ex in (("1 worker (serial)", SerialExecutor()),
                          ("2 workers (processes)", ProcessExecutor(2))):
            out = Path(tmp) / label.split()[0]
            t0 = time.perf_counter()
            with ex:
                res = parameter_recovery("bimanual", "bimanual-decomposed", executor=ex,
                                         out=out, **common)
            wall = time.perf_counter() - t0
            busy = sum(r["seconds"] for r in res.records_)
            rates[label] = n_subjects / wall
            print(f"  {label:24s} {n_subjects} subjects in {wall:6.2f} s = "
                  f"{rates[label]:.2f} subjects/s (wall, pool start-up included); "
                  f"subjects running at once on average: {busy / wall:.2f}")
        same = all(
            (Path(tmp) / "1" / f).read_text() == (Path(tmp) / "2" / f).read_text()
            for f in ("recovery.csv", "parameters.csv", "correlations.csv")
        )
    r1, r2 = rates.values()
    print(f"  ratio 2 workers / 1 worker: {r2 / r1:.2f}   (tables identical: {same}; "
          f"load average now {os.getloadavg()[0]:.2f}: other processes share the CPUs)")


def certification(n_episodes: int) -> None:
    try:
        from modfit.checks.softmax_certify import certification_gap, certify_softmax_weights
    except ImportError:
        print("  modfit.checks.softmax_certify is not available: skipped")
        return
    from modfit.fit import fit
    from modfit.models.expert import module_sign
    from modfit.models.registry import get_model
    from modfit.simulation import simulate_log

    model = get_model("walkway-expert")
    modules = ("path", "obstacle", "litter")
    truth = {"w_path": 3.0, "w_obstacle": 4.0, "w_litter": 6.0, "gamma_path": 0.6,
             "gamma_obstacle": 0.4, "gamma_litter": 0.7, "kappa": 2.0}
    log = simulate_log("walkway", "walkway-expert", subjects=["b1"], seed=7,
                       subject_params={"b1": truth}, n_episodes=n_episodes)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fit(log, "walkway-expert", starts=1, progress=False, by_condition=False)  # warm-up
        t0 = time.perf_counter()
        full = fit(log, "walkway-expert", starts=3, progress=False, by_condition=False)
        t_full = time.perf_counter() - t0
    est = full.subjects_.iloc[0]
    gammas = {f"gamma_{m}": float(est[f"gamma_{m}"]) for m in modules}
    weights = [f"w_{m}" for m in modules] + ["kappa"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t0 = time.perf_counter()
        wonly = fit(log, "walkway-expert", free=weights, fixed=gammas, starts=3,
                    progress=False, by_condition=False)
        t_w = time.perf_counter() - t0
    data = model.prepare(log, "b1")
    g = np.array([gammas[f"gamma_{m}"] for m in data.modules])
    sign = np.array([module_sign(m) for m in data.modules])
    D = data.D
    feat = np.where(np.isnan(D), 0.0, sign[None, :, None] * g[None, :, None] ** D)
    feat = feat * data.active[:, :, None]
    X = np.concatenate(
        [np.transpose(feat, (0, 2, 1)),
         np.broadcast_to(np.cos(np.radians(data.turns))[None, :, None],
                         (data.n_obs, len(data.turns), 1))], axis=2)
    t0 = time.perf_counter()
    cert = certify_softmax_weights(X, data.actions, lower=0.0, upper=50.0)
    t_cert = time.perf_counter() - t0
    theta = np.array([float(wonly.subjects_.iloc[0][n]) for n in weights])
    gap = certification_gap(theta, X, data.actions, lower=0.0, upper=50.0, certificate=cert)
    print(f"  walkway expert, {n_episodes} episodes, {data.n_obs} steps, 3 starts")
    print(f"  optimiser, all 7 parameters:        {t_full:7.3f} s")
    print(f"  optimiser, 4 weights (gammas held): {t_w:7.3f} s")
    print(f"  cvxpy certification, same 4 weights: {t_cert:7.3f} s (solver {cert.solve_time:.3f} s,"
          f" status {cert.status})")
    print(f"  ratio cvxpy / optimiser (weights):  {t_cert / t_w:7.2f}")
    print(f"  loglik gap certified - optimiser:   {gap['gap']:.2e}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small sizes (about 30 s)")
    args = ap.parse_args()
    n, trials, eps = (8, 300, 10) if args.quick else (30, 300, 50)
    try:
        load = os.getloadavg()[0]
    except OSError:  # pragma: no cover
        load = float("nan")
    print(f"CPUs: {os.cpu_count()}, load average (1 min) at start: {load:.2f}")
    print("bimanual parameter recovery (bimanual-decomposed):")
    throughput(n, trials)
    print("walkway expert: optimiser vs cvxpy certification:")
    certification(eps)


if __name__ == "__main__":
    main()
