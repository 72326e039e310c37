"""Parameter- and model-recovery studies, the executors that run them, and resume.

- :func:`parameter_recovery`: simulate subjects with known parameters, fit
  the same model, compare (Wilson & Collins 2019, rule 5);
- :func:`model_recovery`: simulate from each candidate model, fit every
  model, confusion and inversion matrices (rule 6);
- :func:`make_executor`: ``"serial"``, ``"local"`` (processes) or ``"dask"``;
- :class:`StudyStore`: the study folder, one file per finished subject, so a
  rerun resumes.

See ``docs/recovery.md`` and ``modfit recover --help``.
"""

from modfit.recovery.distributions import (
    DEFAULT_DISTRIBUTIONS,
    ParameterSpace,
    draw_parameters,
    parameter_space,
)
from modfit.recovery.executors import (
    DaskExecutor,
    Executor,
    ProcessExecutor,
    SerialExecutor,
    make_executor,
)
from modfit.recovery.model_recovery import ModelRecovery, model_recovery
from modfit.recovery.parameter_recovery import (
    BOUND_MAX,
    R_MIN,
    ParameterRecovery,
    parameter_recovery,
)
from modfit.recovery.store import StudyStore

__all__ = [
    "parameter_recovery",
    "ParameterRecovery",
    "model_recovery",
    "ModelRecovery",
    "make_executor",
    "Executor",
    "SerialExecutor",
    "ProcessExecutor",
    "DaskExecutor",
    "StudyStore",
    "parameter_space",
    "ParameterSpace",
    "draw_parameters",
    "DEFAULT_DISTRIBUTIONS",
    "R_MIN",
    "BOUND_MAX",
]
