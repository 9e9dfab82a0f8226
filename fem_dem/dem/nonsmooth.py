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
    below ``tol_abs``. Returns (sweeps done, residual).

    The active constraints are first gathered into contiguous arrays with their
    coefficients (``omega m* / dt^2`` and ``dt / m`` per side, formed as the update
    forms them), the walls into a list of the active ones: the sweeps then read no
    inactive pair or wall and no index array. The updates are the same operations in
    the same order: the same result to the bit."""
    na = ak.shape[0]
    ci = np.empty(na, dtype=np.int64)
    cj = np.empty(na, dtype=np.int64)
    cn = np.empty((na, 3))
    cg = np.empty(na)
    cc = np.empty(na)  # omega m* / dt^2
    cr = np.empty(na)  # m*, for the residual
    ai = np.empty(na)  # dt / m_i
    aj = np.empty(na)
    cf = np.empty(na)
    for t in range(na):
        k = ak[t]
        i, j = pi[k], pj[k]
        ci[t], cj[t] = i, j
        for c in range(3):
            cn[t, c] = nrm[k, c]
        cg[t] = gap[k]
        ms = m[i] * m[j] / (m[i] + m[j])
        cr[t] = ms
        cc[t] = omega * ms / (dt * dt)
        ai[t] = dt / m[i]
        aj[t] = dt / m[j]
        cf[t] = f_pair[k]
    n, nw = wact.shape
    nwa = 0
    for i in range(n):
        for q in range(nw):
            if wact[i, q]:
                nwa += 1
    wi = np.empty(nwa, dtype=np.int64)
    wq = np.empty(nwa, dtype=np.int64)
    wg = np.empty(nwa)
    wc = np.empty(nwa)  # omega m / dt^2
    wa = np.empty(nwa)  # dt / m
    wm = np.empty(nwa)
    wf = np.empty(nwa)
    t = 0
    for i in range(n):
        for q in range(nw):
            if wact[i, q]:
                wi[t], wq[t] = i, q
                wg[t] = wgap[i, q]
                wc[t] = omega * m[i] / (dt * dt)
                wa[t] = dt / m[i]
                wm[t] = m[i]
                wf[t] = f_wall[i, q]
                t += 1
    it = 0
    res = 0.0
    for sweep in range(1, max_it + 1):
        it = sweep
        for t in range(na):
            i, j = ci[t], cj[t]
            n0, n1, n2 = cn[t, 0], cn[t, 1], cn[t, 2]
            vr = 0.0
            vr += (v[j, 0] - v[i, 0]) * n0
            vr += (v[j, 1] - v[i, 1]) * n1
            vr += (v[j, 2] - v[i, 2]) * n2
            g = cg[t] + dt * vr
            fk = cf[t]
            fnew = max(0.0, fk - cc[t] * g)
            df = fnew - fk
            if df != 0.0:
                a, b = ai[t], aj[t]
                v[i, 0] -= a * df * n0
                v[j, 0] += b * df * n0
                v[i, 1] -= a * df * n1
                v[j, 1] += b * df * n1
                v[i, 2] -= a * df * n2
                v[j, 2] += b * df * n2
                cf[t] = fnew
        for t in range(nwa):
            i, q = wi[t], wq[t]
            vr = 0.0
            for c in range(3):
                vr += v[i, c] * wall_n[q, c]
            g = wg[t] + dt * vr
            fnew = max(0.0, wf[t] - wc[t] * g)
            df = fnew - wf[t]
            if df != 0.0:
                for c in range(3):
                    v[i, c] += wa[t] * df * wall_n[q, c]
                wf[t] = fnew
        # residual of the complementarity problem 0 <= f  _|_  g >= 0, in metres:
        # |min(g, f dt^2/m*)| -- penetration where f = 0, any gap where f > 0 (a force
        # that pushes a contact open would make a spurious rebound)
        res = 0.0
        for t in range(na):
            i, j = ci[t], cj[t]
            vr = 0.0
            for c in range(3):
                vr += (v[j, c] - v[i, c]) * cn[t, c]
            res = max(res, abs(min(cg[t] + dt * vr, cf[t] * dt * dt / cr[t])))
        for t in range(nwa):
            i, q = wi[t], wq[t]
            vr = 0.0
            for c in range(3):
                vr += v[i, c] * wall_n[q, c]
            res = max(res, abs(min(wg[t] + dt * vr, wf[t] * dt * dt / wm[t])))
        if res < tol_abs:
            break
    for t in range(na):
        f_pair[ak[t]] = cf[t]
    for t in range(nwa):
        f_wall[wi[t], wq[t]] = wf[t]
    return it, res
