"""Point location in an affine simplex mesh (numba): a uniform bin grid over the cells.

The Python side unpacks the dolfinx mesh (geometry, cell-to-node map, global cell
indices) into plain arrays once; the kernels take those arrays. Cells are the
local ones, owned and ghost, so that a point on a partition boundary is found by
every rank that holds a cell around it; ties (a point on a shared face, edge or
vertex) go to the cell with the smallest original (input) index, which does not
depend on the partition: the same cell on every rank and on any number of ranks.
"""

from __future__ import annotations

import weakref

import numba
import numpy as np
from mpi4py import MPI

__all__ = ["CellLocator", "cell_neighbours", "unique_owner"]


@numba.njit(cache=True)
def _affine_inverses(X, cells, gdim):
    nc = cells.shape[0]
    x0 = np.empty((nc, gdim))
    invJ = np.empty((nc, gdim, gdim))
    J = np.empty((gdim, gdim))
    for c in range(nc):
        for d in range(gdim):
            x0[c, d] = X[cells[c, 0], d]
        for k in range(gdim):
            for d in range(gdim):
                J[d, k] = X[cells[c, k + 1], d] - x0[c, d]
        invJ[c] = np.linalg.inv(J)
    return x0, invJ


@numba.njit(cache=True)
def _bin_range(X, cells, c, gdim, lo, h, nb):
    blo = np.zeros(3, dtype=np.int64)
    bhi = np.zeros(3, dtype=np.int64)
    for d in range(gdim):
        mn, mx = 1e300, -1e300
        for v in range(cells.shape[1]):
            mn = min(mn, X[cells[c, v], d])
            mx = max(mx, X[cells[c, v], d])
        # padded: in_cell accepts points a tolerance outside the cell
        blo[d] = max(0, min(nb[d] - 1, int((mn - 1e-9 * h - lo[d]) / h)))
        bhi[d] = max(0, min(nb[d] - 1, int((mx + 1e-9 * h - lo[d]) / h)))
    return blo, bhi


@numba.njit(cache=True)
def _build_bins(X, cells, gdim, lo, h, nb):
    """CSR lists (start, members) of the cells whose bounding box meets each bin."""
    nc = cells.shape[0]
    nbin = nb[0] * nb[1] * nb[2]
    start = np.zeros(nbin + 1, dtype=np.int64)
    for c in range(nc):
        blo, bhi = _bin_range(X, cells, c, gdim, lo, h, nb)
        for bz in range(blo[2], bhi[2] + 1):
            for by in range(blo[1], bhi[1] + 1):
                for bx in range(blo[0], bhi[0] + 1):
                    start[(bz * nb[1] + by) * nb[0] + bx + 1] += 1
    for b in range(nbin):
        start[b + 1] += start[b]
    fill = start[:-1].copy()
    members = np.empty(start[nbin], dtype=np.int64)
    for c in range(nc):
        blo, bhi = _bin_range(X, cells, c, gdim, lo, h, nb)
        for bz in range(blo[2], bhi[2] + 1):
            for by in range(blo[1], bhi[1] + 1):
                for bx in range(blo[0], bhi[0] + 1):
                    b = (bz * nb[1] + by) * nb[0] + bx
                    members[fill[b]] = c
                    fill[b] += 1
    return start, members


@numba.njit(cache=True)
def in_cell(p, i, c, x0, invJ, eps):
    """Whether point p[i] lies in the affine simplex c (barycentric test, tolerance eps)."""
    gdim = p.shape[1]
    tot = 0.0
    for a in range(gdim):
        acc = 0.0
        for d in range(gdim):
            acc += invJ[c, a, d] * (p[i, d] - x0[c, d])
        if acc < -eps:
            return False
        tot += acc
    return tot <= 1.0 + eps


@numba.njit(cache=True)
def locate_points(p, x0, invJ, gidx, lo, h, nb, start, members, eps):
    """Cell (local index) of each point, -1 if none; ties -> smallest ``gidx``.

    Args:
        p: points (n, gdim).
        gidx: the cells' tie key (``CellLocator.key``, their original indices).
    """
    return _locate(p, x0, invJ, gidx, lo, h, nb, start, members, eps, x0.shape[0])


@numba.njit(cache=True)
def _locate(p, x0, invJ, gidx, lo, h, nb, start, members, eps, limit):
    """``locate_points`` among the cells below ``limit`` (the owned ones: num_owned)."""
    n, gdim = p.shape
    out = np.full(n, -1, dtype=np.int64)
    for i in range(n):
        bb = 0
        ok = True
        for d in range(gdim - 1, -1, -1):
            k = int(np.floor((p[i, d] - lo[d]) / h))
            if k < 0 or k >= nb[d]:
                ok = False
                break
            bb = bb * nb[d] + k
        if not ok:
            continue
        best = -1
        for s in range(start[bb], start[bb + 1]):
            c = members[s]
            if c >= limit:
                continue
            if in_cell(p, i, c, x0, invJ, eps) and (best < 0 or gidx[c] < gidx[best]):
                best = c
        out[i] = best
    return out


def cell_neighbours(cells: np.ndarray) -> np.ndarray:
    """For simplices ``cells`` (n, k) of vertex indices, the cell across the face
    opposite each vertex, (n, k), -1 where no other cell of ``cells`` shares that face."""
    n, k = cells.shape
    faces = np.empty((n, k, k - 1), dtype=np.int64)
    for v in range(k):
        faces[:, v] = np.delete(cells, v, axis=1)
    faces = np.sort(faces.reshape(n * k, k - 1), axis=1)
    order = np.lexsort(faces.T[::-1])
    f = faces[order]
    same = np.all(f[1:] == f[:-1], axis=1)  # a face shared by two cells: neighbours
    a, b = order[:-1][same], order[1:][same]
    out = np.full(n * k, -1, dtype=np.int64)
    out[a], out[b] = b // k, a // k
    return out.reshape(n, k)


