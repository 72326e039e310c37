"""Every compiled (numba) kernel of modfit, in one layer.

=========================  ===============================================
module                     kernels
=========================  ===============================================
``modfit.kernels.agent``   the learning modular agent: acting (eq. 10),
                           credit assignment (eqs. 14-16, 20), SARSA
                           (eqs. 17-18), schedulers (eq. 13), and the
                           likelihood replay of a learner
``modfit.kernels.expert``  the expert (non-learning) walkers: utilities,
                           per-step log-probabilities, the latent mixture,
                           value iteration of a module's MDP
``modfit.kernels.``        the expert walkers' log-likelihoods with their
``expert_grad``            exact gradients in one pass (forward-mode
                           through value iteration for ``-vi``)
=========================  ===============================================

``modfit.kernels.reference`` mirrors this package file for file: the
plain-Python reference of every kernel, written as the equations. The tests
compare each kernel with its reference.
"""
