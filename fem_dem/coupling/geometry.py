"""Overlap geometry of disks and spheres with simplices and planes: numba kernels and
numpy functions on plain arrays (no mesh library), for the solid fraction of
``fem_dem.coupling.solid_fraction`` (docs/method.md section 2).

Exact, to round-off:

* ``disk_triangle_area``: disk intersected with a triangle, in closed form edge by
  edge (``_edge_area``: the triangle (centre, p, q) clipped by the circle is circular
  sectors (``_sector``) and a triangle); ``deposit_exact_2d`` sums it over the cells
  of the bin grid around each disk.
* ``cap_inside_volume``: a sphere minus the spherical cap beyond one plane.
* ``_slice_area``: a disk inside a few half-planes (a square around it clipped by
  each line, Sutherland-Hodgman, then the disk-polygon overlap by edges).
* ``planes_hit``: which boundary planes cut a sphere (plane within r of the centre
  and the bounding box of the plane's facets within r).

Quadrature-accurate:

* ``convex_cut_volume``: a sphere inside two or three half-spaces (a convex edge or
  corner): the exact ``_slice_area`` of slices normal to the first plane, integrated
  over the height by composite Gauss-Legendre (the first plane bounds the height
  exactly); to ~1e-8 with the 64 panels x 8 points that ``SolidProjector`` uses.
* ``particle_quadrature``: the product rule on the unit disk/ball: ``q``
  Gauss-Legendre nodes in the radius, ``2q`` equispaced azimuths and, in 3D, ``q``
  Gauss-Legendre nodes in cos(polar angle). Its weights sum to the disk's area (any
  ``q``) or the ball's volume (``q >= 2``; ``q = 1`` gives pi instead of 4 pi / 3),
  and it integrates polynomials exactly up to degree ``2q - 1`` in 2D and ``2q - 3``
  in 3D. ``deposit_quadrature`` and ``node_cells`` place it on every particle (scaled by r,
  turned by a fixed pseudo-random azimuth per particle id, ``_azimuth`` and
  ``_node_offset``) and give each node's weight to the owned cell that contains it
  (``fem_dem.locate.locate_points`` on the bin-grid arrays): whole
  particles deposit exactly the rule's volume; the split between cells, and a cut
  particle's inside part, converge with ``q``.
"""

from __future__ import annotations

import numba
import numpy as np

from fem_dem.locate import locate_points

__all__ = [
    "cap_inside_volume",
    "convex_cut_volume",
    "deposit_exact_2d",
    "deposit_quadrature",
    "disk_triangle_area",
    "node_cells",
    "particle_quadrature",
    "planes_hit",
]


# ------------------------------------------------------ disk-triangle (2D, exact)


@numba.njit(cache=True, inline="always")
def _sector(ux, uy, vx, vy, r2):
    return 0.5 * r2 * np.arctan2(ux * vy - uy * vx, ux * vx + uy * vy)


@numba.njit(cache=True)
def _edge_area(px, py, qx, qy, r):
    """Signed area of (disk of radius r at 0) intersected with triangle (0, p, q)."""
    r2 = r * r
    dx, dy = qx - px, qy - py
    a = dx * dx + dy * dy
    if a == 0.0:
        return 0.0
    b = px * dx + py * dy
    c = px * px + py * py - r2
    disc = b * b - a * c
    if disc <= 0.0:
        return _sector(px, py, qx, qy, r2)
    sq = np.sqrt(disc)
    t1 = (-b - sq) / a
    t2 = (-b + sq) / a
    if t2 <= 0.0 or t1 >= 1.0:
        return _sector(px, py, qx, qy, r2)
    t1 = max(t1, 0.0)
    t2 = min(t2, 1.0)
    ax, ay = px + t1 * dx, py + t1 * dy
    bx, by = px + t2 * dx, py + t2 * dy
    return _sector(px, py, ax, ay, r2) + 0.5 * (ax * by - ay * bx) + _sector(bx, by, qx, qy, r2)


