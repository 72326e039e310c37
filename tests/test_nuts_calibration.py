"""Simulation-based calibration of the hierarchical NUTS fit, at test size.

Data sets are simulated from the hierarchical prior itself (group means from
``normal(z(default), 2)``, group SDs from ``halfnormal(1)``, non-centred
subject effects), sampled, and the subjects' central 50% and 90% posterior
intervals are checked to cover the truth at about their nominal rates. The
rates are printed (``pytest -s``); the asserted band is generous because a
test-size run holds few, correlated intervals.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from nuts_toys import rate_mean_data, rate_mean_spec

pytest.importorskip("nutpie")

from modfit.fitting.log_density import GROUP_MU_SD  # noqa: E402
from modfit.fitting.nuts import sample_posterior  # noqa: E402
from modfit.fitting.optimize import ConvergenceWarning  # noqa: E402

N_DATASETS, N_SUBJECTS, N_TRIALS = 8, 4, 20


def simulate_from_prior(rng):
    mu = rng.normal(0.0, GROUP_MU_SD, 2)  # defaults p = 0.5 and m = 0 are z = 0
    sd = np.abs(rng.normal(0.0, 1.0, 2))
    z = mu + sd * rng.normal(size=(N_SUBJECTS, 2))
    truth = np.column_stack([1 / (1 + np.exp(-z[:, 0])), z[:, 1]])
    ds = {f"s{i}": rate_mean_data(truth[i, 0], truth[i, 1], N_TRIALS, rng)
          for i in range(N_SUBJECTS)}
    return ds, truth, mu


def test_central_intervals_cover_at_about_their_nominal_rates():
    rng = np.random.default_rng(20260)
    hits = {0.5: [], 0.9: []}
    for rep in range(N_DATASETS):
        ds, truth, mu = simulate_from_prior(rng)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            r = sample_posterior(rate_mean_spec(), ds, hierarchical=True, chains=2, draws=200,
                                 tune=250, seed=rep, progress=False)
        post = r.posterior_.posterior
        for j, name in enumerate(("p", "m")):
            draws = post[name].stack(s=("chain", "draw")).transpose("subject", "s").values
            for level in hits:
                lo, hi = np.quantile(draws, [(1 - level) / 2, (1 + level) / 2], axis=1)
                hits[level].extend((lo <= truth[:, j]) & (truth[:, j] <= hi))
            mu_draws = post["mu_z"].sel(parameter=name).values.ravel()
            for level in hits:
                lo, hi = np.quantile(mu_draws, [(1 - level) / 2, (1 + level) / 2])
                hits[level].append(lo <= mu[j] <= hi)
    rates = {level: float(np.mean(h)) for level, h in hits.items()}
    print(f"coverage over {len(hits[0.5])} intervals: 50% -> {rates[0.5]:.2f}, "
          f"90% -> {rates[0.9]:.2f}")
    assert 0.35 <= rates[0.5] <= 0.65
    assert 0.78 <= rates[0.9] <= 0.98
