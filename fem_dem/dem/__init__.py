"""Discrete element method (numba): state arrays, neighbour search, contact laws, walls,
integrators and the non-smooth contact solver. Never imports dolfinx."""

from __future__ import annotations

import importlib

# name -> module: imported on first use, so that a light part (the parameters) does
# not pull in dolfinx, PETSc or numba (``fem-dem check`` needs none of them)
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


def __getattr__(name: str):
    if name not in _WHERE:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(_WHERE[name]), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
