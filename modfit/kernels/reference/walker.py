"""Plain-Python reference of :mod:`modfit.kernels.walker`, written as the model's equations.

Each function has the compiled one's name and arguments (``objects_in_view``
returns lists instead of filling buffers; ``heading_utilities`` returns the
utilities; ``walker_loglik`` returns the value only). Angles are radians;
``theta`` is the natural-scale parameter vector in the order of
``modfit.kernels.walker.PARAMS``. The equations are those of
:mod:`modfit.models.walker`'s docstring; nothing here calls the compiled kernels.
"""

from __future__ import annotations

import math

import numpy as np

TARGET, OBSTACLE = 0, 1
"""Object kinds (indices into ``radii``), as in the compiled kernels."""

(W_PATH, LOOKAHEAD, W_TARGET, GAMMA_TARGET, W_OBSTACLE, GAMMA_OBSTACLE, KAPPA, RHO, LAPSE,
 V_PREF, RELAX, MOMENTUM, STOP_DIST, SPEED_SD, BEND_SLOW, PLAN_STEP, LAPSE_SCALE, SWITCH,
 ATTEND_TEMP, TEMP_POWER) = range(20)
STEP_REF = 0.25


def wrap(a: float) -> float:
    """``a`` minus the multiple of ``2 pi`` that puts it in ``[-pi, pi)``."""
    return a - 2.0 * math.pi * math.floor((a + math.pi) / (2.0 * math.pi))


# -- geometry ------------------------------------------------------------------------------
def _segments(wx, wz, cum):
    """``(start arc length, end arc length, start point, end point)`` of each segment."""
    return [(float(cum[i]), float(cum[i + 1]), (float(wx[i]), float(wz[i])),
             (float(wx[i + 1]), float(wz[i + 1]))) for i in range(len(wx) - 1)]


def path_point(wx, wz, cum, s):
    """The centre-line point at arc length ``s`` and the unit tangent there.

    ``s`` is clipped to ``[0, L]``; ``inside`` is ``0 < s < L`` (strictly: only
    there does the point move with ``s``). The point lies on the first
    segment with ``c0 <= s <= c1`` (at a waypoint, the segment ending there).
    A zero-length path (or segment holding the point) has tangent ``(0, 0)``.
    """
    total = float(cum[-1])
    inside = 0.0 < s < total
    s = min(max(float(s), 0.0), total)
    for c0, c1, (x0, z0), (x1, z1) in _segments(wx, wz, cum):
        if c0 <= s <= c1:
            if c1 == c0:
                return x0, z0, 0.0, 0.0, False
            u = (s - c0) / (c1 - c0)
            return (x0 + u * (x1 - x0), z0 + u * (z1 - z0), (x1 - x0) / (c1 - c0),
                    (z1 - z0) / (c1 - c0), inside)
    return float(wx[-1]), float(wz[-1]), 0.0, 0.0, False  # a single waypoint


def _nearest_on_segment(x, z, p0, p1, u_lo, u_hi):
    """The point ``p0 + u (p1 - p0)``, ``u`` in ``[u_lo, u_hi]``, nearest to ``(x, z)``."""
    ex, ez = p1[0] - p0[0], p1[1] - p0[1]
    u = ((x - p0[0]) * ex + (z - p0[1]) * ez) / (ex * ex + ez * ez)
    u = min(max(u, u_lo), u_hi)
    return u, math.hypot(x - (p0[0] + u * ex), z - (p0[1] + u * ez))


def _nearest_on_path(wx, wz, cum, x, z, lo, hi):
    """``(distance, arc length)`` of the centre-line point nearest to ``(x, z)`` among those
    with arc length in ``[lo, hi]`` (the earliest on a tie); ``None`` if there is none."""
    best = None
    for c0, c1, p0, p1 in _segments(wx, wz, cum):
        a, b = max(c0, lo), min(c1, hi)  # the part of this segment in [lo, hi]
        if c1 <= c0 or a > b:
            continue
        u, d = _nearest_on_segment(x, z, p0, p1, (a - c0) / (c1 - c0), (b - c0) / (c1 - c0))
        if best is None or d < best[0]:
            best = (d, c0 + u * (c1 - c0))
    return best


