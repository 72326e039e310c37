"""Reading speed of a large log: validation and per-subject replay data, against pandas itself.

Run: ``python -m benchmarks.validate [--steps N]``. Prints (measured in this one
run; the ratios are what to read, absolute times depend on the machine and its
load):

1. seconds to validate a 100 000-step, 10-subject log (``BehaviourLog(df, meta)``)
   and to build every subject's replay data, in ns per step;
2. the same as a ratio to ``df.copy(deep=True)`` of the same frame (a floor no
   validator can beat: it touches every value once);
3. seconds to read the same log from a canonical CSV and from an MCAP file
   (``read_log``, no pandas), and to build its DataFrame ``log.steps``
   afterwards.

(Was a wall-clock assertion in ``tests/test_formats_validate.py``: under 0.5 s
each.)
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

from benchmarks.timing import best_of
from modfit.agent.spec import ModuleSpec
from modfit.formats import read_log, write_log
from modfit.formats.log import BehaviourLog, LogMeta


def big_log(n_steps: int, ep_len: int = 20) -> pd.DataFrame:
    rng = np.random.default_rng(1)
    n_ep = n_steps // ep_len
    both = np.repeat(rng.random(n_ep) < 0.5, ep_len)
    return pd.DataFrame(
        {
            "subject": np.repeat([f"s{i}" for i in range(10)], n_steps // 10),
            "episode": np.repeat(np.arange(n_ep), ep_len),
            "step": np.tile(np.arange(ep_len), n_ep),
            "active": np.where(both, "food|pred", "food"),
            "action": rng.integers(0, 3, n_steps),
            "state_food": rng.integers(0, 5, n_steps),
            "state_pred": np.where(both, rng.integers(0, 5, n_steps), np.nan),
            "reward": rng.standard_normal(n_steps),
            "reward_food": rng.standard_normal(n_steps),
            "info_logp": rng.standard_normal(n_steps),
        }
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=100_000)
    n = ap.parse_args().steps
    meta = LogMeta(
        task="foraging",
        modules=(ModuleSpec("food", 5, 3), ModuleSpec("pred", 5, 3)),
        shared_actions=True,
    )
    df = big_log(n)
    t_copy = best_of(lambda: df.copy(deep=True))
    t_valid = best_of(lambda: BehaviourLog(df, meta))
    logs = iter([BehaviourLog(df, meta) for _ in range(3)])  # fresh: replay data is cached

    def replay_all() -> None:
        log = next(logs)
        for s in log.subjects:
            log.replay_data(s)

    t_replay = best_of(replay_all)
    print(f"{n} steps, 10 subjects (best of 3; measured in this run, on a shared machine)")
    print(f"  deep copy of the frame : {t_copy:.3f} s ({1e9 * t_copy / n:.0f} ns/step)")
    print(f"  validation             : {t_valid:.3f} s ({1e9 * t_valid / n:.0f} ns/step), "
          f"{t_valid / t_copy:.1f}x the copy")
    print(f"  replay data, all       : {t_replay:.3f} s ({1e9 * t_replay / n:.0f} ns/step), "
          f"{t_replay / t_copy:.1f}x the copy")
    with tempfile.TemporaryDirectory() as tmp:
        for suffix in (".csv", ".mcap"):
            path = Path(tmp) / f"log{suffix}"
            write_log(BehaviourLog(df, meta), path)
            t_read = best_of(lambda p=path: read_log(p))
            fresh = iter([read_log(path) for _ in range(3)])
            t_frame = best_of(lambda f=fresh: next(f).steps)
            print(f"  read {suffix:<5s}             : {t_read:.3f} s "
                  f"({1e9 * t_read / n:.0f} ns/step); then log.steps {t_frame:.3f} s")


if __name__ == "__main__":
    main()
