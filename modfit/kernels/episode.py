"""The one act -> step -> learn loop of a learning agent in a task (numba).

:func:`episode_loop` runs one episode: the agent's kernels
(:func:`modfit.kernels.agent.act`, :func:`modfit.kernels.agent.learn_step`)
and a task's compiled ``observe`` / ``step`` / ``raw_state``, passed in
through the common interface of :mod:`modfit.kernels.tasks` (each task's
cached ``run_episode`` binds its kernels to it). The simulator
:func:`modfit.simulate.run_agent` and the chapter studies
(``sims/fast_loop.py``) are both built on it.

Order of one step ``t``: observe the world (the task's states), map them to
the agent's modules, record the raw fields of the state, choose the
action(s) (eq. 10), map them to the task's modules, step the world, sum the
active modules' rewards into ``G``, learn (eqs. 14-20, 17-18; the episode's
last step is a terminal state or the step limit), record.

Module mappings (``mapping``): :data:`SAME_MODULES` (the agent's modules
are the task's) or :data:`JOINT_MODULE` (one agent module over the joint
actions of every task module, joint action ``a = ravel(a_1, ..., a_M)`` in
C order, one state 0, the task's modules all active). ``own_is_global``:
each agent module learns ``G`` as its own reward (the joint module always
does) instead of its task module's reward.
"""

from __future__ import annotations

import numpy as np

from modfit.agent.config import HP_TAU
from modfit.kernels.agent import act, learn_step, timeout_update
from modfit.kernels.jit import njit

SAME_MODULES, JOINT_MODULE = 0, 1


@njit(cache=True)
def _record_stats(visits, rsum, rsq, states, actions, active, own):
    for i in range(active.shape[0]):
        if active[i]:
            s = states[i]
            a = actions[i]
            visits[i, s, a] += 1
            rsum[i, s, a] += own[i]
            rsq[i, s, a] += own[i] * own[i]


