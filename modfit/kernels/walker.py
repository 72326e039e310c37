"""Compiled kernels of the modular walker (:mod:`modfit.models.walker`).

One definition of the model serves the likelihood and the simulator: the
geometry (:func:`path_point`, :func:`track_progress`, :func:`objects_in_view`),
the heading utilities (:func:`heading_utilities`) and the speed process
(:func:`speed_mean`) are called both by :func:`walker_loglik` (the recorded
steps, with the exact gradient) and by :func:`walker_walk` (the walker stepped
through a scene). The plain-Python reference is
:mod:`modfit.kernels.reference.walker`; the tests compare the two.

Parameter vector ``theta`` (natural scale), in this order (:data:`PARAMS`)::

    0 w_path      1 lookahead   2 w_target   3 gamma_target  4 w_obstacle
    5 gamma_obstacle  6 kappa   7 rho        8 lapse         9 v_pref
    10 relax      11 momentum   12 stop_dist 13 speed_sd      14 bend_slow
    15 plan_step  16 lapse_scale  17 switch      18 attend_temp  19 temp_power

``switch`` and ``attend_temp`` drive the target module's attention (which
target it pursues, :func:`target_choice`); the likelihood that uses them is
:mod:`modfit.kernels.walker_attention`.

Angles inside the kernels are radians.
"""

from __future__ import annotations

import math

import numpy as np

from modfit.kernels.jit import njit

PARAMS = (
    "w_path", "lookahead", "w_target", "gamma_target", "w_obstacle", "gamma_obstacle",
    "kappa", "rho", "lapse", "v_pref", "relax", "momentum", "stop_dist", "speed_sd",
    "bend_slow", "plan_step", "lapse_scale", "switch", "attend_temp", "temp_power",
)
N_PARAMS = len(PARAMS)
N_HEADING = 9  # dU columns: theta[0:8], then theta[15] (plan_step); theta[8] is the lapse
TARGET, OBSTACLE = 0, 1
TEMP_POWER = 19
STEP_REF = 0.25
"""Step length (m) at which the heading softmax's temperature is 1."""
LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)


