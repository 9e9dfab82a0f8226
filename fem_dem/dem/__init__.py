"""Discrete element method (numba): state arrays, neighbour search, contact laws, walls,
integrators and the non-smooth contact solver. Never imports dolfinx."""

from __future__ import annotations

from fem_dem.dem.engine import DEM, Timings
from fem_dem.dem.state import Material, PairTable, ParticleState, rayleigh_time

__all__ = ["DEM", "Material", "PairTable", "ParticleState", "Timings", "rayleigh_time"]
