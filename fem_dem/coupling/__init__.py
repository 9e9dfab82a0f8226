"""The only package that knows both dolfinx and the particle arrays: particle-mesh
transfer (solid fraction, solid velocity), mesh-particle point evaluation, the coupled
loop and particle injection."""

from __future__ import annotations

from fem_dem import lazy

# name -> module, imported on first use (fem_dem.lazy)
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


__getattr__, __dir__ = lazy.exports(globals(), _WHERE)
