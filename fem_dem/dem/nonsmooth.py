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

The sweeps run in chunks (numba kernels), back in Python between two (``CHUNK_SECONDS``
apart at most, after a first chunk of ``FIRST_CHUNK`` sweeps): numba code never runs a
Python signal handler, so without them a step of many sweeps (a tight tolerance, a high
cap) would not answer SIGINT / SIGTERM until its end. The chunks do the same sweeps in
the same order: the result is the one of a single loop to the bit.
"""

from __future__ import annotations

import time

import numba
import numpy as np

__all__ = ["CHUNK_SECONDS", "FIRST_CHUNK", "nonsmooth_velocities"]

FIRST_CHUNK = 16  # sweeps of the first chunk (most steps converge in a few chunks)
CHUNK_SECONDS = 0.05  # the later chunks: as many sweeps as take about this long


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

    The sweeps run in chunks, in Python between two (the module's docstring): a signal
    handler raising there (a second SIGINT, ``fem_dem.run``) stops the solve within a
    chunk's time, leaving ``v`` and the forces part-way.
    """
    gap, nrm, ak, wgap, wact = _constraints(x, r, pi, pj, f_pair, wall_p, wall_n, f_wall, margin)
    _warm_start(v, m, pi, pj, f_pair, nrm, ak, wall_n, f_wall, wact, dt)
    it, res, chunk = 0, 0.0, FIRST_CHUNK
    while it < max_it:
        t0 = time.perf_counter()
        n = min(chunk, max_it - it)
        done, res = _sweeps(
            v, m, pi, pj, f_pair, wall_n, f_wall, dt, omega, tol_abs, n, gap, nrm, ak, wgap, wact
        )
        it += done
        if res < tol_abs:
            break
        per_sweep = (time.perf_counter() - t0) / done
        chunk = max(1, int(CHUNK_SECONDS / max(per_sweep, 1e-9)))
    return it, res


@numba.njit(cache=True)
def _constraints(x, r, pi, pj, f_pair, wall_p, wall_n, f_wall, margin):
    """The geometry of the active constraints: the pairs' gaps and normals and the active
    pairs' indices, the walls' gaps and active mask; the inactive ones' forces zeroed."""
    n = x.shape[0]
    nw = wall_p.shape[0]
    P = pi.shape[0]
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
    ak = np.flatnonzero(act)  # the sweeps visit the active pairs only
    return gap, nrm, ak, wgap, wact


@numba.njit(cache=True)
def _warm_start(v, m, pi, pj, f_pair, nrm, ak, wall_n, f_wall, wact, dt):
    """Apply the previous step's forces of the active constraints to ``v``."""
    for k in ak:
        if f_pair[k] != 0.0:
            i, j = pi[k], pj[k]
            for c in range(3):
                v[i, c] -= dt / m[i] * f_pair[k] * nrm[k, c]
                v[j, c] += dt / m[j] * f_pair[k] * nrm[k, c]
    for i in range(wact.shape[0]):
        for q in range(wact.shape[1]):
            if wact[i, q] and f_wall[i, q] != 0.0:
                for c in range(3):  # the wall normal points into the domain: push along it
                    v[i, c] += dt / m[i] * f_wall[i, q] * wall_n[q, c]


@numba.njit(cache=True)
def _sweeps(
    v, m, pi, pj, f_pair, wall_n, f_wall, dt, omega, tol_abs, max_it, gap, nrm, ak, wgap, wact
):
    """Up to ``max_it`` projected Gauss-Seidel sweeps, stopping once the residual is
    below ``tol_abs``. Returns (sweeps done, residual)."""
    n, nw = wact.shape
    it = 0
    res = 0.0
    for sweep in range(1, max_it + 1):
        it = sweep
        for k in ak:
            i, j = pi[k], pj[k]
            # the normal and masses in locals: the stores to v below may alias them as
            # far as the compiler knows (arguments), so it would load them again
            n0, n1, n2 = nrm[k, 0], nrm[k, 1], nrm[k, 2]
            mi, mj = m[i], m[j]
            vr = 0.0
            vr += (v[j, 0] - v[i, 0]) * n0
            vr += (v[j, 1] - v[i, 1]) * n1
            vr += (v[j, 2] - v[i, 2]) * n2
            g = gap[k] + dt * vr
            ms = mi * mj / (mi + mj)
            fk = f_pair[k]
            fnew = max(0.0, fk - omega * ms / (dt * dt) * g)
            df = fnew - fk
            if df != 0.0:
                v[i, 0] -= dt / mi * df * n0
                v[j, 0] += dt / mj * df * n0
                v[i, 1] -= dt / mi * df * n1
                v[j, 1] += dt / mj * df * n1
                v[i, 2] -= dt / mi * df * n2
                v[j, 2] += dt / mj * df * n2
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
