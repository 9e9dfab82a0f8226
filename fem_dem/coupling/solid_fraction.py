"""Particles -> mesh: the DG0 solid fraction chi_s and solid velocity u_s.

``chi_s(cell) = sum_i |particle i inside cell| / |cell|``. In 2D the overlap areas are
exact (disk-triangle intersection in closed form, by edges: sectors and triangles).
In 3D, and for the velocity in both, a quadrature over each particle: polar (disk)
or spherical product rules whose weights sum exactly to the particle's volume
(for ``q >= 2`` in 3D). Each
node's weight goes to the cell that contains it, so

* a particle wholly inside the domain deposits exactly its volume (to round-off),
  whatever its size relative to the cells (smaller, similar, larger);
* a particle cut by the boundary deposits the quadrature estimate of its inside part
  (in 3D rescaled to the exact inside volume at one plane or a convex edge/corner);
* the split between cells converges with the quadrature order ``q`` (``q`` radial
  nodes, ``2q`` azimuthal, and ``q`` polar in 3D).

``u_s`` is the volume-weighted mean of ``v_i + w_i x (x - x_i)`` over the nodes in
the cell, so a rigid motion is reproduced exactly. The rule's azimuth is turned by a
fixed pseudo-random angle per particle id, so nodes do not line up with mesh faces.
In parallel every rank holds every particle; a node counts on the rank owning its
cell (ties on shared faces are broken by global cell index), and ghost values are
then updated: a particle on a partition boundary contributes to both sides.

This module is the dolfinx side (the mesh, its boundary planes, the DG0 functions,
MPI); the overlap kernels, on arrays only, are in ``fem_dem.coupling.geometry``.
"""

from __future__ import annotations

import numpy as np
from dolfinx import fem
from mpi4py import MPI

from fem_dem.coupling.geometry import (
    cap_inside_volume,
    convex_cut_volume,
    deposit_exact_2d,
    deposit_quadrature,
    node_cells,
    particle_quadrature,
    planes_hit,
)
from fem_dem.locate import CellLocator

__all__ = ["SolidProjector"]


def boundary_planes(msh, tol: float = 1e-9):
    """The distinct planes of the boundary facets of a 3D mesh, on every rank:
    unit outward normals (P, 3), offsets (P,) (``n . x = offset`` on the plane) and the
    bounding box of the facets on each plane (P, 3), (P, 3). Collective."""
    from dolfinx.mesh import entities_to_geometry, exterior_facet_indices

    tdim = msh.topology.dim
    fdim = tdim - 1
    msh.topology.create_connectivity(fdim, tdim)
    facets = exterior_facet_indices(msh.topology)
    nloc = msh.topology.index_map(fdim).size_local
    facets = facets[facets < nloc]  # owned: each facet once
    X = msh.geometry.x
    fx = X[entities_to_geometry(msh, fdim, facets)]  # (F, 3, 3)
    f2c = msh.topology.connectivity(fdim, tdim)
    cells = np.array([f2c.links(f)[0] for f in facets], dtype=np.int32)
    cx = X[entities_to_geometry(msh, tdim, cells)].mean(axis=1) if len(cells) else fx[:, 0]
    nrm = np.cross(fx[:, 1] - fx[:, 0], fx[:, 2] - fx[:, 0])
    nrm /= np.linalg.norm(nrm, axis=1)[:, None]
    cen = fx.mean(axis=1)
    flip = np.einsum("ij,ij->i", nrm, cen - cx) < 0
    nrm[flip] *= -1
    off = np.einsum("ij,ij->i", nrm, cen)
    allg = msh.comm.allgather((nrm, off, fx.min(axis=1), fx.max(axis=1)))
    nrm = np.concatenate([a[0] for a in allg])
    off = np.concatenate([a[1] for a in allg])
    lo = np.concatenate([a[2] for a in allg])
    hi = np.concatenate([a[3] for a in allg])
    size = float(np.max(np.ptp(np.concatenate([lo, hi]), axis=0), initial=1.0))
    key = np.round(np.column_stack([nrm, off / size]) / tol).astype(np.int64)
    _, group = np.unique(key, axis=0, return_inverse=True)
    group = group.ravel()
    P = group.max(initial=-1) + 1
    pn, po = np.zeros((P, 3)), np.zeros(P)
    plo, phi = np.full((P, 3), np.inf), np.full((P, 3), -np.inf)
    pn[group], po[group] = nrm, off
    np.minimum.at(plo, group, lo)
    np.maximum.at(phi, group, hi)
    return pn, po, plo, phi