@njit(cache=True)
def wrap(a):
    """``a`` (radians) wrapped to ``[-pi, pi)``."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@njit(cache=True)
def path_point(wx, wz, cum, s):
    """The centre-line point at arc length ``s`` (clipped to the path) and its unit tangent.

    Returns
    -------
    (x, z, tx, tz, inside)
        ``inside`` is False where ``s`` was clipped (the point does not move with ``s``).
    """
    n = wx.shape[0]
    total = cum[n - 1]
    inside = True
    if s <= 0.0:
        s = 0.0
        inside = False
    elif s >= total:
        s = total
        inside = False
    i = 0
    while i < n - 2 and cum[i + 1] < s:
        i += 1
    seg = cum[i + 1] - cum[i]
    dx = wx[i + 1] - wx[i]
    dz = wz[i + 1] - wz[i]
    if seg <= 0.0:
        return wx[i], wz[i], 0.0, 0.0, False
    u = (s - cum[i]) / seg
    return wx[i] + u * dx, wz[i] + u * dz, dx / seg, dz / seg, inside


@njit(cache=True)
def _nearest_on_path(wx, wz, cum, x, z, lo, hi):
    """``(squared distance, arc length)`` of the centre-line point nearest to ``(x, z)``
    among arc lengths ``[lo, hi]``."""
    best_d = np.inf
    best_s = lo
    for i in range(wx.shape[0] - 1):
        c0 = cum[i]
        c1 = cum[i + 1]
        seg = c1 - c0
        if c1 < lo or c0 > hi or seg <= 0.0:
            continue
        dx = wx[i + 1] - wx[i]
        dz = wz[i + 1] - wz[i]
        u = ((x - wx[i]) * dx + (z - wz[i]) * dz) / (seg * seg)
        u = min(max(u, max(0.0, (lo - c0) / seg)), min(1.0, (hi - c0) / seg))
        px = wx[i] + u * dx
        pz = wz[i] + u * dz
        d = (x - px) ** 2 + (z - pz) ** 2
        if d < best_d:
            best_d = d
            best_s = c0 + u * seg
    return best_d, best_s


@njit(cache=True)
def track_progress(wx, wz, cum, x, z, s_prev, back, ahead, jump):
    """Forward-only progress along the path, never below ``s_prev``.

    The nearest centre-line point to ``(x, z)`` within arc lengths
    ``[s_prev - back, s_prev + ahead]``; where a point further on is within
    ``jump`` metres of the walker and nearer than the window's by more than
    ``jump`` (the walker cut across a bend and is on the path again), that one.
    """
    d_w, s_w = _nearest_on_path(wx, wz, cum, x, z, s_prev - back, s_prev + ahead)
    if jump > 0.0:
        d_g, s_g = _nearest_on_path(wx, wz, cum, x, z, s_prev + ahead, cum[cum.shape[0] - 1])
        r_g = math.sqrt(d_g)
        if r_g <= jump and r_g + jump < math.sqrt(d_w):
            s_w = s_g
    return max(s_w, s_prev)


@njit(cache=True)
def objects_in_view(x, z, h, objects, alive, fov, view_range, kind, nearest, out_c, out_phi,
                    out_kind, out_idx, n):
    """Append the alive objects within ``fov`` of heading ``h`` and ``view_range`` (centre
    distance) to ``out_*`` from index ``n`` (only the nearest of them with ``nearest``);
    ``out_idx`` gets each one's row in ``objects``. Returns the new count."""
    best = -1
    best_c = np.inf
    best_phi = 0.0
    for k in range(objects.shape[0]):
        if not alive[k]:
            continue
        dx = objects[k, 0] - x
        dz = objects[k, 1] - z
        c = math.sqrt(dx * dx + dz * dz)
        if c > view_range:
            continue
        phi = wrap(math.atan2(dz, dx) - h)
        if abs(phi) > fov:
            continue
        if nearest:
            if c < best_c:
                best = k
                best_c = c
                best_phi = phi
            continue
        out_c[n] = c
        out_phi[n] = phi
        out_kind[n] = kind
        out_idx[n] = k
        n += 1
    if nearest and best >= 0:
        out_c[n] = best_c
        out_phi[n] = best_phi
        out_kind[n] = kind
        out_idx[n] = best
        n += 1
    return n


@njit(cache=True)
def path_angle(x, z, h, wx, wz, cum, s, lookahead):
    """Angle (relative to ``h``) of the look-ahead point ``lookahead`` past progress ``s``,
    and its derivative with respect to ``lookahead``."""
    qx, qz, tx, tz, inside = path_point(wx, wz, cum, s + lookahead)
    dx = qx - x
    dz = qz - z
    r2 = dx * dx + dz * dz
    phi = wrap(math.atan2(dz, dx) - h)
    dphi = 0.0
    if inside and r2 > 1e-12:
        dphi = (dx * tz - dz * tx) / r2
    return phi, dphi


@njit(cache=True)
def obstacle_gap(c, cq, step):
    """Closest approach to an obstacle's centre of a straight move of length ``step``, and its
    derivative in ``step``.

    The obstacle is at centre distance ``c``; ``cq`` is the cosine of the angle between the
    move and the obstacle's direction. The move's closest point is its start when the
    obstacle is behind (``c cq <= 0``), the foot of the perpendicular when that lies on the
    move (``c cq < step``: the distance ``c |sin|``), else its end (law of cosines).
    """
    t = c * cq
    if t <= 0.0:
        return c, 0.0
    if t < step:
        return math.sqrt(max(c * c - t * t, 0.0)), 0.0
    root = math.sqrt(max(c * c + step * step - 2.0 * c * step * cq, 0.0))
    return root, ((step - t) / root if root > 0.0 else 0.0)


