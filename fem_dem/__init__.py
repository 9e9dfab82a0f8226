"""fem-dem: CFD-DEM for particle-laden liquid flows on FEniCSx.

Subpackages:
    fluid: Taylor-Hood Navier-Stokes-Brinkman solver (dolfinx).
    mesh: built-in and gmsh meshes with named tags.
"""

from __future__ import annotations

__version__ = "0.1.0"
__all__ = ["__version__"]
