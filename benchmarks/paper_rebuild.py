"""Rebuilding the paper from finished outputs, against the build that made them.

Run from the repository: ``python -m benchmarks.paper_rebuild --from OUT`` where
``OUT`` is a finished build (``python -m paper.build --quick --out OUT``; the tests
leave one in ``.modfit-cache/paper-quick``). Rebuilds into a temporary folder
with ``from_outputs=OUT/outputs`` (no analysis reruns) and prints its time, the
original build's total from ``OUT/build.json``, and the ratio (measured in this
one run; the original's time is from its own run, so read the ratio as an order
of magnitude on a shared machine).

(Was a wall-clock assertion in ``tests/test_paper_build.py``: under 30 s.)
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path


def main() -> None:
    from paper import build as pb

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--from", dest="source", required=True, type=Path,
                    help="a finished quick build folder")
    src = ap.parse_args().source
    record = src / "build.json"
    if not record.is_file():
        raise SystemExit(f"{record} not found: build the paper into {src} first")
    original = float(json.loads(record.read_text(encoding="utf-8"))["timings_s"]["total"])
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        pb.build(Path(tmp) / "b", quick=True, from_outputs=src / "outputs", pdf=False,
                 log=lambda m: None)
        rebuild = time.perf_counter() - t0
    print(f"original build {original:.1f} s; rebuild from its outputs {rebuild:.1f} s "
          f"({rebuild / original:.3f}x)")


if __name__ == "__main__":
    main()
