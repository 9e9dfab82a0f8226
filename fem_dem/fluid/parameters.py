"""The fluid's parameters and choices (no dolfinx: the case checker reads them)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fem_dem.constants import WATER_DENSITY, WATER_VISCOSITY

__all__ = ["LINEAR_SOLVERS", "SCHEMES", "FluidParameters"]

SCHEMES = ("coupled", "projection")  # the transient steps
LINEAR_SOLVERS = ("direct", "direct-distributed", "iterative")  # the coupled step's


@dataclass
class FluidParameters:
    """Physical and numerical parameters of the fluid (SI units).

    Attributes:
        rho: fluid density (kg/m^3).
        mu: dynamic viscosity (Pa s).
        K: intrinsic permeability of the particle material (m^2): the Brinkman
            penalty parameter (small for impermeable particles).
        eta: exponent of the solid fraction in the penalty ``chi^eta mu/K``.
        K_f: permeability of the filter zone (m^2), used in cells tagged FILTER.
        stabilization: SUPG + grad-div (consistent, vanishes under refinement).
        projection_graddiv: the projection scheme's grad-div term (with
            ``stabilization``; ``fem_dem.fluid.pressure_correction``): True, False, or
            None (the default) for 3D only. Without it the 3D filter channel's clean flow
            blew up within 0.1 s; in 2D the shipped cases run without it.
        body_force: constant body force per unit volume (N/m^3), length gdim, or None.
        scheme: the transient step: "coupled" (the velocity-pressure system in one
            linear solve, ``linear_solver``) or "projection" (incremental pressure
            correction with the resistance in the correction: three smaller solves,
            ``fem_dem.fluid.pressure_correction``).
    """

    rho: float = WATER_DENSITY
    mu: float = WATER_VISCOSITY
    K: float = 1.0e-10
    eta: float = 2.0
    K_f: float = 1.0e-10
    stabilization: bool = True
    projection_graddiv: bool | None = None
    body_force: tuple | None = None
    scheme: str = "coupled"

    def validate(self) -> None:
        for name in ("rho", "mu", "K", "K_f"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"FluidParameters.{name} must be a positive number, got {v!r}")
        if not (np.isfinite(self.eta) and self.eta > 0):
            raise ValueError(f"FluidParameters.eta must be a finite number > 0, got {self.eta!r}")
        if not isinstance(self.stabilization, bool | np.bool_):
            raise TypeError(
                f"FluidParameters.stabilization must be True or False, got {self.stabilization!r}"
            )
        if self.projection_graddiv not in (None, True, False):
            raise TypeError(
                "FluidParameters.projection_graddiv must be None (3D only), True or False, "
                f"got {self.projection_graddiv!r}"
            )
        if self.scheme not in SCHEMES:
            raise ValueError(
                f"FluidParameters.scheme must be one of {SCHEMES}, got {self.scheme!r}"
            )
        if self.body_force is not None:
            f = np.asarray(self.body_force, dtype=float)
            if f.ndim != 1 or len(f) not in (2, 3) or not np.isfinite(f).all():
                raise ValueError(
                    "FluidParameters.body_force must be None or finite, one component per "
                    f"space dimension (N/m^3), got {self.body_force!r}"
                )