def unique_owner(found: np.ndarray, key: np.ndarray, num_owned: int, comm) -> np.ndarray:
    """From each point's best owned cell on every rank (``found``, local indices, -1
    none; best = the smallest ``key`` among the owned cells that hold it), the one cell
    that holds it over all ranks: kept on the rank whose cell has the smallest key, -1
    on the others and for points outside the mesh. Each rank proposes only cells it
    owns, so the smallest proposal is always claimed: one owner per point. Collective.

    Args:
        key: the local cells' tie key (their original indices).
        num_owned: the number of owned cells (local indices below it).
    """
    big = np.iinfo(np.int64).max
    k = np.where(found >= 0, key[np.maximum(found, 0)], big)
    best = np.empty_like(k)
    comm.Allreduce(k, best, op=MPI.MIN)
    mine = (found >= 0) & (found < num_owned) & (k == best)
    return np.where(mine, found, -1)


class CellLocator:
    """Locate points in the local (owned + ghost) cells of an affine simplex mesh.

    ``CellLocator.of(msh)`` gives the one locator of a mesh (built on first use and
    shared by the projector, the probes and the point sink).

    Args:
        msh: dolfinx mesh with affine (degree-1) triangles or tetrahedra.
    """

    _per_mesh: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()

    @classmethod
    def of(cls, msh) -> CellLocator:
        """The shared locator of ``msh`` (the mesh does not move)."""
        loc = cls._per_mesh.get(msh)
        if loc is None:
            loc = cls._per_mesh[msh] = cls(msh)
        return loc

    def __init__(self, msh):
        if msh.geometry.cmap.degree != 1:
            raise ValueError(
                "the particle-mesh transfer needs an affine mesh (geometry degree 1); "
                f"this mesh has degree {msh.geometry.cmap.degree}"
            )
        tdim = msh.topology.dim
        gdim = msh.geometry.dim
        if tdim != gdim:
            raise ValueError("manifold meshes are not supported (tdim != gdim)")
        imap = msh.topology.index_map(tdim)
        self.num_owned = imap.size_local
        self.num_cells = imap.size_local + imap.num_ghosts
        self.gdim = gdim
        X = np.ascontiguousarray(msh.geometry.x[:, :gdim])
        cells = np.ascontiguousarray(msh.geometry.dofmap[: self.num_cells]).astype(np.int64)
        self.X, self.cells = X, cells
        # the tie key: the input ordering of the cells, independent of the partition
        self.key = np.asarray(msh.topology.original_cell_index, dtype=np.int64)
        if len(self.key) != self.num_cells:
            raise ValueError(
                f"the mesh has {self.num_cells} local cells but {len(self.key)} original "
                "cell indices (a refined mesh or a submesh?): the particle coupling needs "
                "a mesh made by dolfinx.mesh.create_* or dolfinx.io.gmshio"
            )
        self.x0, self.invJ = _affine_inverses(X, cells, gdim)
        lo = X.min(axis=0) - 1e-12
        hi = X.max(axis=0) + 1e-12
        vol = np.prod(hi - lo)
        h = (vol / max(self.num_cells, 1)) ** (1.0 / gdim) * 1.5
        nb = np.ones(3, dtype=np.int64)
        nb[:gdim] = np.maximum(1, np.ceil((hi - lo) / h)).astype(np.int64)
        self.lo, self.h, self.nb = lo, h, nb
        self.start, self.members = _build_bins(X, cells, gdim, lo, h, nb)
        self.eps = 1e-12
        # each cell's neighbour across the face opposite each of its vertices (-1: none
        # among the local cells), for the walks of ``fem_dem.coupling.geometry``
        self.neighbours = cell_neighbours(cells)
        # the arrays the numba kernels take, in locate_points' order
        self.kernel_args = (
            self.x0,
            self.invJ,
            self.key,
            lo,
            h,
            nb,
            self.start,
            self.members,
            self.eps,
        )

    def locate(self, points: np.ndarray) -> np.ndarray:
        """Local cell index of each point (shape (n,)), -1 where no local cell has it."""
        p = np.ascontiguousarray(np.asarray(points, dtype=float)[:, : self.gdim])
        return locate_points(p, *self.kernel_args)

    def locate_in_owned(self, points: np.ndarray) -> np.ndarray:
        """``locate`` among the owned cells only (-1 where none holds the point)."""
        p = np.ascontiguousarray(np.asarray(points, dtype=float)[:, : self.gdim])
        return _locate(p, *self.kernel_args, self.num_owned)

    def owners(self, found: np.ndarray, comm) -> np.ndarray:
        """``unique_owner`` of each point's best owned cell on this rank (``found``,
        from ``locate_in_owned``; -1 none). Collective."""
        return unique_owner(found, self.key, self.num_owned, comm)

    def locate_owned(self, points: np.ndarray, comm) -> np.ndarray:
        """``owners(locate_in_owned(points))``: each point's cell on the one rank that
        owns it. Collective."""
        return self.owners(self.locate_in_owned(points), comm)

    def cell_volumes(self) -> np.ndarray:
        """|cell| of the local cells (shape (num_cells,))."""
        import math

        return np.abs(np.linalg.det(np.linalg.inv(self.invJ))) / math.factorial(self.gdim)
