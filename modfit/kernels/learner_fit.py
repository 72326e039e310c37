"""Every optimiser start of a learner's fit in one compiled call.

scipy's L-BFGS-B drives its iterations from Python, about 20 us of Python
per evaluation; a bandit subject's compiled likelihood and gradient cost
about 6 us. Here the optimiser and the likelihood are both compiled, so all
starts of a subject run without returning to Python.

The optimiser is a projected L-BFGS (Nocedal & Wright 2006, algorithms 7.4
and 3.1) in the transformed space of :mod:`modfit.fitting.transforms`, on
the box ``z_lo <= z <= z_hi``:

- **direction**: the two-loop recursion over the last ``MEMORY`` pairs
  ``(s, y)``, scaled by ``s'y / y'y``, applied to the projected gradient
  (zero where a coordinate sits on a bound and the gradient pushes outward);
  those coordinates do not move. A direction that is not downhill resets
  the memory to steepest descent.
- **step**: backtracking along the projected path from ``t = 1`` (the first
  iteration from ``min(1, 1 / |d|)``, as L-BFGS-B), Armijo's sufficient
  decrease with ``C1``; a failed trial moves to the minimiser of the
  quadratic through ``f(0)``, the slope and ``f(t)``, kept within
  ``[0.1 t, 0.5 t]``; a non-finite value cuts ``t`` tenfold.
- **memory**: a pair is kept when ``s'y > CURVATURE * y'y``.
- **stops**: ``max |projected gradient| <= gtol``; the relative reduction
  ``(f_old - f) / max(|f_old|, |f|, 1) <= ftol`` (L-BFGS-B's ``factr``
  test) on a step from a fresh memory (a stall with memory first clears
  it: along a flat ridge old pairs give short steps); ``maxiter``
  iterations; a line search that fails ``MAX_TRIALS`` times.

The objective is ``-loglik(x(z))`` of one of the learner kernels (``code``:
:data:`KERNEL_MYOPIC`, :data:`KERNEL_REPLAY` or the bandit variants'
:data:`KERNEL_VARIANT`, which share one signature)
with the chain rule ``dx/dz`` applied once per evaluation, minus the log
prior: the group's Gaussian on ``z`` in EM's E-step, natural-scale priors
with the transform's log-Jacobian in MAP fits. The plain-Python
reference is :mod:`modfit.kernels.reference.learner_fit`; the tests compare
the two iterate for iterate.
"""

from __future__ import annotations

import math

import numpy as np

from modfit.kernels import agent_myopic
from modfit.kernels.agent_grad import replay_loglik_grad
from modfit.kernels.bandit_variants import variant_loglik_grad
from modfit.kernels.jit import njit

#: Which kernel the objective calls (``KERNEL_VARIANT``: the bandit variants').
KERNEL_MYOPIC, KERNEL_REPLAY, KERNEL_VARIANT = 0, 1, 2
#: Transform kinds (:mod:`modfit.fitting.transforms`): two bounds, lower, upper, none.
BOTH, LOWER, UPPER, NONE = 0, 1, 2, 3
#: The prior term's kind (``prior[0, 0]``).
PRIOR_GAUSSIAN, PRIOR_NATURAL = 1.0, 2.0

#: Pairs ``(s, y)`` kept (L-BFGS-B's ``maxcor`` default).
MEMORY = 10
#: Armijo's constant.
C1 = 1e-4
#: A pair is kept when ``s'y > CURVATURE * y'y``.
CURVATURE = 1e-10
#: Line-search trials before it gives up.
MAX_TRIALS = 40
#: Above this ``exp`` overflows (as ``transforms._EXP_MAX``).
EXP_MAX = 709.0

#: How a start ended.
CONVERGED_GTOL, CONVERGED_FTOL, MAXITER, LINE_SEARCH, START_IMPOSSIBLE, BAD_GRADIENT = range(6)