@numba.njit(cache=True)
def disk_triangle_area(cx, cy, r, tri):
    """Exact area of the disk (cx, cy, r) intersected with the triangle tri (3, 2)."""
    s = 0.0
    for e in range(3):
        p = tri[e]
        q = tri[(e + 1) % 3]
        s += _edge_area(p[0] - cx, p[1] - cy, q[0] - cx, q[1] - cy, r)
    return abs(s)


@numba.njit(cache=True)
def deposit_exact_2d(x, r, X, cells, lo, h, nb, start, members, num_owned, marks):
    """Exact disk-triangle overlaps, particle by particle, over the candidate cells.

    Returns CSR (offsets, cells, volumes) of the (particle, cell) overlaps on owned cells.
    """
    n = x.shape[0]
    out_c = []
    out_v = []
    offs = np.zeros(n + 1, dtype=np.int64)
    tri = np.empty((3, 2))
    for i in range(n):
        blo = np.zeros(2, dtype=np.int64)
        bhi = np.zeros(2, dtype=np.int64)
        for d in range(2):
            blo[d] = max(0, min(nb[d] - 1, int(np.floor((x[i, d] - r[i] - lo[d]) / h))))
            bhi[d] = max(0, min(nb[d] - 1, int(np.floor((x[i, d] + r[i] - lo[d]) / h))))
        for by in range(blo[1], bhi[1] + 1):
            for bx in range(blo[0], bhi[0] + 1):
                b = by * nb[0] + bx
                for s in range(start[b], start[b + 1]):
                    c = members[s]
                    if c >= num_owned or marks[c] == i:
                        continue
                    marks[c] = i
                    for v in range(3):
                        tri[v, 0] = X[cells[c, v], 0]
                        tri[v, 1] = X[cells[c, v], 1]
                    a = disk_triangle_area(x[i, 0], x[i, 1], r[i], tri)
                    if a > 0.0:
                        out_c.append(c)
                        out_v.append(a)
        offs[i + 1] = len(out_c)
    return offs, np.array(out_c, dtype=np.int64), np.array(out_v)


# --------------------------------------------- sphere and planes (3D boundary cuts)


def cap_inside_volume(r, s):
    """Volume of a sphere of radius r on the inside of a plane at signed distance s
    (positive: centre inside): the sphere minus the cap of height r - s."""
    hc = np.clip(r - s, 0.0, 2 * r)
    return 4.0 / 3.0 * np.pi * r**3 - np.pi * hc**2 * (3 * r - hc) / 3.0


@numba.njit(cache=True)
def planes_hit(x, r, normals, offsets, blo, bhi):
    """Per sphere: how many boundary planes cut it (within their facets' bounding box),
    the signed distance (positive inside) of the centre to the last one, and the
    indices of the first three (hits, (n, 3), -1 where fewer)."""
    n = x.shape[0]
    count = np.zeros(n, dtype=np.int64)
    dist = np.zeros(n)
    hits = np.full((n, 3), -1, dtype=np.int64)
    for i in range(n):
        for k in range(normals.shape[0]):
            sd = offsets[k] - (
                normals[k, 0] * x[i, 0] + normals[k, 1] * x[i, 1] + normals[k, 2] * x[i, 2]
            )
            if abs(sd) >= r[i]:
                continue
            d2 = 0.0
            for a in range(3):
                e = max(blo[k, a] - x[i, a], 0.0, x[i, a] - bhi[k, a])
                d2 += e * e
            if d2 < r[i] * r[i]:
                if count[i] < 3:
                    hits[i, count[i]] = k
                count[i] += 1
                dist[i] = sd
    return count, dist, hits


