"""Speed of the compiled walkway rollout against its plain-Python reference, in one run.

Walks a fitted-looking expert walker (3 modules, 16 turns) through a random
scene with 12 targets, 12 obstacles and a 22-waypoint path, as the human
analysis does from every held-out origin (20 walks of 11 steps, about 2 m).
Prints microseconds per walk step for the batch kernel, the single-walk
wrapper and the reference, and their ratios. Run:
``python -m benchmarks.walkway_rollout`` (``--quick`` for shorter timing).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from benchmarks.timing import per_call
from modfit.kernels.reference.walkway_rollout import rollout_reference
from modfit.models.expert import EXPERT_MODELS
from modfit.walkway_rollout import (
    OBSTACLE,
    PATH,
    TARGET,
    Scene,
    Walker,
    rollout,
    rollouts,
)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args(argv)
    min_time = 0.3 if a.quick else 2.0
    rng = np.random.default_rng(0)
    turns = np.arange(-7, 9) * 22.5
    model = EXPERT_MODELS["walkway-expert-vm"]
    walker = Walker(np.array([TARGET, OBSTACLE, PATH], dtype=np.int64), np.array([2.0, 3.0, 5.0]),
                    np.log([0.4, 0.3, 0.6]), np.array([1.0, -1.0, 1.0]), 3.0,
                    np.asarray(model.turn_utility(turns, 8.0)), turns.astype(float), 0.19,
                    0.2134, 0.1753, 0.4, 0.5)
    wp = np.cumsum(rng.normal([0.25, 0.0], 0.2, size=(22, 2)), axis=0) - [2.5, 0.0]
    scene = Scene(rng.uniform(-3, 3, (12, 2)), rng.uniform(-3, 3, (12, 2)), wp)
    K, n = 20, 11
    U = rng.uniform(0, 1, (K, n))
    batch = per_call(lambda: rollouts(walker, scene, wp[0], 0.0, 0.19, n, U), min_time,
                     clock=time.perf_counter)
    single = per_call(lambda: [rollout(walker, scene, wp[0], 0.0, 0.19, n, uniforms=U[k])
                               for k in range(K)], min_time, clock=time.perf_counter)
    ref = per_call(lambda: [rollout_reference(walker, scene, wp[0], 0.0, 0.19, n, U[k], False)
                            for k in range(K)], min_time, clock=time.perf_counter)
    steps = K * n
    print(f"{K} walks x {n} steps per origin (measured in this run; the machine may be shared)")
    print(f"  batch kernel   {1e6 * batch / steps:8.2f} us/step")
    print(f"  single walks   {1e6 * single / steps:8.2f} us/step  ({single / batch:.1f}x batch)")
    print(f"  reference      {1e6 * ref / steps:8.2f} us/step  ({ref / batch:.0f}x batch)")


if __name__ == "__main__":
    main()
