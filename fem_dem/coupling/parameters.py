"""The coupling's parameters and their defaults, in one place (docs/method.md section 4).

``Simulation``, the cases and the command line read these; ``HydrodynamicForces``
takes them whole.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

from fem_dem.coupling.sinks import REGISTRY

__all__ = ["FORCES", "KERNELS", "SINKS", "CouplingParameters", "InjectionParameters"]

SINKS = tuple(REGISTRY)  # the unresolved-particle methods (fem_dem.coupling.sinks)
# the forces beyond the drag and the pressure-gradient force (CouplingParameters.forces):
# the lift (fem_dem.coupling.lift) and the unsteady forces (fem_dem.coupling.unsteady)
FORCES = ("saffman_mei", "magnus", "virtual_mass", "basset")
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
        forces: the unresolved particles' forces beyond the drag and the
            pressure-gradient force, by name (``FORCES``): the lift
            (``fem_dem.coupling.lift``: ``"saffman_mei"``, the shear lift; ``"magnus"``,
            the rotational lift), each evaluated at the start of the step from the
            fluid's u^n and vorticity at the particle's centre and the particle's
            velocity and spin, its reaction in the same fluid step where the method has
            one (``"drag"``: point forces; ``"averaged"`` and ``"vans"``: spread over the
            particle's kernel); and the unsteady forces (``fem_dem.coupling.unsteady``:
            ``"virtual_mass"``, ``"basset"``), their implicit part the particle's
            inertia, their reaction in the next fluid step. The third law holds to
            round-off (the unsteady forces' one step apart).
        added_mass_coefficient: ``C_VM`` of ``"virtual_mass"`` (1/2: a sphere).
        history_window: the window of ``"basset"``'s history integral (s): the slip
            increments of the last ``round(history_window / dt)`` steps.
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
    forces: tuple = ()
    added_mass_coefficient: float = 0.5
    history_window: float = 0.1

    def __post_init__(self):
        if isinstance(self.forces, list):  # (a case file's list)
            object.__setattr__(self, "forces", tuple(self.forces))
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
        if self.unresolved_sink not in REGISTRY:
            raise ValueError(
                f"CouplingParameters.unresolved_sink must be one of {tuple(REGISTRY)}, "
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
        if not isinstance(self.forces, tuple) or not all(isinstance(f, str) for f in self.forces):
            raise ValueError(
                "CouplingParameters.forces must be a list of force names "
                f"{list(FORCES)}, got {self.forces!r}"
            )
        bad = [f for f in self.forces if f not in FORCES]
        if bad:
            raise ValueError(
                f"CouplingParameters.forces: unknown force {bad[0]!r}; the forces are "
                f"{list(FORCES)} (the drag and the pressure-gradient force are always on)"
            )
        if not (np.isfinite(self.added_mass_coefficient) and self.added_mass_coefficient >= 0):
            raise ValueError(
                "CouplingParameters.added_mass_coefficient must be >= 0 (1/2 for a sphere), "
                f"got {self.added_mass_coefficient!r}"
            )
        if not (np.isfinite(self.history_window) and self.history_window > 0):
            raise ValueError(
                "CouplingParameters.history_window must be > 0 (s), " f"got {self.history_window!r}"
            )
        if len(set(self.forces)) != len(self.forces):
            raise ValueError(f"CouplingParameters.forces names a force twice: {list(self.forces)}")
        for name in ("kernel_order", "ball_order", "projection_order"):
            v = getattr(self, name)
            if not (isinstance(v, int | np.integer) and 1 <= v <= 16):
                raise ValueError(f"CouplingParameters.{name} must be an integer 1..16, got {v!r}")


# ------------------------------------------------------------------------ injection
def _finite_vector(name: str, value, sizes=(2, 3)) -> tuple[float, ...]:
    try:
        vec = tuple(float(c) for c in value)
    except (TypeError, ValueError):
        raise ValueError(
            f"InjectionParameters.{name} must be a sequence of {' or '.join(map(str, sizes))} "
            f"numbers, got {value!r}"
        ) from None
    if len(vec) not in sizes:
        raise ValueError(
            f"InjectionParameters.{name} must have {' or '.join(map(str, sizes))} "
            f"coordinates, got {len(vec)}: {value!r}"
        )
    if not all(math.isfinite(c) for c in vec):
        raise ValueError(f"InjectionParameters.{name} must be finite, got {value!r}")
    return vec


def _integer(name: str, value, minimum: int) -> int:
    ok = isinstance(value, numbers.Real) and not isinstance(value, bool)
    try:
        ok = ok and float(value).is_integer() and int(value) >= minimum
    except OverflowError:
        ok = False
    if not ok:
        raise ValueError(
            f"InjectionParameters.{name} must be an integer >= {minimum}, got {value!r}"
        )
    return int(value)


def _positive(name: str, value, unit: str) -> float:
    ok = isinstance(value, numbers.Real) and not isinstance(value, bool)
    v = float(value) if ok else math.nan
    if not (math.isfinite(v) and v > 0):
        raise ValueError(
            f"InjectionParameters.{name} must be a positive finite number ({unit}), got {value!r}"
        )
    return v


@dataclass(frozen=True, kw_only=True)
class InjectionParameters:
    """What an Injector places, where, when and how fast. SI units; validated when made.

    Attributes:
        lo, hi: opposite corners of the injection box (m), 2 coordinates in 2D, 3 in
            3D, ``lo < hi`` in every direction. Centres lie in the box shrunk by the
            particle's radius (the particles lie inside it).
        count: total number of particles N (>= 0).
        rate: particles per second (> 0).
        t_start: time (s, >= 0) from which particles come: ``floor(rate (t - t_start)
            + 1e-9)`` of them are due at time t, up to ``count``.
        diameter: mean diameter (m); it and its spread must fit the box.
        diameter_spread: relative spread s in [0, 1): diameters uniform in
            ``[diameter (1 - s), diameter (1 + s)]`` (0: all the same).
        density: particle density (kg/m^3).
        material: the particles' type (index into the DEM's materials).
        velocity: ``"fluid"`` (the fluid velocity at the centre when placed) or the
            initial velocity (m/s), 2 components in 2D, 3 in 3D. Angular velocity 0.
        seed: seed of the numpy Generator that draws diameters and centres (>= 0).
        max_tries: centres tried per particle before the region counts as full (>= 1).
    """

    lo: tuple[float, ...]
    hi: tuple[float, ...]
    count: int
    rate: float
    t_start: float = 0.0
    diameter: float
    diameter_spread: float = 0.0
    density: float
    material: int = 0
    velocity: str | tuple[float, ...] = "fluid"
    seed: int = 0
    max_tries: int = 200

    def __post_init__(self):
        def put(name, value):
            object.__setattr__(self, name, value)

        lo, hi = _finite_vector("lo", self.lo), _finite_vector("hi", self.hi)
        if len(lo) != len(hi):
            raise ValueError(
                f"InjectionParameters.lo and hi must have as many coordinates (the "
                f"dimension), got lo={lo} and hi={hi}"
            )
        for k, (a, b) in enumerate(zip(lo, hi, strict=True)):
            if not a < b:
                raise ValueError(
                    f"InjectionParameters.lo must be below hi in every direction: direction "
                    f"{k} has lo={a} >= hi={b}; swap or widen them"
                )
        put("lo", lo)
        put("hi", hi)
        put("count", _integer("count", self.count, 0))
        put("rate", _positive("rate", self.rate, "particles per second"))
        t0 = float(self.t_start) if isinstance(self.t_start, numbers.Real) else math.nan
        if not (math.isfinite(t0) and t0 >= 0):
            raise ValueError(
                f"InjectionParameters.t_start must be a finite time >= 0 (s), got {self.t_start!r}"
            )
        put("t_start", t0)
        put("diameter", _positive("diameter", self.diameter, "m"))
        s = self.diameter_spread
        if not (isinstance(s, numbers.Real) and math.isfinite(s) and 0 <= s < 1):
            raise ValueError(
                f"InjectionParameters.diameter_spread must be in [0, 1) (relative), got {s!r}"
            )
        put("diameter_spread", float(s))
        d_max = self.diameter * (1 + self.diameter_spread)
        extent = min(b - a for a, b in zip(lo, hi, strict=True))
        if d_max > extent:
            raise ValueError(
                f"InjectionParameters.diameter does not fit the region: the largest diameter "
                f"{d_max:g} m exceeds the region's smallest extent {extent:g} m; enlarge the "
                "region or make the particles smaller"
            )
        put("density", _positive("density", self.density, "kg/m^3"))
        put("material", _integer("material", self.material, 0))
        v = self.velocity
        if isinstance(v, str):
            if v != "fluid":
                raise ValueError(
                    f"InjectionParameters.velocity must be 'fluid' or a tuple of "
                    f"{len(lo)} numbers (m/s), got {v!r}"
                )
        else:
            v = _finite_vector("velocity", v, sizes=(len(lo),))
        put("velocity", v)
        put("seed", _integer("seed", self.seed, 0))
        put("max_tries", _integer("max_tries", self.max_tries, 1))

    @property
    def dim(self) -> int:
        """2 or 3: the number of coordinates of the region."""
        return len(self.lo)

    def due(self, t: float) -> int:
        """Number of particles due by time t (s): ``min(count, floor(rate (t - t_start)
        + 1e-9))``, 0 before t_start (the 1e-9 particle absorbs the round-off of a
        time that is a sum of steps)."""
        if t < self.t_start:
            return 0
        return min(self.count, int(math.floor(self.rate * (t - self.t_start) + 1e-9)))