@njit(cache=True, nogil=True)
def to_natural(z, kinds, t_lo, t_hi, x, dx_dz):
    """``x(z)`` and ``dx/dz`` elementwise, exactly as ``Transform.natural_and_dx_dz``."""
    for i in range(z.shape[0]):
        zi, kind, lo, hi = z[i], kinds[i], t_lo[i], t_hi[i]
        if kind == BOTH:
            e = math.exp(-abs(zi))
            s = 1.0 / (1.0 + e) if zi >= 0 else e / (1.0 + e)
            x[i] = min(lo + (hi - lo) * s, hi)
            dx_dz[i] = (hi - lo) * s * (1.0 - s)
        elif kind == NONE:
            x[i] = zi
            dx_dz[i] = 1.0
        else:
            e = math.inf if zi >= EXP_MAX else math.exp(zi)
            if kind == LOWER:
                x[i] = lo + e
                dx_dz[i] = e
            else:
                x[i] = hi - e
                dx_dz[i] = -e


@njit(cache=True, nogil=True, inline="always")
def _gaussian_prior(prior, z, g_out):
    """``-log N(z; mu, P^-1)`` (rows: header, mean, precision, constant); adds its gradient."""
    k = z.shape[0]
    quad = 0.0
    for i in range(k):
        row = 0.0
        for j in range(k):
            row += prior[2 + i, j] * (z[j] - prior[1, j])
        g_out[i] += row
        quad += (z[i] - prior[1, i]) * row
    return 0.5 * quad - prior[k + 2, 0]


@njit(cache=True, nogil=True, inline="always")
def _natural_prior(prior, z, kinds, t_lo, t_hi, x, dx_dz, g_out):
    """``-(sum_i log p_i(x_i) + log|dx_i/dz_i|)`` of natural-scale priors; adds its gradient.

    Row ``1 + i`` holds prior ``i`` as ``log p(x) = c + A x + B x^2 + C log x
    + D log(1 - x) + E (log x)^2`` on ``[lo, hi]`` (columns ``A B C D E c lo
    hi``), which every family of :mod:`modfit.models.priors` is; outside
    ``[lo, hi]`` the density is 0 and the point impossible.
    """
    f = 0.0
    for i in range(z.shape[0]):
        A, B, C, D, E = prior[1 + i, 0], prior[1 + i, 1], prior[1 + i, 2], prior[1 + i, 3], \
            prior[1 + i, 4]
        xi = x[i]
        if not (prior[1 + i, 6] <= xi <= prior[1 + i, 7]):
            return math.inf
        lp = prior[1 + i, 5] + A * xi + B * xi * xi
        dlp = A + 2.0 * B * xi
        if C != 0.0 or E != 0.0:
            lx = math.log(xi)
            lp += C * lx + E * lx * lx
            dlp += (C + 2.0 * E * lx) / xi
        if D != 0.0:
            lp += D * math.log1p(-xi)
            dlp -= D / (1.0 - xi)
        zi = z[i]
        if kinds[i] == BOTH:  # log(hi - lo) - softplus(z) - softplus(-z)
            e = math.exp(-abs(zi))
            lp += math.log(t_hi[i] - t_lo[i]) - 2.0 * (max(zi, 0.0) + math.log1p(e)) + zi
            s = 1.0 / (1.0 + e) if zi >= 0 else e / (1.0 + e)
            dlj = 1.0 - 2.0 * s
        elif kinds[i] == NONE:
            dlj = 0.0
        else:
            lp += zi
            dlj = 1.0
        f -= lp
        g_out[i] -= dlp * dx_dz[i] + dlj
    return f


