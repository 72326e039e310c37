"""Small helpers every layer shares; this module imports nothing of modfit's.

- :func:`did_you_mean`: the " (did you mean 'x'?)" hint of an error message;
- :func:`child_seeds`: independent child seeds, one per subject or job;
- :func:`jsonable`: any result as plain JSON data;
- :func:`versions`: the versions of modfit and the libraries that shape the numbers.
"""

from __future__ import annotations

import dataclasses
import math
import platform
from collections.abc import Iterable, Mapping, Sequence
from importlib import metadata
from typing import Any

import numpy as np

__all__ = ["child_seeds", "did_you_mean", "jsonable", "modfit_version", "versions"]


def did_you_mean(
    name: str,
    choices: Iterable[str],
    cutoff: float = 0.6,
    form: str = " (did you mean {!r}?)",
) -> str:
    """The hint ``" (did you mean 'x'?)"`` for the choice closest to ``name``, or ``""``.

    Parameters
    ----------
    name : str
        What the user typed.
    choices : iterable of str
        The valid names (``name`` itself is never suggested).
    cutoff : float
        Similarity below which no choice is suggested (:func:`difflib.get_close_matches`).
    form : str
        The hint, with ``{!r}`` where the suggestion goes.
    """
    import difflib

    valid = [str(c) for c in choices if str(c) != str(name)]
    near = difflib.get_close_matches(str(name), valid, n=1, cutoff=cutoff)
    return form.format(near[0]) if near else ""


def child_seeds(
    seed: int | np.random.SeedSequence | Sequence[np.random.SeedSequence] | None, n: int
) -> list[np.random.SeedSequence]:
    """``n`` independent seeds: ``np.random.SeedSequence(seed).spawn(n)``.

    ``seed`` may also be a SeedSequence (spawned) or a list of ``n``
    SeedSequences used as they are (a caller that splits subjects across
    workers passes each chunk its subjects' own seeds).

    Raises
    ------
    ValueError
        A list of seeds that is not ``n`` SeedSequences.
    """
    if isinstance(seed, list | tuple):
        if len(seed) != n or not all(isinstance(s, np.random.SeedSequence) for s in seed):
            raise ValueError(f"expected {n} SeedSequences, one per subject")
        return list(seed)
    if isinstance(seed, np.random.SeedSequence):
        return seed.spawn(n)
    entropy: Any = seed  # an int or None here
    return np.random.SeedSequence(entropy).spawn(n)


def jsonable(obj: Any, non_finite: str = "keep", other: str = "str") -> Any:
    """``obj`` as plain JSON data: dicts, lists, str, int, float, bool and None.

    numpy scalars and arrays become numbers and lists, tuples and sets lists
    (sets sorted), dataclasses dicts, keys strings, anything else its ``str``.

    Parameters
    ----------
    obj : any
    non_finite : {"keep", "null", "text"}
        What NaN and infinities become: kept as floats (``json`` writes
        ``NaN``), ``None``, or the text ``"nan"``/``"inf"`` (strict JSON).
    """
    if non_finite not in ("keep", "null", "text"):
        raise ValueError(f"non_finite must be 'keep', 'null' or 'text', got {non_finite!r}")

    def walk(x: Any) -> Any:
        if isinstance(x, Mapping):
            return {str(k): walk(v) for k, v in x.items()}
        if isinstance(x, list | tuple):
            return [walk(v) for v in x]
        if isinstance(x, set | frozenset):
            return [walk(v) for v in sorted(x)]
        if isinstance(x, np.ndarray):
            return walk(x.tolist())
        if isinstance(x, bool | np.bool_):
            return bool(x)
        if isinstance(x, int | np.integer):
            return int(x)
        if isinstance(x, float | np.floating):
            v = float(x)
            if math.isfinite(v) or non_finite == "keep":
                return v
            return None if non_finite == "null" else str(v)
        if x is None or isinstance(x, str):
            return x
        if dataclasses.is_dataclass(x) and not isinstance(x, type):
            return walk(dataclasses.asdict(x))
        if other == "error":
            raise TypeError(f"{type(x).__name__} is not JSON data")
        return str(x)

    return walk(obj)


def modfit_version() -> str:
    """The installed modfit's version (package metadata), ``"unknown"`` if not installed."""
    try:
        return metadata.version("modfit")
    except metadata.PackageNotFoundError:
        return "unknown"


def versions() -> dict[str, str]:
    """Versions of modfit, Python and the libraries that shape the numbers."""
    out = {"modfit": modfit_version(), "python": platform.python_version()}
    for lib in ("numpy", "scipy", "pandas", "numba"):
        try:
            out[lib] = metadata.version(lib)
        except metadata.PackageNotFoundError:  # pragma: no cover - all are dependencies
            out[lib] = "not installed"
    return out
