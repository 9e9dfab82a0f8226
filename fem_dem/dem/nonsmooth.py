"""Non-smooth, perfectly inelastic contacts (contact dynamics, Moreau-Jean), docs/method.md 5b.

Hard particles, no overlap, zero normal restitution. With the predicted velocities
``v^ = v + dt/m F_h`` (every force but contacts), find contact force magnitudes
``f_c >= 0`` for the candidate pairs such that every gap at the end of the step is
non-negative::

    g_c(f) = d_c + dt (v_j - v_i) . n_c >= 0,   v_i = v^_i - dt/m_i sum_c f_c n_c(i)

by projected Gauss-Seidel, ``f_c <- max(0, f_c - omega m*_c / dt^2 g_c)``, warm-started
from the previous step's forces, until the complementarity residual
``max_c |min(g_c, f_c dt^2 / m*_c)| < tol * d_min``: no penetration where f_c = 0, and no
open gap where f_c > 0 (docs/method.md stops on penetration alone; a force still pushing an
open contact would make the particle rebound, which a perfectly inelastic contact must
not). Walls are
pairs with an infinite mass. The time step is limited by the flow, not by a contact
stiffness. The constraints are all pairs (and walls) whose gap is below the margin the
engine passes: the skin plus twice the farthest any particle can move in the step. So a
particle that crosses several skins per step still stops at first touch, instead of
running into its neighbour or through a wall unseen and popping out the next step.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["nonsmooth_velocities"]


@numba.njit(cache=True)
def nonsmooth_velocities(
    x, v, r, m, pi, pj, f_pair, wall_p, wall_n, f_wall, dt, omega, tol_abs, max_it, margin
):
    """Correct predicted velocities ``v`` (N, 3) in place for the contact constraints.

    Args:
        x: positions at the start of the step (N, 3); r, m: radii, masses.
        pi, pj: candidate pairs; f_pair: their forces (P,), warm start in, result out.
        wall_p, wall_n: walls; f_wall: (N, W) forces, warm start in, result out.
        dt: time step; omega: relaxation; tol_abs: gap tolerance (m);
        max_it: iteration cap; margin: only pairs with gap < margin are constraints
            (at least every gap the step's motion can close).

    Returns:
        (iterations, residual): the complementarity residual (m).
    """
    n = x.shape[0]
    nw = wall_p.shape[0]
    P = pi.shape[0]
    # geometry of the active constraints
    gap = np.empty(P)
    nrm = np.empty((P, 3))
    act = np.zeros(P, dtype=np.bool_)
    for k in range(P):
        i, j = pi[k], pj[k]
        d2 = 0.0
        for c in range(3):
            t = x[j, c] - x[i, c]
            nrm[k, c] = t
            d2 += t * t
        d = np.sqrt(d2)
        for c in range(3):
            nrm[k, c] /= d
        gap[k] = d - r[i] - r[j]
        act[k] = gap[k] < margin
        if not act[k]:
            f_pair[k] = 0.0
    wgap = np.empty((n, nw))
    wact = np.zeros((n, nw), dtype=np.bool_)
    for i in range(n):
        for q in range(nw):
            dist = 0.0
            for c in range(3):
                dist += (x[i, c] - wall_p[q, c]) * wall_n[q, c]
            wgap[i, q] = dist - r[i]
            wact[i, q] = wgap[i, q] < margin
            if not wact[i, q]:
                f_wall[i, q] = 0.0
    # warm start: apply the previous forces
    for k in range(P):
        if act[k] and f_pair[k] != 0.0:
            i, j = pi[k], pj[k]
            for c in range(3):
                v[i, c] -= dt / m[i] * f_pair[k] * nrm[k, c]
                v[j, c] += dt / m[j] * f_pair[k] * nrm[k, c]
    for i in range(n):
        for q in range(nw):
            if wact[i, q] and f_wall[i, q] != 0.0:
                for c in range(3):  # the wall normal points into the domain: push along it
                    v[i, c] += dt / m[i] * f_wall[i, q] * wall_n[q, c]
    ak = np.flatnonzero(act)  # the sweeps visit the active pairs only
    it = 0
    res = 0.0
    for sweep in range(1, max_it + 1):
        it = sweep
        for k in ak:
            i, j = pi[k], pj[k]
            vr = 0.0
            for c in range(3):
                vr += (v[j, c] - v[i, c]) * nrm[k, c]
            g = gap[k] + dt * vr
            ms = m[i] * m[j] / (m[i] + m[j])
            fnew = max(0.0, f_pair[k] - omega * ms / (dt * dt) * g)
            df = fnew - f_pair[k]
            if df != 0.0:
                for c in range(3):
                    v[i, c] -= dt / m[i] * df * nrm[k, c]
                    v[j, c] += dt / m[j] * df * nrm[k, c]
                f_pair[k] = fnew
        for i in range(n):
            for q in range(nw):
                if not wact[i, q]:
                    continue
                vr = 0.0
                for c in range(3):
                    vr += v[i, c] * wall_n[q, c]
                g = wgap[i, q] + dt * vr
                fnew = max(0.0, f_wall[i, q] - omega * m[i] / (dt * dt) * g)
                df = fnew - f_wall[i, q]
                if df != 0.0:
                    for c in range(3):
                        v[i, c] += dt / m[i] * df * wall_n[q, c]
                    f_wall[i, q] = fnew
        # residual of the complementarity problem 0 <= f  _|_  g >= 0, in metres:
        # |min(g, f dt^2/m*)| -- penetration where f = 0, any gap where f > 0 (a force
        # that pushes a contact open would make a spurious rebound)
        res = 0.0
        for k in ak:
            i, j = pi[k], pj[k]
            vr = 0.0
            for c in range(3):
                vr += (v[j, c] - v[i, c]) * nrm[k, c]
            ms = m[i] * m[j] / (m[i] + m[j])
            res = max(res, abs(min(gap[k] + dt * vr, f_pair[k] * dt * dt / ms)))
        for i in range(n):
            for q in range(nw):
                if wact[i, q]:
                    vr = 0.0
                    for c in range(3):
                        vr += v[i, c] * wall_n[q, c]
                    res = max(res, abs(min(wgap[i, q] + dt * vr, f_wall[i, q] * dt * dt / m[i])))
        if res < tol_abs:
            break
    return it, res