@njit(cache=True, nogil=True, inline="always")
def _objective(kernel, z, kinds, t_lo, t_hi, theta, which, layout, base, dims, steps, rewards,
               prior, scratch, g_out, k_size):
    """``-loglik(x(z)) - logprior(z)`` and its gradient in ``z`` (into ``g_out``).

    Returns ``inf`` where the model is impossible. ``theta`` holds the held
    parameters; its free entries (``which``) are overwritten. ``prior`` is
    empty (shape ``(0, 1)``) for none; otherwise ``prior[0, 0]`` says which
    (:data:`PRIOR_GAUSSIAN`: a Gaussian on ``z``, the group prior of EM's
    E-step, with its mean in row 1, its precision in rows ``2..k+1`` and its
    log normalising constant at ``[k + 2, 0]``; :data:`PRIOR_NATURAL`:
    natural-scale priors plus the transform's log-Jacobian, MAP, one row per
    parameter as :func:`_natural_prior` reads them). ``scratch`` is ``(3,
    k)``: ``x``, ``dx/dz`` and the kernel's gradient.
    """
    x, dx_dz, g_x = scratch[0], scratch[1], scratch[2]
    to_natural(z, kinds, t_lo, t_hi, x, dx_dz)
    for i in range(z.shape[0]):
        theta[which[i]] = x[i]
    ll = kernel(theta, which, layout, base, dims, steps, rewards, np.empty(0), g_x, k_size)
    k = z.shape[0]
    for i in range(k):
        g_out[i] = -g_x[i] * dx_dz[i]
    if not math.isfinite(ll):
        return math.inf
    f = -ll
    if prior.shape[0] > 0:
        if prior[0, 0] == PRIOR_GAUSSIAN:
            f += _gaussian_prior(prior, z, g_out)
        else:
            f += _natural_prior(prior, z, kinds, t_lo, t_hi, x, dx_dz, g_out)
    return f if math.isfinite(f) else math.inf


@njit(cache=True, nogil=True, inline="always")
def _project(z, g, z_lo, z_hi, pg):
    """The projected gradient into ``pg``; return its largest magnitude."""
    top = 0.0
    for i in range(z.shape[0]):
        out = (z[i] <= z_lo[i] and g[i] > 0.0) or (z[i] >= z_hi[i] and g[i] < 0.0)
        pg[i] = 0.0 if out else g[i]
        top = max(top, abs(pg[i]))
    return top


@njit(cache=True, nogil=True, inline="always")
def _direction(pg, S, Y, rho, n_pairs, newest, alpha, d):
    """``d = -H pg`` by the two-loop recursion; zero where ``pg`` is zero."""
    k = pg.shape[0]
    for i in range(k):
        d[i] = pg[i]
    m = S.shape[0]
    for back in range(n_pairs):
        j = (newest - back) % m
        a = rho[j] * np.dot(S[j], d)
        alpha[j] = a
        for i in range(k):
            d[i] -= a * Y[j, i]
    if n_pairs > 0:
        j = newest % m
        scale = np.dot(S[j], Y[j]) / np.dot(Y[j], Y[j])
        for i in range(k):
            d[i] *= scale
    for back in range(n_pairs - 1, -1, -1):
        j = (newest - back) % m
        b = rho[j] * np.dot(Y[j], d)
        for i in range(k):
            d[i] += (alpha[j] - b) * S[j, i]
    for i in range(k):
        d[i] = 0.0 if pg[i] == 0.0 else -d[i]


