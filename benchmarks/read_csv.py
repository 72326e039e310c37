"""Cost of reading CSV logs with every row checked and the file's own line numbers, in one run.

A large plain table (no quotes, blank lines, spaces or ragged rows: every log
modfit writes) is read by pandas' C parser into typed columns
(:mod:`modfit.formats.csv_typed`), a smaller one split at once
(:mod:`modfit.formats.csv_bulk`);
any other table, and any refusal, goes through the checked parser, the standard
``csv`` module row by row (:mod:`modfit.formats.csv_table`), so that ragged
rows, short rows and duplicated names are refused at the file line an editor
shows. This prints, per 1e5 steps: the checked table parser and pandas' C
parser on the same table; the whole ``read_csv_log`` (parse + schema checks)
with the bulk reader and with it switched off; and the bulk ``read_csv_log``'s
steps per second. Run: ``python -m benchmarks.read_csv`` (``--quick`` for a
smaller log).
"""

from __future__ import annotations

import argparse
import io
import tempfile
from pathlib import Path

import pandas as pd

import modfit.formats.csv_log as csv_log
from benchmarks.timing import best_of
from modfit.formats import write_log
from modfit.formats.csv_log import read_csv_log
from modfit.formats.csv_table import parse_table
from modfit.simulation import simulate_log


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a smaller log, fewer repeats")
    args = parser.parse_args()
    subjects, repeats = (20, 2) if args.quick else (170, 3)
    log = simulate_log("bimanual", "bimanual-credit", n_subjects=subjects, seed=0,
                       progress=False)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "log.csv"
        write_log(log, path)
        text = path.read_text(encoding="utf-8")
        table = text.split("\n", 2)[2]
        n = len(log)
        ours = best_of(lambda: parse_table(table, str(path), first_line=3), repeats)
        theirs = best_of(
            lambda: pd.read_csv(io.StringIO(table), dtype=str, keep_default_na=False,
                                na_values=[""]),
            repeats,
        )
        whole = best_of(lambda: read_csv_log(path), repeats)
        bulk = csv_log.plain_table
        csv_log.plain_table = lambda *a, **k: None
        try:
            checked = best_of(lambda: read_csv_log(path), repeats)
        finally:
            csv_log.plain_table = bulk
    per = 1e5 / n
    print(f"{n} steps, {len(log.steps.columns)} columns (best of {repeats})")
    print(f"  csv-module table parser (checked rows) : {ours * per:8.3f} s per 1e5 steps")
    print(f"  pandas C parser (unchecked)            : {theirs * per:8.3f} s per 1e5 steps")
    print(f"  ratio checked / pandas                 : {ours / theirs:8.2f}")
    print(f"  read_csv_log, bulk reader              : {whole * per:8.3f} s per 1e5 steps")
    print(f"  read_csv_log, checked parser only      : {checked * per:8.3f} s per 1e5 steps")
    print(f"  ratio checked / bulk                   : {checked / whole:8.2f}")
    print(f"  bulk read_csv_log                      : {n / whole:8.0f} steps per second")


if __name__ == "__main__":
    main()
