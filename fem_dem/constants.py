"""Physical constants and the rig's liquid (SI units), and the end-time tolerance, once."""

from __future__ import annotations

__all__ = ["END_TOLERANCE", "G", "WATER_DENSITY", "WATER_VISCOSITY", "reached"]

G = 9.81  # gravitational acceleration (m/s^2)
WATER_DENSITY = 998.0  # kg/m^3, at 20 C
WATER_VISCOSITY = 1.0e-3  # Pa s, at 20 C

# t is a sum of steps: it has reached an end time t_end when t >= t_end - END_TOLERANCE dt
END_TOLERANCE = 1e-6


def reached(t: float, t_end: float, dt: float) -> bool:
    """Whether a time ``t`` that is a sum of steps ``dt`` has reached ``t_end``."""
    return t >= t_end - END_TOLERANCE * dt
