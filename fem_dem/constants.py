"""Physical constants and the rig's liquid, once (SI units)."""

from __future__ import annotations

__all__ = ["G", "WATER_DENSITY", "WATER_VISCOSITY"]

G = 9.81  # gravitational acceleration (m/s^2)
WATER_DENSITY = 998.0  # kg/m^3, at 20 C
WATER_VISCOSITY = 1.0e-3  # Pa s, at 20 C
