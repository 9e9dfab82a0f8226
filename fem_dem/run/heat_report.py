"""The run's heat diagnostics as a plug-in (``Run`` calls ``sections``, ``columns``,
``values`` and ``summary``): the liquid's temperature range and outflow (bulk)
temperature, the particles' temperatures, the heat they took, both energies, the
largest Biot number."""

from __future__ import annotations

import math

import numpy as np
import ufl
from dolfinx import fem
from mpi4py import MPI

from fem_dem import case as cs
from fem_dem import kernels
from fem_dem.coupling.heat_exchange import BIOT_LIMIT

__all__ = ["HEAT_COLUMNS", "HeatDiagnostics", "biot_summary"]

HEAT_COLUMNS = (
    "T_liquid_min",
    "T_liquid_max",
    "T_outflow",
    "T_particles_mean",
    "T_particles_min",
    "T_particles_max",
    "heat_to_particles_W",
    "heat_exchanged_J",
    "energy_liquid_J",
    "energy_particles_J",
    "max_biot",
)


class HeatDiagnostics:
    """The temperatures' columns (``HEAT_COLUMNS``; 2D energies and heat per unit
    depth). ``T_outflow`` is the outlet's bulk (flow-weighted) temperature,
    ``int u.n T ds / int u.n ds`` over the facets tagged outlet (empty without one)."""

    def __init__(self, case: cs.Case, outlet_tag: int | None):
        self.case = case
        self.outlet_tag = outlet_tag
        self._forms = None

    def sections(self, fluid, lo, hi) -> dict:
        return {}

    def columns(self) -> list:
        return list(HEAT_COLUMNS)

    def _outflow(self, sim) -> float:
        if self.outlet_tag is None:
            return math.nan
        if self._forms is None:
            msh = sim.fluid.mesh
            ds = ufl.Measure("ds", domain=msh, subdomain_data=sim.fluid.tmesh.facet_tags)
            u = ufl.split(sim.fluid.solution)[0]
            un = ufl.dot(u, ufl.FacetNormal(msh))
            T = sim.heat.liquid.T
            self._forms = (
                kernels.form(un * T * ds(self.outlet_tag)),
                kernels.form(un * ds(self.outlet_tag)),
            )
        comm = sim.fluid.comm
        a, b = (comm.allreduce(fem.assemble_scalar(f), op=MPI.SUM) for f in self._forms)
        return a / b if b > 0 else math.nan

    def values(self, sim, output: bool) -> dict:
        h, s, comm = sim.heat, sim.dem.state, sim.fluid.comm
        T = h.liquid.T.x.array
        n_own = h.liquid.V.dofmap.index_map.size_local
        lo = comm.allreduce(float(T[:n_own].min(initial=np.inf)), op=MPI.MIN)
        hi = comm.allreduce(float(T[:n_own].max(initial=-np.inf)), op=MPI.MAX)
        Tp = h.particles.temperatures(s)
        return {
            "T_liquid_min": lo,
            "T_liquid_max": hi,
            "T_outflow": self._outflow(sim),
            "T_particles_mean": float(Tp.mean()) if s.n else "",
            "T_particles_min": float(Tp.min()) if s.n else "",
            "T_particles_max": float(Tp.max()) if s.n else "",
            "heat_to_particles_W": h.rate,
            "heat_exchanged_J": h.exchanged,
            "energy_liquid_J": h.liquid_energy(),
            "energy_particles_J": h.particle_energy(s),
            "max_biot": h.max_biot,
        }

    def summary(self, sim) -> dict:
        """The heat the particles took since the start (the largest Biot number and its
        warning come from the whole time series: ``series_summary``)."""
        return {"heat_exchanged_J": sim.heat.exchanged}


def biot_summary(max_biot: float) -> dict:
    """The summary's ``max_biot`` and, above ``BIOT_LIMIT``, a ``biot_warning``."""
    out = {"max_biot": max_biot}
    if max_biot > BIOT_LIMIT:
        out["biot_warning"] = (
            f"the particles' Biot number reached {max_biot:.3g}, above {BIOT_LIMIT:g}: "
            "their temperature is not uniform and the lumped model (one temperature per "
            "particle) overstates the exchange"
        )
    return out
