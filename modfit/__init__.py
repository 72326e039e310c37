"""modfit: simulate, fit and check modular reinforcement-learning models of behaviour.

The main entry points::

    import modfit
    log = modfit.simulate_log("bimanual", "bimanual-credit", n_subjects=30, seed=1)
    result = modfit.fit(log, "bimanual-credit", starts=5)
    print(result.summary())

``modfit.fit`` is the function :func:`modfit.fit.fit` (the module of the same
name stays importable as ``from modfit.fit import ...``).
"""

from modfit.common import modfit_version

__version__ = modfit_version()

from modfit.fit import fit  # noqa: E402  (binds the function over the submodule)
from modfit.formats import read_log, write_log  # noqa: E402
from modfit.simulation import simulate_log  # noqa: E402

__all__ = ["__version__", "fit", "read_log", "simulate_log", "write_log"]
