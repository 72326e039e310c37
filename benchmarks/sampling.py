"""Speed of full Bayesian inference: hierarchical NUTS fits, effective samples per second.

1. The 45-subject x 200-trial two-armed bandit job of issue 9 (20 blocks of 10
   trials, rewards in {-1, 0, 1, 2}, values reset each block), simulated here
   from a delta-rule softmax learner; fitted with the hierarchical model,
   4 chains x (1000 tune + 1000 draws) on the machine's cores. Reference: Stan
   (rstan 2.21, the hBayesDM-style non-centred model of the same learner, 4
   chains x 2000 iterations, two at a time on 2 cores) takes 690 s of wall
   time and ends with max R-hat 1.03 and a minimum bulk ESS of 125, which is
   0.18 ESS/s.
2. The hierarchical bimanual credit model on the bundled log
   ``datasets/bimanual_credit_sim.csv``.

Prints wall time, sampling time, max R-hat, minimum bulk and tail ESS, and
minimum bulk ESS per second of wall time, against Stan's. Run:
``python benchmarks/sampling.py`` (``--quick``: 2 chains x (300 + 300), a
smoke run; ``--only bandit|bimanual``).

A model without an exact gradient (``ModelSpec.loglik_grad``) is refused by
the sampler; ``--fd-gradient`` stands in a central-difference gradient from
``loglik_batch`` for such a model so that the job can still be timed (say so
when quoting figures: the exact gradient is cheaper and more accurate).
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

STAN_WALL_S = 690.0
STAN_MIN_ESS = 125.0
STAN_ESS_PER_S = STAN_MIN_ESS / STAN_WALL_S
ROOT = Path(__file__).resolve().parents[1]


def simulate_bandit_csv(path: Path, n_subjects=45, n_blocks=20, n_trials=10, seed=9) -> None:
    """A plain bandit CSV of the benchmark's shape from a delta-rule softmax learner."""
    import pandas as pd

    rng = np.random.default_rng(seed)
    rewards = np.array([-1.0, 0.0, 1.0, 2.0])
    rows = []
    for s in range(n_subjects):
        alpha = 1 / (1 + np.exp(-rng.normal(-0.8, 0.6)))
        tau = np.exp(rng.normal(-0.3, 0.4))
        for b in range(n_blocks):
            # each arm's reward distribution over {-1, 0, 1, 2}, redrawn each block
            probs = rng.dirichlet(np.ones(4), size=2)
            q = np.zeros(2)
            for _ in range(n_trials):
                z = q / tau
                p1 = 1 / (1 + np.exp(z[0] - z[1]))
                a = int(rng.uniform() < p1)
                r = float(rng.choice(rewards, p=probs[a]))
                q[a] += alpha * (r - q[a])
                rows.append((f"s{s + 1:02d}", b + 1, "AB"[a], r))
    pd.DataFrame(rows, columns=["subject", "block", "choice", "reward"]).to_csv(path, index=False)


def fd_gradient(spec, rel: float = 1e-6):
    """``spec`` with a central-difference ``loglik_grad`` (see the module docstring)."""

    def grad(theta, data, which):
        h = rel * np.maximum(1.0, np.abs(theta[which]))
        pts = np.repeat(theta[None, :], 2 * len(which) + 1, axis=0)
        for i, (j, hj) in enumerate(zip(which, h, strict=True)):
            pts[1 + 2 * i, j] += hj
            pts[2 + 2 * i, j] -= hj
        v = spec.loglik_batch(pts, data)
        return float(v[0]), (v[1::2] - v[2::2]) / (2 * h)

    return dataclasses.replace(spec, loglik_grad=grad)


