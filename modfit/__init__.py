"""modfit: simulate, fit and check modular reinforcement-learning models of behaviour.

The main entry points::

    import modfit
    log = modfit.simulate_log("bimanual", "bimanual-credit", n_subjects=30, seed=1)
    result = modfit.fit(log, "bimanual-credit", starts=5)
    print(result.summary())

``modfit.fit`` is the function :func:`modfit.fit.fit` (the module of the same
name stays importable as ``from modfit.fit import ...``).

The entry points are imported on first use, so ``import modfit`` (and the
``modfit`` command's ``--help``) does not load numba, scipy or pandas;
``__version__`` (from the package metadata) is read on first use too.
"""

from __future__ import annotations

import importlib
import sys
import types
from typing import Any

_ENTRY_POINTS = {
    "fit": "modfit.fit",
    "read_log": "modfit.formats",
    "write_log": "modfit.formats",
    "simulate_log": "modfit.simulation",
    "predict_routes": "modfit.routes",
    "posterior_predictive": "modfit.ppc",
}

__all__ = ["__version__", "fit", "posterior_predictive", "predict_routes", "read_log",
           "simulate_log", "write_log"]

__version__: str  # read from the package metadata on first use (below)


class _Package(types.ModuleType):
    """``modfit`` itself: keeps ``modfit.fit`` the function once the submodule loads.

    Importing a submodule sets it as an attribute of its package, which
    would replace the function ``fit`` by the module ``modfit.fit``.
    """

    def __setattr__(self, name: str, value: Any) -> None:
        if name == "fit" and isinstance(value, types.ModuleType):
            value = value.fit
        super().__setattr__(name, value)

    def __getattr__(self, name: str) -> Any:
        if name == "__version__":
            from modfit.common import modfit_version

            value = modfit_version()
            super().__setattr__(name, value)
            return value
        if name not in _ENTRY_POINTS:
            raise AttributeError(f"module 'modfit' has no attribute {name!r}")
        value = getattr(importlib.import_module(_ENTRY_POINTS[name]), name)
        super().__setattr__(name, value)
        return value

    def __dir__(self) -> list[str]:
        return sorted(set(super().__dir__()) | set(_ENTRY_POINTS) | {"__version__"})


sys.modules[__name__].__class__ = _Package