def track_progress(wx, wz, cum, x, z, s_prev, back, ahead, jump):
    """Forward-only progress, never below ``s_prev``: the arc length of the centre-line point
    nearest to ``(x, z)`` within ``[s_prev - back, s_prev + ahead]``, unless (``jump > 0``) the
    nearest point further on, in ``[s_prev + ahead, L]``, is within ``jump`` of the walker and
    nearer than the window's by more than ``jump``: then that one. No point in the window
    counts as infinitely far; no point at all keeps ``s_prev``."""
    near = _nearest_on_path(wx, wz, cum, x, z, s_prev - back, s_prev + ahead)
    if jump > 0.0:
        far = _nearest_on_path(wx, wz, cum, x, z, s_prev + ahead, float(cum[-1]))
        if far is not None and far[0] <= jump and (near is None or far[0] + jump < near[0]):
            near = far
    return s_prev if near is None else max(near[1], s_prev)


def objects_in_view(x, z, h, objects, alive, fov, view_range, kind, nearest):
    """The alive objects whose centre is within ``view_range`` and whose bearing relative to
    the heading ``h`` is within ``[-fov, fov]`` (with ``nearest``, only the one of them with
    the smallest centre distance, the first on a tie): lists of centre distance, bearing,
    kind and row in ``objects``."""
    cs, phis, kinds, rows = [], [], [], []
    for k in range(len(objects)):
        if not alive[k]:
            continue
        ox, oz = float(objects[k][0]) - x, float(objects[k][1]) - z
        c = math.hypot(ox, oz)
        phi = wrap(math.atan2(oz, ox) - h)
        if c <= view_range and abs(phi) <= fov:
            cs.append(c)
            phis.append(phi)
            kinds.append(kind)
            rows.append(k)
    if nearest and cs:
        k = cs.index(min(cs))
        return [cs[k]], [phis[k]], [kind], [rows[k]]
    return cs, phis, kinds, rows


def path_angle(x, z, h, wx, wz, cum, s, lookahead):
    """Bearing (relative to ``h``) of the look-ahead point, the centre-line point ``lookahead``
    past progress ``s``, and its derivative in ``lookahead``: the point moves along the unit
    tangent ``t``, so ``d phi = (q - p) x t / |q - p|^2`` (0 where the point is clipped to the
    path's ends, or on the walker)."""
    qx, qz, tx, tz, inside = path_point(wx, wz, cum, s + lookahead)
    dx, dz = qx - x, qz - z
    phi = wrap(math.atan2(dz, dx) - h)
    r2 = dx * dx + dz * dz
    dphi = (dx * tz - dz * tx) / r2 if inside and r2 > 1e-12 else 0.0
    return phi, dphi


# -- the two processes ---------------------------------------------------------------------
def heading_utilities(theta, grid, step, r, phi_path, obj_c, obj_phi, obj_kind, radii):
    """``U(a)`` for each turn ``a`` of ``grid`` (the list of utilities)::

        U(a) = w_path cos(a - phi_path) + kappa cos(a - rho r)
             + sum_targets w_target gamma_target ** d(a) - sum_obstacles w_obstacle
               gamma_obstacle ** d(a)

    over a move of length ``step`` (the planning step, ``plan_step``, in the likelihood
    and the walk) in direction ``a``, in the heading's frame. For a target ``d(a)`` is the
    distance from the move's end point to the target's disc, 0 inside it; for an obstacle
    it is the distance from the move's nearest point (:func:`closest_on_move`) to the
    obstacle's centre minus its radius, negative inside the disc.
    """
    out = []
    for a in grid:
        a = float(a)
        u = (theta[W_PATH] * math.cos(a - phi_path)
             + theta[KAPPA] * math.cos(a - theta[RHO] * r))
        ex, ez = step * math.cos(a), step * math.sin(a)  # where the move ends
        for c, phi, kind in zip(obj_c, obj_phi, obj_kind, strict=True):
            ox, oz = c * math.cos(phi), c * math.sin(phi)
            if kind == TARGET:
                d = max(math.hypot(ox - ex, oz - ez) - radii[kind], 0.0)
                u += theta[W_TARGET] * theta[GAMMA_TARGET] ** d
            else:
                px, pz = closest_on_move(ex, ez, ox, oz)
                d = math.hypot(ox - px, oz - pz) - radii[kind]
                u -= theta[W_OBSTACLE] * theta[GAMMA_OBSTACLE] ** d
        out.append(u)
    return out


