"""Plain-Python reference of :mod:`modfit.kernels.walker_attention`: the forward algorithm.

Written from the equations, with dictionaries over targets; the turn's
probability under each attention is :func:`~modfit.kernels.reference.walker.heading_utilities`
of the obstacles and that one target (nothing here calls the compiled kernels).
"""

from __future__ import annotations

import math

from modfit.kernels.reference.walker import (
    LOOKAHEAD,
    PLAN_STEP,
    SPEED_SD,
    TARGET,
    attention_prior,
    heading_utilities,
    inverse_temperature,
    lapse_at,
    normal_logpdf,
    path_angle,
    speed_mean,
    target_choice,
    tempered,
    turn_probabilities,
)


def attention_loglik(theta, grid, px, pz, h, r, ell, v, v2, s, d_end, act, moving, trial_of,
                     wp_ptr, wx, wz, wcum, obj_ptr, obj_c, obj_phi, obj_kind, obj_id, radii,
                     move_min):
    """``sum_t [log Normal(ell_t; speed_mean_t, speed_sd) + log sum_j prior_t(j) p_t(j)]``.

    ``prior_t`` is :func:`attention_prior` of the last step's posterior (a fresh
    choice at a trial's first step), over the step's candidate targets (its
    ``TARGET`` objects, by ``obj_id``) and none; ``p_t(j)`` the probability of the
    recorded turn with target ``j``'s term in the utilities (1 for a step whose
    heading is not scored); the posterior is ``prior_t(j) p_t(j)``, normalised.
    """
    total = 0.0
    alpha: dict = {}
    for t in range(len(px)):
        if t == 0 or trial_of[t] != trial_of[t - 1]:
            alpha = {}
        a0, a1 = wp_ptr[trial_of[t]], wp_ptr[trial_of[t] + 1]
        phi, _ = path_angle(px[t], pz[t], h[t], wx[a0:a1], wz[a0:a1], wcum[a0:a1], s[t],
                            theta[LOOKAHEAD])
        total += normal_logpdf(ell[t], speed_mean(theta, v[t], v2[t], d_end[t], phi),
                               theta[SPEED_SD])
        objs = list(range(obj_ptr[t], obj_ptr[t + 1]))
        cands = [k for k in objs if obj_kind[k] == TARGET]
        others = [k for k in objs if obj_kind[k] != TARGET]
        ids = [int(obj_id[k]) for k in cands]
        prior = attention_prior(theta, alpha, ids,
                                target_choice(theta, [obj_c[k] for k in cands], radii[TARGET]))
        p = {}
        for key, k in zip(ids + [None], cands + [None], strict=True):
            if not moving[t]:
                p[key] = 1.0
                continue
            use = others + ([] if k is None else [k])
            U = heading_utilities(theta, grid, theta[PLAN_STEP], r[t], phi,
                                  [obj_c[i] for i in use], [obj_phi[i] for i in use],
                                  [obj_kind[i] for i in use], radii)
            U = tempered(U, inverse_temperature(theta, ell[t]))
            p[key] = turn_probabilities(U, lapse_at(theta, ell[t], move_min))[act[t]]
        L = sum(prior[key] * p[key] for key in prior)
        total += math.log(L)
        alpha = {key: prior[key] * p[key] / L for key in prior}
    return total
