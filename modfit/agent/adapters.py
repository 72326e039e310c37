"""How an agent's modules map onto a task's modules.

Most models use the task's modules as they are (:class:`SameModules`). The
bimanual *joint* model is one module over the four joint actions of two hands
(:class:`JointModule`). An adapter serves the simulator (observations in,
actions out) and the likelihood (a log's arrays in the agent's view), so both
see the model the same way.
"""

from __future__ import annotations

import numpy as np

from modfit.agent.spec import ModuleSpec, ReplayData


class SameModules:
    """The agent's modules are the task's.

    Parameters
    ----------
    own_reward : str
        What the oracle credit rule reads as each module's own reward:
        ``"module"`` (the task's per-module reward) or ``"module_or_global"``
        (the per-module reward where known, else the global reward G: a
        decomposed learner whose feedback is summed treats G as its own).
    """

    name = "same"

    def __init__(self, own_reward: str = "module"):
        self.own_reward = own_reward

    def agent_modules(self, modules, shared: bool):
        return tuple(modules), shared

    def agent_obs(self, obs):
        return np.asarray(obs, dtype=np.int64)

    def agent_active(self, active):
        return np.asarray(active, dtype=bool)

    def task_action(self, agent_actions, task_active, shared: bool):
        """The action argument of ``task.step`` and the per-module actions to log."""
        if shared:
            return int(agent_actions[np.flatnonzero(task_active)[0]]), agent_actions
        return agent_actions, agent_actions

    def own_rewards(self, G, module_rewards, feedback_separate: bool):
        if self.own_reward == "module_or_global" and not feedback_separate:
            return np.full(len(module_rewards), float(G))
        return np.asarray(module_rewards, dtype=float)

    def replay(self, data: ReplayData) -> ReplayData:
        if self.own_reward != "module_or_global":
            return data
        own = data.module_rewards.copy()
        missing = np.isnan(own)
        own[missing] = np.broadcast_to(data.reward[:, None], own.shape)[missing]
        return ReplayData(data.episode, data.active, data.states, data.actions, data.reward, own)


class JointModule:
    """One module over the joint actions of several one-state modules.

    With two hands of two options each, joint action ``a = 2 * left + right``.
    The joint module learns from the global reward as its own.
    """

    name = "joint"

    def agent_modules(self, modules, shared: bool):
        n = int(np.prod([m.n_actions for m in modules]))
        return (ModuleSpec("joint", 1, n),), True

    def agent_obs(self, obs):
        return np.zeros(1, dtype=np.int64)

    def agent_active(self, active):
        return np.ones(1, dtype=bool)

    def task_action(self, agent_actions, task_active, shared: bool, sizes=(2, 2)):
        joint = int(agent_actions[0])
        per_module = np.array(np.unravel_index(joint, sizes), dtype=np.int64)
        return per_module, per_module

    def own_rewards(self, G, module_rewards, feedback_separate: bool):
        return np.array([float(G)])

    def replay(self, data: ReplayData, sizes=(2, 2)) -> ReplayData:
        T = data.n_steps
        if (data.actions < 0).any():
            raise ValueError("the joint model needs every module's action at every step")
        joint = np.ravel_multi_index(tuple(data.actions.T), sizes).astype(np.int64)
        return ReplayData(
            episode=data.episode,
            active=np.ones((T, 1), dtype=bool),
            states=np.zeros((T, 1), dtype=np.int64),
            actions=joint[:, None],
            reward=data.reward,
            module_rewards=data.reward[:, None].copy(),
        )
