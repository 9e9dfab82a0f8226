"""``unresolved_sink = "penalty"``: the unresolved particles' volume enters chi_s like the
resolved ones', and their drag uses the point value u(x_i); the fluid feels
``chi_s^eta mu/K`` instead of the drag's reaction (the third law does not hold for them)."""

from __future__ import annotations

import numpy as np

from fem_dem.coupling.sinks.base import UnresolvedSink

__all__ = ["Penalty"]


class Penalty(UnresolvedSink):
    name = "penalty"
    penalizes_unresolved = True

    def prepare(self, state, idx, alpha, new=None, overlaps=None, extra=None):
        return None, None  # (no reaction of the extra forces either)

    def forces(self, state, sink, u, gradp, F, Fx) -> None:
        unres = ~sink.resolved & ~np.isnan(u[:, 0])  # inside the mesh
        self.point_pressure_force(state, unres, gradp, F)
        if unres.any():
            s, g = self.solver, self.gdim
            rho_f, mu = float(s.rho.value), float(s.mu.value)
            slip = u[unres] - state.v[unres, :g]
            a = sink.void_fraction[unres] if self.law.dense else None
            Fx[unres, :g] = self.law.force(slip, state.r[unres], rho_f, mu, g, a)
