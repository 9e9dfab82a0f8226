"""The contract of a transient scheme: what ``FluidSolver.step`` asks of the coupled
step (``fem_dem.fluid.coupled.CoupledStep``) and of the pressure-correction step
(``fem_dem.fluid.pressure_correction.ProjectionStep``).

``FluidSolver.step`` sets the BDF coefficients, the time and the boundary data of the
new step, calls the scheme's ``step()`` (which writes the new solution into
``solver.solution``), and then shifts the history. Light module: no dolfinx.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

__all__ = ["StepInfo", "TransientScheme", "ksp_prefix"]

_KSP_IDS = itertools.count()  # a fresh options prefix for every KSP of the process


def ksp_prefix(name: str = "fluid") -> str:
    """A PETSc options prefix no other solver of this process has (``name_N_``)."""
    return f"{name}_{next(_KSP_IDS)}_"


@dataclass
class StepInfo:
    """What one solve cost: seconds in assembly and in the linear solve, Krylov iterations."""

    t_assemble: float = 0.0
    t_solve: float = 0.0
    iterations: int = 0


@runtime_checkable
class TransientScheme(Protocol):
    """A transient scheme of a FluidSolver, built at its first step. Collective."""

    #: what its kept preconditioner was built from (a checkpoint carries it), or None
    kept: dict | None

    def step(self) -> StepInfo:
        """One step at the solver's current BDF coefficients, time and boundary data:
        the new (u, p) into ``solver.solution``. Raises FloatingPointError on every rank
        if the step blew up."""
        ...

    def restart(self, kept: dict | None = None) -> None:
        """Forget what the solvers keep from step to step; given ``kept``, rebuild the
        kept preconditioner from those ingredients at the next step."""
        ...
