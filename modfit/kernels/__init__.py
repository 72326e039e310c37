"""Every compiled (numba) kernel of modfit, in one layer.

=========================  ===============================================
module                     kernels
=========================  ===============================================
``modfit.kernels.agent``   the learning modular agent: acting (eq. 10),
                           credit assignment (eqs. 14-16, 20), SARSA
                           (eqs. 17-18), schedulers (eq. 13), and the
                           likelihood replay of a learner
``agent_grad``             the learner's log-likelihood with its exact
                           gradient (forward-mode sensitivities), and the
                           packed step arrays its kernels read
``agent_myopic``           the same for gamma = 0 delta-rule learners
                           (bandit, bimanual), specialised for speed
``modfit.kernels.expert``  the expert (non-learning) walkers: utilities,
                           per-step log-probabilities, the latent mixture,
                           value iteration of a module's MDP
``modfit.kernels.``        the expert walkers' log-likelihoods with their
``expert_grad``            exact gradients in one pass (forward-mode
                           through value iteration for ``-vi``)
=========================  ===============================================

``modfit.kernels.reference`` mirrors this package file for file: the
plain-Python reference of every kernel, written as the equations. The tests
compare each kernel with its reference. The gradient kernels' reference
(``reference/agent_grad.py``) is the reference likelihood run on dual numbers
(``reference/dual.py``); it also serves ``agent_myopic``, whose kernels are
further tested against ``agent_grad``'s.
"""
