"""Hydrodynamic force and torque on the particles, and the particles' sink in the fluid
(docs/method.md section 4, Brinkman method).

Two regimes, chosen per particle by ``d / h`` (h: the size of the cell that holds
the particle's centre) against ``resolved_ratio`` (default 2):

* resolved (``d/h > ratio``): the particle's volume enters the DG0 solid fraction
  ``chi_s`` and the fluid feels the Brinkman penalty ``sigma_B (u - u_s)``,
  ``sigma_B = chi_s^eta mu / K``. The particle gets the penalty force integrated over
  it, ``F_i = sum_c s_ic int_c sigma_B (u - u_s) dx`` and the matching torque
  ``T_i = sum_c s_ic int_c (x - x_i) x sigma_B (u - u_s) dx``, where
  ``s_ic = V_ic / sum_j V_jc`` is particle i's share of the penalized solid in cell c.
* unresolved (``d/h <= ratio``): the drag law plus the pressure-gradient force,
  ``F_i = beta_i (u_i - v_i) - V_i grad p(x_i)``, with ``beta_i`` the chosen law's
  (``CouplingParameters.drag_law``): a single-particle law (``1/2 rho_f A C_D(Re)
  |v_r|``) or a dense closure at the particle's local void fraction (one minus the
  solid fraction of all particles in its cell, the equivalent 3D value in 2D, bounded
  below: ``_void_fraction``).

How the unresolved particles act on the fluid, and it on them, is the method of
``unresolved_sink``: one class per method in ``fem_dem.coupling.sinks`` (``drag``:
point forces, the default; ``averaged``: spread over a kernel, for dense regions;
``vans``: the volume-averaged fluid; ``penalty``: in chi_s like the resolved ones),
registered there by name, behind the protocol of ``sinks.base.UnresolvedSink``.

The lift forces (``CouplingParameters.forces``: shear lift, rotational lift;
``fem_dem.coupling.lift``) act on the unresolved particles on top of these. They are
explicit: evaluated before the fluid step from u^n, given to the particle after it, and
their reaction is in that fluid step (with the drag's, where the method has one), so
the momentum given and received is the same to round-off.

``solver.solid_fraction`` ("solid_fraction") always holds the solid fraction of all particles.
Buoyancy is not here: give the DEM ``fluid_density`` (buoyant weight ``(m - rho_f V) g``),
since ``p`` is the hydrodynamic pressure.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import ufl
from dolfinx import fem
from mpi4py import MPI

from fem_dem.coupling.drag import get_law, void_fraction_3d
from fem_dem.coupling.lift import LIFT_FORCES, lift_force
from fem_dem.coupling.parameters import CouplingParameters
from fem_dem.coupling.sinks import sink_class
from fem_dem.coupling.sinks.averaged import BallKernel
from fem_dem.coupling.unsteady import UNSTEADY_FORCES, UnsteadyForces
from fem_dem.fluid.cell_forms import CellForms, cell_measure
from fem_dem.profile import StepProfile
from forms.navier_stokes import brinkman_resistance

__all__ = ["BallKernel", "ForceReport", "HydrodynamicForces", "ParticleSink"]


@dataclass
class ForceReport:
    """Per particle: resolved (bool), local d/h, the local void fraction its drag law
    saw (NaN outside the mesh), the exchange part of the force (the drag or penalty
    force and the lift, without the pressure-gradient force), (N, 3), and the lift
    (``CouplingParameters.forces``; None without), (N, 3); the added-mass and history
    forces' explicit part (N, 3) and the inertia their implicit part adds to each
    particle (N,), for the DEM (``DEM.set_external(..., added_mass=...)``), None
    without; the fluid's velocity at the particles (N, gdim) the forces used, u^(n+1)
    (NaN rows outside the mesh)."""

    resolved: np.ndarray
    d_over_h: np.ndarray
    void_fraction: np.ndarray
    exchange: np.ndarray
    lift: np.ndarray | None = None
    unsteady: np.ndarray | None = None
    added_mass: np.ndarray | None = None
    fluid_velocity: np.ndarray | None = None


@dataclass
class ParticleSink:
    """What ``prepare`` put into the fluid for N particles, and ``compute`` needs after
    the fluid step.

    Attributes:
        n: number of particles it was prepared for.
        ids: their ids (``ParticleState.id``).
        resolved: (N,) bool, the particles in the penalized solid fraction.
        d_over_h: (N,) diameter over the size of the cell that holds the centre (NaN
            outside the mesh).
        void_fraction: (N,) the local void fraction of the drag law (``_void_fraction``;
            dense closures use it, single-particle laws do not).
        penalized_volume: (local cells,) the penalized solid volume per cell (m^3).
        beta: (N,) the lagged drag coefficient of the point forces (kg/s; zero for
            resolved particles), or None when the unresolved sink is the penalty.
        kernel: the averaged particles' ball weights (``"averaged"`` sink), or None.
        lift: (N, 3) the lift forces (``CouplingParameters.forces``) evaluated at the
            start of the step, whose reaction the fluid step carries; None without.
        u_start: (N, gdim) the fluid's velocity at the particles at the step's start
            (the unsteady forces' ``du/dt``), or None.
    """

    n: int
    ids: np.ndarray
    resolved: np.ndarray
    d_over_h: np.ndarray
    void_fraction: np.ndarray
    penalized_volume: np.ndarray
    beta: np.ndarray | None
    kernel: BallKernel | None = None
    lift: np.ndarray | None = None
    u_start: np.ndarray | None = None


class HydrodynamicForces:
    """Particles' sink in the fluid (``prepare``) and forces on them (``compute``): the
    resolved particles' penalty here, the unresolved ones' by the method of
    ``params.unresolved_sink`` (``self.method``, a ``sinks.base.UnresolvedSink``).

    Args:
        solver: FluidSolver (VANSSolver for ``unresolved_sink="vans"``).
        projector: SolidProjector on the solver's mesh.
        probe: ParticleProbe on the solver.
        params: CouplingParameters (None: the defaults).
        dt: the coupling step (s): the added-mass and history forces need it.
    """

    def __init__(
        self,
        solver,
        projector,
        probe,
        params: CouplingParameters | None = None,
        profile: StepProfile | None = None,
        dt: float | None = None,
    ):
        if params is not None and not isinstance(params, CouplingParameters):
            raise TypeError(f"params must be CouplingParameters, got {type(params).__name__}")
        params = params or CouplingParameters()
        if projector.order != params.projection_order:
            raise ValueError(
                f"the projector's quadrature order is {projector.order}, the coupling "
                f"parameters' projection_order {params.projection_order}: build the "
                "SolidProjector with order=params.projection_order"
            )
        self.params = params
        self.solver, self.projector, self.probe = solver, projector, probe
        self.profile = StepProfile() if profile is None else profile  # wall time by part
        self.law = get_law(params.drag_law)
        self.sink = params.unresolved_sink
        msh = solver.mesh
        g = msh.geometry.dim
        self.gdim = g
        V0 = fem.functionspace(msh, ("DG", 0, (g,)))
        v0 = ufl.TestFunction(V0)
        u = ufl.split(solver.solution)[0]
        f = brinkman_resistance(solver.chi, solver.eta, solver.mu, solver.K) * (u - solver.u_s)
        x = ufl.SpatialCoordinate(msh)
        # per cell: int_c f dx, and the moments int_c x_a f_b dx (for the torque), on
        # the cells the resolved particles overlap (compiled once: fem_dem.fluid.cell_forms)
        dxc = cell_measure(msh)
        self._penalty_forms = CellForms(
            [ufl.inner(f, v0) * dxc] + [ufl.inner(x[a] * f, v0) * dxc for a in range(g)]
        )
        self.method = sink_class(self.sink)(self)
        self.lift_names = tuple(f for f in params.forces if f in LIFT_FORCES)
        self.unsteady = None
        if any(f in UNSTEADY_FORCES for f in params.forces):
            if dt is None or not dt > 0:
                raise ValueError(
                    f"the forces {[f for f in params.forces if f in UNSTEADY_FORCES]} need "
                    "the coupling step: give HydrodynamicForces dt (Simulation does)"
                )
            self.unsteady = UnsteadyForces(
                params.forces,
                float(solver.rho.value),
                float(solver.mu.value),
                dt,
                g,
                params.added_mass_coefficient,
                params.history_window,
            )

    # ----------------------------------------------------------------- helpers
    def cell_vectors(self, form) -> np.ndarray:
        """Per owned cell, the integral of the vector integrand of ``form`` (n_own, gdim)."""
        vec = fem.assemble_vector(form)
        n = self.projector.loc.num_owned
        return vec.array.reshape(-1, self.gdim)[:n].copy()

    def _at_particles(self, field, n: int):
        """The DG0 ``field``'s value in the cell that holds each particle's centre (as
        the probe last located them), the same on every rank, and whether a cell holds
        it (bool). Collective."""
        cells = self.probe.cells
        owned = (cells >= 0) & (cells < self.probe.loc.num_owned)
        loc = np.zeros((2, n))
        loc[0, owned] = field.x.array[cells[owned]]
        loc[1, owned] = 1.0
        out = np.empty_like(loc)
        self.solver.comm.Allreduce(loc, out, op=MPI.SUM)  # each particle is owned by one rank
        return out[0], out[1] > 0

    def cell_means(self, form) -> np.ndarray:
        """Per owned cell, the mean of the vector integrand of ``form`` (n_own, gdim)."""
        n = self.projector.loc.num_owned
        return self.cell_vectors(form) / self.projector.cell_volume[:n, None]

    def _classify(self, state):
        pts = np.zeros((state.n, 3))
        pts[:, : self.gdim] = state.x[:, : self.gdim]
        self.probe.locate(pts)
        h, _ = self._at_particles(self.solver.h, state.n)
        resolved = (2 * state.r > self.params.resolved_ratio * h) & (h > 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(h > 0, 2 * state.r / h, np.nan)
        return resolved, ratio

    def _void_fraction(self, state) -> np.ndarray:
        """The local void fraction each particle's drag law sees: one minus the solid
        fraction of all particles in the cell that holds its centre (``solid_fraction``,
        exact overlaps), in 2D converted to the equivalent 3D value
        (``CouplingParameters.void_fraction_3d``), bounded below by
        ``min_void_fraction`` and kept below 1; NaN outside the mesh. Collective."""
        solid, found = self._at_particles(self.solver.solid_fraction, state.n)
        alpha = 1.0 - np.minimum(solid, 1.0)
        if self.gdim == 2 and self.params.void_fraction_3d:
            alpha = void_fraction_3d(alpha)
        alpha = np.clip(alpha, self.params.min_void_fraction, 1.0 - 1e-12)
        return np.where(found, alpha, np.nan)

    def remove_from_void_fraction_history(self, state, sink, leaving) -> None:
        """The particles ``leaving`` (a mask over ``state``, the same on every rank:
        removed at the outlet after this step) taken out of the fluid's void-fraction
        history as ``sink`` (this step's) spread them (VANS; other methods: nothing to
        do). Collective."""
        self.method.remove_from_void_fraction_history(state, sink, leaving)

    # ------------------------------------------------------------------- steps
    def prepare(self, state, new=None) -> ParticleSink:
        """Before the fluid step: classify the particles and fill the solver's sink
        fields (``solid_fraction``, ``chi``, ``u_s``, and the method's exchange; with no
        particles every one of them is emptied). ``new``: a mask of the particles
        injected since the last step (VANS puts them into the void fraction's history
        too). Returns the ``ParticleSink`` that ``compute`` takes. Collective."""
        s, P, method, prof = self.solver, self.projector, self.method, self.profile
        n_own = P.loc.num_owned
        with prof.part("coupling.locate"):
            resolved, ratio = self._classify(state)
        method.adjust_regimes(state, resolved, ratio)
        with prof.part("coupling.solid_fraction"):
            pen = np.arange(state.n) if method.penalizes_unresolved else np.flatnonzero(resolved)
            vols = P.volumes(state, None if len(pen) == state.n else pen)
            overlaps = None  # every particle's overlaps, computed once (the overlap kernel)
            if method.wants_overlaps(self.params):
                overlaps = P.overlaps(state, np.arange(state.n))
            if len(pen) == state.n:
                vol_all = vols[0]
            elif overlaps is not None:  # the solid volume per cell is their sum
                vol_all = np.bincount(overlaps[1], weights=overlaps[2], minlength=P.loc.num_cells)
            else:
                vol_all = P.solid_volume(state)
            s.solid_fraction.x.array[:n_own] = np.minimum(
                vol_all[:n_own] / P.cell_volume[:n_own], 1.0
            )
            s.solid_fraction.x.scatter_forward()
            P.project(state, s.chi, s.u_s, volumes=vols)
            alpha = self._void_fraction(state)
        lift = u_start = reaction = None
        if self.params.forces:
            with prof.part("coupling.lift"):
                u_start = self.probe.evaluate(state.x)[0]  # u^n at the particles
                if self.lift_names:
                    lift = self._lift(state, resolved, u_start)
                if self.unsteady is not None:  # what the particles got last step
                    reaction = self.unsteady.after_step(state)
        extra = lift if reaction is None else reaction if lift is None else lift + reaction
        with prof.part("coupling.sink"):
            unres = np.flatnonzero(~resolved)
            ex, kernel = method.prepare(state, unres, alpha, new, overlaps, extra)
        return ParticleSink(
            state.n, state.id.copy(), resolved, ratio, alpha, vols[0], ex, kernel, lift, u_start
        )

    def state_dict(self) -> dict:
        """What the forces carry from step to step (the unsteady forces' history)."""
        return {} if self.unsteady is None else self.unsteady.state_dict()

    def load_state_dict(self, d: dict) -> None:
        if self.unsteady is not None:
            self.unsteady.load_state_dict(d)

    def _lift(self, state, resolved, u) -> np.ndarray:
        """The lift forces ``params.forces`` (``fem_dem.coupling.lift``) on the unresolved
        particles inside the mesh, (N, 3), from the fluid's velocity and vorticity at
        their centres as the solver has them now (u^n: before the step), and their
        velocity and spin. The velocity is the solver's (VANS: interstitial; the Brinkman
        one superficial, which in a dense region understates the slip by the void
        fraction). Collective."""
        g, s = self.gdim, self.solver
        vort = self.probe.vorticity(state.x)
        sel = ~resolved & ~np.isnan(u[:, 0])
        F = np.zeros((state.n, 3))
        if sel.any():
            slip = np.zeros((int(sel.sum()), 3))
            slip[:, :g] = u[sel] - state.v[sel, :g]
            rho_f, mu = float(s.rho.value), float(s.mu.value)
            F[sel] = lift_force(
                self.lift_names, slip, vort[sel], state.w[sel], state.r[sel], rho_f, mu, g
            )
        return F

    def compute(self, state, sink: ParticleSink) -> tuple[np.ndarray, np.ndarray, ForceReport]:
        """After the fluid step: force and torque on every particle (N, 3), the same on
        every rank, from the new fluid solution and the ``sink`` that ``prepare`` made
        for these particles before the step. Collective."""
        if not isinstance(sink, ParticleSink):
            raise TypeError("compute needs the ParticleSink that prepare(state) returned")
        if sink.n != state.n or not np.array_equal(sink.ids, state.id):
            raise ValueError(
                f"the sink was prepared for {sink.n} other particles (the state has "
                f"{state.n}): call prepare(state) after adding or removing particles"
            )
        n = state.n
        F = np.zeros((n, 3))
        T = np.zeros((n, 3))
        Fx = np.zeros((n, 3))  # exchange part
        with self.profile.part("coupling.point_evaluation"):
            u, gradp = self.probe.evaluate(state.x)
        with self.profile.part("coupling.forces"):
            self.method.forces(state, sink, u, gradp, F, Fx)
        idx = np.flatnonzero(sink.resolved)
        if len(idx):
            with self.profile.part("coupling.penalty_forces"):
                Fi, Ti = self._penalty_forces(state, idx, sink.penalized_volume)
            Fx[idx], T[idx] = Fi, Ti
        if sink.lift is not None:  # its reaction is in the fluid step that just ran
            Fx += sink.lift
        F += Fx
        Fu = m_x = None
        if self.unsteady is not None:  # (the reaction: in the next fluid step)
            with self.profile.part("coupling.unsteady"):
                grad = self.probe.velocity_gradient(state.x)
                sel = ~sink.resolved & ~np.isnan(u[:, 0]) & ~np.isnan(sink.u_start[:, 0])
                Fu, m_x = self.unsteady.forces(state, sel, sink.u_start, u, grad)
            F += Fu
        rep = ForceReport(
            sink.resolved, sink.d_over_h, sink.void_fraction, Fx, sink.lift, Fu, m_x, u
        )
        return F, T, rep

    def _penalty_forces(self, state, idx, pen_vol):
        """Integrated penalty force and torque on the resolved particles ``idx``."""
        g, comm = self.gdim, self.solver.comm
        offs, ocells, ovols = self.projector.overlaps(state, idx)
        share = ovols / np.maximum(pen_vol[ocells], 1e-300)
        F_form, *M_forms = self._penalty_forms.on(np.unique(ocells))
        Fc = self.cell_vectors(F_form)
        Mc = [self.cell_vectors(f) for f in M_forms]  # Mc[a][c, b] = int x_a f_b
        pid = np.repeat(np.arange(len(idx)), np.diff(offs))
        Fi = np.zeros((len(idx), 3))
        Ti = np.zeros((len(idx), 3))
        np.add.at(Fi[:, :g], pid, share[:, None] * Fc[ocells])
        xi = state.x[idx][pid]
        # int (x - x_i) x f = M - x_i x F, with M_ab = int x_a f_b
        comps = [(0, 1, 2)] if g == 2 else [(1, 2, 0), (2, 0, 1), (0, 1, 2)]
        for a, b, e in comps:
            m = Mc[a][ocells, b] - Mc[b][ocells, a]
            m -= xi[:, a] * Fc[ocells, b] - xi[:, b] * Fc[ocells, a]
            np.add.at(Ti[:, e], pid, share * m)
        Fi_all, Ti_all = np.empty_like(Fi), np.empty_like(Ti)
        comm.Allreduce(Fi, Fi_all, op=MPI.SUM)
        comm.Allreduce(Ti, Ti_all, op=MPI.SUM)
        return Fi_all, Ti_all
