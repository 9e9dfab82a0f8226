"""Heat in the coupled run (docs/method.md section 6, "Heat"): the liquid's temperature
(``fem_dem.fluid.heat.TemperatureSolver``) stepped after the fluid with its new
velocity, and the particles' lumped temperatures (``ParticleHeat``) exchanging with it
at their centres.

In each coupled step, after the fluid step and the forces:

1. the liquid's temperature ``T^n`` at each particle: at its centre (the cell the probe
   found for the forces), or, for the particles the sink spreads over a kernel (the
   ``averaged`` and ``vans`` sinks, ``BallKernel``), the kernel mean of the cells' mean
   temperatures; and the slip ``|u^{n+1} - v|``;
2. each particle's exact exponential step over ``dt`` with that ``T_f`` held
   (``ParticleHeat.step``): the heat ``Q_i`` it took (W);
3. ``-Q_i`` into the liquid, as a point sink at the centre (``set_point_sources``) or
   spread over the same kernel (``-Q_i w_ic`` uniformly over cell c: the adjoint of the
   kernel mean), so that ``int q dx = -sum Q_i`` to round-off; then the liquid's step
   ``T^n -> T^{n+1}`` (BDF1, then BDF2) with ``u^{n+1}`` (VANS: with the void fraction).

A point sink heats the liquid at the very point it samples: on cells smaller than the
particle the exchange then collapses (a packed bed's outflow rise was 6 % short of its
1D model on cells of 1.3 d and 81 % short on cells of 0.64 d with point sampling), so
the spread particles sample and heat alike over their kernel.

So what the particles gain the liquid's equation loses in the same step: with P1
temperatures and the coupled scheme's velocity (``(q, div u) = 0`` for every P1 ``q``),
in a closed adiabatic box, the liquid's BDF energy change (``E^1 - E^0``, then ``1.5
E^{n+1} - 2 E^n + 0.5 E^{n-1}``) is minus the particles' gain, to round-off, step by
step (``tests/test_run_heat.py``). In VANS with moving particles the advective form
with ``alpha^{n+1}`` keeps ``int alpha rho c_p T`` only as far as the discrete
continuity does, not to round-off. Penalized particles (the Brinkman method's resolved
ones) do not exchange heat: ``fem-dem check`` refuses heat where they occur."""

from __future__ import annotations

import numpy as np
import ufl
from dolfinx import fem
from mpi4py import MPI

from fem_dem import kernels
from fem_dem.fluid.heat import TemperatureSolver
from fem_dem.fluid.probes import gather_from_owners
from fem_dem.fluid.solver import checkpoint_rows

__all__ = ["CoupledHeat"]


