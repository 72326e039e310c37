"""The decorator every modfit kernel is compiled with: numba's ``njit``, cached where it can be.

``njit(cache=True)`` keeps a compiled kernel on disk, in the first folder numba
can write: ``NUMBA_CACHE_DIR``, the ``__pycache__`` beside the kernel's source,
or the user's cache folder (``~/.cache/numba``). Where it can write none of
them (a read-only install, a container without a home), numba refuses to
decorate the function at all. :func:`njit` then compiles the kernel in memory
and says once, on stderr, why every run compiles again and how to restore the
cache. Where a folder can be written it is numba's ``njit``, unchanged.
"""

from __future__ import annotations

import inspect
import os
import sys
from typing import Any

import numba

#: The end of numba's refusal (``numba.core.caching.CacheImpl``) when no folder is writable.
NO_LOCATOR = "no locator available"
#: Set once the notice is printed, so that worker processes (forked or spawned) stay quiet.
TOLD = "MODFIT_NUMBA_CACHE_TOLD"

uncached: list[str] = []
"""The source files whose kernels compile in memory, in the order met."""


def njit(*args: Any, **options: Any) -> Any:
    """:func:`numba.njit`, in memory instead where ``cache=True`` finds no writable folder.

    Parameters
    ----------
    *args, **options
        As for :func:`numba.njit`: a function (bare ``@njit``), or signatures
        and options (``@njit(cache=True, nogil=True)``).

    Returns
    -------
    numba dispatcher, or a decorator making one
    """
    if len(args) == 1 and inspect.isfunction(args[0]):
        return _compile(args[0], (), options)
    return lambda func: _compile(func, args, options)


def _compile(func: Any, args: tuple, options: dict[str, Any]) -> Any:
    try:
        return numba.njit(*args, **options)(func)
    except RuntimeError as exc:
        if not options.get("cache") or NO_LOCATOR not in str(exc):
            raise
    source = inspect.getfile(func)
    if source not in uncached:
        uncached.append(source)
    if not os.environ.get(TOLD):
        print(notice(source), file=sys.stderr, flush=True)
        os.environ[TOLD] = "1"
    return numba.njit(*args, **{**options, "cache": False})(func)


def notice(source: str) -> str:
    """The one line saying that kernels (of ``source``) compile in memory, why, and the fix."""
    from numba.misc.appdirs import AppDirs  # where numba's user-wide locator looks

    cache_dir = numba.config.CACHE_DIR  # type: ignore[attr-defined]  # set at run time
    tried = [os.path.join(os.path.dirname(source), "__pycache__"),
             AppDirs(appname="numba", appauthor=False).user_cache_dir]
    if cache_dir:
        tried.insert(0, f"NUMBA_CACHE_DIR={cache_dir}")
    unset = "" if cache_dir else " (NUMBA_CACHE_DIR is not set)"
    return (
        "modfit: notice: numba cannot cache modfit's compiled kernels, so they are compiled "
        "in memory and every run compiles them again, which is slower: none of "
        f"{', '.join(tried)} can be written{unset}. Set NUMBA_CACHE_DIR to a writable folder "
        "to cache them."
    )
