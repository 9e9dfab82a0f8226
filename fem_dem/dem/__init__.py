"""Discrete element method (numba): state arrays, neighbour search, contact laws, walls,
integrators and the non-smooth contact solver. Never imports dolfinx."""

from __future__ import annotations

from fem_dem import lazy

# name -> module, imported on first use (fem_dem.lazy)
_WHERE = {
    "DEM": "fem_dem.dem.engine",
    "Material": "fem_dem.dem.state",
    "PairTable": "fem_dem.dem.state",
    "ParticleState": "fem_dem.dem.state",
    "Timings": "fem_dem.dem.engine",
    "rayleigh_time": "fem_dem.dem.state",
}

__all__ = [
    "DEM",
    "Material",
    "PairTable",
    "ParticleState",
    "Timings",
    "rayleigh_time",
]


__getattr__, __dir__ = lazy.exports(globals(), _WHERE)