class ParticleSubset:
    """The arrays of some particles of a ParticleState (what the kernels read)."""

    def __init__(self, state, idx):
        idx = np.asarray(idx, dtype=np.int64)
        self.dim, self.n = state.dim, len(idx)
        for name in ("x", "v", "w", "r", "id"):
            setattr(self, name, np.ascontiguousarray(getattr(state, name)[idx]))


class SolidProjector:
    """Projects particles onto the DG0 fields ``chi_s`` and ``u_s`` of a FluidSolver.

    Args:
        msh: the (affine) fluid mesh.
        order: quadrature order q (q radial x 2q azimuthal [x q polar] nodes).
        exact: in 2D, exact disk-triangle overlap areas for chi_s (the nodes then only
            give the velocity's distribution); in 3D the volumes are the quadrature's.
    """

    def __init__(self, msh, order: int = 4, exact: bool = True):
        self.msh = msh
        self.exact = exact
        self.order = order
        self.loc = CellLocator.of(msh)
        self.dim = msh.geometry.dim
        self.ref_pts, self.ref_w = particle_quadrature(self.dim, order)
        self.cell_volume = self.loc.cell_volumes()
        self.comm = msh.comm
        self._planes = boundary_planes(msh) if self.dim == 3 and exact else None
        if self._planes is not None:
            # planes a and b are "convex" to each other when a's facets lie inside b
            pn, po, plo, phi = self._planes
            corners = np.stack(
                [np.where(np.array(m)[None, :] == 1, phi, plo) for m in np.ndindex(2, 2, 2)], 1
            )  # (P, 8, 3)
            side = np.einsum("bj,acj->abc", pn, corners) - po[None, :, None]  # (a, b, 8)
            tol = 1e-9 * float(np.ptp(np.vstack([plo, phi]), axis=0).max(initial=1.0))
            self._convex = (side <= tol).all(axis=2)

    def weight_scales(self, state, nodes: np.ndarray | None = None) -> np.ndarray:
        """Per particle, the factor on its node weights (3D, ``exact``): for a sphere
        cut by one planar boundary (exact cap) or by two or three planes of a convex
        edge or corner (sliced exactly, integrated to ~1e-8 over the height), the inside
        volume over the quadrature's inside volume, so that its deposited total is
        right; 1 otherwise (whole spheres are exact anyway; at curved or re-entrant
        boundaries the quadrature stands). ``nodes``: the cells of the particles'
        nodes (``node_cells``), if located already. Collective."""
        scale = np.ones(state.n)
        if self._planes is None or state.n == 0:
            return scale
        pn, po, plo, phi = self._planes
        x3 = np.ascontiguousarray(state.x)
        count, dist, hits = planes_hit(x3, np.ascontiguousarray(state.r), pn, po, plo, phi)
        exact = np.full(state.n, np.nan)
        one = np.flatnonzero(count == 1)
        exact[one] = cap_inside_volume(state.r[one], dist[one])
        gx, gw = np.polynomial.legendre.leggauss(8)
        for i in np.flatnonzero((count == 2) | (count == 3)):
            k = hits[i, : count[i]]
            if self._convex[np.ix_(k, k)].all():
                exact[i] = convex_cut_volume(x3[i], state.r[i], pn[k], po[k], 64, gx, gw)
        one = np.flatnonzero(~np.isnan(exact))
        if self.comm.allreduce(len(one), op=MPI.MAX) == 0:
            return scale
        L = self.loc
        # the quadrature's inside volume: the weights of the nodes in owned cells
        if nodes is not None:
            nc = nodes[one]
        else:
            nc = node_cells(
                x3[one],
                np.ascontiguousarray(state.r[one]),
                np.ascontiguousarray(state.id[one]),
                self.ref_pts,
                self.dim,
                *L.kernel_args,
                L.neighbours,
            )
        inside = (nc >= 0) & (nc < L.num_owned)
        quad_loc = (inside @ self.ref_w) * state.r[one] ** self.dim
        quad = np.empty_like(quad_loc)
        self.comm.Allreduce(quad_loc, quad, op=MPI.SUM)
        ok = quad > 0
        scale[one[ok]] = exact[one][ok] / quad[ok]
        return scale

    def solid_volume(self, state) -> np.ndarray:
        """Particle volume per owned cell (ncells,), without the velocities (the solid
        fraction alone: in 2D only the exact overlaps are computed)."""
        if self.dim == 2 and self.exact:
            if state.dim != self.dim:
                raise ValueError(f"particles are {state.dim}D but the mesh is {self.dim}D")
            offs, cells, vols = self.overlaps(state, np.arange(state.n))
            return np.bincount(cells, weights=vols, minlength=self.loc.num_cells)
        return self.volumes(state)[0]

    def volumes(self, state, subset: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Particle volume (ncells,) and volume-weighted solid velocity (ncells, 3) per
        owned cell (zero on ghosts). ``state`` is a ``fem_dem.dem.ParticleState``;
        ``subset``: indices of the particles to count (None: all)."""
        L = self.loc
        if subset is not None:
            state = ParticleSubset(state, subset)
        vol = np.zeros(L.num_cells)
        us = np.zeros((L.num_cells, 3))
        if state.dim != self.dim:
            raise ValueError(f"particles are {state.dim}D but the mesh is {self.dim}D")
        wscale = self.weight_scales(state) if self.dim == 3 else np.ones(state.n)
        deposit_quadrature(
            state.x,
            state.v,
            state.w,
            state.r,
            state.id,
            self.ref_pts,
            self.ref_w,
            self.dim,
            *L.kernel_args,
            L.num_owned,
            wscale,
            vol,
            us,
            L.neighbours,
        )
        if self.dim == 2 and self.exact:
            # exact disk-triangle volumes; the nodes' per-cell mean velocity is kept
            marks = np.full(L.num_cells, -1, dtype=np.int64)
            offs, cells, vols = deposit_exact_2d(
                state.x,
                state.r,
                L.X,
                L.cells,
                L.lo,
                L.h,
                L.nb,
                L.start,
                L.members,
                L.num_owned,
                marks,
            )
            exact = np.zeros(L.num_cells)
            np.add.at(exact, cells, vols)
            has = vol > 0
            us[has] *= (exact[has] / vol[has])[:, None]
            # an overlap that no node hit: the rigid velocity at the cell's centroid
            miss = (exact > 0) & ~has
            if np.any(miss):
                pid = np.repeat(np.arange(state.n), np.diff(offs))
                sel = miss[cells]
                c, i, vi = cells[sel], pid[sel], vols[sel]
                rel = np.zeros((len(c), 3))
                rel[:, :2] = L.X[L.cells[c]].mean(axis=1)[:, :2] - state.x[i, :2]
                vel = state.v[i] + np.cross(state.w[i], rel)
                np.add.at(us, c, vi[:, None] * vel)
            vol = exact
        return vol, us

    def overlaps(self, state, subset: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Volumes of the particles ``subset`` (indices) in each owned cell they touch.

        Returns:
            CSR ``(offsets (len(subset)+1,), cells, volumes)``: exact in 2D (``exact``),
            the quadrature's in 3D, consistent with ``volumes``.
        """
        L = self.loc
        sub = ParticleSubset(state, subset)
        if self.dim == 2 and self.exact:
            marks = np.full(L.num_cells, -1, dtype=np.int64)
            return deposit_exact_2d(
                sub.x, sub.r, L.X, L.cells, L.lo, L.h, L.nb, L.start, L.members, L.num_owned, marks
            )
        nc = node_cells(sub.x, sub.r, sub.id, self.ref_pts, self.dim, *L.kernel_args, L.neighbours)
        n, m = nc.shape
        cflat = nc.ravel()
        pid = np.repeat(np.arange(n, dtype=np.int64), m)
        ws = self.weight_scales(sub, nc)
        wts = (self.ref_w[None, :] * (ws * sub.r**self.dim)[:, None]).ravel()
        ok = (cflat >= 0) & (cflat < L.num_owned)
        key, inv = np.unique(pid[ok] * L.num_cells + cflat[ok], return_inverse=True)
        vols = np.bincount(inv, weights=wts[ok], minlength=len(key))
        offs = np.searchsorted(key // L.num_cells, np.arange(n + 1)).astype(np.int64)
        return offs, (key % L.num_cells).astype(np.int64), vols

    def project(
        self,
        state,
        chi: fem.Function,
        u_s: fem.Function | None = None,
        subset: np.ndarray | None = None,
        volumes: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> float:
        """Fill ``chi`` (DG0) with the solid fraction (clipped at 1) and ``u_s`` (DG0
        vector) with the solid velocity; update ghosts. Returns the total particle
        volume deposited on this rank's owned cells (sum it over ranks). Collective.

        ``subset``: only these particles; ``volumes``: the output of ``volumes`` for
        them, if already computed."""
        vol, us = volumes if volumes is not None else self.volumes(state, subset)
        n = self.loc.num_owned
        frac = vol[:n] / self.cell_volume[:n]
        chi.x.array[:n] = np.minimum(frac, 1.0)
        chi.x.scatter_forward()
        if u_s is not None:
            g = self.dim
            vel = np.zeros((n, g))
            has = vol[:n] > 0
            vel[has] = us[:n][has, :g] / vol[:n][has, None]
            u_s.x.array[: n * g] = vel.ravel()
            u_s.x.scatter_forward()
        return float(vol[:n].sum())
