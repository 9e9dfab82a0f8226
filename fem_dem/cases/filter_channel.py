"""The filter channel of docs/method.md section 7: liquid through a porous filter band.

A 2D channel of height H = 40 mm, a uniform inflow U (0.885 m/s in the rig), no-slip
top and bottom, a traction-free outlet, and a porous band of thickness t
(0.5 mm) and permeability K_f (1e-10 m^2) across it, at x = length_up. The case holds
no particles (the coupling, ``fem_dem.coupling``, adds them), so this is the clean
filter: its pressure drop is Darcy's ``mu U t / K_f`` once the flow is steady.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from mpi4py import MPI

from fem_dem.cases.filter_geometry import (
    INLET_VELOCITY,
    PROBE_DISTANCE,
    RAMP_TIME,
    FilterGeometry,
)
from fem_dem.fluid import FluidParameters, FluidSolver, Inlet, Outlet, Wall
from fem_dem.fluid.probes import cross_section_mean
from fem_dem.mesh import Tags, filter_channel

__all__ = ["FilterChannel", "FilterGeometry"]


@dataclass
class FilterChannel:
    """The clean-filter flow: mesh, solver, and the pressure-drop diagnostics.

    Args:
        geometry: FilterGeometry.
        U: inlet velocity (m/s), uniform.
        ramp_time: inflow ramp (s).
        fluid: FluidParameters (water by default; K_f is the filter's permeability).
        probe_distance: the pressure drop is the difference of cross-section means at
            this distance upstream of the filter face and downstream of its back (m).
        depth: 0 for the 2D channel, else the 3D channel's depth (m; ``pressure_drop``
            is 2D only).
    """

    geometry: FilterGeometry = field(default_factory=FilterGeometry)
    U: float = INLET_VELOCITY
    ramp_time: float = RAMP_TIME
    fluid: FluidParameters = field(default_factory=FluidParameters)
    probe_distance: float = PROBE_DISTANCE
    linear_solver: str = "direct"
    petsc_options: dict | None = None
    depth: float = 0.0
    comm: MPI.Comm = field(default_factory=lambda: MPI.COMM_WORLD)

    def __post_init__(self):
        if not self.U > 0:
            raise ValueError(f"FilterChannel: inlet velocity U must be > 0, got {self.U}")
        g = self.geometry
        if not 0 < self.probe_distance < min(g.length_up, g.length_down):
            raise ValueError(
                f"probe_distance {self.probe_distance} must lie inside the channel on both sides"
            )
        self.tmesh = filter_channel(
            self.comm,
            g.length_up,
            g.length_down,
            g.height,
            g.filter_thickness,
            g.h_filter,
            g.h_coarse,
            g.fine_width,
            depth=self.depth,
        )
        bcs = {
            Tags.INLET: Inlet(U=self.U, profile="uniform", ramp_time=self.ramp_time),
            Tags.WALL: Wall(),
            Tags.OUTLET: Outlet(),
        }
        self.solver = FluidSolver(
            self.tmesh,
            bcs,
            self.fluid,
            filter_tag=Tags.FILTER,
            linear_solver=self.linear_solver,
            petsc_options=self.petsc_options,
        )

    def darcy_pressure_drop(self) -> float:
        """``mu U t / K_f`` (Pa): the clean filter's pressure drop by Darcy's law."""
        return self.fluid.mu * self.U * self.geometry.filter_thickness / self.fluid.K_f

    def pressure_drop(self) -> dict:
        """Pressure drops (Pa): across the filter (cross-section means at probe_distance
        on either side) and inlet minus outlet."""
        g = self.geometry
        p = self.solver.p
        x0, x1 = g.x_filter
        d = self.probe_distance
        L = g.length_up + g.filter_thickness + g.length_down
        mean = lambda x: cross_section_mean(p, x, 0.0, g.height)  # noqa: E731
        return {
            "filter": mean(x0 - d) - mean(x1 + d),
            "inlet_outlet": mean(1e-9 * L) - mean(L * (1 - 1e-9)),
        }

    def max_speed(self) -> float:
        u = self.solver.velocity_values()
        return self.comm.allreduce(float(np.sqrt((u**2).sum(axis=1)).max(initial=0.0)), op=MPI.MAX)
