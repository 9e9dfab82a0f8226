"""The protocol of an unresolved-particle method (a "sink"): what it puts into the
fluid before the step and what forces it gives the particles after it.

``HydrodynamicForces`` classifies the particles (resolved: penalized in the solid
fraction; unresolved: this method's), projects the solid fraction, and calls:

1. ``adjust_regimes(state, resolved, ratio)``: a method may change the classification
   (VANS: every particle is unresolved);
2. ``prepare(state, idx, alpha, new, overlaps, extra)`` before the fluid step, for the
   unresolved particles ``idx``: fill the fluid's exchange fields, with the reaction of
   the ``extra`` forces (N, 3) (the lift, ``CouplingParameters.forces``; None without)
   if the method has reactions; returns the lagged exchange coefficients (N,) or None,
   and the spreading kernel or None, which the ``ParticleSink`` keeps for step 3;
3. ``forces(state, sink, u, gradp, F, Fx)`` after the fluid step: add the unresolved
   particles' forces to F (all) and Fx (the exchange part, whose reaction the fluid
   carried);
4. ``remove_from_void_fraction_history(state, sink, leaving)`` when particles leave at
   the outlet.

Class attributes say what the method needs: ``penalizes_unresolved`` (the unresolved
particles' volume enters chi_s too), ``wants_overlaps(params)`` (all particles' cell
overlaps, computed once per step). A method keeps no state across steps that a
checkpoint would need: what carries over (VANS's void-fraction history) lives in the
fluid solver.
"""

from __future__ import annotations

import abc

import numpy as np

__all__ = ["UnresolvedSink"]


class UnresolvedSink(abc.ABC):
    """Base of the methods. ``forces``: the ``HydrodynamicForces`` it serves (its solver,
    projector, probe, parameters, drag law and cell helpers)."""

    name = ""
    penalizes_unresolved = False

    def __init__(self, forces):
        self.hf = forces
        self.solver, self.params, self.law = forces.solver, forces.params, forces.law
        self.gdim = forces.gdim

    @staticmethod
    def wants_overlaps(params) -> bool:
        """Whether ``prepare`` takes every particle's cell overlaps."""
        return False

    def adjust_regimes(self, state, resolved: np.ndarray, ratio: np.ndarray) -> None:
        """Change ``resolved`` in place if the method decides the regimes itself."""
        return  # by default: the d/h classification stands

    @abc.abstractmethod
    def prepare(self, state, idx, alpha, new=None, overlaps=None, extra=None):
        """Before the fluid step: the exchange of the unresolved particles ``idx`` into
        the fluid, with the reaction of the ``extra`` forces (N, 3) or None; returns
        (lagged coefficients (N,) or None, kernel or None)."""

    @abc.abstractmethod
    def forces(self, state, sink, u, gradp, F, Fx) -> None:
        """After the fluid step: the unresolved particles' forces added to F and their
        exchange part to Fx ((N, 3) each), from the new u and grad p at the particles."""

    def remove_from_void_fraction_history(self, state, sink, leaving) -> None:
        """Nothing to do, but for a method whose fluid keeps a void-fraction history."""
        return

    # shared by the methods that push on points
    def point_pressure_force(self, state, unres, gradp, F) -> None:
        """``-V_i grad p(x_i)`` on the unresolved particles inside the mesh (``unres``)."""
        if unres.any():
            F[unres, : self.gdim] -= state.volume[unres, None] * gradp[unres]