@numba.njit(cache=True)
def _slice_area(cx, cy, rho, lines, nl):
    """Area of the disk (cx, cy, rho) inside the half-planes a x + b y <= c (lines[k])."""
    if rho <= 0.0:
        return 0.0
    # a square around the disk, clipped by each half-plane (Sutherland-Hodgman)
    px = np.empty(16)
    py = np.empty(16)
    qx = np.empty(16)
    qy = np.empty(16)
    L = 1.5 * rho
    px[0], py[0] = cx - L, cy - L
    px[1], py[1] = cx + L, cy - L
    px[2], py[2] = cx + L, cy + L
    px[3], py[3] = cx - L, cy + L
    m = 4
    for k in range(nl):
        a, b, c = lines[k, 0], lines[k, 1], lines[k, 2]
        mm = 0
        for v in range(m):
            w = (v + 1) % m
            fv = a * px[v] + b * py[v] - c
            fw = a * px[w] + b * py[w] - c
            if fv <= 0.0:
                qx[mm], qy[mm] = px[v], py[v]
                mm += 1
            if (fv < 0.0 < fw) or (fw < 0.0 < fv):
                t = fv / (fv - fw)
                qx[mm] = px[v] + t * (px[w] - px[v])
                qy[mm] = py[v] + t * (py[w] - py[v])
                mm += 1
        m = mm
        for v in range(m):
            px[v], py[v] = qx[v], qy[v]
        if m == 0:
            return 0.0
    area = 0.0
    for v in range(m):
        w = (v + 1) % m
        area += _edge_area(px[v] - cx, py[v] - cy, px[w] - cx, py[w] - cy, rho)
    return abs(area)