@njit(cache=True, nogil=True, inline="always")
def _minimize_start(kernel, z0, kinds, t_lo, t_hi, z_lo, z_hi, theta, which, layout, base, dims,
                   steps, rewards, prior, ftol, gtol, maxiter, z_out, g_out, k_size):
    """One start: minimise from ``z0``; the end point into ``z_out``, its gradient ``g_out``.

    Returns ``(f, status, evaluations, iterations)``.
    """
    k = z0.shape[0]
    S, Y = np.zeros((MEMORY, k)), np.zeros((MEMORY, k))
    rho, alpha = np.zeros(MEMORY), np.zeros(MEMORY)
    scratch = np.empty((3, k))
    z, g = z_out, g_out
    pg, d, zt, gt = np.empty(k), np.empty(k), np.empty(k), np.empty(k)
    dz, dg = np.empty(k), np.empty(k)
    for i in range(k):
        z[i] = min(max(z0[i], z_lo[i]), z_hi[i])
    f = _objective(kernel, z, kinds, t_lo, t_hi, theta, which, layout, base, dims, steps, rewards,
                  prior, scratch, g, k_size)
    n_eval = 1
    if not math.isfinite(f):
        return f, START_IMPOSSIBLE, n_eval, 0
    n_pairs, newest, fresh = 0, -1, False
    for it in range(maxiter):
        for i in range(k):
            if not math.isfinite(g[i]):
                return f, BAD_GRADIENT, n_eval, it
        if _project(z, g, z_lo, z_hi, pg) <= gtol:
            return f, CONVERGED_GTOL, n_eval, it
        _direction(pg, S, Y, rho, n_pairs, newest, alpha, d)
        if np.dot(d, pg) >= 0.0:
            n_pairs = 0
            for i in range(k):
                d[i] = -pg[i]
        t = 1.0
        if it == 0:
            t = min(1.0, 1.0 / math.sqrt(np.dot(d, d)))
        accepted = False
        ft = math.inf
        for _ in range(MAX_TRIALS):
            for i in range(k):
                zt[i] = min(max(z[i] + t * d[i], z_lo[i]), z_hi[i])
            ft = _objective(kernel, zt, kinds, t_lo, t_hi, theta, which, layout, base, dims, steps,
                           rewards, prior, scratch, gt, k_size)
            n_eval += 1
            for i in range(k):
                dz[i] = zt[i] - z[i]
            slope = np.dot(g, dz)
            if math.isfinite(ft) and ft <= f + C1 * slope:
                accepted = True
                break
            if not math.isfinite(ft):
                t *= 0.1
            else:
                curv = ft - f - slope
                t_new = 0.5 * t if curv <= 0.0 else -0.5 * slope * t / curv
                t = min(max(t_new, 0.1 * t), 0.5 * t)
        if not accepted:
            return f, LINE_SEARCH, n_eval, it
        for i in range(k):
            dz[i] = zt[i] - z[i]
            dg[i] = gt[i] - g[i]
        sy, yy = np.dot(dz, dg), np.dot(dg, dg)
        if sy > CURVATURE * yy and yy > 0.0:
            newest = (newest + 1) % MEMORY
            for i in range(k):
                S[newest, i] = dz[i]
                Y[newest, i] = dg[i]
            rho[newest] = 1.0 / sy
            n_pairs = min(n_pairs + 1, MEMORY)
        reduction = f - ft
        f_old = f
        f = ft
        for i in range(k):
            z[i] = zt[i]
            g[i] = gt[i]
        if reduction > ftol * max(abs(f_old), abs(f), 1.0):
            fresh = False
        elif fresh or n_pairs == 0:
            for i in range(k):
                if not math.isfinite(g[i]):
                    return f, BAD_GRADIENT, n_eval, it + 1
            return f, CONVERGED_FTOL, n_eval, it + 1
        else:  # confirm the stall from a fresh memory (a flat ridge stalls a stale one)
            n_pairs, fresh = 0, True
    return f, MAXITER, n_eval, maxiter


@njit(cache=True, nogil=True, inline="always")
def _minimize_starts(kernel, Z0, kinds, t_lo, t_hi, z_lo, z_hi, theta, which, layout, base, dims,
                     steps, rewards, prior, ftol, gtol, maxiter, Z_out, G_out, f_out, status_out,
                     evals_out, iters_out, k_size):
    for r in range(Z0.shape[0]):
        f, status, n_eval, n_iter = _minimize_start(
            kernel, Z0[r], kinds, t_lo, t_hi, z_lo, z_hi, theta, which, layout, base, dims, steps,
            rewards, prior, ftol, gtol, maxiter, Z_out[r], G_out[r], k_size,
        )
        f_out[r] = f
        status_out[r] = status
        evals_out[r] = n_eval
        iters_out[r] = n_iter