@njit(cache=True)
def heading_utilities(theta, grid, step, r, phi_path, obj_c, obj_phi, obj_kind, n_obj,
                      radii, out_u):
    """Utility of each candidate turn ``grid[a]`` (radians, relative to the heading).

    ``U(a) = w_path cos(a - phi_path) + kappa cos(a - rho r)
    + sum_k u_k w_k gamma_k ** d_k(a)``, ``u = +1`` for targets and ``-1`` for
    obstacles, over a planned move of length ``step`` (the planning step,
    ``plan_step``) in direction ``a``. For a target ``d_k(a)`` is the edge
    distance from the move's end (law of cosines, floored at 0: reaching the disc
    is worth the most); for an obstacle it is the move's closest approach to the
    centre (:func:`obstacle_gap`) minus the radius, not floored: the further a move
    cuts into the disc, the more it costs.
    """
    w_path = theta[0]
    kappa = theta[6]
    lg_t = math.log(theta[3])
    lg_o = math.log(theta[5])
    # cos(a - b) by angle addition: one cos and one sin per candidate turn
    cp, sp = math.cos(phi_path), math.sin(phi_path)
    rr = theta[7] * r
    ck, sk = math.cos(rr), math.sin(rr)
    for a in range(grid.shape[0]):
        cg, sg = math.cos(grid[a]), math.sin(grid[a])
        u = w_path * (cg * cp + sg * sp) + kappa * (cg * ck + sg * sk)
        for k in range(n_obj):
            c = obj_c[k]
            cq = cg * math.cos(obj_phi[k]) + sg * math.sin(obj_phi[k])
            if obj_kind[k] == TARGET:
                d2 = c * c + step * step - 2.0 * c * step * cq
                d = max(math.sqrt(max(d2, 0.0)) - radii[TARGET], 0.0)
                u += theta[2] * math.exp(d * lg_t)
            else:
                gap, _ = obstacle_gap(c, cq, step)
                u -= theta[4] * math.exp((gap - radii[OBSTACLE]) * lg_o)
        out_u[a] = u


@njit(cache=True)
def _utilities_and_grad(theta, grid, step, r, phi_path, dphi, obj_c, obj_phi, obj_kind, radii,
                        out_u, out_du):
    """:func:`heading_utilities` and their derivatives ``out_du[A, N_HEADING]`` in one pass."""
    w_path = theta[0]
    kappa = theta[6]
    g_t = theta[3]
    g_o = theta[5]
    lg_t = math.log(g_t)
    lg_o = math.log(g_o)
    n_obj = obj_c.shape[0]
    cp, sp = math.cos(phi_path), math.sin(phi_path)
    rr = theta[7] * r
    ck, sk = math.cos(rr), math.sin(rr)
    co = np.empty(n_obj)
    so = np.empty(n_obj)
    for q in range(n_obj):
        co[q] = math.cos(obj_phi[q])
        so[q] = math.sin(obj_phi[q])
    for a in range(grid.shape[0]):
        cg, sg = math.cos(grid[a]), math.sin(grid[a])
        c_path = cg * cp + sg * sp  # cos(a - phi_path)
        c_turn = cg * ck + sg * sk  # cos(a - rho r)
        u = w_path * c_path + kappa * c_turn
        out_du[a, 0] = c_path
        out_du[a, 1] = w_path * (sg * cp - cg * sp) * dphi
        out_du[a, 6] = c_turn
        out_du[a, 7] = kappa * (sg * ck - cg * sk) * r
        e_t = 0.0
        de_t = 0.0
        e_o = 0.0
        de_o = 0.0
        ds_u = 0.0
        for q in range(n_obj):
            c = obj_c[q]
            cq = cg * co[q] + sg * so[q]
            if obj_kind[q] == TARGET:
                d2 = c * c + step * step - 2.0 * c * step * cq
                root = math.sqrt(max(d2, 0.0))
                d = root - radii[TARGET]
                dd = 0.0
                if d > 0.0 and root > 0.0:
                    dd = (step - c * cq) / root
                else:
                    d = 0.0
            else:
                gap, dd = obstacle_gap(c, cq, step)
                d = gap - radii[OBSTACLE]
            if obj_kind[q] == TARGET:
                e = math.exp(d * lg_t)
                e_t += e
                de_t += d * e
                ds_u += theta[2] * e * lg_t * dd
            else:
                e = math.exp(d * lg_o)
                e_o += e
                de_o += d * e
                ds_u -= theta[4] * e * lg_o * dd
        out_u[a] = u + theta[2] * e_t - theta[4] * e_o
        out_du[a, 2] = e_t
        out_du[a, 3] = theta[2] * de_t / g_t
        out_du[a, 4] = -e_o
        out_du[a, 5] = -theta[4] * de_o / g_o
        out_du[a, 8] = ds_u


