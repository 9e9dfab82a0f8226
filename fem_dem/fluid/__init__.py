"""Taylor-Hood Navier-Stokes-Brinkman-Darcy fluid solver."""

from __future__ import annotations

from fem_dem import lazy

# name -> module, imported on first use (fem_dem.lazy)
_WHERE = {
    "FluidParameters": "fem_dem.fluid.parameters",
    "FluidSolver": "fem_dem.fluid.solver",
    "Inlet": "fem_dem.fluid.boundary",
    "Outlet": "fem_dem.fluid.boundary",
    "StepInfo": "fem_dem.fluid.schemes",
    "Symmetry": "fem_dem.fluid.boundary",
    "VANSSolver": "fem_dem.fluid.vans",
    "Wall": "fem_dem.fluid.boundary",
}

__all__ = [
    "FluidParameters",
    "FluidSolver",
    "Inlet",
    "Outlet",
    "StepInfo",
    "Symmetry",
    "VANSSolver",
    "Wall",
]


__getattr__, __dir__ = lazy.exports(globals(), _WHERE)
