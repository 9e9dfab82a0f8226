"""``unresolved_sink = "one_way"``: the fluid acts on the unresolved particles (their
drag law at the point value ``u(x_i)``, and ``-V_i grad p(x_i)``), they do not act on the
fluid: one-way coupling, for dilute suspensions and tracers whose feedback on the flow
is negligible. Without a reaction the particles disturb no liquid, so their drag sees
the undisturbed slip at any d/h (no self-induced velocity); the third law does not
hold, by design."""

from __future__ import annotations

import numpy as np

from fem_dem.coupling.sinks.base import UnresolvedSink

__all__ = ["OneWay"]


class OneWay(UnresolvedSink):
    name = "one_way"

    def prepare(self, state, idx, alpha, new=None, overlaps=None):
        return None, None  # nothing enters the fluid

    def forces(self, state, sink, u, gradp, F, Fx) -> None:
        unres = ~sink.resolved & ~np.isnan(u[:, 0])  # inside the mesh
        self.point_pressure_force(state, unres, gradp, F)
        if unres.any():
            s, g = self.solver, self.gdim
            rho_f, mu = float(s.rho.value), float(s.mu.value)
            slip = u[unres] - state.v[unres, :g]
            a = sink.void_fraction[unres] if self.law.dense else None
            Fx[unres, :g] = self.law.force(slip, state.r[unres], rho_f, mu, g, a)
