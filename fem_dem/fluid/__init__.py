"""Taylor-Hood Navier-Stokes-Brinkman-Darcy fluid solver."""

from __future__ import annotations

from fem_dem.fluid.boundary import Inlet, Outlet, Symmetry, Wall
from fem_dem.fluid.solver import FluidParameters, FluidSolver, StepInfo
from fem_dem.fluid.vans import VANSSolver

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
