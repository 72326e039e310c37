"""Credit assignment alone converges to the true rewards when the rank condition holds."""

import numpy as np

from modfit.agent.agent import ModularAgent
from modfit.agent.config import AgentConfig
from modfit.agent.spec import ModuleSpec

TRUE = np.array([1.0, -2.0, 0.5, 3.0, 4.0])


def run(subsets, beta, credit="fixed", steps=6000, seed=0, q=0.0):
    modules = [ModuleSpec(f"m{i}", 1, 1) for i in range(len(TRUE))]
    cfg = AgentConfig(alpha=0.0, beta=beta, gamma=0.0, credit=credit, sigma_obs2=0.01, q=q)
    ag = ModularAgent(cfg, modules, True)
    rng = np.random.default_rng(seed)
    zeros = np.zeros(len(TRUE), np.int64)
    for _ in range(steps // 10):
        active = subsets(rng)
        for _ in range(10):  # an episode: the set does not change inside it
            ag.learn(zeros, np.where(active, 0, -1), active, G=TRUE[active].sum())
    return ag.R[:, 0, 0]


def random_subset(rng):
    mask = rng.random(len(TRUE)) < 0.5
    mask[rng.integers(len(TRUE))] = True
    return mask


def always_together(rng):
    mask = random_subset(rng)
    mask[1] = mask[0]  # modules 0 and 1 are never apart
    return mask


def test_small_beta_converges_to_true_rewards():
    est = run(random_subset, beta=0.05)
    np.testing.assert_allclose(est, TRUE, atol=1e-3)


def test_variance_weighting_converges_too():
    # with q = 0 the weights decay like 1/n; a little process noise keeps them adaptive
    est = run(random_subset, beta=0.0, credit="variance", q=1e-3)
    np.testing.assert_allclose(est, TRUE, atol=1e-2)


def test_always_coactive_modules_cannot_be_told_apart():
    est = run(always_together, beta=0.05)
    # their sum is learned, their split is not (an offset stays unidentified)
    assert abs(est[0] + est[1] - (TRUE[0] + TRUE[1])) < 1e-3
    assert abs(est[0] - TRUE[0]) > 0.5
    np.testing.assert_allclose(est[2:], TRUE[2:], atol=1e-3)


def test_too_large_beta_does_not_converge():
    # several co-active modules with a large beta: 1 - beta * k < -1, the Jacobi step diverges
    est = run(random_subset, beta=0.5)
    assert not np.all(np.abs(est - TRUE) < 0.5)
