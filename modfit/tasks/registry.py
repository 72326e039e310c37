"""Tasks by name: ``make_task("foraging", episode_len=50)``."""

from __future__ import annotations

import importlib
import inspect
from typing import Any

from modfit.errors import UserError

#: Task name -> (module, class name). Imported on first use, so a task whose
#: file is missing (or slow to import) does not break the others.
_TASK_CLASSES: dict[str, tuple[str, str]] = {
    "gridworld": ("modfit.tasks.gridworld", "GridworldTask"),
    "foraging": ("modfit.tasks.foraging", "ForagingTask"),
    "walkway": ("modfit.tasks.walkway", "WalkwayTask"),
    "bimanual": ("modfit.tasks.bimanual", "BimanualTask"),
    "bandit": ("modfit.tasks.bandit", "BanditTask"),
}

#: The names ``make_task`` knows.
TASKS: tuple[str, ...] = tuple(_TASK_CLASSES)


def task_class(name: str) -> type:
    """The class of task ``name``.

    Raises
    ------
    modfit.errors.UserError
        For an unknown name (the message lists the known ones) or a task
        whose module cannot be imported.
    """
    if name not in _TASK_CLASSES:
        raise UserError(f"unknown task {name!r}; known tasks: {', '.join(TASKS)}")
    module_name, class_name = _TASK_CLASSES[name]
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name != module_name:
            raise
        raise UserError(f"task {name!r} is not available: {module_name} is missing") from exc
    try:
        return getattr(module, class_name)
    except AttributeError as exc:
        raise UserError(
            f"task {name!r} is not available: {module_name} has no {class_name}"
        ) from exc


def task_settings(name: str) -> dict[str, Any]:
    """The settings task ``name`` accepts, with their defaults."""
    sig = inspect.signature(task_class(name).__init__)
    return {
        p.name: p.default
        for p in sig.parameters.values()
        if p.name != "self" and p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)
    }


def make_task(name: str, **settings: Any) -> Any:
    """Build task ``name`` with the given settings.

    Parameters
    ----------
    name : str
        One of ``TASKS``.
    **settings
        The task's constructor settings; see ``task_settings(name)``.

    Returns
    -------
    ModularTask
        A new task; call ``reset(seed=...)`` before stepping.

    Raises
    ------
    modfit.errors.UserError
        For an unknown task or setting (the message lists what exists), or
        a setting value the task rejects.
    """
    cls = task_class(name)
    known = task_settings(name)
    unknown = sorted(set(settings) - set(known))
    if unknown:
        listing = ", ".join(f"{k}={v!r}" for k, v in known.items())
        raise UserError(
            f"task {name!r}: unknown setting(s) {', '.join(unknown)}; "
            f"known settings (defaults): {listing}"
        )
    try:
        return cls(**settings)
    except UserError:
        raise
    except (TypeError, ValueError) as exc:
        raise UserError(f"task {name!r}: {exc}") from exc