@njit(cache=True, nogil=True, inline="always")
def _replay_kernel(theta, which, layout, base, dims, steps, rewards, logp_out, grad_out, k_size):
    """``replay_loglik_grad`` with the myopic kernel's signature (it has no sized copies)."""
    return replay_loglik_grad(theta, which, layout, base, dims, steps, rewards, logp_out, grad_out)


# One compiled entry point per kernel: the generic code above is inlined into
# each, so a first run compiles only the kernel it uses, and all are cached.
# ``k_size`` (see agent_myopic.k_size_for) gives one copy per number of free
# parameters, compiled when first used.
@njit(cache=True, nogil=True)
def _starts_two_choice(Z0, kinds, t_lo, t_hi, z_lo, z_hi, theta, which, layout, base, dims,
                       steps, rewards, prior, ftol, gtol, maxiter, Z_out, G_out, f_out,
                       status_out, evals_out, iters_out, k_size):
    _minimize_starts(agent_myopic.two_choice_loglik_grad, Z0, kinds, t_lo, t_hi,
                     z_lo, z_hi, theta, which, layout, base, dims, steps, rewards, prior, ftol,
                     gtol, maxiter, Z_out, G_out, f_out, status_out, evals_out, iters_out, k_size)


@njit(cache=True, nogil=True)
def _starts_rows(Z0, kinds, t_lo, t_hi, z_lo, z_hi, theta, which, layout, base, dims, steps,
                 rewards, prior, ftol, gtol, maxiter, Z_out, G_out, f_out, status_out,
                 evals_out, iters_out, k_size):
    _minimize_starts(agent_myopic.rows_loglik_grad, Z0, kinds, t_lo, t_hi, z_lo,
                     z_hi, theta, which, layout, base, dims, steps, rewards, prior, ftol, gtol,
                     maxiter, Z_out, G_out, f_out, status_out, evals_out, iters_out, k_size)


@njit(cache=True, nogil=True)
def _starts_table(Z0, kinds, t_lo, t_hi, z_lo, z_hi, theta, which, layout, base, dims, steps,
                  rewards, prior, ftol, gtol, maxiter, Z_out, G_out, f_out, status_out,
                  evals_out, iters_out, k_size):
    _minimize_starts(agent_myopic.table_loglik_grad, Z0, kinds, t_lo, t_hi, z_lo,
                     z_hi, theta, which, layout, base, dims, steps, rewards, prior, ftol, gtol,
                     maxiter, Z_out, G_out, f_out, status_out, evals_out, iters_out, k_size)


@njit(cache=True, nogil=True)
def _starts_replay(Z0, kinds, t_lo, t_hi, z_lo, z_hi, theta, which, layout, base, dims, steps,
                   rewards, prior, ftol, gtol, maxiter, Z_out, G_out, f_out, status_out,
                   evals_out, iters_out, k_size):
    _minimize_starts(_replay_kernel, Z0, kinds, t_lo, t_hi, z_lo, z_hi, theta, which, layout,
                     base, dims, steps, rewards, prior, ftol, gtol, maxiter, Z_out, G_out, f_out,
                     status_out, evals_out, iters_out, k_size)


@njit(cache=True, nogil=True)
def _starts_variant(Z0, kinds, t_lo, t_hi, z_lo, z_hi, theta, which, layout, base, dims, steps,
                    rewards, prior, ftol, gtol, maxiter, Z_out, G_out, f_out, status_out,
                    evals_out, iters_out, k_size):
    _minimize_starts(variant_loglik_grad, Z0, kinds, t_lo, t_hi, z_lo, z_hi, theta, which,
                     layout, base, dims, steps, rewards, prior, ftol, gtol, maxiter, Z_out, G_out,
                     f_out, status_out, evals_out, iters_out, k_size)


@njit(cache=True, nogil=True)
def _objective_two_choice(z, kinds, t_lo, t_hi, theta, which, layout, base, dims, steps,
                          rewards, prior, scratch, g_out, k_size):
    return _objective(agent_myopic.two_choice_loglik_grad, z, kinds, t_lo, t_hi,
                      theta, which, layout, base, dims, steps, rewards, prior, scratch, g_out,
                      k_size)