@numba.njit(cache=True)
def convex_cut_volume(x, r, normals, offsets, panels, gx, gw):
    """Volume of the sphere (x, r) inside the half-spaces n . y <= o (all given planes):
    slices normal to the first plane's normal, each slice's disk clipped exactly by the
    other planes' lines; composite Gauss-Legendre (``panels`` x len(gx)) over the height,
    which the first plane bounds exactly."""
    e = normals[0]
    # an orthonormal frame (t1, t2, e)
    a = np.array([1.0, 0.0, 0.0]) if abs(e[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    t1 = a - (a[0] * e[0] + a[1] * e[1] + a[2] * e[2]) * e
    t1 /= np.sqrt(t1[0] ** 2 + t1[1] ** 2 + t1[2] ** 2)
    t2 = np.array(
        [e[1] * t1[2] - e[2] * t1[1], e[2] * t1[0] - e[0] * t1[2], e[0] * t1[1] - e[1] * t1[0]]
    )
    s0 = offsets[0] - (e[0] * x[0] + e[1] * x[1] + e[2] * x[2])  # inside: z <= s0
    zlo, zhi = -r, min(r, s0)
    if zhi <= zlo:
        return 0.0
    nl = normals.shape[0] - 1
    lines = np.empty((max(nl, 1), 3))
    vol = 0.0
    hp = (zhi - zlo) / panels
    for p in range(panels):
        z0 = zlo + p * hp
        for g in range(gx.shape[0]):
            z = z0 + 0.5 * hp * (gx[g] + 1.0)
            # the slice plane: y = x + z e + u t1 + v t2; half-space k: n.(x + z e) + u n.t1
            # + v n.t2 <= o
            for k in range(nl):
                nk = normals[k + 1]
                lines[k, 0] = nk[0] * t1[0] + nk[1] * t1[1] + nk[2] * t1[2]
                lines[k, 1] = nk[0] * t2[0] + nk[1] * t2[1] + nk[2] * t2[2]
                lines[k, 2] = offsets[k + 1] - (
                    nk[0] * (x[0] + z * e[0])
                    + nk[1] * (x[1] + z * e[1])
                    + nk[2] * (x[2] + z * e[2])
                )
            rho = np.sqrt(max(r * r - z * z, 0.0))
            vol += 0.5 * hp * gw[g] * _slice_area(0.0, 0.0, rho, lines, nl)
    return vol


# ------------------------------------------------------------ particle quadrature


def particle_quadrature(dim: int, q: int) -> tuple[np.ndarray, np.ndarray]:
    """Reference rule on the unit disk/ball: nodes (m, 3) and weights (m,) summing to its
    volume (pi or 4 pi / 3): q Gauss points in the radius (weight s, or s^2 in 3D), 2q
    in the azimuth [x q in cos(polar)]. Order q >= 1 in 2D, q >= 2 in 3D (one radial
    point integrates s^2 as 1/4 instead of 1/3: the weights would sum to 3/4 of the
    ball)."""
    if q < 1 or (dim == 3 and q < 2):
        raise ValueError(
            f"quadrature order of the particle volume must be >= {1 if dim == 2 else 2} "
            f"in {dim}D, got {q}"
        )
    s, ws = np.polynomial.legendre.leggauss(q)
    s, ws = 0.5 * (s + 1), 0.5 * ws  # on [0, 1]
    nth = 2 * q
    th = 2 * np.pi * (np.arange(nth) + 0.5) / nth
    if dim == 2:
        S, TH = np.meshgrid(s, th, indexing="ij")
        W = np.outer(ws * s, np.full(nth, 2 * np.pi / nth))
        pts = np.column_stack(
            [(S * np.cos(TH)).ravel(), (S * np.sin(TH)).ravel(), np.zeros(S.size)]
        )
        return pts, W.ravel()
    mu, wmu = np.polynomial.legendre.leggauss(q)
    S, MU, TH = np.meshgrid(s, mu, th, indexing="ij")
    W = (ws * s**2)[:, None, None] * wmu[None, :, None] * np.full(nth, 2 * np.pi / nth)[None, None]
    sin = np.sqrt(1 - MU**2)
    pts = np.column_stack(
        [(S * sin * np.cos(TH)).ravel(), (S * sin * np.sin(TH)).ravel(), (S * MU).ravel()]
    )
    return pts, W.ravel()


@numba.njit(cache=True, inline="always")
def _azimuth(pid):
    """cos, sin of the fixed pseudo-random azimuth of the rule for particle id pid."""
    a = (pid * 0.6180339887498949) % 1.0 * 2.0 * np.pi
    return np.cos(a), np.sin(a)


@numba.njit(cache=True, inline="always")
def _node_offset(ca, sa, r, ref_pts, k):
    """Offset of node k from the particle centre: the reference node turned and scaled."""
    return (
        r * (ca * ref_pts[k, 0] - sa * ref_pts[k, 1]),
        r * (sa * ref_pts[k, 0] + ca * ref_pts[k, 1]),
        r * ref_pts[k, 2],
    )


# a node this deep inside a cell (in its barycentric coordinates) is
# in no other cell, even with the locator's tolerance (1e-12): that cell is the one
# ``locate_points`` would find, without the search of its bin
_DEEP = 1e-6


# the most cells a walk from the previous node's cell visits before the bin search
_WALK_STEPS = 6


@numba.njit(cache=True, inline="always")
def _walk(p, c, x0, invJ, nbr):
    """From cell c towards p[0] across the face opposite the smallest barycentric
    coordinate, up to _WALK_STEPS cells: the cell p lies deep inside (``_deep_inside``),
    or -1 (a cell p is near a face of, or the walk left the local cells)."""
    gdim = p.shape[1]
    for _ in range(_WALK_STEPS):
        tot = 0.0
        low = 1e300
        k = -1
        deep = True
        for a in range(gdim):
            acc = 0.0
            for d in range(gdim):
                acc += invJ[c, a, d] * (p[0, d] - x0[c, d])
            if acc < _DEEP:
                deep = False
            if acc < low:
                low, k = acc, a + 1  # coordinate a belongs to the cell's vertex a + 1
            tot += acc
        if deep and tot <= 1.0 - _DEEP:
            return c
        if 1.0 - tot < low:
            low, k = 1.0 - tot, 0
        if low >= 0.0:  # inside c, near a face: the bin search breaks the tie
            return -1
        c = nbr[c, k]
        if c < 0:
            return -1
    return -1


@numba.njit(cache=True, inline="always")
def _node_cell(
    x, i, ca, sa, r_i, ref_pts, k, p, x0, invJ, gidx, lo, h, nb, start, members, eps, hint, nbr
):
    """Node k of particle i: its cell (-1 outside) and its offset from the centre; ``p``
    (1, gdim) is scratch. ``hint``: the previous node's cell (or -1), where a walk
    towards the node starts (``_walk``, over the cells' neighbours ``nbr``): a
    particle's consecutive nodes share a cell or lie a few cells apart. A node the walk
    does not end deep inside a cell is located by the bin search; either way the cell
    is the one ``locate_points`` gives."""
    ox, oy, oz = _node_offset(ca, sa, r_i, ref_pts, k)
    p[0, 0] = x[i, 0] + ox
    p[0, 1] = x[i, 1] + oy
    if p.shape[1] == 3:
        p[0, 2] = x[i, 2] + oz
    if hint >= 0:
        c = _walk(p, hint, x0, invJ, nbr)
        if c >= 0:
            return c, ox, oy, oz
    c = locate_points(p, x0, invJ, gidx, lo, h, nb, start, members, eps)[0]
    return c, ox, oy, oz


@numba.njit(cache=True)
def deposit_quadrature(
    x,
    v,
    w,
    r,
    ids,
    ref_pts,
    ref_w,
    dim,
    x0,
    invJ,
    gidx,
    lo,
    h,
    nb,
    start,
    members,
    eps,
    num_owned,
    wscale,
    vol,
    us,
    nbr,
):
    """Add particle volumes (vol, (ncells,)) and volume x velocity (us, (ncells, 3));
    particle i's node weights are multiplied by wscale[i]. ``nbr``: the cells'
    neighbours (``CellLocator.neighbours``)."""
    n = x.shape[0]
    m = ref_pts.shape[0]
    gdim = x0.shape[1]
    p = np.empty((1, gdim))
    for i in range(n):
        ca, sa = _azimuth(ids[i])
        scale = r[i] ** dim * wscale[i]
        c = -1
        for k in range(m):
            c, ox, oy, oz = _node_cell(
                x,
                i,
                ca,
                sa,
                r[i],
                ref_pts,
                k,
                p,
                x0,
                invJ,
                gidx,
                lo,
                h,
                nb,
                start,
                members,
                eps,
                c,
                nbr,
            )
            if c < 0 or c >= num_owned:
                continue
            wt = ref_w[k] * scale
            vol[c] += wt
            # rigid-body velocity at the node: v + w x (x_k - x_i)
            us[c, 0] += wt * (v[i, 0] + w[i, 1] * oz - w[i, 2] * oy)
            us[c, 1] += wt * (v[i, 1] + w[i, 2] * ox - w[i, 0] * oz)
            us[c, 2] += wt * (v[i, 2] + w[i, 0] * oy - w[i, 1] * ox)


@numba.njit(cache=True)
def node_cells(x, r, ids, ref_pts, dim, x0, invJ, gidx, lo, h, nb, start, members, eps, nbr):
    """Cell of every quadrature node of every particle, shape (n, m); -1 outside.
    ``nbr``: the cells' neighbours (``CellLocator.neighbours``)."""
    n = x.shape[0]
    m = ref_pts.shape[0]
    gdim = x0.shape[1]
    out = np.full((n, m), -1, dtype=np.int64)
    p = np.empty((1, gdim))
    for i in range(n):
        ca, sa = _azimuth(ids[i])
        c = -1
        for k in range(m):
            c = _node_cell(
                x,
                i,
                ca,
                sa,
                r[i],
                ref_pts,
                k,
                p,
                x0,
                invJ,
                gidx,
                lo,
                h,
                nb,
                start,
                members,
                eps,
                c,
                nbr,
            )[0]
            out[i, k] = c
    return out
