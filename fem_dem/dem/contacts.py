"""Contact laws (numba kernels): Hertz-Mindlin with tangential history, linear spring-dashpot.

Hertz-Mindlin is the LIGGGHTS ``pair gran model hertz tangential history`` model
(docs/method.md 5a). For a pair (i, j) with normal ``n = (x_j - x_i)/|x_j - x_i|`` and
overlap ``delta = r_i + r_j - |x_j - x_i| > 0``::

    S_n = 2 E* sqrt(R* delta), k_n = 4/3 E* sqrt(R* delta), S_t = k_t = 8 G* sqrt(R* delta)
    g_n = -2 sqrt(5/6) beta sqrt(S_n m*),  g_t = -2 sqrt(5/6) beta sqrt(S_t m*)
    force on i:  -(k_n delta + g_n v_n) n + F_t,     v_n = (v_i - v_j) . n  (approach rate)
    F_t = -k_t xi - g_t v_t, |F_t| <= mu_f |F_n|; on sliding xi is truncated
    torque on i: l_i n x F_t, on j: l_j n x F_t   (lever arms l = r, or r - delta/2)

``xi`` is the tangential displacement accumulated over the contact's life, rotated
into the current tangent plane every step, zeroed when the contact opens. The
normal force is not clipped at zero (as in LIGGGHTS): with this damping the
restitution coefficient is then exactly ``e`` whatever the impact speed.

Walls are planes ``(point, inward normal)``: the same law with the wall an
infinitely heavy, infinitely large body (``R* = r_i``, ``m* = m_i``).

**2D (disks), the bead-row law** (``row=True``, docs/method.md 5a). A disk stands for
the beads along one metre of depth, so its mass is that of a metre of depth; the
sphere's Hertz force on that mass would make the contact hundreds of times too soft.
Instead each disk is a row of beads at a spacing ``s`` equal to their diameter along
the depth, and a contact is the beads' contacts per unit depth: the Hertz-Mindlin
force above, computed with the mass ``m* s`` of one spacing of disk, divided by ``s``
(``s = r_i + r_j`` for a pair, ``2 r_i`` at a wall). One spacing then moves exactly as
a Hertz contact of mass ``m* s`` (a disk's length ``d`` of depth is 1.5 beads' mass):
its contact time, restitution and overlap are the sphere's with that mass. The linear
model is not scaled (its ``k_linear`` is per disk).
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["HERTZ", "LAWS_2D", "LINEAR", "contact_forces"]

HERTZ, LINEAR = 0, 1
_C56 = 2.0 * np.sqrt(5.0 / 6.0)

# 2D contact laws (Hertz): "bead_row", each disk a row of beads at the spacing of their
# diameter along the depth (the force per unit depth, consistent with the disk's mass
# per unit depth); "per_disk", the sphere's force in newtons on the disk (too soft)
LAWS_2D = ("bead_row", "per_disk")


@numba.njit(cache=True, inline="always", error_model="numpy", fastmath=True)
def _cross(a0, a1, a2, b0, b1, b2):
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def _law(model, delta, R, ms, E, G, beta, kn_lin):
    """Stiffnesses and damping (k_n, g_n, k_t, g_t) of the contact law."""
    if model == HERTZ:
        sq = np.sqrt(R * delta)
        Sn = 2.0 * E * sq
        St = 8.0 * G * sq
        return (
            4.0 / 3.0 * E * sq,
            -_C56 * beta * np.sqrt(Sn * ms),
            St,
            -_C56 * beta * np.sqrt(St * ms),
        )
    kn = kn_lin
    kt = 2.0 / 7.0 * kn
    return kn, -2.0 * beta * np.sqrt(kn * ms), kt, -2.0 * beta * np.sqrt(kt * ms)


# not inline="always": LLVM optimizes this body on its own and calls it; inlined, fastmath
# could reorder its arithmetic with the caller's and change the last bits of the forces
@numba.njit(cache=True, error_model="numpy", fastmath=True)
def _force(dt, model, delta, n, R, ms, vr, ws, hist, k, E, G, beta, mu_f, kn_lin):
    """Normal force magnitude and tangential force on i (fn, ftx, fty, ftz) of one contact
    along the unit normal ``n`` (from i to the other body): ``vr`` is the relative
    velocity v_i - v_j, ``ws`` the lever-arm weighted spin l_i w_i + l_j w_j. Updates
    the tangential history hist[k]."""
    nx, ny, nz = n
    vrx, vry, vrz = vr
    kn, gn, kt, gt = _law(model, delta, R, ms, E, G, beta, kn_lin)
    vn = vrx * nx + vry * ny + vrz * nz
    # relative velocity of the contact points: v_i - v_j + (r_i w_i + r_j w_j) x n
    cx, cy, cz = _cross(ws[0], ws[1], ws[2], nx, ny, nz)
    ux, uy, uz = vrx + cx, vry + cy, vrz + cz
    un = ux * nx + uy * ny + uz * nz
    vtx, vty, vtz = ux - un * nx, uy - un * ny, uz - un * nz
    fn = kn * delta + gn * vn
    # rotate the history into the current tangent plane, keeping its magnitude
    x0, x1, x2 = hist[k, 0], hist[k, 1], hist[k, 2]
    m0 = np.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
    xn = x0 * nx + x1 * ny + x2 * nz
    x0, x1, x2 = x0 - xn * nx, x1 - xn * ny, x2 - xn * nz
    m1 = np.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
    if m1 > 0.0:
        s = m0 / m1
        x0, x1, x2 = x0 * s, x1 * s, x2 * s
    x0 += vtx * dt
    x1 += vty * dt
    x2 += vtz * dt
    ftx, fty, ftz = -kt * x0 - gt * vtx, -kt * x1 - gt * vty, -kt * x2 - gt * vtz
    ft = np.sqrt(ftx * ftx + fty * fty + ftz * ftz)
    fmax = mu_f * abs(fn)
    if ft > fmax:
        if ft > 0.0:
            ratio = fmax / ft
            if kt > 0.0:
                x0 = ratio * (x0 + gt * vtx / kt) - gt * vtx / kt
                x1 = ratio * (x1 + gt * vty / kt) - gt * vty / kt
                x2 = ratio * (x2 + gt * vtz / kt) - gt * vtz / kt
            ftx, fty, ftz = ftx * ratio, fty * ratio, ftz * ratio
    hist[k, 0], hist[k, 1], hist[k, 2] = x0, x1, x2
    return fn, ftx, fty, ftz


@numba.njit(cache=True, inline="always", error_model="numpy", fastmath=True)
def _contact_force(dt, model, delta, n, R, ms, sp, vr, ws, hist, k, law, a, b):
    """``_force`` of one contact with the law's parameters ``law[:, a, b]`` (E*, G*, beta,
    mu_f, k_linear) of the pair of types (a, b), the mass ``ms`` and the result scaled to
    the bead spacing ``sp`` of the 2D bead-row law (1 otherwise)."""
    fn, ftx, fty, ftz = _force(
        dt,
        model,
        delta,
        n,
        R,
        ms * sp,
        vr,
        ws,
        hist,
        k,
        law[0, a, b],
        law[1, a, b],
        law[2, a, b],
        law[3, a, b],
        law[4, a, b],
    )
    return fn / sp, ftx / sp, fty / sp, ftz / sp


@numba.njit(cache=True, inline="always", error_model="numpy", fastmath=True)
def _apply(F, T, i, j, n, li, lj, fn, ftx, fty, ftz):
    """Add the force of one contact (normal magnitude ``fn`` along the unit normal ``n``
    from i to the other body, tangential ``ft``) and its torques (lever arms ``li``,
    ``lj``) into F, T: on particles i and j, or on i alone for a wall (``j = -1``)."""
    nx, ny, nz = n
    fx, fy, fz = -fn * nx + ftx, -fn * ny + fty, -fn * nz + ftz
    tx, ty, tz = _cross(nx, ny, nz, ftx, fty, ftz)
    F[i, 0] += fx
    F[i, 1] += fy
    F[i, 2] += fz
    T[i, 0] += li * tx
    T[i, 1] += li * ty
    T[i, 2] += li * tz
    if j >= 0:
        F[j, 0] -= fx
        F[j, 1] -= fy
        F[j, 2] -= fz
        T[j, 0] += lj * tx
        T[j, 1] += lj * ty
        T[j, 2] += lj * tz


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def _pair_contacts(
    x, v, w, r, m, I, typ, pi, pj, hist, law, mu_r, model, dt, F, T, contact_point, row
):
    """The particle-particle part of ``contact_forces``: returns (touching pairs,
    maximum overlap / diameter)."""
    ntouch = 0
    max_ov = 0.0
    for k in range(pi.shape[0]):
        i = pi[k]
        j = pj[k]
        dx = x[j, 0] - x[i, 0]
        dy = x[j, 1] - x[i, 1]
        dz = x[j, 2] - x[i, 2]
        d2 = dx * dx + dy * dy + dz * dz
        rs = r[i] + r[j]
        if d2 >= rs * rs:
            if hist[k, 0] != 0.0 or hist[k, 1] != 0.0 or hist[k, 2] != 0.0:
                hist[k, 0] = 0.0
                hist[k, 1] = 0.0
                hist[k, 2] = 0.0
            continue
        d = np.sqrt(d2)
        delta = rs - d
        ntouch += 1
        max_ov = max(max_ov, delta / (2.0 * min(r[i], r[j])))
        li, lj = r[i], r[j]
        if contact_point:
            li, lj = li - 0.5 * delta, lj - 0.5 * delta
        R = r[i] * r[j] / rs
        a, b = typ[i], typ[j]
        n = (dx / d, dy / d, dz / d)
        fn, ftx, fty, ftz = _contact_force(
            dt,
            model,
            delta,
            n,
            R,
            m[i] * m[j] / (m[i] + m[j]),
            rs if row and model == HERTZ else 1.0,  # bead spacing along the depth
            (v[i, 0] - v[j, 0], v[i, 1] - v[j, 1], v[i, 2] - v[j, 2]),
            (li * w[i, 0] + lj * w[j, 0], li * w[i, 1] + lj * w[j, 1], li * w[i, 2] + lj * w[j, 2]),
            hist,
            k,
            law,
            a,
            b,
        )
        _apply(F, T, i, j, n, li, lj, fn, ftx, fty, ftz)
        if mu_r[a, b] > 0.0:
            _rolling(i, j, w, R, abs(fn), mu_r[a, b], T, I, dt)
    return ntouch, max_ov


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def _wall_contacts(
    x, v, w, r, m, I, typ, wall_p, wall_n, wall_hist, law, mu_r, model, dt, F, T, row, touched
):
    """The particle-wall part of ``contact_forces``: counts on from ``touched``, the pairs'
    (touching contacts, maximum overlap / diameter), and returns both updated."""
    ntouch, max_ov = touched
    nwt = mu_r.shape[0] - 1  # the walls' entry of the pair tables
    for i in range(x.shape[0]):
        for q in range(wall_p.shape[0]):
            dist = (
                (x[i, 0] - wall_p[q, 0]) * wall_n[q, 0]
                + (x[i, 1] - wall_p[q, 1]) * wall_n[q, 1]
                + (x[i, 2] - wall_p[q, 2]) * wall_n[q, 2]
            )
            delta = r[i] - dist
            if delta <= 0.0:
                wall_hist[i, q, 0] = 0.0
                wall_hist[i, q, 1] = 0.0
                wall_hist[i, q, 2] = 0.0
                continue
            ntouch += 1
            max_ov = max(max_ov, delta / (2.0 * r[i]))
            a = typ[i]
            n = (-wall_n[q, 0], -wall_n[q, 1], -wall_n[q, 2])
            fn, ftx, fty, ftz = _contact_force(
                dt,
                model,
                delta,
                n,
                r[i],
                m[i],
                2.0 * r[i] if row and model == HERTZ else 1.0,
                (v[i, 0], v[i, 1], v[i, 2]),
                (r[i] * w[i, 0], r[i] * w[i, 1], r[i] * w[i, 2]),
                wall_hist[i],
                q,
                law,
                a,
                nwt,
            )
            _apply(F, T, i, -1, n, r[i], 0.0, fn, ftx, fty, ftz)
            if mu_r[a, nwt] > 0.0:
                _rolling(i, -1, w, r[i], abs(fn), mu_r[a, nwt], T, I, dt)
    return ntouch, max_ov


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def contact_forces(
    x,
    v,
    w,
    r,
    m,
    I,
    typ,
    pi,
    pj,
    hist,
    wall_p,
    wall_n,
    wall_hist,
    E_star,
    G_star,
    beta,
    mu_f,
    mu_r,
    kn_lin,
    model,
    dt,
    F,
    T,
    contact_point,
    row=False,
):
    """Add the contact forces and torques of all pairs and walls into F, T (N, 3).

    Args:
        x, v, w: positions, velocities, angular velocities (N, 3).
        r, m, I: radii, masses, moments of inertia (N,).
        typ: type index (N,); the wall type is the last.
        pi, pj: candidate pairs; hist: their tangential history (P, 3), updated.
        wall_p, wall_n: wall points and inward unit normals (W, 3);
        wall_hist: particle-wall history (N, W, 3), updated.
        E_star .. mu_r: pair tables (T+1, T+1); kn_lin: linear stiffness table.
        model: HERTZ or LINEAR; dt: time step (s).
        contact_point: lever arms to the middle of the overlap (``r - delta/2``), so that
            particle-particle contacts conserve angular momentum exactly; False: the
            radii (LIGGGHTS' choice; the two differ by O(delta/d)).
        row: 2D bead-row law (Hertz only): the force per unit depth of a row of beads
            at the spacing of their diameter (module docstring).

    Returns:
        (number of touching contacts, maximum overlap / diameter).
    """
    # the law's tables as one array: a tuple of arrays would be reference-counted per contact
    law = np.stack((E_star, G_star, beta, mu_f, kn_lin))
    touched = _pair_contacts(
        x, v, w, r, m, I, typ, pi, pj, hist, law, mu_r, model, dt, F, T, contact_point, row
    )
    return _wall_contacts(
        x, v, w, r, m, I, typ, wall_p, wall_n, wall_hist, law, mu_r, model, dt, F, T, row, touched
    )


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def _rolling(i, j, w, R, fn, mu_r, T, I, dt):
    """Constant directional torque (CDT) rolling resistance: -mu_r R* |F_n| w_rel/|w_rel|.

    The torque is capped at what stops the relative rotation within one step
    (``I |w_rel| / dt``), so that it never reverses it: without the cap the constant
    torque chatters around w_rel = 0 and makes a resting bed creep.
    """
    wx, wy, wz = w[i, 0], w[i, 1], w[i, 2]
    Ie = I[i]
    if j >= 0:
        wx, wy, wz = wx - w[j, 0], wy - w[j, 1], wz - w[j, 2]
        Ie = I[i] * I[j] / (I[i] + I[j])
    wm = np.sqrt(wx * wx + wy * wy + wz * wz)
    if wm == 0.0:
        return
    t = min(mu_r * R * fn, Ie * wm / dt) / wm
    T[i, 0] -= t * wx
    T[i, 1] -= t * wy
    T[i, 2] -= t * wz
    if j >= 0:
        T[j, 0] += t * wx
        T[j, 1] += t * wy
        T[j, 2] += t * wz