class CoupledHeat:
    """The liquid's and the particles' temperatures of a ``Simulation``.

    Args:
        fluid: the FluidSolver (or VANSSolver) of the run.
        probe: the run's ``ParticleProbe`` (its cells locate the particles).
        conditions: ``{facet tag: FixedTemperature | HeatFlux | Adiabatic}``.
        params: ``HeatParameters`` (``rho_cp`` the liquid's, ``k``, degree, SUPG).
        particles: ``ParticleHeat`` (the particles' properties, closure and ``T0``).
        T0: the liquid's initial temperature (K).
    """

    def __init__(self, fluid, probe, conditions, params, particles, T0):
        self.fluid, self.probe, self.particles = fluid, probe, particles
        u = ufl.split(fluid.solution)[0]
        self.alpha = fluid.alpha
        self.liquid = TemperatureSolver(
            fluid.tmesh, conditions, params, velocity=u, alpha=self.alpha, T0=T0
        )
        msh = fluid.mesh
        a = 1.0 if self.alpha is None else self.alpha
        self._energy = kernels.form(a * params.rho_cp * self.liquid.T * ufl.dx(domain=msh))
        self.exchanged = 0.0  # heat into the particles since the start (J; per depth in 2D)
        self.rate = 0.0  # this step's, W
        self.max_biot = 0.0
        self.conductance = np.zeros(0)  # each particle's h A in the last step (W/K)

    # ------------------------------------------------------------------ values
    def temperature_at(self, x: np.ndarray) -> np.ndarray:
        """The liquid's temperature at the points ``x`` (N, 3) (NaN outside the mesh).
        Collective."""
        cells = self.probe.locate(np.asarray(x, float))
        owned = (cells >= 0) & (cells < self.probe.loc.num_owned)
        vals = np.zeros((len(x), 1))
        if owned.any():
            T = self.liquid.T
            vals[owned] = T.eval(x[owned], cells[owned].astype(np.int32)).reshape(-1, 1)
        return gather_from_owners(vals, owned, self.fluid.comm)[:, 0]

    def liquid_energy(self) -> float:
        """``int alpha rho c_p T dx`` (J; per unit depth in 2D). Collective."""
        return self.fluid.comm.allreduce(fem.assemble_scalar(self._energy), op=MPI.SUM)

    def particle_energy(self, state) -> float:
        """``sum m c_p T_p`` of the particles (J; per unit depth in 2D)."""
        p = self.particles
        return float(np.sum(p.heat_capacity(state) * p.temperatures(state)))

    # ------------------------------------------------------------------ step
    def step(self, state, void_fraction, dt: float, kernel=None, u=None) -> None:
        """The exchange and the liquid's step (module docstring), after the fluid's step
        and the forces (``void_fraction``: the forces' per particle, NaN outside;
        ``kernel``: the sink's ``BallKernel`` of the averaged particles, or None; ``u``:
        the fluid's velocity at the particles as the forces evaluated it, or None to
        evaluate it here). Collective."""
        Q = np.zeros(state.n)
        spread = np.zeros(state.n, dtype=bool)
        if kernel is not None and len(kernel.idx):
            spread[kernel.idx] = True
        if state.n:
            g = self.fluid.mesh.geometry.dim
            T_f = self.temperature_at(state.x)
            if spread.any():  # the kernel mean of the cells' mean temperatures
                T_k = kernel.mean(self.liquid.cell_means(), self.fluid.comm)[:, 0]
                T_k[~kernel.inside] = np.nan
                T_f[kernel.idx] = T_k
            if u is None:
                u, _ = self.probe.evaluate(state.x)
            slip = np.linalg.norm(u - state.v[:, :g], axis=1)
            slip[~np.isfinite(slip)] = 0.0
            alpha = None
            if self.alpha is not None or self.particles.closure == "gunn":
                alpha = np.where(np.isfinite(void_fraction), void_fraction, 1.0)
                alpha = np.clip(alpha, 1e-6, 1.0)
            Q = self.particles.step(state, T_f, slip, dt, alpha)
            self.conductance = self.particles.coefficient(state, slip, alpha)
            bi = self.particles.biot(state, slip, alpha)
            self.max_biot = float(np.max(bi, initial=0.0))
        cells = self.probe.cells if state.n else np.zeros(0, np.int64)
        owned = np.where((cells >= 0) & (cells < self.probe.loc.num_owned) & ~spread, cells, -1)
        cell_heat = None
        if spread.any():  # -Q_i w_ic into each cell c of the kernel
            n_own = self.fluid.mesh.topology.index_map(self.fluid.mesh.topology.dim).size_local
            cell_heat = kernel.spread(-Q[kernel.idx], n_own)[:, 0]
        self.liquid.set_point_sources(state.x, owned, -Q, cell_heat)
        self.liquid.step(dt)
        self.rate = float(Q.sum())
        self.exchanged += self.rate * dt

    # ------------------------------------------------------------------ restarts
    def state_dict(self) -> dict:
        """The liquid's temperatures cell by cell (rows as the fluid's ``fluid_cells``:
        this rank's owned cells in order), its step count and step, and the exchanged
        heat (the particles' temperatures: ``ParticleHeat.state_dict``, saved with the
        particles)."""
        msh = self.fluid.mesh
        n_own = msh.topology.index_map(msh.topology.dim).size_local
        dofs = self.liquid.V.dofmap.list[:n_own]
        L = self.liquid
        d = {
            "fluid_heat_cT": L.T.x.array[dofs],
            "fluid_heat_cT_n": L.T_n.x.array[dofs],
            "fluid_heat_cT_nm1": L.T_nm1.x.array[dofs],
            "fluid_heat_steps": L.n_steps,
            "fluid_heat_dt": float(L.dt.value),
            "fluid_heat_exchanged": self.exchanged,
        }
        return d

    def load_state_dict(self, fluid_d: dict, particles_d: dict) -> None:
        """Continue from ``state_dict`` (its cell arrays gathered from all ranks, in the
        order of ``fluid_d["fluid_cells"]``) and the particles' temperatures. Collective."""
        if "fluid_heat_cT" not in fluid_d or "heat_T" not in particles_d:
            raise ValueError(
                "the checkpoint has no temperatures (written by a run without [heat]): "
                "resume it with the case as it was, or start this one afresh"
            )
        rows, local = checkpoint_rows(self.fluid.mesh, fluid_d["fluid_cells"])
        dofs = self.liquid.V.dofmap.list[local]
        L = self.liquid
        for key, f in (("", L.T), ("_n", L.T_n), ("_nm1", L.T_nm1)):
            f.x.array[dofs] = np.asarray(fluid_d[f"fluid_heat_cT{key}"])[rows[local]]
            f.x.scatter_forward()
        L.n_steps = int(fluid_d["fluid_heat_steps"])
        L.dt.value = float(fluid_d["fluid_heat_dt"])
        self.exchanged = float(fluid_d["fluid_heat_exchanged"])
        self.particles.load_state_dict(particles_d)