def run_job(label, log, model_name, chains, draws, tune, allow_fd) -> dict:
    from modfit.fit import prepare_datasets
    from modfit.fitting.nuts import sample_posterior
    from modfit.fitting.optimize import ConvergenceWarning
    from modfit.models.registry import get_model

    m = get_model(model_name)
    spec = m.spec(log.meta)
    gradient = "exact"
    if spec.loglik_grad is None:
        if not allow_fd:
            print(f"{label}: model {model_name!r} has no exact gradient yet; "
                  "rerun with --fd-gradient to time it with a difference gradient")
            return {}
        spec, gradient = fd_gradient(spec), "central differences (--fd-gradient)"
    datasets, _, failed = prepare_datasets(m, log)
    free = list(m.default_free_for(log.meta))

    def pointwise(theta, data):
        return m.step_logprobs(dict(zip(spec.names, theta, strict=True)), data)

    t0, c0 = time.perf_counter(), time.process_time()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ConvergenceWarning)
        r = sample_posterior(spec, datasets, free=free, hierarchical=True, chains=chains,
                             draws=draws, tune=tune, seed=1, progress=False,
                             pointwise=pointwise)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    t = r.diagnostics_.table
    out = {
        "label": label, "gradient": gradient, "wall_s": wall, "cpu_s": cpu,
        "sampling_s": r.settings_["timing"]["sampling_s"],
        "loglik_s": r.settings_["timing"]["log_likelihood_s"],
        "subjects": len(datasets), "free": free, "dim": (2 + len(datasets)) * len(free),
        "max_r_hat": float(t["r_hat"].max()), "min_ess_bulk": float(t["ess_bulk"].min()),
        "min_ess_tail": float(t["ess_tail"].min()),
        "divergent": r.diagnostics_.n_divergent, "maxdepth": r.diagnostics_.n_maxdepth,
        "warnings": [str(w.message) for w in caught],
        "mean_steps": float(r.posterior_.sample_stats["n_steps"].mean()),
    }
    out["ess_per_s"] = out["min_ess_bulk"] / wall
    return out


def report(res: dict, chains: int, draws: int, tune: int) -> None:
    if not res:
        return
    print(f"\n== {res['label']}: hierarchical, {res['subjects']} subjects, free "
          f"{', '.join(res['free'])} ({res['dim']} sampled dimensions), {chains} chains x "
          f"({tune} tune + {draws} draws), gradient: {res['gradient']}")
    print(f"wall time            {res['wall_s']:9.1f} s   (Stan: {STAN_WALL_S:.0f} s); sampling "
          f"{res['sampling_s']:.1f} s, per-observation log-likelihoods {res['loglik_s']:.1f} s")
    print(f"CPU time (process)   {res['cpu_s']:9.1f} s   (on an idle machine wall time is about "
          "CPU time / cores in use)")
    print(f"max r_hat            {res['max_r_hat']:9.4f}     (Stan: 1.03)")
    print(f"min ess_bulk         {res['min_ess_bulk']:9.0f}     (Stan: {STAN_MIN_ESS:.0f})")
    print(f"min ess_tail         {res['min_ess_tail']:9.0f}")
    print(f"divergences          {res['divergent']:9d}     at max tree depth: {res['maxdepth']}")
    print(f"leapfrog steps/draw  {res['mean_steps']:9.1f}")
    ratio = res["ess_per_s"] / STAN_ESS_PER_S
    print(f"min ess_bulk / s     {res['ess_per_s']:9.2f}     (Stan: {STAN_ESS_PER_S:.2f}; "
          f"ratio {ratio:.1f}x, goal 10x)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="2 chains x (300 + 300)")
    ap.add_argument("--only", choices=("bandit", "bimanual"), default=None)
    ap.add_argument("--fd-gradient", action="store_true",
                    help="time models without an exact gradient with a difference gradient")
    args = ap.parse_args()
    chains, draws, tune = (2, 300, 300) if args.quick else (4, 1000, 1000)
    import os

    print(f"cores: {os.cpu_count()}, load average: {os.getloadavg()[0]:.1f} "
          "(other work on the machine slows every figure)")
    if args.only in (None, "bandit"):
        from modfit.formats.bandit_csv import read_bandit_csv

        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "bandit_45x200.csv"
            simulate_bandit_csv(path)
            log = read_bandit_csv(path, columns="subject=subject,episode=block,choice=choice,"
                                                 "reward=reward")
        report(run_job("bandit 45 x 200", log, "bandit", chains, draws, tune,
                       args.fd_gradient), chains, draws, tune)
    if args.only in (None, "bimanual"):
        from modfit.formats import read_log

        log = read_log(ROOT / "datasets" / "bimanual_credit_sim.csv")
        report(run_job("bimanual-credit on the bundled log", log, "bimanual-credit", chains,
                       draws, tune, args.fd_gradient), chains, draws, tune)


if __name__ == "__main__":
    main()
