"""Cost of reading MCAP logs, against iterating the file with the mcap library alone, one run.

For simulated bimanual logs of about 1e5 and 6e5 steps (``simulate_log('bimanual',
'bimanual-credit', n_subjects=334 and 2000, seed=0)``, written by ``write_log``), this
prints, best of a few runs each (interleaved):

- ``read_mcap_log``: the bulk reader where the file is plain
  (:mod:`modfit.formats.mcap_bulk`);
- the checked reader alone, message by message (what ``read_mcap_log`` did before);
- the mcap library alone: ``make_reader(f).iter_messages()`` over every message, and
  the same with ``json.loads`` of each ``/steps`` message;
- the ratios of the readers to the mcap library (with and without JSON), steps per
  second;
- peak memory of each, from a fresh process that reads the file once: the growth of
  its peak resident set (Linux's ``VmHWM``) over the process after its imports, which
  counts pyarrow's own allocations too (tracemalloc does not see them).

Run: ``python -m benchmarks.read_mcap`` (``--quick``: 1e4 and 1e5 steps; ``--no-checked``
leaves out the checked reader, about 25 s and 1.4 GB at 6e5 steps).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

from benchmarks.timing import best_of

READERS = ("bulk", "checked", "mcap", "mcap+json")


def read_with(how: str, path: str) -> int:
    """Read ``path`` one way; the number of steps (or messages) read."""
    if how == "bulk":
        from modfit.formats.mcap_log import read_mcap_log

        return len(read_mcap_log(path))
    if how == "checked":
        from modfit.formats.mcap_log import _read_checked

        return len(_read_checked(path, False))
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        if how == "mcap":
            return sum(1 for _ in make_reader(f).iter_messages())
        return len([json.loads(m.data) for _, c, m in make_reader(f).iter_messages()
                    if c.topic == "/steps"])


_MEMORY = """
import sys
from benchmarks.read_mcap import read_with, vm_hwm_kb
import modfit.formats.mcap_log, modfit.formats.mcap_bulk, mcap.reader
try:
    import pyarrow.json
except ImportError:
    pass
before = vm_hwm_kb()
read_with(sys.argv[1], sys.argv[2])
print(vm_hwm_kb() - before)
"""


def vm_hwm_kb() -> int:
    """This process's peak resident set so far, in kB (Linux's VmHWM: unlike ``ru_maxrss``,
    it starts afresh in a new program instead of keeping its parent's)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1])
    raise RuntimeError("no VmHWM in /proc/self/status (Linux only)")


def peak_mb(how: str, path: str) -> float:
    """Growth of the peak resident set while reading, in MB, in a fresh process."""
    out = subprocess.run([sys.executable, "-c", _MEMORY, how, path], capture_output=True,
                         text=True, check=True, cwd=Path(__file__).resolve().parents[1])
    return int(out.stdout.split()[-1]) / 1024


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="smaller logs, fewer repeats")
    parser.add_argument("--no-checked", action="store_true", help="leave out the checked reader")
    args = parser.parse_args()
    from modfit.formats import write_log
    from modfit.simulation import simulate_log

    sizes, repeats = ((34, 334), 2) if args.quick else ((334, 2000), 3)
    readers = [r for r in READERS if not (args.no_checked and r == "checked")]
    with tempfile.TemporaryDirectory() as tmp:
        for subjects in sizes:
            log = simulate_log("bimanual", "bimanual-credit", n_subjects=subjects, seed=0,
                               progress=False)
            path = str(Path(tmp) / f"log{subjects}.mcap")
            write_log(log, path)
            n = len(log)
            del log
            size = Path(path).stat().st_size / 1e6
            print(f"{n} steps, {subjects} subjects, {size:.1f} MB MCAP")
            times = dict.fromkeys(readers, float("inf"))
            for r in range(repeats):  # interleaved, so that the machine's load touches all
                for how in readers:
                    if how != "checked" or r == 0:
                        t = best_of(lambda how=how, path=path: read_with(how, path), 1)
                        times[how] = min(times[how], t)
            for how in readers:
                t = times[how]
                print(f"  {how:10s}: {t:7.3f} s  {n / t:10.0f} steps/s  "
                      f"{t / times['mcap']:5.2f}x mcap  {t / times['mcap+json']:5.2f}x mcap+json  "
                      f"peak +{peak_mb(how, path):6.0f} MB")
            if "checked" in times:
                print(f"  checked / bulk: {times['checked'] / times['bulk']:.1f}x")


if __name__ == "__main__":
    main()