@njit(cache=True)
def lapse_at(theta, ell, move_min):
    """The lapse of a step of length ``ell``: ``lapse exp(-(ell - move_min) / lapse_scale)``
    (big unexplained turns are a slow walker's)."""
    return theta[8] * math.exp(-max(ell - move_min, 0.0) / theta[16])


@njit(cache=True)
def inverse_temperature(theta, ell):
    """``((ell / STEP_REF) ** temp_power, log(ell / STEP_REF))``: the heading utilities of a
    step of length ``ell`` are multiplied by the first (the softmax's temperature is
    ``(STEP_REF / ell) ** temp_power``: a longer step turns with less noise)."""
    lr = math.log(max(ell, 1e-6) / STEP_REF)
    return math.exp(theta[TEMP_POWER] * lr), lr


@njit(cache=True, inline="always")
def _exp_shifted(u):
    """``u <- exp(u - max(u))`` in place; returns the sum (the softmax's normaliser)."""
    m = u[0]
    for a in range(1, u.shape[0]):
        m = max(m, u[a])
    z = 0.0
    for a in range(u.shape[0]):
        u[a] = math.exp(u[a] - m)
        z += u[a]
    return z


@njit(cache=True)
def speed_mean(theta, v, v2, d_end, phi_path):
    """Expected next step length: relaxation at rate ``relax`` toward the target speed
    ``v_pref (1 - exp(-d_end / stop_dist)) exp(-bend_slow (1 - cos phi_path))`` (slowing
    to a stop at the path's end and for the bend ahead), plus ``momentum`` times the last
    change of speed."""
    f = (1.0 - math.exp(-max(d_end, 0.0) / theta[12])) * math.exp(
        -theta[14] * (1.0 - math.cos(phi_path)))
    return v + theta[10] * (theta[9] * f - v) + theta[11] * (v - v2)


@njit(cache=True)
def speed_logpdf(theta, ell, v, v2, d_end, phi, dphi, want_grad, out_grad):
    """Log density of the step length ``ell``: Normal around :func:`speed_mean`, sd
    ``speed_sd``; with ``want_grad`` its gradient is added to ``out_grad`` (``dphi``: the
    look-ahead angle's derivative in ``lookahead``)."""
    sd = theta[13]
    mu = speed_mean(theta, v, v2, d_end, phi)
    zres = (ell - mu) / sd
    if want_grad:
        de = max(d_end, 0.0)
        f_e = math.exp(-de / theta[12])
        f_b = math.exp(-theta[14] * (1.0 - math.cos(phi)))
        dmu = zres / sd
        f = (1.0 - f_e) * f_b
        out_grad[9] += dmu * theta[10] * f
        out_grad[10] += dmu * (theta[9] * f - v)
        out_grad[11] += dmu * (v - v2)
        out_grad[12] += dmu * theta[10] * theta[9] * f_b * (-f_e * de / (theta[12] * theta[12]))
        out_grad[13] += (zres * zres - 1.0) / sd
        out_grad[14] += dmu * theta[10] * theta[9] * f * (-(1.0 - math.cos(phi)))
        out_grad[1] += dmu * theta[10] * theta[9] * f * (-theta[14] * math.sin(phi) * dphi)
    return -0.5 * zres * zres - math.log(sd) - LOG_SQRT_2PI


