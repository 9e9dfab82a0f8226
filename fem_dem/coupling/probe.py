"""Mesh -> particles: fluid velocity and pressure gradient at the particle positions.

Batched dolfinx point evaluation: each particle's cell is kept between calls and
tried first (a numba barycentric test); particles that left it are located in the
mesh's ``CellLocator`` (a numba bin grid), and the values come from
``Function.eval`` on the cells found. ``grad p`` of the P1 pressure is cell-wise
constant on affine simplices and is read from a DG0 interpolation.
Collective: every rank passes all particles and gets all values. A particle belongs to
one cell, on one rank: the cell that holds it, or, on a shared face, edge or vertex,
the one with the smallest original (input) index, so that the discontinuous fields
read there (grad p, cell size, solid fraction) are the same on any number of ranks.
"""

from __future__ import annotations

import numba
import numpy as np
import ufl
from dolfinx import fem

from fem_dem import kernels
from fem_dem.fluid.probes import gather_from_owners
from fem_dem.locate import CellLocator, in_cell

__all__ = ["ParticleProbe"]


@numba.njit(cache=True)
def _still_inside(p, cells, x0, invJ, eps):
    """True where p[i] is still in its cached cell (cells[i] >= 0), at least ``eps``
    (barycentric) inside it: no other cell can then hold it."""
    ok = np.zeros(p.shape[0], dtype=np.bool_)
    for i in range(p.shape[0]):
        if cells[i] >= 0:
            ok[i] = in_cell(p, i, cells[i], x0, invJ, -eps)
    return ok


class ParticleProbe:
    """Fluid velocity and pressure gradient of a FluidSolver at particle positions.

    Args:
        solver: the FluidSolver (affine mesh).
    """

    def __init__(self, solver):
        self.solver = solver
        msh = solver.mesh
        self.loc = CellLocator.of(msh)
        self.gdim = msh.geometry.dim
        V0v = fem.functionspace(msh, ("DG", 0, (self.gdim,)))
        self.grad_p = fem.Function(V0v, name="grad_p")
        p = ufl.split(solver.solution)[1]
        self._grad_expr = kernels.expression(ufl.grad(p), V0v.element.interpolation_points())
        self._p1_fields = {}  # derivatives of u on DG1 (``_p1_at``), built on first use
        self.cells = np.zeros(0, dtype=np.int64)
        self.n_fallback = 0  # particles searched for (not in their cached cell) in the last call

    def locate(self, pts3: np.ndarray) -> np.ndarray:
        """The cell (local index) of each point (N, 3) on the one rank that owns it, -1
        on the other ranks and where no cell holds the point. A point on cell
        boundaries goes to the cell with the smallest original index among those that
        hold it (partition-independent). The cells are cached: a point still well
        inside its cell keeps it without a search. Collective."""
        n = len(pts3)
        if len(self.cells) != n:
            self.cells = np.full(n, -1, dtype=np.int64)
        loc = self.loc
        p = np.ascontiguousarray(pts3[:, : self.gdim])
        ok = _still_inside(p, self.cells, loc.x0, loc.invJ, 1e3 * loc.eps)
        ok &= self.cells < loc.num_owned  # a cached ghost cell: its owner has the point
        todo = np.flatnonzero(~ok)
        self.n_fallback = len(todo)
        found = np.full(n, -1, dtype=np.int64)
        found[ok] = self.cells[ok]
        found[todo] = loc.locate_in_owned(p[todo])
        self.cells = loc.owners(found, self.solver.comm)
        return self.cells

    def evaluate(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """u and grad p at the points ``x`` (N, 3) or (N, gdim).

        Returns:
            (u, grad_p), each (N, gdim); NaN rows for points outside the mesh.
        """
        comm = self.solver.comm
        n = len(x)
        pts = np.zeros((n, 3))
        pts[:, : np.shape(x)[1]] = x
        cells = self.locate(pts)
        g = self.gdim
        owned = (cells >= 0) & (cells < self.loc.num_owned)
        vals = np.zeros((n, 2 * g))
        if owned.any():
            u = self.solver.solution.sub(0)
            vals[owned, :g] = u.eval(pts[owned], cells[owned].astype(np.int32)).reshape(-1, g)
            self.grad_p.interpolate(self._grad_expr)
            vals[owned, g:] = self.grad_p.x.array.reshape(-1, g)[cells[owned]]
        else:
            self.grad_p.interpolate(self._grad_expr)
        out = gather_from_owners(vals, owned, comm)
        return out[:, :g], out[:, g:]

    def _p1_at(self, key: str, x: np.ndarray) -> np.ndarray:
        """The derivative field ``key`` ("vorticity": curl u, "grad": grad u) of the P2
        velocity, P1 on each affine cell: interpolated exactly into DG1 (built on first
        use) and read in the cell that holds each point (on a shared face, the probe's
        cell), flat per point; NaN rows outside the mesh. Collective."""
        g = self.gdim
        if key not in self._p1_fields:
            u = ufl.split(self.solver.solution)[0]
            if key == "vorticity":
                expr, shape = (u[1].dx(0) - u[0].dx(1), ()) if g == 2 else (ufl.curl(u), (3,))
            else:
                expr, shape = ufl.grad(u), (g, g)
            W = fem.functionspace(self.solver.mesh, ("DG", 1, shape))
            e = kernels.expression(expr, W.element.interpolation_points())
            self._p1_fields[key] = (fem.Function(W, name=key), e)
        f, expr = self._p1_fields[key]
        n = len(x)
        pts = np.zeros((n, 3))
        pts[:, : np.shape(x)[1]] = x
        cells = self.locate(pts)
        owned = (cells >= 0) & (cells < self.loc.num_owned)
        f.interpolate(expr)
        k = f.function_space.dofmap.index_map_bs
        vals = np.zeros((n, k))
        if owned.any():
            vals[owned] = f.eval(pts[owned], cells[owned].astype(np.int32)).reshape(-1, k)
        return gather_from_owners(vals, owned, self.solver.comm)

    def vorticity(self, x: np.ndarray) -> np.ndarray:
        """The fluid's vorticity ``curl u`` at the points ``x`` (N, 3) or (N, gdim), as
        (N, 3): in 2D along z (``du_y/dx - du_x/dy``); exact for the P2 velocity
        (``_p1_at``). NaN rows outside the mesh. Collective."""
        out = self._p1_at("vorticity", x)
        if self.gdim == 3:
            return out
        res = np.zeros((len(x), 3))
        res[:, 2] = out[:, 0]
        res[np.isnan(out[:, 0])] = np.nan
        return res

    def velocity_gradient(self, x: np.ndarray) -> np.ndarray:
        """``grad u`` at the points ``x``, (N, gdim, gdim) with ``[i, j] = du_i/dx_j``;
        exact for the P2 velocity (``_p1_at``). NaN outside the mesh. Collective."""
        g = self.gdim
        return self._p1_at("grad", x).reshape(-1, g, g)
