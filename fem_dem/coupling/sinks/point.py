"""``unresolved_sink = "drag"`` (the default): the reaction of the unresolved particles'
drag as point forces ``-beta_i (u(x_i) - v_i) delta(x - x_i)``, implicit in the fluid
step (``point_sink``: cell-wise polynomial fields whose weak form is exactly the adjoint
of point evaluation). ``beta_i`` is evaluated with the slip at the start of the step
(lagged coefficient), ``u(x_i)`` is the new velocity at the particle, so the fluid's
sink integrates to ``sum_i beta_i (u(x_i) - v_i)``, minus the sum of the drag forces,
to round-off.

A particle drags the fluid around it along: with the force on a point of a mesh of size
h the drag law sees a slip smaller than the undisturbed one by a fraction that grows
with ``d/h`` (the self-induced velocity of unresolved CFD-DEM;
``demos/settling_unresolved.py`` measures it); keep ``d/h`` small where the
single-particle drag matters, or give a ``smoothing_length`` L: the drag then sees the
mean of u over the ball of radius L around x_i and its reaction is spread over the same
ball (the adjoint, so the forces still balance to round-off; the spread force's moment
about x_i, about beta L^2 curl(u) / 5, is not given to the particle)."""

from __future__ import annotations

import numpy as np

from fem_dem.coupling.geometry import particle_quadrature
from fem_dem.coupling.point_sink import PointSink
from fem_dem.coupling.probe import ParticleProbe
from fem_dem.coupling.sinks.base import UnresolvedSink
from fem_dem.fluid.probes import first_owner

__all__ = ["PointForces"]


class PointForces(UnresolvedSink):
    name = "drag"

    def __init__(self, forces):
        super().__init__(forces)
        self.probe, self.projector = forces.probe, forces.projector
        self.point_sink = PointSink(self.solver, self.projector.loc)
        self.smoothing_length = float(self.params.smoothing_length)
        if self.smoothing_length > 0:
            ref, wq = particle_quadrature(self.gdim, self.params.kernel_order)
            self._kernel = (ref, wq / wq.sum())  # nodes and normalized weights of the ball
            self.kernel_probe = ParticleProbe(self.solver)

    def drag_velocity(self, state, idx, u_all=None):
        """The fluid velocity the drag of the particles ``idx`` sees: ``u(x_i)``, or with
        a smoothing length L its mean over the ball of radius L around x_i (the nodes
        inside the mesh). Returns (ubar (len(idx), gdim), inside (bool), nodes), nodes =
        (points, normalized weights, particle of each point (index into idx), cells)
        for the point forces: the adjoint of this average. Collective."""
        g = self.gdim
        if self.smoothing_length == 0:
            u = self.probe.evaluate(state.x)[0] if u_all is None else u_all
            ok = ~np.isnan(u[idx, 0])
            ubar = np.where(ok[:, None], u[idx], 0.0)
            pid = np.arange(len(idx))
            return ubar, ok, (state.x[idx], ok.astype(float), pid, self.probe.cells[idx])
        ref, wq = self._kernel
        m = len(wq)
        pts = (state.x[idx][:, None, :] + self.smoothing_length * ref[None]).reshape(-1, 3)
        if g == 2:
            pts[:, 2] = 0.0
        u, _ = self.kernel_probe.evaluate(pts)
        pid = np.repeat(np.arange(len(idx)), m)
        good = ~np.isnan(u[:, 0])
        wk = np.tile(wq, len(idx)) * good
        wsum = np.bincount(pid, weights=wk, minlength=len(idx))
        ok = wsum > 0
        wn = wk / np.where(ok[pid], wsum[pid], 1.0)
        ubar = np.zeros((len(idx), g))
        for a in range(g):
            ubar[:, a] = np.bincount(pid, weights=wn * np.nan_to_num(u[:, a]), minlength=len(idx))
        return ubar, ok, (pts, wn, pid, self.kernel_probe.cells)

    def prepare(self, state, idx, alpha, new=None, overlaps=None, extra=None):
        """beta_i from the slip at the start of the step (u^n at the particle, or averaged
        over its kernel), and the point forces into the fluid (with the reaction of the
        ``extra`` forces (N, 3), at the same points). Collective."""
        s, g, comm = self.solver, self.gdim, self.solver.comm
        ubar, inside, nodes = self.drag_velocity(state, idx)
        beta_i = np.zeros(state.n)
        if self.law.dense:  # a centre outside the mesh has no void fraction (its ball may reach in)
            inside = inside & np.isfinite(alpha[idx])
        sel = idx[inside]
        if len(sel):
            speed = np.linalg.norm(state.v[sel, :g] - ubar[inside], axis=1)
            rho_f, mu = float(s.rho.value), float(s.mu.value)
            a = alpha[sel] if self.law.dense else None
            beta_i[sel] = self.law.beta(speed, state.r[sel], rho_f, mu, g, a)
        pts, wn, pid, cells = nodes
        found = (cells >= 0) & (cells < self.projector.loc.num_owned)
        mine = found & (first_owner(found, comm) == comm.rank)
        owner = idx[pid[mine]]
        force = None if extra is None else extra[owner] * wn[mine, None]
        self.point_sink.set(pts[mine], cells[mine], beta_i[owner] * wn[mine], state.v[owner], force)
        return beta_i, None

    def forces(self, state, sink, u, gradp, F, Fx) -> None:
        g = self.gdim
        self.point_pressure_force(state, ~sink.resolved & ~np.isnan(u[:, 0]), gradp, F)
        idx = np.flatnonzero(~sink.resolved)
        ubar, ok, _ = self.drag_velocity(state, idx, u_all=u)
        sel = idx[ok]
        Fx[sel, :g] = sink.beta[sel, None] * (ubar[ok] - state.v[sel, :g])
