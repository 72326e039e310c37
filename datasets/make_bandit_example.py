"""Write ``datasets/bandit_example.csv``: a plain two-armed bandit CSV in a lab's own layout.

Simulated, not real data: 8 people x 10 blocks x 20 trials, two arms whose
reward probabilities are redrawn each block, rewards in {-1, 0, 1, 2} (lose,
nothing, win, big win), and a softmax delta-rule learner per person whose
values reset each block (the model ``bandit`` fits). Columns are named as a lab
might name them (``id, block, trial, arm, win``), so reading it needs
``--columns subject=id,episode=block,choice=arm,reward=win``.

Run ``python datasets/make_bandit_example.py datasets/bandit_example.csv``;
``tests/test_datasets.py`` runs it again and checks the file byte for byte.
"""

from __future__ import annotations

import csv
import sys

import numpy as np

OUTCOMES = np.array([-1, 0, 1, 2])


def rows(seed: int = 2019) -> list[list]:
    rng = np.random.default_rng(seed)
    out = []
    for person in range(8):
        alpha = rng.uniform(0.1, 0.6)
        tau = rng.uniform(0.2, 1.0)
        for block in range(10):
            # each arm's probabilities of -1, 0, 1, 2
            probs = rng.dirichlet(np.ones(4), size=2)
            q = np.zeros(2)
            for trial in range(20):
                p_right = 1.0 / (1.0 + np.exp(-(q[1] - q[0]) / tau))
                arm = int(rng.random() < p_right)
                win = int(rng.choice(OUTCOMES, p=probs[arm]))
                q[arm] += alpha * (win - q[arm])
                out.append([f"p{person + 1}", block + 1, trial + 1, "LR"[arm], win])
    return out


def main(path: str) -> None:
    with open(path, "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(["id", "block", "trial", "arm", "win"])
        w.writerows(rows())


if __name__ == "__main__":
    main(sys.argv[1])