def closest_on_move(ex: float, ez: float, ox: float, oz: float) -> tuple[float, float]:
    """The point of the straight move from the origin to ``(ex, ez)`` nearest to ``(ox, oz)``."""
    L2 = ex * ex + ez * ez
    u = 0.0 if L2 == 0.0 else min(max((ox * ex + oz * ez) / L2, 0.0), 1.0)
    return u * ex, u * ez


def speed_mean(theta, v, v2, d_end, phi_path):
    """The expected next step length ``v + relax (v_pref f - v) + momentum (v - v2)``::

        f = (1 - exp(-max(d_end, 0) / stop_dist)) exp(-bend_slow (1 - cos phi_path))
    """
    stop = 1.0 - math.exp(-max(d_end, 0.0) / theta[STOP_DIST])
    bend = math.exp(-theta[BEND_SLOW] * (1.0 - math.cos(phi_path)))
    target = theta[V_PREF] * stop * bend
    return v + theta[RELAX] * (target - v) + theta[MOMENTUM] * (v - v2)


def lapse_at(theta, ell, move_min):
    """The lapse of a step of length ``ell``: ``lapse exp(-max(ell - move_min, 0) /
    lapse_scale)``."""
    return theta[LAPSE] * math.exp(-max(ell - move_min, 0.0) / theta[LAPSE_SCALE])


def inverse_temperature(theta, ell):
    """``(ell / STEP_REF) ** temp_power``, the factor on a step's heading utilities."""
    return (max(ell, 1e-6) / STEP_REF) ** theta[TEMP_POWER]


def tempered(U, beta):
    """The utilities ``U`` times ``beta``."""
    return [beta * u for u in U]


def turn_probabilities(U, lapse):
    """``(1 - lapse) softmax(U) + lapse / A``."""
    m = max(U)
    e = [math.exp(u - m) for u in U]
    Z = sum(e)
    return [(1.0 - lapse) * x / Z + lapse / len(U) for x in e]


def normal_logpdf(x, mu, sd):
    return -0.5 * ((x - mu) / sd) ** 2 - math.log(sd * math.sqrt(2.0 * math.pi))


# -- the likelihood and the walk -----------------------------------------------------------
def walker_loglik(theta, grid, px, pz, h, r, ell, v, v2, s, d_end, act, moving, trial_of,
                  wp_ptr, wx, wz, wcum, obj_ptr, obj_c, obj_phi, obj_kind, radii, move_min):
    """``sum_t log Normal(ell_t; speed_mean_t, speed_sd)`` (``speed_mean`` at step ``t``'s
    look-ahead angle) ``+ sum_{moving t} log[(1 - l_t) softmax(b_t U_t)[act_t] + l_t / A]``
    with ``U_t`` after the planning step, ``b_t = inverse_temperature(ell_t)`` and
    ``l_t = lapse_at(ell_t)``."""
    total = 0.0
    for t in range(len(px)):
        a0, a1 = wp_ptr[trial_of[t]], wp_ptr[trial_of[t] + 1]
        phi, _ = path_angle(px[t], pz[t], h[t], wx[a0:a1], wz[a0:a1], wcum[a0:a1], s[t],
                            theta[LOOKAHEAD])
        mu = speed_mean(theta, v[t], v2[t], d_end[t], phi)
        total += normal_logpdf(ell[t], mu, theta[SPEED_SD])
        if not moving[t]:
            continue
        o0, o1 = obj_ptr[t], obj_ptr[t + 1]
        U = heading_utilities(theta, grid, theta[PLAN_STEP], r[t], phi, obj_c[o0:o1],
                              obj_phi[o0:o1], obj_kind[o0:o1], radii)
        lapse = lapse_at(theta, ell[t], move_min)
        U = tempered(U, inverse_temperature(theta, ell[t]))
        total += math.log(turn_probabilities(U, lapse)[act[t]])
    return total


def touches(p0, p1, centre, radius) -> bool:
    """Whether the segment ``p0 -> p1`` comes within ``radius`` of ``centre``."""
    dx, dz = p1[0] - p0[0], p1[1] - p0[1]
    L2 = dx * dx + dz * dz
    u = 0.0 if L2 == 0.0 else ((centre[0] - p0[0]) * dx + (centre[1] - p0[1]) * dz) / L2
    u = min(max(u, 0.0), 1.0)
    return math.hypot(p0[0] + u * dx - centre[0], p0[1] + u * dz - centre[1]) <= radius


