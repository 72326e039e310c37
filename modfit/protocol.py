"""The one interface every modfit model implements; this module imports nothing of modfit's.

A model is a declaration (HSSM-style): its parameters, how it reads one
subject of a log, its likelihood (and gradient) as a
:class:`~modfit.models.spec.ModelSpec`, and how it behaves in a task. The
fitters, the simulator, the predictions and the recovery studies use only
these members, so a new kind of model is one new class, not a new code path.
Learners (:class:`~modfit.models.agent_models.AgentModel`) and expert walkers
(:class:`~modfit.models.expert.ExpertModel`) both satisfy it (a test checks).

Optional beyond it: ``choice_probs(thetas, data)`` (every option's probability at
each step, ``[K, T, choosers, options]``) and ``choosers(meta)``, which posterior
predictive checks (:mod:`modfit.ppc`) need; the learners have them, and a model
without them is refused there by name.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

__all__ = ["Model"]


@runtime_checkable
class Model(Protocol):
    """What the fitters, the simulator and the recovery studies ask of a model.

    Attributes
    ----------
    name : str
        The model's name on the command line and in result tables.
    kind : str
        ``"learner"`` or ``"expert"`` (recorded in results; never branched on).
    description : str
        One line.
    fit_by_condition : bool
        Fit each subject's conditions separately unless told otherwise.
    """

    @property
    def name(self) -> str: ...

    @property
    def kind(self) -> str: ...

    @property
    def description(self) -> str: ...

    @property
    def fit_by_condition(self) -> bool: ...

    def parameters_for(self, meta: Any) -> tuple[Any, ...]:
        """The declared parameters (``Parameter``) for a log's (or task's) meta."""
        ...

    def default_free_for(self, meta: Any) -> tuple[str, ...]:
        """Parameters fitted unless the user says otherwise."""
        ...

    def check_log(self, log: Any) -> None:
        """Refuse (``ModelSpecError``) a log this model cannot score, saying why."""
        ...

    def prepare(self, log: Any, subject: str) -> Any:
        """One subject's steps in the form the likelihood reads."""
        ...

    def spec(self, meta: Any) -> Any:
        """The likelihood (and gradient) as a ``ModelSpec``."""
        ...

    def step_logprobs(self, params: dict, data: Any) -> np.ndarray:
        """Per-step log-probability of the observed action(s) at ``params``."""
        ...

    def simulation_values(
        self, task_name: str, task: Any, params: dict
    ) -> dict[str, Any]:
        """Every setting a simulation of ``task`` uses, ``params`` on top of the
        model's defaults for the task; refuse (``ModelSpecError``) unknown names
        and tasks the model cannot simulate."""
        ...

    def simulate(
        self, task: Any, values: dict, n_episodes: int, seed: np.random.SeedSequence
    ) -> Any:
        """One subject's ``Trajectory`` in ``task`` at ``values``."""
        ...

    def simulated_params(self, values: dict) -> dict[str, Any]:
        """The parameter values a simulation used, as recorded in the log."""
        ...

    def simulation_record(self, values: dict) -> dict[str, Any] | None:
        """Settings beyond the parameters (a learner's agent settings), or ``None``."""
        ...