@njit(inline="always")
def episode_loop(observe, step, raw_state, agent, flags, rng, task_rng, world, agent_active,
                 task_active, task_n_actions, rec, stats):
    """Run one episode; return ``(G_total, steps, terminated)``.

    Inlined into each task's cached ``run_episode``
    (:mod:`modfit.kernels.tasks`), which passes that task's kernels: numba
    can neither cache a signature holding functions nor a call that passes
    them as values.

    Parameters
    ----------
    observe, step, raw_state : compiled functions
        The task's kernels (:mod:`modfit.kernels.tasks`).
    agent : tuple
        ``(Q, R, P, C, pend_s, pend_a, hp, gamma, n_actions)`` of
        :class:`modfit.agent.agent.ModularAgent`, updated in place.
    flags : int64 [11]
        ``credit`` (the agent's credit rule code), ``terminal`` (episode-end
        rule), ``shared`` (one action), ``mapping`` (:data:`SAME_MODULES` or
        :data:`JOINT_MODULE`), ``own_is_global`` (agent modules learn ``G``
        as their own reward), ``max_steps`` (steps before truncation),
        ``record`` (write each step into row ``offset + t`` of ``rec``),
        ``offset``, ``n_raw_state`` (how many of the raw fields are the
        state's; the rest are written by the task's ``step``),
        ``keep_stats`` (update the ``[M, S, A]`` statistics) and ``timeout``
        (the time-limit rule of Pardo et al. 2018: an episode that ends at its
        step limit bootstraps its last transitions on the observed final
        state, :func:`modfit.kernels.agent.timeout_update`; one that ends at a
        terminal state of the task does not), in this order.
    rng, task_rng : numpy.random.Generator
        The agent's generator (action draws) and the task's.
    world : tuple
        The task's world arrays, moved in place.
    agent_active, task_active : bool [M_agent], bool [M_task]
        The episode's active modules.
    task_n_actions : int64 [M_task]
        Actions per task module (for the joint mapping).
    rec : tuple
        ``(states int64 [T, M_task], actions int64 [T, M_task], reward [T],
        module_rewards [T, M_task], logp [T], raw [T, n_raw])``; inactive
        modules get -1 states and actions.
    n_raw_state : int
        How many of the ``n_raw`` raw fields are the state's (the rest are
        written by the task's ``step``).
    stats : tuple
        ``(episode_module_reward [M_task], visits, reward_sum, reward_sq)``,
        the last three ``[M_agent, S, A]`` per-entry statistics of the
        active modules' true rewards (the task's; with the joint mapping the
        joint module's ``G``), kept when ``keep_stats``.
    """
    Q, R, P, C, pend_s, pend_a, hp, gamma, n_actions = agent
    credit = flags[0]
    terminal = flags[1] != 0
    shared = flags[2] != 0
    mapping = flags[3]
    own_is_global = flags[4] != 0
    max_steps = flags[5]
    record = flags[6] != 0
    offset = flags[7]
    n_raw_state = flags[8]
    keep_stats = flags[9] != 0
    timeout = flags[10] != 0
    rec_states, rec_actions, rec_reward, rec_own, rec_logp, rec_raw = rec
    ep_module, visits, rsum, rsq = stats
    M = agent_active.shape[0]
    K = task_active.shape[0]
    task_obs = np.empty(K, dtype=np.int64)
    agent_obs = np.zeros(M, dtype=np.int64)
    agent_actions = np.empty(M, dtype=np.int64)
    task_actions = np.empty(K, dtype=np.int64)
    rewards = np.zeros(K)
    own = np.empty(M)
    work = np.empty(Q.shape[2])
    raw_row = np.zeros(rec_raw.shape[1])
    for k in range(K):
        ep_module[k] = 0.0
    total = 0.0
    observe(world, task_obs)
    for t in range(max_steps):
        if mapping == SAME_MODULES:
            for i in range(M):
                agent_obs[i] = task_obs[i]
        if record:
            raw_state(world, t, raw_row)
        logp = act(Q, agent_obs, agent_active, n_actions, hp[HP_TAU], shared, rng,
                   agent_actions, work)
        if mapping == JOINT_MODULE:
            rest = agent_actions[0]
            for k in range(K - 1, -1, -1):
                task_actions[k] = rest % task_n_actions[k]
                rest //= task_n_actions[k]
        elif shared:
            chosen = -1
            for i in range(M):
                if agent_active[i]:
                    chosen = agent_actions[i]
                    break
            for k in range(K):
                task_actions[k] = chosen
        else:
            for k in range(K):
                task_actions[k] = agent_actions[k]
        done = step(world, task_actions, task_active, t, task_rng, rewards, raw_row[n_raw_state:])
        G = 0.0
        for k in range(K):
            if task_active[k]:
                G += rewards[k]
        last = done or t == max_steps - 1
        for i in range(M):
            own[i] = G if (own_is_global or mapping == JOINT_MODULE) else rewards[i]
        timed_out = timeout and last and not done
        learn_step(Q, R, P, C, pend_s, pend_a, agent_obs, agent_actions, agent_active, G, own,
                   hp, gamma, credit, last, terminal or (timeout and done))
        if timed_out:  # bootstrap on the final state (observing draws no random number)
            observe(world, task_obs)
            if mapping == SAME_MODULES:
                for i in range(M):
                    agent_obs[i] = task_obs[i]
            timeout_update(Q, R, pend_s, pend_a, agent_obs, agent_active, n_actions, hp, gamma)
        if keep_stats:
            truth = rewards if mapping == SAME_MODULES else own
            _record_stats(visits, rsum, rsq, agent_obs, agent_actions, agent_active, truth)
        if record:
            j = offset + t
            for k in range(K):
                rec_states[j, k] = task_obs[k] if task_active[k] else -1
                rec_actions[j, k] = task_actions[k] if task_active[k] else -1
                rec_own[j, k] = rewards[k]
            rec_reward[j] = G
            rec_logp[j] = logp
            for f in range(raw_row.shape[0]):
                rec_raw[j, f] = raw_row[f]
        total += G
        for k in range(K):
            ep_module[k] += rewards[k]
        if last:
            return total, t + 1, done
        observe(world, task_obs)
    return total, max_steps, False