def sample_turn(U, lapse, u):
    """The turn index drawn by the uniform ``u``: ``u < lapse`` picks the lapse's uniform turn
    ``floor(A u / lapse)``; otherwise ``(u - lapse) / (1 - lapse)`` is inverted through the
    softmax's cumulative distribution (the first turn whose cumulative probability exceeds it)."""
    A = len(U)
    if u < lapse:
        return min(int(u / lapse * A), A - 1)
    soft = turn_probabilities(U, 0.0)
    q = (u - lapse) / (1.0 - lapse)
    acc = 0.0
    for k, p in enumerate(soft):
        acc += p
        if acc > q:
            return k
    return A - 1


def target_choice(theta, cand_c, radius):
    """The target module's choice: a softmax over the candidates' values ``w_target
    gamma_target ** d / attend_temp`` (``d`` the edge distance, ``cand_c`` the centre
    distances) and none's 0; probabilities of the candidates, then of none."""
    logits = [theta[W_TARGET] * theta[GAMMA_TARGET] ** max(c - radius, 0.0)
              / theta[ATTEND_TEMP] for c in cand_c] + [0.0]
    m = max(logits)
    e = [math.exp(x - m) for x in logits]
    return [x / sum(e) for x in e]


def attention_prior(theta, alpha, candidates, q):
    """The attention after one step: ``alpha`` maps a target (or ``None``, none) to its
    probability; an attended candidate (or none) is kept with ``1 - switch``, otherwise it
    and every target no longer among ``candidates`` is chosen again from ``q``
    (``candidates`` and none, in that order). Returns the dict over candidates and none."""
    keys = list(candidates) + [None]
    kept = sum(alpha.get(k, 0.0) for k in keys)
    again = theta[SWITCH] * kept + (1.0 - kept)
    return {k: (1.0 - theta[SWITCH]) * alpha.get(k, 0.0) + qk * again
            for k, qk in zip(keys, q, strict=True)}


def _utilities(view, which):
    """:func:`heading_utilities` of the obstacles in view and the targets in view (``which``
    ``"all"``), one of them (its place) or none (``None``)."""
    theta, grid, r, phi_path, (c, phi, kind), (c2, phi2, kind2), radii = view
    keep = range(len(c)) if which == "all" else ([] if which is None else [which])
    return heading_utilities(theta, grid, theta[PLAN_STEP], r, phi_path,
                             [c[i] for i in keep] + c2, [phi[i] for i in keep] + phi2,
                             [kind[i] for i in keep] + kind2, radii)


