"""Likelihood of the attending walker: the target module pursues one target at a time.

Which target the module attends is a hidden state (the chapter's module
activation, one level down: a softmax over the targets' values chooses the
one to pursue, :func:`~modfit.kernels.walker.target_choice`; it is kept from
step to step unless it switches, :func:`~modfit.kernels.walker.attention_prior`).
The likelihood sums over it with the forward algorithm, and its exact gradient
is carried through the recursion (forward mode). Speed and the other modules
are those of :func:`modfit.kernels.walker.walker_loglik`. The plain-Python
reference is :mod:`modfit.kernels.reference.walker_attention`.
"""

from __future__ import annotations

import math

import numpy as np

from modfit.kernels.jit import njit
from modfit.kernels.walker import (
    N_HEADING,
    N_PARAMS,
    TARGET,
    TEMP_POWER,
    _exp_shifted,
    _utilities_and_grad,
    attention_prior,
    heading_utilities,
    inverse_temperature,
    lapse_at,
    path_angle,
    speed_logpdf,
    target_choice,
    target_term,
)

SWITCH = 17
ATTEND_TEMP = 18
_HEADING_COLUMNS = (0, 1, 2, 3, 4, 5, 6, 7, 15)  # theta index of each dU column


@njit(cache=True)
def _turn_prob(U, k, lapse, want_grad, dU, col, out_grad_row, ell_excess, lapse_scale, beta,
               log_ratio, raw):
    """``(1 - lapse) softmax(beta U)[k] + lapse / A`` (``U`` is overwritten; ``beta``:
    :func:`~modfit.kernels.walker.inverse_temperature`); with ``want_grad`` its derivatives in
    every parameter go to ``out_grad_row`` (``dU[a, c]``: ``U``'s in the parameter
    ``col[c]``; ``raw``: scratch of ``U``'s size)."""
    A = U.shape[0]
    mean_raw = 0.0
    for a in range(A):
        raw[a] = U[a]
        U[a] *= beta
    Z = _exp_shifted(U)
    p_k = U[k] / Z
    pm = (1.0 - lapse) * p_k + lapse / A
    if want_grad:
        for j in range(out_grad_row.shape[0]):
            out_grad_row[j] = 0.0
        for c in range(dU.shape[1]):
            mean = 0.0
            for a in range(A):
                mean += U[a] / Z * dU[a, c]
            out_grad_row[col[c]] += (1.0 - lapse) * p_k * beta * (dU[k, c] - mean)
        for a in range(A):
            mean_raw += U[a] / Z * raw[a]
        out_grad_row[TEMP_POWER] += (1.0 - lapse) * p_k * beta * log_ratio * (raw[k] - mean_raw)
        dl = 1.0 / A - p_k  # times the lapse's derivatives
        out_grad_row[8] += dl * math.exp(-ell_excess / lapse_scale)
        out_grad_row[16] += dl * lapse * ell_excess / (lapse_scale * lapse_scale)
    return pm


