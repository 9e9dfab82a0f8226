"""The only package that knows both dolfinx and the particle arrays: particle-mesh
transfer (solid fraction, solid velocity), mesh-particle point evaluation, the coupled
loop and particle injection."""

from __future__ import annotations

from fem_dem.coupling.forces import ForceReport, HydrodynamicForces, ParticleSink
from fem_dem.coupling.geometry import particle_quadrature
from fem_dem.coupling.injection import InjectionParameters, Injector
from fem_dem.coupling.parameters import CouplingParameters
from fem_dem.coupling.probe import ParticleProbe
from fem_dem.coupling.projection import SolidProjector
from fem_dem.coupling.simulation import Simulation
from fem_dem.locate import CellLocator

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