@njit(cache=True, nogil=True)
def _objective_rows(z, kinds, t_lo, t_hi, theta, which, layout, base, dims, steps, rewards,
                    prior, scratch, g_out, k_size):
    return _objective(agent_myopic.rows_loglik_grad, z, kinds, t_lo, t_hi, theta,
                      which, layout, base, dims, steps, rewards, prior, scratch, g_out, k_size)


@njit(cache=True, nogil=True)
def _objective_table(z, kinds, t_lo, t_hi, theta, which, layout, base, dims, steps, rewards,
                     prior, scratch, g_out, k_size):
    return _objective(agent_myopic.table_loglik_grad, z, kinds, t_lo, t_hi, theta,
                      which, layout, base, dims, steps, rewards, prior, scratch, g_out, k_size)


@njit(cache=True, nogil=True)
def _objective_replay(z, kinds, t_lo, t_hi, theta, which, layout, base, dims, steps, rewards,
                      prior, scratch, g_out, k_size):
    return _objective(_replay_kernel, z, kinds, t_lo, t_hi, theta, which, layout, base, dims,
                      steps, rewards, prior, scratch, g_out, k_size)


@njit(cache=True, nogil=True)
def _objective_variant(z, kinds, t_lo, t_hi, theta, which, layout, base, dims, steps, rewards,
                       prior, scratch, g_out, k_size):
    return _objective(variant_loglik_grad, z, kinds, t_lo, t_hi, theta, which, layout, base,
                      dims, steps, rewards, prior, scratch, g_out, k_size)


#: The entry points of each myopic variant (agent_myopic.myopic_variant's order).
_STARTS_MYOPIC = (_starts_two_choice, _starts_rows, _starts_table)
_OBJECTIVES_MYOPIC = (_objective_two_choice, _objective_rows, _objective_table)


def minimize_starts(code, Z0, kinds, t_lo, t_hi, z_lo, z_hi, theta, which, layout, base, dims,
                    steps, rewards, prior, ftol, gtol, maxiter, Z_out, G_out, f_out, status_out,
                    evals_out, iters_out):
    """Minimise from each row of ``Z0``; results row by row into the ``*_out`` arrays.

    ``code`` picks the kernel (:data:`KERNEL_MYOPIC`, :data:`KERNEL_REPLAY`,
    :data:`KERNEL_VARIANT`);
    each row ends as ``_minimize_start`` says: its point and gradient in
    ``Z_out``/``G_out``, the objective, the status (``CONVERGED_GTOL`` ...),
    the evaluations and the iterations.
    """
    run, k_size = _entry(code, _STARTS_MYOPIC, (_starts_replay, _starts_variant), which, dims,
                         steps)
    run(Z0, kinds, t_lo, t_hi, z_lo, z_hi, theta, which, layout, base, dims, steps, rewards,
        prior, ftol, gtol, maxiter, Z_out, G_out, f_out, status_out, evals_out, iters_out, k_size)


def objective(code, z, kinds, t_lo, t_hi, theta, which, layout, base, dims, steps, rewards,
              prior, scratch, g_out):
    """The objective the optimiser minimises, at one point (see ``_objective``)."""
    run, k_size = _entry(code, _OBJECTIVES_MYOPIC, (_objective_replay, _objective_variant),
                         which, dims, steps)
    return run(z, kinds, t_lo, t_hi, theta, which, layout, base, dims, steps, rewards, prior,
               scratch, g_out, k_size)


def _entry(code, myopic, replay, which, dims, steps):
    """The entry point for ``code`` and the data, and its ``k_size`` (``replay``: the replay
    kernel's and the bandit variants' entry points, which have one each)."""
    if code == KERNEL_MYOPIC:
        variant = agent_myopic.myopic_variant(dims, (steps.shape[1] - 1) // 2)
        return myopic[variant], agent_myopic.k_size_for(len(which))
    if code == KERNEL_VARIANT:
        return replay[1], 0
    return replay[0], ()