@njit(cache=True)
def attention_loglik(theta, grid, px, pz, h, r, ell, v, v2, s, d_end, act, moving, trial_of,
                     wp_ptr, wx, wz, wcum, obj_ptr, obj_c, obj_phi, obj_kind, obj_id, n_ids,
                     radii, move_min, want_grad, out_grad, keep_alpha, out_alpha, out_step):
    """Log-likelihood of recorded steps under the attending walker.

    Each step's objects are its candidate targets (``obj_kind == TARGET``, every
    target in view, first) and then the obstacles; ``obj_id`` is a target's
    identity within its trial (``0 .. n_ids - 1``). The attention is a fresh
    choice at a trial's first step. With ``want_grad`` the exact gradient goes to
    ``out_grad[N_PARAMS]``; with ``keep_alpha`` the attention's distribution
    after each step's turn (``out_alpha[t, id]``, ``out_alpha[t, n_ids]``: none)
    goes to ``out_alpha[T, n_ids + 1]`` and each step's log-likelihood given the steps before
    it to ``out_step[T]``.
    """
    A = grid.shape[0]
    T = px.shape[0]
    P = N_PARAMS
    M = n_ids + 1
    none = n_ids
    col = np.array(_HEADING_COLUMNS)
    alpha = np.zeros(M)
    dalpha = np.zeros((M, P))
    pi = np.zeros(M)
    dpi = np.zeros((M, P))
    p = np.ones(M)
    dp = np.zeros((M, P))
    dL = np.zeros(P)
    ds_in = np.zeros(P)
    k_max = 1
    for t in range(T):
        k_max = max(k_max, obj_ptr[t + 1] - obj_ptr[t])
    q = np.empty(k_max + 1)
    dq = np.empty((k_max + 1, 3))
    idx = np.empty(k_max + 1, dtype=np.int64)  # the candidates' ids, then none
    Ub = np.empty(A)
    dUb = np.zeros((A, N_HEADING))
    U = np.empty(A)
    raw = np.empty(A)
    dU = np.empty((A, N_HEADING))
    e = np.empty(A)
    e_g = np.empty(A)
    e_s = np.empty(A)
    row = np.empty(P)
    for j in range(P):
        out_grad[j] = 0.0
    total = 0.0
    for t in range(T):
        tr = trial_of[t]
        if t == 0 or tr != trial_of[t - 1]:
            alpha[:] = 0.0
            dalpha[:, :] = 0.0
        a0, a1 = wp_ptr[tr], wp_ptr[tr + 1]
        phi, dphi = path_angle(px[t], pz[t], h[t], wx[a0:a1], wz[a0:a1], wcum[a0:a1], s[t],
                               theta[1])
        ll_speed = speed_logpdf(theta, ell[t], v[t], v2[t], d_end[t], phi, dphi, want_grad,
                                out_grad)
        total += ll_speed
        o0, o1 = obj_ptr[t], obj_ptr[t + 1]
        nc = 0
        while o0 + nc < o1 and obj_kind[o0 + nc] == TARGET:
            idx[nc] = obj_id[o0 + nc]
            nc += 1
        idx[nc] = none
        # the attention's step: the prior of this step's turn
        target_choice(theta, obj_c[o0:o1], nc, radii[TARGET], want_grad, q, dq)
        s_in = attention_prior(theta, alpha, idx, nc, q, none, pi)
        if want_grad:
            sigma = theta[SWITCH]
            carry = sigma * s_in + 1.0 - s_in
            for j in range(P):
                ds_in[j] = 0.0
                for i in range(nc + 1):
                    ds_in[j] += dalpha[idx[i], j]
            dpi[:, :] = 0.0
            for i in range(nc + 1):
                m = idx[i]
                for j in range(P):
                    dpi[m, j] = (1.0 - sigma) * dalpha[m, j] + q[i] * (sigma - 1.0) * ds_in[j]
                dpi[m, SWITCH] += -alpha[m] + q[i] * s_in
                dpi[m, 2] += dq[i, 0] * carry
                dpi[m, 3] += dq[i, 1] * carry
                dpi[m, ATTEND_TEMP] += dq[i, 2] * carry
        # the turn's probability under each attention
        if moving[t]:
            ob = o0 + nc
            if want_grad:
                _utilities_and_grad(theta, grid, theta[15], r[t], phi, dphi, obj_c[ob:o1],
                                    obj_phi[ob:o1], obj_kind[ob:o1], radii, Ub, dUb)
            else:
                heading_utilities(theta, grid, theta[15], r[t], phi, obj_c[ob:o1],
                                  obj_phi[ob:o1], obj_kind[ob:o1], o1 - ob, radii, Ub)
            lapse = lapse_at(theta, ell[t], move_min)
            excess = max(ell[t] - move_min, 0.0)
            beta, log_ratio = inverse_temperature(theta, ell[t])
            for i in range(nc + 1):
                m = idx[i]
                U[:] = Ub
                if want_grad:
                    dU[:, :] = dUb
                if i < nc:
                    target_term(theta, grid, theta[15], obj_c[o0 + i], obj_phi[o0 + i],
                                radii[TARGET], want_grad, e, e_g, e_s)
                    for a in range(A):
                        U[a] += theta[2] * e[a]
                        if want_grad:
                            dU[a, 2] += e[a]
                            dU[a, 3] += theta[2] * e_g[a]
                            dU[a, 8] += theta[2] * e_s[a]
                p[m] = _turn_prob(U, act[t], lapse, want_grad, dU, col, row, excess,
                                  theta[16], beta, log_ratio, raw)
                if want_grad:
                    dp[m, :] = row
        else:
            for i in range(nc + 1):
                p[idx[i]] = 1.0
                if want_grad:
                    dp[idx[i], :] = 0.0
        L = 0.0
        for i in range(nc + 1):
            L += pi[idx[i]] * p[idx[i]]
        total += math.log(L)
        if want_grad:
            dL[:] = 0.0
            for i in range(nc + 1):
                m = idx[i]
                for j in range(P):
                    dL[j] += dpi[m, j] * p[m] + pi[m] * dp[m, j]
            for j in range(P):
                out_grad[j] += dL[j] / L
            dalpha[:, :] = 0.0
        alpha[:] = 0.0
        for i in range(nc + 1):
            m = idx[i]
            alpha[m] = pi[m] * p[m] / L
            if want_grad:
                for j in range(P):
                    dalpha[m, j] = (dpi[m, j] * p[m] + pi[m] * dp[m, j]) / L - alpha[m] * dL[j] / L
        if keep_alpha:
            out_alpha[t, :] = alpha
            out_step[t] = ll_speed + math.log(L)
    return total
