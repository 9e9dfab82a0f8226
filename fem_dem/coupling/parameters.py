"""The coupling's parameters and their defaults, in one place (docs/method.md section 4).

``Simulation``, the cases and the command line read these; ``HydrodynamicForces``
takes them whole.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["KERNELS", "SINKS", "CouplingParameters"]

SINKS = ("drag", "penalty", "averaged", "vans")
KERNELS = ("ball", "centre", "overlap")


@dataclass(frozen=True)
class CouplingParameters:
    """How particles and fluid act on each other (Brinkman method).

    Attributes:
        drag_law: drag law of the unresolved particles (``fem_dem.coupling.drag.LAWS``).
        resolved_ratio: a particle with ``d / h`` above this (h: the size of the cell
            that holds its centre) is resolved: it is in the penalized solid fraction
            and gets the integrated penalty force; at or below, the drag law.
        unresolved_sink: how unresolved particles act on the fluid: ``"drag"`` (the
            reaction of their drag as point forces, implicit in u; momentum balances
            to round-off), ``"penalty"`` (their volume in chi_s like resolved ones), or
            ``"averaged"`` (for dense regions: the particle's volume, drag and
            pressure-gradient force spread over the cells its ball of radius
            ``smoothing_length`` overlaps; the drag sees the interstitial slip
            ``u/alpha - v`` at the ball's void fraction; the liquid feels
            ``-(1 - phi_u) grad p``; momentum balances to round-off), or ``"vans"``
            (the same spreading for a ``VANSSolver``: the spread solid fraction becomes
            the fluid's void fraction, the drag sees the interstitial ``u - v``).
        void_fraction_kernel: how the ``"averaged"`` and ``"vans"`` sinks spread a
            particle over the cells: ``"ball"`` (over the ball of radius
            ``smoothing_length`` centred on it; its void fraction is the ball mean of
            the solid fraction), ``"centre"`` (the whole particle in the cell that holds
            its centre, the particle centroid method of CFDEMcoupling), or ``"overlap"``
            (its exact overlaps with the cells; a particle cut by the domain's boundary
            counts with the part inside). With ``"centre"`` and ``"overlap"`` the void
            fraction a particle sees is not centred on it: it is the fluid's own (VANS:
            the P1 void fraction, filtered by ``void_fraction_filter`` if given, averaged
            with the particle's weights; the averaged sink: the P1 (lumped) projection of
            the exact solid fraction of all particles, for both kernels), so give the
            cells (or the filter) a few diameters: a cell of one particle's size has a
            void fraction between 0 and 1.
        smoothing_length: 0, or the radius L (m) of the ball over which the drag of an
            unresolved particle averages the fluid velocity and spreads its reaction
            (needs ``unresolved_sink="drag"`` or ``"averaged"``, which requires it;
            about the particle diameter).
        kernel_order: quadrature order of that ball (2q x q [x q] nodes). Give the ball at
            least as many nodes as it covers cells: with fewer, the spread reaction is a
            few point forces again, and a dense region's resistance saturates (measured
            on a packed layer with Ls = d at d/h = 1 and 2: order 2 gives 6 % and 2 % of
            the resistance that order 8 gives, order 4 82 % and 24 %).
        ball_order: quadrature order of the averaged sink's ball in 3D (q x 2q x q
            nodes; in 2D its overlaps with the cells are exact). The ball covers many
            cells: at d/h = 1.1 and L = d, order 4 (128 nodes) put the ball void
            fraction of a packed bed at 0.553 for 0.5, order 8 at 0.50.
        void_fraction_filter: VANS only: 0, or the length L_s (m) of a Helmholtz filter
            ``phi_s - L_s^2 lap phi_s = phi`` (P1, natural boundary condition: the solid
            volume is kept) applied to the spread solid fraction before it becomes the
            fluid's void fraction; about 2 d smooths a fluidized bed's void fraction
            enough to keep the ``d(alpha)/dt`` term stable, but its exponential tail
            spreads a bed's top into its interior (on the fluidized-bed demo's 18 d bed,
            the interior gradient 11 % below Ergun's: docs/method.md section 3).
        projection_order: quadrature order of the particle volume in the 3D solid
            fraction (2D overlaps are exact; at least 2 in 3D).
        min_void_fraction: lower bound of the local void fraction a dense closure sees
            (one minus the solid fraction of all particles in the particle's cell).
        void_fraction_3d: in 2D, give the closures (written for spheres) the
            equivalent 3D void fraction of the disks' area fraction (Hoomans et al.
            1996: a random disk packing's area fraction, about 0.82, stands for a
            sphere packing's 0.64); False: the area fraction as it is.
    """

    drag_law: str = "schiller-naumann"
    resolved_ratio: float = 2.0
    unresolved_sink: str = "drag"
    void_fraction_kernel: str = "ball"
    smoothing_length: float = 0.0
    kernel_order: int = 2
    ball_order: int = 8
    void_fraction_filter: float = 0.0
    projection_order: int = 4
    min_void_fraction: float = 0.3
    void_fraction_3d: bool = True

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Raise ValueError naming the first bad field and what it accepts."""
        from fem_dem.coupling.drag import check_law

        check_law(self.drag_law)
        if not (np.isfinite(self.resolved_ratio) and self.resolved_ratio > 0):
            raise ValueError(
                f"CouplingParameters.resolved_ratio must be a positive number (d/h), "
                f"got {self.resolved_ratio!r}"
            )
        if self.unresolved_sink not in SINKS:
            raise ValueError(
                f"CouplingParameters.unresolved_sink must be one of {SINKS}, "
                f"got {self.unresolved_sink!r}"
            )
        if not (np.isfinite(self.smoothing_length) and self.smoothing_length >= 0):
            raise ValueError(
                f"CouplingParameters.smoothing_length must be >= 0 (m), "
                f"got {self.smoothing_length!r}"
            )
        if self.smoothing_length > 0 and self.unresolved_sink == "penalty":
            raise ValueError(
                "CouplingParameters.smoothing_length needs unresolved_sink='drag' or "
                "'averaged' (got 'penalty')"
            )
        if self.void_fraction_kernel not in KERNELS:
            raise ValueError(
                f"CouplingParameters.void_fraction_kernel must be one of {KERNELS}, "
                f"got {self.void_fraction_kernel!r}"
            )
        spread = self.unresolved_sink in ("averaged", "vans")
        if self.void_fraction_kernel != "ball" and not spread:
            raise ValueError(
                f"CouplingParameters.void_fraction_kernel={self.void_fraction_kernel!r} "
                "spreads particles for the averaged sink or VANS: it needs "
                f"unresolved_sink='averaged' or 'vans' (got {self.unresolved_sink!r})"
            )
        if spread and self.void_fraction_kernel != "ball" and self.smoothing_length > 0:
            raise ValueError(
                "CouplingParameters.smoothing_length is the radius of the averaging ball: "
                f"with void_fraction_kernel={self.void_fraction_kernel!r} it is not used; "
                "remove it (or smooth the VANS void fraction with void_fraction_filter)"
            )
        if spread and self.void_fraction_kernel == "ball" and self.smoothing_length == 0:
            raise ValueError(
                f"CouplingParameters.unresolved_sink={self.unresolved_sink!r} spreads each "
                "particle over a ball: give its radius smoothing_length > 0 (m), e.g. twice "
                "the particle diameter (or void_fraction_kernel='centre' or 'overlap')"
            )
        if not (np.isfinite(self.void_fraction_filter) and self.void_fraction_filter >= 0):
            raise ValueError(
                "CouplingParameters.void_fraction_filter must be >= 0 (m), "
                f"got {self.void_fraction_filter!r}"
            )
        if self.void_fraction_filter > 0 and self.unresolved_sink != "vans":
            raise ValueError(
                "CouplingParameters.void_fraction_filter filters the VANS void fraction: it "
                f"needs unresolved_sink='vans' (got {self.unresolved_sink!r})"
            )
        if not (np.isfinite(self.min_void_fraction) and 0 < self.min_void_fraction < 1):
            raise ValueError(
                "CouplingParameters.min_void_fraction must lie in (0, 1), "
                f"got {self.min_void_fraction!r}"
            )
        if not isinstance(self.void_fraction_3d, bool | np.bool_):
            raise ValueError(
                f"CouplingParameters.void_fraction_3d must be True or False, "
                f"got {self.void_fraction_3d!r}"
            )
        for name in ("kernel_order", "ball_order", "projection_order"):
            v = getattr(self, name)
            if not (isinstance(v, int | np.integer) and 1 <= v <= 16):
                raise ValueError(f"CouplingParameters.{name} must be an integer 1..16, got {v!r}")
