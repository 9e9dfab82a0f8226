"""Point evaluation of dolfinx Functions at arbitrary points, in serial and parallel.

``evaluate`` is collective: every rank passes the same points and gets all values.
Each point belongs to one cell on one rank (``owned_cells``: on a face, edge or vertex
that cells share, the cell with the smallest original index, the same on any number of
ranks), which evaluates it (``Function.eval``).
"""

from __future__ import annotations

import math

import numpy as np
from dolfinx import geometry
from mpi4py import MPI

from fem_dem.locate import CellLocator, unique_owner

__all__ = ["SectionProbe", "cross_section_mean", "evaluate", "gather_from_owners", "owned_cells"]


def owned_cells(msh, pts: np.ndarray) -> np.ndarray:
    """For points ``pts`` (n, 3): the cell (local index) that holds each one, on the one
    rank that owns it, -1 on the others and outside the mesh. A point on cells' shared
    faces, edges or vertices goes to the one with the smallest original index, on any
    number of ranks: ``CellLocator`` on affine meshes, dolfinx's bounding-box tree and
    colliding cells on curved (higher-degree) ones. Collective."""
    if msh.geometry.cmap.degree == 1:
        return CellLocator.of(msh).locate_owned(pts, msh.comm).astype(np.int32)
    tdim = msh.topology.dim
    key = np.asarray(msh.topology.original_cell_index, dtype=np.int64)
    tree = geometry.bb_tree(msh, tdim)
    colliding = geometry.compute_colliding_cells(
        msh, geometry.compute_collisions_points(tree, pts), pts
    )
    found = np.full(len(pts), -1, dtype=np.int64)
    num_owned = msh.topology.index_map(tdim).size_local
    for i in range(len(pts)):
        links = colliding.links(i)
        links = links[links < num_owned]  # proposals: owned cells only
        if len(links):
            found[i] = links[np.argmin(key[links])]
    return unique_owner(found, key, num_owned, msh.comm).astype(np.int32)


def evaluate(f, points: np.ndarray) -> np.ndarray:
    """Values of ``f`` at ``points``.

    Args:
        f: a dolfinx Function (or anything with ``eval`` and ``function_space``).
        points: shape (n, gdim) or (n, 3), the same on every rank.

    Returns:
        shape (n, value_size); NaN where no rank found the point (outside the mesh).
    """
    msh = f.function_space.mesh
    comm = msh.comm
    pts = np.zeros((len(points), 3))
    pts[:, : np.shape(points)[1]] = points
    cells = owned_cells(msh, pts)
    vs = f.function_space.value_size if hasattr(f.function_space, "value_size") else 1
    vals = np.zeros((len(pts), vs))
    found = cells >= 0
    if found.any():
        vals[found] = f.eval(pts[found], cells[found]).reshape(-1, vs)
    return gather_from_owners(vals, found, comm)


def first_owner(found: np.ndarray, comm) -> np.ndarray:
    """The lowest rank where ``found`` (bool (n,)) holds, ``comm.size`` where none.
    Collective."""
    owner = np.where(found, comm.rank, comm.size).astype(np.int32)
    first = np.empty_like(owner)
    comm.Allreduce(owner, first, op=MPI.MIN)
    return first


def gather_from_owners(vals: np.ndarray, found: np.ndarray, comm) -> np.ndarray:
    """Rows ``vals`` (n, k) computed where ``found`` on some ranks -> the same array on
    every rank, each row from the lowest rank that found it, NaN where none did.
    Collective."""
    first = first_owner(found, comm)
    vals = np.where((first == comm.rank)[:, None], vals, 0.0)
    out = np.empty_like(vals)
    comm.Allreduce(vals, out, op=MPI.SUM)
    out[first == comm.size] = np.nan
    return out


class SectionProbe:
    """Mean of a scalar field over the cross-section x = x0 of the box [lo, hi] (a line
    of ``n`` points in 2D, default 201, by the trapezoidal rule; an n x n grid in 3D,
    default 41); the end points pulled in by 1e-9 of the box so that they lie inside
    the mesh, the cells found once. Collective."""

    def __init__(self, msh, x0: float, lo, hi, n: int | None = None):
        dim = msh.geometry.dim
        eps = 1e-9 * (np.asarray(hi) - np.asarray(lo))
        axes = [
            np.linspace(lo[k] + eps[k], hi[k] - eps[k], n or (201 if dim == 2 else 41))
            for k in range(1, dim)
        ]
        grid = np.meshgrid(*axes, indexing="ij")
        pts = np.zeros((grid[0].size, 3))
        pts[:, 0] = x0
        for k in range(1, dim):
            pts[:, k] = grid[k - 1].ravel()
        cells = owned_cells(msh, pts)
        self.pts, self.cells, self.found = pts, cells, cells >= 0
        self.comm = msh.comm
        self.dim = dim
        self.axis = axes[0]

    def mean(self, p) -> float:
        """The mean of ``p`` (a scalar Function on the mesh) over the section."""
        vals = np.zeros((len(self.pts), 1))
        if self.found.any():
            vals[self.found] = p.eval(self.pts[self.found], self.cells[self.found]).reshape(-1, 1)
        v = gather_from_owners(vals, self.found, self.comm)[:, 0]
        if self.dim == 2 and np.isfinite(v).all():
            return float(np.trapezoid(v, self.axis) / (self.axis[-1] - self.axis[0]))
        return float(np.nanmean(v)) if np.isfinite(v).any() else math.nan


def cross_section_mean(f, x0: float, y0: float, y1: float, n: int = 201) -> float:
    """Mean of a scalar field over the vertical line ``x = x0``, ``y in [y0, y1]`` (2D):
    ``SectionProbe`` of that line, trapezoidal rule on ``n`` points."""
    return SectionProbe(f.function_space.mesh, x0, (x0, y0), (x0, y1), n).mean(f)