@njit(cache=True)
def target_choice(theta, obj_c, n, radius, want_grad, q, dq):
    """Module activation of the target module: which target (or none) it attends.

    A softmax over the ``n`` candidate targets (centre distances ``obj_c[:n]``)
    and "none": target ``j``'s logit is its value from where the walker stands,
    ``w_target gamma_target ** d_j / attend_temp`` (``d_j`` the edge distance),
    none's is 0. ``q[:n]`` get the targets' probabilities, ``q[n]`` none's; with
    ``want_grad``, ``dq[j, 0:3]`` their derivatives in ``w_target``,
    ``gamma_target`` and ``attend_temp``.
    """
    w, g, tau = theta[2], theta[3], theta[18]
    lg = math.log(g)
    m = 0.0
    for j in range(n):
        d = max(obj_c[j] - radius, 0.0)
        q[j] = w * math.exp(d * lg) / tau
        m = max(m, q[j])
    q[n] = 0.0
    z = 0.0
    for j in range(n + 1):
        x = q[j]
        q[j] = math.exp(x - m)
        z += q[j]
        if want_grad:  # dx_j, before q[j] is normalised
            if j < n:
                d = max(obj_c[j] - radius, 0.0)
                e = math.exp(d * lg)
                dq[j, 0] = e / tau
                dq[j, 1] = w * d * e / (g * tau)
                dq[j, 2] = -x / tau
            else:
                dq[j, 0] = 0.0
                dq[j, 1] = 0.0
                dq[j, 2] = 0.0
    for j in range(n + 1):
        q[j] /= z
    if want_grad:
        for c in range(3):
            mean = 0.0
            for j in range(n + 1):
                mean += q[j] * dq[j, c]
            for j in range(n + 1):
                dq[j, c] = q[j] * (dq[j, c] - mean)


@njit(cache=True)
def target_term(theta, grid, step, c, phi, radius, want_grad, e, e_g, e_s):
    """One target's share of the heading utilities, without its weight: ``e[a] =
    gamma_target ** d(a)``, ``d(a)`` the edge distance to the target (centre distance ``c``,
    bearing ``phi``) after a planning step of length ``step`` in direction ``grid[a]``. With
    ``want_grad``: ``e_g`` and ``e_s``, its derivatives in ``gamma_target`` and the step."""
    g = theta[3]
    lg = math.log(g)
    cphi, sphi = math.cos(phi), math.sin(phi)
    for a in range(grid.shape[0]):
        cq = math.cos(grid[a]) * cphi + math.sin(grid[a]) * sphi
        d2 = c * c + step * step - 2.0 * c * step * cq
        root = math.sqrt(max(d2, 0.0))
        d = root - radius
        dd = 0.0
        if d > 0.0 and root > 0.0:
            dd = (step - c * cq) / root
        else:
            d = 0.0
        x = math.exp(d * lg)
        e[a] = x
        if want_grad:
            e_g[a] = d * x / g
            e_s[a] = x * lg * dd


