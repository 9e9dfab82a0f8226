"""Taylor-Hood Navier-Stokes-Brinkman-Darcy fluid solver."""

from __future__ import annotations

import importlib

# name -> module: imported on first use, so that a light part (the parameters) does
# not pull in dolfinx, PETSc or numba (``fem-dem check`` needs none of them)
_WHERE = {
    "FluidParameters": "fem_dem.fluid.parameters",
    "FluidSolver": "fem_dem.fluid.solver",
    "Inlet": "fem_dem.fluid.boundary",
    "Outlet": "fem_dem.fluid.boundary",
    "StepInfo": "fem_dem.fluid.solver",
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


def __getattr__(name: str):
    if name not in _WHERE:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(_WHERE[name]), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
