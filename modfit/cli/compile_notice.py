"""Tell the user when numba compiles modfit's kernels, which only a first run does.

With an empty numba cache a command spends 10-20 s compiling before it shows
anything. :func:`compile_notice` prints one line on stderr when the first
compilation starts and one at the end with the seconds it took; a later run,
which loads the kernels from numba's cache, prints nothing. Where numba cannot
cache them (:mod:`modfit.kernels.jit`) every run compiles, and the lines say so.
"""

from __future__ import annotations

import contextlib
import sys
import time
from collections.abc import Iterator
from typing import TextIO

from numba.core import event

from modfit.kernels import jit


class CompileListener(event.Listener):
    """Counts the seconds of top-level ``numba:compile`` events (nested ones are inside them)."""

    def __init__(self, command: str, stream: TextIO) -> None:
        self.command, self.stream = command, stream
        self.seconds, self.compiles = 0.0, 0
        self._depth, self._started = 0, 0.0

    def on_start(self, event: event.Event) -> None:
        if self._depth == 0:
            if self.compiles == 0:
                why = ("in memory, as every run will: numba cannot cache them" if jit.uncached
                       else "the first run only: later runs load them from numba's cache")
                print(f"modfit {self.command}: compiling modfit's kernels ({why}) ...",
                      file=self.stream, flush=True)
            self._started = time.perf_counter()
            self.compiles += 1
        self._depth += 1

    def on_end(self, event: event.Event) -> None:
        self._depth -= 1
        if self._depth == 0:
            self.seconds += time.perf_counter() - self._started


@contextlib.contextmanager
def compile_notice(command: str, stream: TextIO | None = None) -> Iterator[CompileListener]:
    """Report numba compiling inside the block (see the module docstring)."""
    listener = CompileListener(command, stream or sys.stderr)
    with event.install_listener("numba:compile", listener):
        yield listener
    if listener.compiles:
        kept = "not cached" if jit.uncached else "they are cached for later runs"
        print(f"modfit {command}: compiled {listener.compiles} kernel(s) in "
              f"{listener.seconds:.1f} s; {kept}", file=listener.stream, flush=True)
