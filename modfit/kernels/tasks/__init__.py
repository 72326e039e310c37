"""Compiled task transitions: one file per task, with a common episode interface.

Every task's world lives in a tuple of numpy arrays (``world``), and three
compiled functions of one signature per role act on it:

``observe(world, obs)``
    Write every module's state (int64 ``[M]``) into ``obs``.
``step(world, actions, active, t, rng, rewards, raw) -> terminated``
    Advance the world by one step for the per-module ``actions`` (int64
    ``[M]``; with shared actions every active entry holds the same action)
    of the ``active`` modules at step ``t`` of the episode, drawing from the
    task's generator ``rng``. Writes each module's own reward into
    ``rewards`` (float64 ``[M]``) and what the step did into ``raw`` (the
    task's "after" raw fields); returns True when the step reached a
    terminal state.
``raw_state(world, t, raw)``
    Write the task's raw fields of the current state (before a step).

:func:`modfit.kernels.episode.episode_loop` is the one act -> step -> learn
loop built on this interface; the Gymnasium environments of
:mod:`modfit.tasks` call the same ``step`` and ``observe``.

==========================================  ===============================
module                                      task
==========================================  ===============================
``modfit.kernels.tasks.gridworld``          separate-action gridworlds
``modfit.kernels.tasks.foraging``           foraging among foods/predators
``modfit.kernels.tasks.geometry``           walkway state grid and geometry
``modfit.kernels.tasks.walkway``            the walkway walker
``modfit.kernels.tasks.payoff``             drifting Bernoulli payoffs
                                            (bandit, bimanual)
==========================================  ===============================

``modfit.kernels.reference.tasks`` holds a plain-Python reference of each,
written from the task's rules.
"""