@njit(cache=True)
def walker_loglik(theta, grid, px, pz, h, r, ell, v, v2, s, d_end, act, moving, trial_of,
                  wp_ptr, wx, wz, wcum, obj_ptr, obj_c, obj_phi, obj_kind, radii, move_min,
                  want_grad, out_grad):
    """Log-likelihood of recorded steps (heading of moving steps, speed of every step).

    With ``want_grad`` the exact gradient with respect to ``theta`` is written
    to ``out_grad[N_PARAMS]``. See :mod:`modfit.models.walker` for the arrays.
    """
    A = grid.shape[0]
    T = px.shape[0]
    U = np.empty(A)
    raw = np.empty(A)
    dU = np.empty((A, N_HEADING))
    mean_dU = np.empty(N_HEADING)
    for j in range(N_PARAMS):
        out_grad[j] = 0.0
    total = 0.0
    look = theta[1]
    for t in range(T):
        tr = trial_of[t]
        a0, a1 = wp_ptr[tr], wp_ptr[tr + 1]
        phi, dphi = path_angle(px[t], pz[t], h[t], wx[a0:a1], wz[a0:a1], wcum[a0:a1], s[t],
                               look)
        total += speed_logpdf(theta, ell[t], v[t], v2[t], d_end[t], phi, dphi, want_grad,
                              out_grad)
        if not moving[t]:
            continue
        o0, o1 = obj_ptr[t], obj_ptr[t + 1]
        if want_grad:
            _utilities_and_grad(theta, grid, theta[15], r[t], phi, dphi, obj_c[o0:o1],
                                obj_phi[o0:o1], obj_kind[o0:o1], radii, U, dU)
        else:
            heading_utilities(theta, grid, theta[15], r[t], phi, obj_c[o0:o1], obj_phi[o0:o1],
                              obj_kind[o0:o1], o1 - o0, radii, U)
        k = act[t]
        beta, log_ratio = inverse_temperature(theta, ell[t])
        for a in range(A):
            raw[a] = U[a]
            U[a] *= beta
        Z = _exp_shifted(U)
        p_k = U[k] / Z
        lapse = lapse_at(theta, ell[t], move_min)
        pm = (1.0 - lapse) * p_k + lapse / A
        total += math.log(pm)
        if not want_grad:
            continue
        for j in range(N_HEADING):
            mean_dU[j] = 0.0
        mean_raw = 0.0
        for a in range(A):
            p_a = U[a] / Z
            mean_raw += p_a * raw[a]
            for j in range(N_HEADING):
                mean_dU[j] += p_a * dU[a, j]
        scale = (1.0 - lapse) * p_k / pm * beta
        for j in range(8):
            out_grad[j] += scale * (dU[k, j] - mean_dU[j])
        out_grad[15] += scale * (dU[k, 8] - mean_dU[8])
        out_grad[TEMP_POWER] += scale * log_ratio * (raw[k] - mean_raw)
        dl = (1.0 / A - p_k) / pm
        excess = max(ell[t] - move_min, 0.0)
        out_grad[8] += dl * math.exp(-excess / theta[16])  # d lapse_t / d lapse
        out_grad[16] += dl * lapse * excess / (theta[16] * theta[16])
    return total


@njit(cache=True)
def _draw(p, n, u):
    """The first index ``k < n`` whose cumulative ``p`` exceeds ``u`` (``n - 1`` if none)."""
    acc = 0.0
    for k in range(n):
        acc += p[k]
        if acc > u:
            return k
    return n - 1


@njit(cache=True)
def attention_prior(theta, alpha, obj_idx, nc, q, none, out):
    """The attention's distribution after one step of its dynamics.

    ``alpha[k]`` is the probability that the target module attended target
    ``k`` (``alpha[none]``: none); the candidates now are ``obj_idx[:nc]`` with
    choice probabilities ``q[:nc]`` (``q[nc]``: none; :func:`target_choice`).
    An attended candidate (or none) is kept with probability ``1 - switch``,
    otherwise chosen again from ``q``; a target no longer a candidate
    (collected, out of view) is always chosen again. Writes ``out``; returns the
    kept share ``S_in`` (the mass on candidates and none before the step).
    """
    sigma = theta[17]
    s_in = alpha[none]
    for i in range(nc):
        s_in += alpha[obj_idx[i]]
    carry = sigma * s_in + 1.0 - s_in
    for k in range(out.shape[0]):
        out[k] = 0.0
    for i in range(nc):
        out[obj_idx[i]] = (1.0 - sigma) * alpha[obj_idx[i]] + q[i] * carry
    out[none] = (1.0 - sigma) * alpha[none] + q[nc] * carry
    return s_in


@njit(cache=True)
def _attended_utilities(theta, grid, Ub, at, obj_c, obj_phi, radius, e, out_u):
    """``out_u``: the utilities ``Ub`` without targets plus candidate target ``at``'s term
    (none for ``at < 0``), ``e`` scratch of the grid's size."""
    out_u[:] = Ub
    if at >= 0:
        # no gradients are asked for, so e also stands in for their buffers
        target_term(theta, grid, theta[15], obj_c[at], obj_phi[at], radius, False, e, e, e)
        for a in range(grid.shape[0]):
            out_u[a] += theta[2] * e[a]