def walker_walk(theta, grid, x0, z0, h0, h_prev0, v0, v20, s0, targets, obstacles, wx, wz,
                wcum, n_steps, sampled, uniforms, normals, fov, view_range, nearest, radii, back,
                ahead, jump, move_min, heading_min, stop_radius, attend, att0, att_uniforms,
                out_xy, out_h):
    """The walk of :func:`modfit.kernels.walker.walker_walk`. Per step: stop (with
    ``stop_radius > 0``) if within it of the path's last point or if the progress is within
    it of the path's end; the look-ahead angle; the step length
    ``max(speed_mean + speed_sd normal, 0)`` (``speed_mean`` alone if not ``sampled``); the
    utilities of the objects in view after the planning step, times the step's
    :func:`inverse_temperature`; the turn drawn by
    :func:`sample_turn` with the step's :func:`lapse_at` (or the circular mean of
    ``(1 - l) softmax(U) + l / A``, which the lapse's uniform part does not move); the
    walker steps in the turned direction (its new heading if the step is at least
    ``heading_min`` long), the objects it touched are gone, progress is tracked
    (:func:`track_progress`). Fills ``out_xy``, ``out_h``; returns ``(steps taken, targets
    collected, obstacles touched)``.

    With ``attend`` every target in view is a candidate and the utilities hold only the
    attended one: sampled, the attention starts drawn from ``att0`` (rows of ``targets``,
    then none; all zeros: a fresh choice) by ``att_uniforms[0][2]`` and is drawn again from
    :func:`target_choice` by ``att_uniforms[t][1]`` where it is no longer a candidate or
    ``att_uniforms[t][0] < switch``; expected, its distribution follows
    :func:`attention_prior` and the turn is the circular mean of the mixture of the
    attended targets' turn distributions."""
    t_alive = [True] * len(targets)
    o_alive = [True] * len(obstacles)
    end = (float(wx[-1]), float(wz[-1]))
    x, z, h, h_prev, v, v2, s = x0, z0, h0, h_prev0, v0, v20, s0
    xy, hh = [(x, z)], [h]
    n_t = n_o = 0
    none = len(targets)
    alpha = {(None if k == none else k): float(p) for k, p in enumerate(att0) if p > 0.0}
    att = "fresh"
    if attend and sampled and sum(att0) > 0.0:
        u, acc = att_uniforms[0][2] * sum(att0), 0.0
        att = none
        for k, p in enumerate(att0):
            acc += p
            if acc > u:
                att = k
                break
        att = None if att == none else att
    for t in range(n_steps):
        if stop_radius > 0.0 and (math.hypot(x - end[0], z - end[1]) <= stop_radius
                                  or s >= float(wcum[-1]) - stop_radius):
            break
        phi_path, _ = path_angle(x, z, h, wx, wz, wcum, s, theta[LOOKAHEAD])
        mu = speed_mean(theta, v, v2, float(wcum[-1]) - s, phi_path)
        ell = max(mu + theta[SPEED_SD] * normals[t] if sampled else mu, 0.0)
        c, phi, kind, rows = objects_in_view(x, z, h, targets, t_alive, fov[TARGET],
                                             view_range, TARGET, nearest and not attend)
        c2, phi2, kind2, _ = objects_in_view(x, z, h, obstacles, o_alive, fov[OBSTACLE],
                                             view_range, OBSTACLE, nearest)
        lapse = lapse_at(theta, ell, move_min)
        beta = inverse_temperature(theta, ell)
        view = (theta, grid, wrap(h - h_prev), phi_path, (c, phi, kind), (c2, phi2, kind2), radii)
        if attend:
            q = target_choice(theta, c, radii[TARGET])
        if attend and not sampled:
            alpha = attention_prior(theta, alpha, rows, q)
            cx = sx = 0.0
            for i, key in enumerate(list(rows) + [None]):
                if alpha[key] <= 0.0:
                    continue
                p = turn_probabilities(
                    tempered(_utilities(view, None if key is None else i), beta), 0.0)
                cx += alpha[key] * sum(pa * math.cos(a) for pa, a in zip(p, grid, strict=True))
                sx += alpha[key] * sum(pa * math.sin(a) for pa, a in zip(p, grid, strict=True))
            turn = math.atan2(sx, cx)
        else:
            if attend:
                if att == "fresh" or (att is not None and att not in rows) or (
                        att_uniforms[t][0] < theta[SWITCH]):
                    acc, pick = 0.0, len(rows)
                    for i, qi in enumerate(q):
                        acc += qi
                        if acc > att_uniforms[t][1]:
                            pick = i
                            break
                    att = rows[pick] if pick < len(rows) else None
                U = tempered(_utilities(view, None if att is None else rows.index(att)), beta)
            else:
                U = tempered(_utilities(view, "all"), beta)
            if sampled:
                turn = float(grid[sample_turn(U, lapse, uniforms[t])])
            else:
                p = turn_probabilities(U, lapse)
                turn = math.atan2(sum(pa * math.sin(a) for pa, a in zip(p, grid, strict=True)),
                                  sum(pa * math.cos(a) for pa, a in zip(p, grid, strict=True)))
        d = wrap(h + turn)
        h_prev = h
        if ell >= heading_min:  # a move shorter than heading_min keeps the heading
            h = d
        new = (x + ell * math.cos(d), z + ell * math.sin(d))
        for objs, alive, radius, is_target in ((targets, t_alive, radii[TARGET], True),
                                               (obstacles, o_alive, radii[OBSTACLE], False)):
            for k in range(len(objs)):
                if alive[k] and touches((x, z), new, objs[k], radius):
                    alive[k] = False
                    if is_target:
                        n_t += 1
                    else:
                        n_o += 1
        x, z = new
        v2, v = v, ell
        s = track_progress(wx, wz, wcum, x, z, s, back, ahead, jump)
        xy.append((x, z))
        hh.append(h)
    taken = len(xy) - 1
    xy += [(x, z)] * (n_steps - taken)
    hh += [h] * (n_steps - taken)
    out_xy[:] = np.array(xy)
    out_h[:] = np.array(hh)
    return taken, n_t, n_o
