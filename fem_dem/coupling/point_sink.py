"""Point forces on the fluid as cell-wise polynomials: the drag reaction of unresolved
particles, exactly the adjoint of point evaluation.

A particle ``i`` in cell ``c`` with drag coefficient ``beta_i`` (kg/s, ``F_d = beta_i
(u(x_i) - v_i)``) pushes on the fluid with ``-beta_i (u(x_i) - v_i) delta(x - x_i)``;
its weak form, tested with the velocity test function ``w``, is
``beta_i (u(x_i) - v_i) . w(x_i)``. Both ``u`` and ``w`` are P_k on the cell, so
``u . w`` is a polynomial of degree 2k, and a field ``beta_h`` in DG_2k with

    int_c beta_h q dx = sum_{i in c} beta_i q(x_i)     for all q in P_2k(c)

(the L2 projection of the point masses, one small solve per cell with the reference
mass matrix) gives ``int beta_h u . w dx = sum_i beta_i u(x_i) . w(x_i)`` exactly
(integrated with a degree-4k rule, on the cells that hold particles only). Likewise
``m_p`` in DG_k (vector) with ``int_c m_p . w = sum_i beta_i v_i . w(x_i)``. The fluid
step then carries the implicit sink ``beta_h u - m_p``; its integral (``w`` = a constant vector) is
``sum_i beta_i (u(x_i) - v_i)``: minus the sum of the drag forces on the particles,
evaluated with the same new ``u`` at the same points, to round-off. ``beta_h`` itself
oscillates inside a cell (it stands for a Dirac mass); only its moments are
meaningful, and its cell mean ``sum beta_i / |c|`` (DG0, the solver's
``exchange_resistance``) is what the stabilization sees.
"""

from __future__ import annotations

import basix
import numpy as np

__all__ = ["PointSink"]


def _lagrange(cell, degree):
    return basix.create_element(
        basix.ElementFamily.P, cell, degree, basix.LagrangeVariant.gll_warped, discontinuous=True
    )


class PointSink:
    """Fills a FluidSolver's exchange fields from point forces.

    Args:
        solver: FluidSolver (affine simplex mesh); its exchange is enabled here.
        locator: a CellLocator of the same mesh (x0, invJ per local cell).
    """

    def __init__(self, solver, locator):
        ex = solver.enable_exchange()
        self.solver, self.loc = solver, locator
        self.gdim = solver.mesh.geometry.dim
        k = solver.degree
        cell = basix.CellType.triangle if self.gdim == 2 else basix.CellType.tetrahedron
        self._spaces = []
        for f, deg in ((ex.resistance, 2 * k), (ex.momentum, k)):
            V = f.function_space
            el = _lagrange(cell, deg)
            # the dolfinx element must be the one whose basis we tabulate
            ref_pts = V.element.interpolation_points
            ref_pts = ref_pts() if callable(ref_pts) else ref_pts
            if not np.allclose(ref_pts, el.points):
                raise RuntimeError("unexpected DG dof layout: cannot build the point sink")
            qp, qw = basix.make_quadrature(cell, 2 * deg)
            tab = el.tabulate(0, qp)[0, :, :, 0]  # (nq, ndofs)
            minv = np.linalg.inv(tab.T @ (qw[:, None] * tab))  # reference mass^-1
            self._spaces.append((el, minv, V.dofmap.list))
        self._ref_vol = 0.5 if self.gdim == 2 else 1.0 / 6.0

    def reference_coordinates(self, x: np.ndarray, cells: np.ndarray) -> np.ndarray:
        """Reference coordinates (N, gdim) of points ``x`` (N, >= gdim) in local cells."""
        g = self.gdim
        d = x[:, :g] - self.loc.x0[cells]
        return np.einsum("nij,nj->ni", self.loc.invJ[cells], d)

    def set(self, x, cells, beta, v, force=None) -> None:
        """Point forces ``beta_i (u(x_i) - v_i)`` at points ``x`` (N, 3) in the local
        owned cells ``cells`` (each point on exactly one rank): fill beta_h, m_p and
        the cell mean beta; update ghosts. ``force`` (N, >= gdim): explicit forces on
        the particles at those points as well (their lift), whose reaction ``-force_i
        delta(x - x_i)`` goes into m_p (the sink ``beta_h u - m_p`` then integrates to
        ``sum_i beta_i (u(x_i) - v_i) + force_i``). Collective (the ghost update)."""
        s, g = self.solver, self.gdim
        ex = s.exchange
        for f in (ex.resistance, ex.momentum, ex.resistance_mean):
            f.x.array[:] = 0.0
        if len(cells):
            X = self.reference_coordinates(x, cells)
            # |det J| of affine cells: the physical-to-reference volume factor
            det = 1.0 / np.abs(np.linalg.det(self.loc.invJ[cells]))
            mom = beta[:, None] * v[:, :g]
            if force is not None:
                mom = mom - force[:, :g]
            for (el, minv, dofs), f, vals in (
                (self._spaces[0], ex.resistance, beta[:, None]),
                (self._spaces[1], ex.momentum, mom),
            ):
                psi = el.tabulate(0, X)[0, :, :, 0]  # (N, ndofs)
                coef = (psi @ minv.T) / det[:, None]  # M_c^-1 psi(X_i), per point
                bs = vals.shape[1]
                arr = f.x.array.reshape(-1, bs)
                idx = dofs[cells].ravel()
                for a in range(bs):
                    w = (coef * vals[:, a : a + 1]).ravel()
                    arr[:, a] += np.bincount(idx, weights=w, minlength=arr.shape[0])
            vol = det * self._ref_vol
            dg0 = ex.resistance_mean.function_space.dofmap.list[cells, 0]
            n0 = len(ex.resistance_mean.x.array)
            ex.resistance_mean.x.array[:] += np.bincount(dg0, weights=beta / vol, minlength=n0)
        for f in (ex.resistance, ex.momentum, ex.resistance_mean):
            f.x.scatter_forward()
        s.set_exchange_cells(cells)
