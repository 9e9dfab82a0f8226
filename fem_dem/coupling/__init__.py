"""The only package that knows both dolfinx and the particle arrays: particle-mesh
transfer (solid fraction, solid velocity), mesh-particle point evaluation, the coupled
loop and particle injection."""

from __future__ import annotations

import importlib

# name -> module: imported on first use, so that a light part (the parameters) does
# not pull in dolfinx, PETSc or numba (``fem-dem check`` needs none of them)
_WHERE = {
    "CellLocator": "fem_dem.locate",
    "CouplingParameters": "fem_dem.coupling.parameters",
    "ForceReport": "fem_dem.coupling.forces",
    "HydrodynamicForces": "fem_dem.coupling.forces",
    "InjectionParameters": "fem_dem.coupling.parameters",
    "Injector": "fem_dem.coupling.injection",
    "ParticleProbe": "fem_dem.coupling.probe",
    "ParticleSink": "fem_dem.coupling.forces",
    "Simulation": "fem_dem.coupling.simulation",
    "SolidProjector": "fem_dem.coupling.solid_fraction",
    "particle_quadrature": "fem_dem.coupling.geometry",
}

__all__ = [
    "CellLocator",
    "CouplingParameters",
    "ForceReport",
    "HydrodynamicForces",
    "InjectionParameters",
    "Injector",
    "ParticleProbe",
    "ParticleSink",
    "Simulation",
    "SolidProjector",
    "particle_quadrature",
]


def __getattr__(name: str):
    if name not in _WHERE:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(_WHERE[name]), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
