"""Hydrodynamic force and torque on the particles (METHOD.md section 4, Brinkman method).

Two regimes, chosen per particle by ``d / h`` (h: the size of the cell that holds
the particle's centre) against ``resolved_ratio`` (default 2):

* unresolved (``d/h <= ratio``): drag law on the slip velocity at the centre plus the
  pressure-gradient force, ``F = -1/2 rho_f A C_D |v_r| v_r - V grad p(x_i)``,
  ``v_r = v_i - u(x_i)``;
* resolved (``d/h > ratio``): the penalty force integrated over the particle,
  ``F_i = sum_c s_ic int_c sigma_B (u - u_s) dx`` and the matching torque
  ``T_i = sum_c s_ic int_c (x - x_i) x sigma_B (u - u_s) dx``, where
  ``s_ic = V_ic / sum_j V_jc`` is particle i's share of the solid in cell c and
  ``sigma_B = chi^eta mu / K``. These are exactly the reaction of the fluid's Brinkman
  sink in the cells the resolved particles occupy: momentum is conserved to round-off.

Buoyancy is not here: give the DEM ``fluid_density`` (buoyant weight ``(m - rho_f V) g``),
since ``p`` is the hydrodynamic pressure.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import ufl
from dolfinx import fem
from mpi4py import MPI

from fem_dem.coupling.drag import drag_force
from forms.navier_stokes import brinkman_resistance

__all__ = ["ForceReport", "HydrodynamicForces"]


@dataclass
class ForceReport:
    """Which particles were treated as resolved (bool (N,)) and their local d/h."""

    resolved: np.ndarray
    d_over_h: np.ndarray


class HydrodynamicForces:
    """Computes ``(F, T)`` (N, 3) on the particles from a FluidSolver's solution.

    Args:
        solver: FluidSolver (its chi, u_s already projected from the same state).
        projector: SolidProjector on the solver's mesh.
        probe: ParticleProbe on the solver.
        drag_law: "schiller-naumann" or "dallavalle".
        resolved_ratio: d/h above which the penalty force is integrated.
    """

    def __init__(
        self,
        solver,
        projector,
        probe,
        drag_law: str = "schiller-naumann",
        resolved_ratio: float = 2.0,
    ):
        if not resolved_ratio > 0:
            raise ValueError(f"resolved_ratio must be > 0, got {resolved_ratio}")
        self.solver, self.projector, self.probe = solver, projector, probe
        self.drag_law, self.resolved_ratio = drag_law, resolved_ratio
        msh = solver.mesh
        g = msh.geometry.dim
        self.gdim = g
        V0 = fem.functionspace(msh, ("DG", 0, (g,)))
        v0 = ufl.TestFunction(V0)
        u = ufl.split(solver.w)[0]
        f = brinkman_resistance(solver.chi, solver.eta, solver.mu, solver.K) * (u - solver.u_s)
        x = ufl.SpatialCoordinate(msh)
        # per cell: int_c f dx, and the moments int_c x_a f_b dx (for the torque)
        self._F_form = fem.form(ufl.inner(f, v0) * ufl.dx)
        self._M_forms = [fem.form(ufl.inner(x[a] * f, v0) * ufl.dx) for a in range(g)]
        self.V0 = V0

    def _cell_vectors(self, form):
        vec = fem.assemble_vector(form)
        n = self.solver.mesh.topology.index_map(self.solver.mesh.topology.dim).size_local
        return vec.array.reshape(-1, self.gdim)[:n].copy()

    def compute(self, state) -> tuple[np.ndarray, np.ndarray, ForceReport]:
        """Force and torque on every particle (N, 3), the same on every rank. Collective."""
        s = self.solver
        comm = s.comm
        n = state.n
        g = self.gdim
        F = np.zeros((n, 3))
        T = np.zeros((n, 3))
        u, gradp = self.probe.evaluate(state.x)
        cells = self.probe.cells
        owned = (cells >= 0) & (cells < self.probe.loc.num_owned)
        h_loc = np.zeros(n)
        h_loc[owned] = s.h.x.array[cells[owned]]
        h_all = np.empty_like(h_loc)
        comm.Allreduce(h_loc, h_all, op=MPI.SUM)  # each particle is owned by one rank
        d = 2 * state.r
        resolved = (d > self.resolved_ratio * h_all) & (h_all > 0)
        inside = ~np.isnan(u[:, 0])
        unres = ~resolved & inside
        if unres.any():
            rho_f, mu = float(s.rho.value), float(s.mu.value)
            v_rel = state.v[unres, :g] - u[unres]
            F[unres, :g] = drag_force(v_rel, state.r[unres], rho_f, mu, g, self.drag_law)
            F[unres, :g] -= state.volume[unres, None] * gradp[unres]
        idx = np.flatnonzero(resolved)
        if len(idx):
            offs, ocells, ovols = self.projector.overlaps(state, idx)
            # every particle's share of each cell: all particles, not only the resolved
            all_vol, _ = self.projector.volumes(state)
            share = ovols / np.maximum(all_vol[ocells], 1e-300)
            Fc = self._cell_vectors(self._F_form)
            Mc = [self._cell_vectors(f) for f in self._M_forms]  # Mc[a][c, b] = int x_a f_b
            pid = np.repeat(np.arange(len(idx)), np.diff(offs))
            Fi = np.zeros((len(idx), 3))
            Ti = np.zeros((len(idx), 3))
            np.add.at(Fi[:, :g], pid, share[:, None] * Fc[ocells])
            xi = state.x[idx]
            for k in range(len(ocells)):
                c, i, w = ocells[k], pid[k], share[k]
                # int (x - x_i) x f = M - x_i x F, with M_ab = int x_a f_b
                if g == 2:
                    mz = Mc[0][c, 1] - Mc[1][c, 0]
                    Ti[i, 2] += w * (mz - (xi[i, 0] * Fc[c, 1] - xi[i, 1] * Fc[c, 0]))
                else:
                    for a, b, e in ((1, 2, 0), (2, 0, 1), (0, 1, 2)):
                        m = Mc[a][c, b] - Mc[b][c, a]
                        Ti[i, e] += w * (m - (xi[i, a] * Fc[c, b] - xi[i, b] * Fc[c, a]))
            Fi_all, Ti_all = np.empty_like(Fi), np.empty_like(Ti)
            comm.Allreduce(Fi, Fi_all, op=MPI.SUM)
            comm.Allreduce(Ti, Ti_all, op=MPI.SUM)
            F[idx], T[idx] = Fi_all, Ti_all
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(h_all > 0, d / h_all, np.nan)
        return F, T, ForceReport(resolved, ratio)
