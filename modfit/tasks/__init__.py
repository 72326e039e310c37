"""modfit's tasks, as Gymnasium environments.

Importing :mod:`modfit.tasks` registers every task with Gymnasium (the task
modules themselves are imported only when an environment is made)::

    import gymnasium
    import modfit.tasks  # noqa: F401  (registers the ids)

    env = gymnasium.make("modfit/Walkway-v0")
    # or, without the import: gymnasium.make("modfit.tasks:modfit/Walkway-v0")

Keyword arguments of ``gymnasium.make`` are the task's settings
(``modfit.tasks.registry.task_settings(name)``). ``env.unwrapped`` is the
modfit task, with its modular extras (``modules``, ``activate()``, the
``info`` fields).
"""

from __future__ import annotations

#: Gymnasium id of each task name of :mod:`modfit.tasks.registry`.
GYMNASIUM_IDS: dict[str, str] = {
    "gridworld": "modfit/Gridworld-v0",
    "foraging": "modfit/Foraging-v0",
    "walkway": "modfit/Walkway-v0",
    "bimanual": "modfit/Bimanual-v0",
    "bandit": "modfit/Bandit-v0",
}

_ENTRY_POINTS: dict[str, str] = {
    "gridworld": "modfit.tasks.gridworld:GridworldTask",
    "foraging": "modfit.tasks.foraging:ForagingTask",
    "walkway": "modfit.tasks.walkway:WalkwayTask",
    "bimanual": "modfit.tasks.bimanual:BimanualTask",
    "bandit": "modfit.tasks.bandit:BanditTask",
}


def register_envs() -> None:
    """Register every task under its id in ``GYMNASIUM_IDS`` (once; later calls do nothing)."""
    from gymnasium.envs.registration import register, registry

    for name, env_id in GYMNASIUM_IDS.items():
        if env_id not in registry:
            # The tasks truncate themselves at episode_len: no TimeLimit wrapper.
            register(id=env_id, entry_point=_ENTRY_POINTS[name])


register_envs()