@njit(cache=True)
def walker_walk(theta, grid, x0, z0, h0, h_prev0, v0, v20, s0, targets, obstacles, wx, wz, wcum,
                n_steps, sampled, uniforms, normals, fov, view_range, nearest, radii, back,
                ahead, jump, move_min, heading_min, stop_radius, attend, att0, att_uniforms,
                out_xy, out_h):
    """Walk the walker ``n_steps`` steps from a recorded state through a scene.

    Each step draws (``sampled``) or takes the expectation of (otherwise) the
    next step length from the speed process, then the turn: the softmax over
    ``grid`` of :func:`heading_utilities` at the step length's
    :func:`inverse_temperature` (with the lapse when sampled: the
    turn is drawn by inverse CDF from ``uniforms[t]``), or the circular mean of
    the turn distribution. ``fov[kind]`` is each kind's field of view (radians either
    side of the heading), as ``radii[kind]`` its radius. Targets and obstacles whose disc
    a step touches are gone from then on. With ``stop_radius > 0`` the walk stops once within it
    of the path's last point or once its progress is within it of the path's end; later rows
    of ``out_xy`` repeat the last position.

    With ``attend`` the target module pursues one target at a time (every
    target in view is a candidate; :func:`target_choice`,
    :func:`attention_prior`). ``att0[k]`` is the probability that it attends
    ``targets[k]`` at the start (``att0[-1]``: none; all zeros: a fresh
    choice). Sampled, the start's attention is drawn from ``att0`` by
    ``att_uniforms[0, 2]``, and each step keeps it unless
    ``att_uniforms[t, 0] < switch`` (or it is no longer a candidate), when it
    is drawn again from the choice by ``att_uniforms[t, 1]``. Expected, the
    attention's distribution is carried forward and the turn is the circular
    mean of the mixture of the attended targets' turn distributions.

    Returns
    -------
    (steps taken, targets collected, obstacles touched)
    """
    A = grid.shape[0]
    nt = targets.shape[0]
    no = obstacles.shape[0]
    t_alive = np.ones(nt, dtype=np.bool_)
    o_alive = np.ones(no, dtype=np.bool_)
    obj_c = np.empty(nt + no)
    obj_phi = np.empty(nt + no)
    obj_kind = np.empty(nt + no, dtype=np.int64)
    obj_idx = np.empty(nt + no, dtype=np.int64)
    U = np.empty(A)
    Ub = np.empty(A)
    e = np.empty(A)
    q = np.empty(nt + 1)
    dq = np.empty((0, 3))
    pi = att0.copy()
    pi_new = np.empty(nt + 1)
    att = -1  # sampled attention: a row of targets, nt for none, -1 for a fresh choice
    if attend and sampled:
        tot = 0.0
        for k in range(nt + 1):
            tot += att0[k]
        if tot > 0.0:
            att = _draw(att0, nt + 1, att_uniforms[0, 2] * tot)
    n_w = wx.shape[0]
    ex, ez = wx[n_w - 1], wz[n_w - 1]
    total_len = wcum[n_w - 1]
    x, z, h, h_prev, v, v2, s = x0, z0, h0, h_prev0, v0, v20, s0
    out_xy[0, 0] = x
    out_xy[0, 1] = z
    out_h[0] = h
    taken = 0
    n_t = 0
    n_o = 0
    for t in range(n_steps):
        if stop_radius > 0.0 and (math.hypot(x - ex, z - ez) <= stop_radius
                                  or s >= total_len - stop_radius):
            break
        phi, _ = path_angle(x, z, h, wx, wz, wcum, s, theta[1])
        mu = speed_mean(theta, v, v2, total_len - s, phi)
        ell = mu + theta[13] * normals[t] if sampled else mu
        ell = max(ell, 0.0)
        r = wrap(h - h_prev)
        beta, _ = inverse_temperature(theta, ell)
        nc = objects_in_view(x, z, h, targets, t_alive, fov[TARGET], view_range, TARGET,
                             nearest and not attend, obj_c, obj_phi, obj_kind, obj_idx, 0)
        n = objects_in_view(x, z, h, obstacles, o_alive, fov[OBSTACLE], view_range, OBSTACLE,
                            nearest, obj_c, obj_phi, obj_kind, obj_idx, nc)
        if attend:
            heading_utilities(theta, grid, theta[15], r, phi, obj_c[nc:n], obj_phi[nc:n],
                              obj_kind[nc:n], n - nc, radii, Ub)
            target_choice(theta, obj_c, nc, radii[TARGET], False, q, dq)
        else:
            heading_utilities(theta, grid, theta[15], r, phi, obj_c, obj_phi, obj_kind, n,
                              radii, U)
        if attend and not sampled:
            attention_prior(theta, pi, obj_idx, nc, q, nt, pi_new)
            pi[:] = pi_new
            cx = 0.0
            sx = 0.0
            for i in range(nc + 1):
                wgt = pi[obj_idx[i]] if i < nc else pi[nt]
                if wgt <= 0.0:
                    continue
                _attended_utilities(theta, grid, Ub, i if i < nc else -1, obj_c, obj_phi,
                                    radii[TARGET], e, U)
                for a in range(A):
                    U[a] *= beta
                Z = _exp_shifted(U)
                for a in range(A):
                    cx += wgt * U[a] / Z * math.cos(grid[a])
                    sx += wgt * U[a] / Z * math.sin(grid[a])
            turn = math.atan2(sx, cx)
        else:
            if attend:
                keep = att == nt
                at = -1  # the attended target's place among the candidates
                for i in range(nc):
                    if obj_idx[i] == att:
                        keep = True
                        at = i
                if not keep or att_uniforms[t, 0] < theta[17]:
                    pick = _draw(q, nc + 1, att_uniforms[t, 1])
                    at = pick if pick < nc else -1
                    att = obj_idx[pick] if pick < nc else nt
                _attended_utilities(theta, grid, Ub, at, obj_c, obj_phi, radii[TARGET], e, U)
            for a in range(A):
                U[a] *= beta
            Z = _exp_shifted(U)
            if sampled:
                u = uniforms[t]
                lapse = lapse_at(theta, ell, move_min)
                if u < lapse:
                    k = min(int(u / lapse * A), A - 1)
                else:
                    target = (u - lapse) / (1.0 - lapse) * Z
                    k = A - 1
                    acc = 0.0
                    for a in range(A):
                        acc += U[a]
                        if acc > target:
                            k = a
                            break
                turn = grid[k]
            else:
                cx = 0.0
                sx = 0.0
                for a in range(A):
                    cx += U[a] * math.cos(grid[a])
                    sx += U[a] * math.sin(grid[a])
                turn = math.atan2(sx, cx)
        d = wrap(h + turn)
        h_prev = h
        if ell >= heading_min:  # as the recordings' headings: a shorter move keeps it
            h = d
        nx = x + ell * math.cos(d)
        nz = z + ell * math.sin(d)
        n_t += _touch(x, z, nx, nz, targets, t_alive, radii[TARGET])
        n_o += _touch(x, z, nx, nz, obstacles, o_alive, radii[OBSTACLE])
        x, z = nx, nz
        v2 = v
        v = ell
        s = track_progress(wx, wz, wcum, x, z, s, back, ahead, jump)
        taken += 1
        out_xy[t + 1, 0] = x
        out_xy[t + 1, 1] = z
        out_h[t + 1] = h
    for t in range(taken + 1, n_steps + 1):
        out_xy[t, 0] = x
        out_xy[t, 1] = z
        out_h[t] = h
    return taken, n_t, n_o


@njit(cache=True)
def _touch(x0, z0, x1, z1, objects, alive, radius):
    """Mark the alive objects whose disc the segment touches as gone; return how many."""
    dx = x1 - x0
    dz = z1 - z0
    L2 = dx * dx + dz * dz
    hit = 0
    for k in range(objects.shape[0]):
        if not alive[k]:
            continue
        u = 0.0
        if L2 > 0.0:
            u = min(max(((objects[k, 0] - x0) * dx + (objects[k, 1] - z0) * dz) / L2, 0.0), 1.0)
        qx = x0 + u * dx - objects[k, 0]
        qz = z0 + u * dz - objects[k, 1]
        if qx * qx + qz * qz <= radius * radius:
            alive[k] = False
            hit += 1
    return hit
