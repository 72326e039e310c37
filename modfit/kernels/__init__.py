"""Every compiled (numba) kernel of modfit, in one layer.

==============================  ===============================================
module                          kernels
==============================  ===============================================
``agent``                       the learning modular agent: acting (eq. 10),
                                credit assignment (eqs. 14-16, 20), SARSA
                                (eqs. 17-18), schedulers (eq. 13), and the
                                likelihood replay of a learner
``agent_predictive``            every choice's softmax probabilities along a
                                learner's replay (the one-step-ahead
                                predictive of a posterior predictive check)
``agent_grad``                  the learner's log-likelihood with its exact
                                gradient (forward-mode sensitivities), and the
                                packed step arrays its kernels read
``agent_myopic``                the same for gamma = 0 delta-rule learners
                                (bandit, bimanual), specialised for speed
``bandit_variants``             the bandit variants' one rule (gain/loss
                                rates, forgetting, perseveration, lapse,
                                Pearce-Hall associability):
                                choice probabilities and learning shared by
                                the simulator and the likelihood, with its
                                exact gradient
``choice_scores``               two-action softmax scores of a whole replay at
                                once (softplus, its weights, an in-line exp),
                                the second pass of ``agent_myopic``
``episode``                     the one act -> step -> learn loop that every
                                simulation (``run_agent``, the chapter's
                                studies) runs
``tasks.gridworld``,            each task's transitions (``observe``, ``step``,
``tasks.foraging``,             ``raw_state``) and its compiled episode;
``tasks.walkway``,              ``tasks.geometry`` is the walkway's distances,
``tasks.payoff``,               angles and state bins
``tasks.geometry``
``expert``                      the expert (non-learning) walkers: utilities,
                                per-step log-probabilities, the latent mixture,
                                value iteration of a module's MDP
``expert_grad``                 the expert walkers' log-likelihoods with their
                                exact gradients in one pass (forward-mode
                                through value iteration for ``-vi``)
``walkway_rollout``             a fitted expert walker stepped through a
                                recorded walkway scene
``walker``                      the modular walker (``walkway-walker``): its
                                geometry, heading utilities and speed process,
                                the likelihood with its exact gradient, and the
                                walk through a recorded scene
``walker_attention``            the attending walker's likelihood
                                (``walkway-walker-attend``): the forward
                                algorithm over the attended target, with its
                                exact gradient
``learner_fit``                 every optimiser start of a learner's fit in
                                one call: a projected L-BFGS on the
                                exact-gradient kernels
==============================  ===============================================

``modfit.kernels.reference`` mirrors this package file for file: the
plain-Python reference of every kernel, written as the equations or the
task's rules. The tests compare each kernel with its reference. The gradient
kernels' reference (``reference/agent_grad.py``) is the reference likelihood
run on dual numbers (``reference/dual.py``); it also serves ``agent_myopic``,
whose kernels are further tested against ``agent_grad``'s.

Every kernel is compiled with ``jit.njit``: numba's ``njit``, compiling in
memory (with one notice) where numba can write no cache folder.

numba's cache checks only the source file of the function it caches: after
editing a kernel that others inline (``agent``, ``episode``,
``tasks.geometry``), delete the ``*.nbi``/``*.nbc`` files under this folder.
"""
