"""fem-dem: CFD-DEM for particle-laden liquid flows on FEniCSx.

Subpackages:
    fluid: Taylor-Hood Navier-Stokes-Brinkman solver (dolfinx).
    mesh: built-in and gmsh meshes with named tags.
"""

from __future__ import annotations

import os

# dolfinx partitions meshes with PT-SCOTCH, whose threaded mapping gives a different
# partition on every call (measured: a 10^3 box on 2 ranks, 6 builds, 6 partitions);
# one thread makes the partition, and with it every parallel run, reproducible. Set
# SCOTCH_PTHREAD_NUMBER before importing fem_dem to choose otherwise.
os.environ.setdefault("SCOTCH_PTHREAD_NUMBER", "1")

__version__ = "0.1.0"
__all__ = ["__version__"]
