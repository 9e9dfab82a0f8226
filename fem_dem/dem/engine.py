"""The DEM driver: walls, time stepping (soft or non-smooth contacts), diagnostics.

    dem = DEM(state, [Material(E=1e7, nu=0.25, restitution=0.5, friction=0.3)],
              gravity=(0, 0, -9.81), dt=1e-5)
    dem.add_box((0, 0, 0), (0.1, 0.1, 0.1), open_top=True)
    dem.step(100)

``contact="soft"``: Hertz-Mindlin (or linear) with velocity Verlet,
``contact="nonsmooth"``: perfectly inelastic hard contacts (nonsmooth.py). The
external force and torque in ``state.f_ext``/``state.t_ext`` (the fluid's) are held
over the steps of one ``step`` call. Never imports dolfinx.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field

import numba
import numpy as np

from fem_dem.dem.contacts import HERTZ, LAWS_2D, LINEAR, contact_forces
from fem_dem.dem.neighbors import build_pairs, max_displacement, transfer_history
from fem_dem.dem.nonsmooth import nonsmooth_velocities
from fem_dem.dem.state import Material, PairTable, ParticleState, rayleigh_time
from fem_dem.dem.validation import (
    as_vector,
    check_arguments,
    check_wall,
    fingerprint,
    wall_plane,
)

__all__ = ["DEM", "LAWS_2D", "RAYLEIGH_LIMIT", "RunningStats", "StepTooLarge", "Timings"]

# soft contacts: a DEM step above this many Rayleigh times is refused (velocity Verlet
# on a Hertz contact gains energy from about 0.8 and blows up to NaN from about 1;
# rayleigh_fraction, 0.2 by default, is where the warning starts)
RAYLEIGH_LIMIT = 1.0
# non-smooth contacts: the most diameters a particle may move in one DEM step (the contact
# search reaches that far; beyond it a step is refused rather than searched O(N^2))
REACH_LIMIT = 10.0


class StepTooLarge(ValueError):
    """A non-smooth step in which a particle would move more than ``REACH_LIMIT``
    diameters: refused before anything moves (a running check, not a bad argument)."""


@dataclass
class RunningStats:
    """Running statistics of a per-step number (constant memory however long the run):
    ``count``, ``sum``, ``max``, ``last`` and ``mean``."""

    count: int = 0
    sum: float = 0.0
    max: float = 0.0
    last: float = 0.0

    def add(self, value) -> None:
        self.count += 1
        self.sum += value
        self.max = value if self.count == 1 else max(self.max, value)
        self.last = value

    @property
    def mean(self) -> float:
        return self.sum / self.count if self.count else 0.0


@dataclass
class Timings:
    """Accumulated wall time (s) per part of the step, and counters."""

    neighbors: float = 0.0
    contacts: float = 0.0
    integration: float = 0.0
    steps: int = 0
    rebuilds: int = 0
    contact_retries: int = 0  # non-smooth steps solved again with a larger reach
    # the non-smooth solver's iterations per step (running statistics, not a list)
    nonsmooth_iterations: RunningStats = field(default_factory=RunningStats)


@numba.njit(cache=True, error_model="numpy")
def _kick(v, w, F, T, m, I, h, dim):
    for i in range(v.shape[0]):
        for c in range(3):
            v[i, c] += h * F[i, c] / m[i]
            w[i, c] += h * T[i, c] / I[i]
        if dim == 2:
            v[i, 2] = 0.0
            w[i, 0] = 0.0
            w[i, 1] = 0.0


@numba.njit(cache=True, error_model="numpy")
def _drift(x, v, dt):
    for i in range(x.shape[0]):
        for c in range(3):
            x[i, c] += dt * v[i, c]


def _skin_of(r: np.ndarray) -> float:
    """The default neighbour-list skin: 0.2 of the smallest diameter (inf if no particle)."""
    return 0.2 * 2.0 * float(r.min(initial=np.inf))


@numba.njit(cache=True, error_model="numpy")
def _max_speed(v):
    out = 0.0
    for i in range(v.shape[0]):
        out = max(out, v[i, 0] * v[i, 0] + v[i, 1] * v[i, 1] + v[i, 2] * v[i, 2])
    return np.sqrt(out)


@numba.njit(cache=True, error_model="numpy")
def _body_forces(F, T, m, g, f_ext, t_ext):
    for i in range(F.shape[0]):
        for c in range(3):
            F[i, c] = m[i] * g[c] + f_ext[i, c]
            T[i, c] = t_ext[i, c]


class DEM:
    """Discrete element method on a ParticleState (the numba engine).

    Args:
        state: ParticleState (modified in place).
        materials: one Material per particle type (``state.type`` indexes it).
        wall_material: Material of the walls (default: the first particle material).
        gravity: (m/s^2), 3 components (in 2D use the y axis: ``(0, -9.81, 0)``).
        dt: time step (s). For soft contacts it must be a fraction of the Rayleigh
            time (``rayleigh_fraction``, default 0.2): a warning says when it is not,
            and above ``RAYLEIGH_LIMIT`` (1) Rayleigh times it is an error.
        skin: neighbour-list skin (m), default 0.2 of the smallest diameter; for
            non-smooth contacts, pairs closer than it, and every pair whose gap the
            step's motion can close, are constraints (the list grows for fast particles).
        contact: "soft" (Hertz-Mindlin / linear) or "nonsmooth".
        model: "hertz" or "linear" (soft contacts); ``k_linear`` (N/m) for "linear".
        omega, tol, max_iterations: non-smooth solver relaxation, gap tolerance as a
            fraction of the smallest diameter, and iteration cap.
        contact_point: torque lever arms to the middle of the overlap (exact angular
            momentum); False uses the radii, as LIGGGHTS does.
        rotation: False keeps every angular velocity at zero (sliding blocks).
        pair_overrides: per-pair restitution/friction, see ``PairTable.build``.
        fluid_density: density of a surrounding fluid (kg/m^3): gravity then acts as
            the buoyant weight ``(m - rho_f V) g``. 0 (default) for dry particles, or
            when the coupling puts buoyancy into ``f_ext`` itself.
        law_2d: 2D Hertz contacts: "bead_row" (default), each disk a row of beads at the
            spacing of their diameter along the depth, so that the contact force is per
            unit depth like the disk's mass (contacts.py); "per_disk", the sphere's
            force in newtons on a metre of depth (far too soft; kept to compare).
        overlap_tolerance: the largest overlap of two particles, or of a particle and
            a wall (``add_wall``), accepted at the start, as a fraction of the smaller
            radius (settled beds have a few percent); larger ones are refused.

    Every argument is checked here (and the walls in ``add_wall``): bad input raises
    ValueError or TypeError naming it, before any step. With soft contacts a step above
    ``RAYLEIGH_LIMIT`` Rayleigh times is refused, one above ``rayleigh_fraction`` warned.
    """

    engine = "numba"

    def __init__(
        self,
        state: ParticleState,
        materials: list[Material],
        wall_material: Material | None = None,
        *,
        gravity=(0.0, 0.0, -9.81),
        dt: float,
        skin: float | None = None,
        contact: str = "soft",
        model: str = "hertz",
        k_linear: float | None = None,
        rayleigh_fraction: float = 0.2,
        omega: float = 0.9,
        tol: float = 1e-4,
        max_iterations: int = 1000,
        contact_point: bool = True,
        rotation: bool = True,
        pair_overrides: dict | None = None,
        fluid_density: float = 0.0,
        overlap_tolerance: float = 0.05,
        law_2d: str = "bead_row",
    ):
        gravity = check_arguments(
            state,
            materials,
            gravity=gravity,
            dt=dt,
            skin=skin,
            contact=contact,
            model=model,
            k_linear=k_linear,
            rayleigh_fraction=rayleigh_fraction,
            omega=omega,
            tol=tol,
            max_iterations=max_iterations,
            fluid_density=fluid_density,
            overlap_tolerance=overlap_tolerance,
            law_2d=law_2d,
        )
        self.overlap_tolerance = float(overlap_tolerance)
        self.state = state
        self.materials = list(materials)
        self.wall_material = wall_material or materials[0]
        self.table = PairTable.build(self.materials, self.wall_material, pair_overrides)
        self.kn_lin = np.full_like(self.table.E_star, k_linear or 0.0)
        self.model = HERTZ if model == "hertz" else LINEAR
        self.law_2d = law_2d
        self.contact = contact
        self.gravity = gravity
        self.dt = float(dt)
        self.fluid_density = float(fluid_density)
        self._default_skin = skin is None  # 0.2 of the smallest diameter, set by add() too
        self.skin = float(skin) if skin is not None else _skin_of(state.r)
        if not np.isfinite(self.skin):
            self.skin = 0.0  # no particle yet: the first add() sets it
        self.omega, self.tol, self.max_iterations = omega, tol, max_iterations
        self.contact_point, self.rotation = bool(contact_point), bool(rotation)
        self.wall_p = np.zeros((0, 3))
        self.wall_n = np.zeros((0, 3))
        self.t = 0.0
        self.timings = Timings()
        self.last_nonsmooth = (0, 0.0)
        self._warned_cap = False
        self.rayleigh_fraction = rayleigh_fraction
        self._next_id = int(state.id.max(initial=-1)) + 1  # ids given by add() start here
        self.max_overlap = 0.0
        self.n_contacts = 0
        self._initial = fingerprint(state)  # a restore must come from the same start
        self._prepare()
        if contact == "soft":
            self.check_time_step()

    # ------------------------------------------------------------- set-up
    def _prepare(self) -> None:
        s = self.state
        self.m = s.mass
        self.I = s.inertia
        self.m_buoyant = self.m - self.fluid_density * s.volume
        self.F = np.zeros((s.n, 3))
        self.T = np.zeros((s.n, 3))
        self.wall_hist = np.zeros((s.n, len(self.wall_p), 3))
        self.f_wall = np.zeros((s.n, len(self.wall_p)))
        self.keys = np.zeros(0, np.int64)
        self.hist = np.zeros((0, 3))  # tangential history of each candidate pair
        self.f_pair = np.zeros((0, 1))  # non-smooth contact force of each pair (warm start)
        self._rebuild()
        self._forces_ready = False

    def add_wall(self, point, normal) -> None:
        """A plane wall through ``point`` whose unit ``normal`` points into the domain.

        Refused (ValueError) if a particle's centre lies beyond it, or a particle
        penetrates it by more than ``overlap_tolerance`` of its radius."""
        p, nvec = wall_plane(point, normal, self.state.dim)
        check_wall(self.state, p, nvec, self.overlap_tolerance)
        self._append_wall(p, nvec)

    def _append_wall(self, p, nvec) -> None:
        self.wall_p = np.vstack([self.wall_p, p])
        self.wall_n = np.vstack([self.wall_n, nvec])
        old_h, old_f = self.wall_hist, self.f_wall
        self.wall_hist = np.zeros((self.state.n, len(self.wall_p), 3))
        self.wall_hist[:, : old_h.shape[1]] = old_h
        self.f_wall = np.zeros((self.state.n, len(self.wall_p)))
        self.f_wall[:, : old_f.shape[1]] = old_f
        self._forces_ready = False

    def add_box(self, lo, hi, open_top: bool = False) -> None:
        """Walls on the faces of the box [lo, hi] (dim of the state); ``open_top``
        leaves out the face at the top of the last axis. Refused (nothing added) if
        lo is not below hi on every axis, or a particle lies outside the box."""
        dim = self.state.dim
        lo_v = as_vector(lo, "add_box lo", "m", min_len=dim)
        hi_v = as_vector(hi, "add_box hi", "m", min_len=dim)
        for k in range(dim):
            if not lo_v[k] < hi_v[k]:
                raise ValueError(
                    f"add_box: lo must be below hi on every axis, but lo[{k}] = {lo_v[k]:g} >= "
                    f"hi[{k}] = {hi_v[k]:g} m: swap them or fix the box"
                )
        faces = []
        for k in range(dim):
            e = np.zeros(3)
            e[k] = 1.0
            p_lo = np.zeros(3)
            p_lo[k] = lo_v[k]
            p_hi = np.zeros(3)
            p_hi[k] = hi_v[k]
            faces.append((p_lo, e, f"box face {'xyz'[k]} = lo"))
            if not (open_top and k == dim - 1):
                faces.append((p_hi, -e, f"box face {'xyz'[k]} = hi"))
        for p, nvec, what in faces:
            check_wall(self.state, p, nvec, self.overlap_tolerance, what)
        for p, nvec, _ in faces:
            self._append_wall(p, nvec)

    def check_time_step(self) -> float:
        """dt as a fraction of the smallest Rayleigh time; warns above
        ``rayleigh_fraction``, raises ValueError above ``RAYLEIGH_LIMIT`` (soft contacts
        would blow up) naming the number of sub-steps that would resolve them."""
        s = self.state
        frac = self._rayleigh_ratio(s.r, s.rho, s.type)
        self.rayleigh_ratio = frac
        return frac

    def _rayleigh_ratio(self, r, rho, types) -> float:
        if len(r) == 0:
            return 0.0
        tr = min(
            rayleigh_time(r[i], rho[i], self.materials[types[i]])
            for t in np.unique(types)
            for i in [np.flatnonzero(types == t)[np.argmin(r[types == t])]]
        )
        frac = self.dt / tr
        if frac > max(RAYLEIGH_LIMIT, self.rayleigh_fraction):
            k = int(np.ceil(frac / self.rayleigh_fraction))
            raise ValueError(
                f"DEM time step dt = {self.dt:.3g} s is {frac:.3g} Rayleigh times "
                f"({tr:.3g} s, the smallest particle's): soft contacts blow up (NaN) above "
                f"{RAYLEIGH_LIMIT:g}. Use dt <= {self.rayleigh_fraction * tr:.3g} s "
                f"(rayleigh_fraction = {self.rayleigh_fraction:g}): in a coupled Simulation "
                f"{k} times as many DEM sub-steps (n_sub) per fluid step; or lower E, or "
                "contact='nonsmooth'"
            )
        if frac > self.rayleigh_fraction:
            warnings.warn(
                f"DEM time step {self.dt:.3g} s is {frac:.1%} of the Rayleigh time {tr:.3g} s, "
                f"above {self.rayleigh_fraction:.0%}: soft contacts are not resolved. Reduce dt, "
                "lower E, or use contact='nonsmooth'.",
                stacklevel=3,
            )
        return frac

    # ------------------------------------------------------------- stepping
    def _rebuild(self, skin: float | None = None) -> None:
        """New candidate pairs: every pair with a gap below ``list_skin``, the larger of
        ``self.skin`` and ``skin``."""
        s = self.state
        t0 = time.perf_counter()
        self.list_skin = self.skin if skin is None else max(self.skin, float(skin))
        pi, pj, keys = build_pairs(s.x, s.r, self.list_skin, s.dim)
        self.hist = transfer_history(self.keys, self.hist, keys)
        self.f_pair = transfer_history(self.keys, self.f_pair, keys)
        self.pi, self.pj, self.keys = pi, pj, keys
        self.x_ref = s.x.copy()
        self.timings.neighbors += time.perf_counter() - t0
        self.timings.rebuilds += 1

    def _maybe_rebuild(self, reach: float = 0.0) -> float:
        """Rebuild the pairs unless they still hold every pair that can touch by the end
        of the step: a pair left out had a gap of at least ``list_skin`` when they were
        built, so it stays open while no particle has moved, since then and within the
        step (``reach``, the farthest it can go), more than half of it. Returns the
        largest displacement since the (new) list's build."""
        t0 = time.perf_counter()
        moved = max_displacement(self.state.x, self.x_ref)
        self.timings.neighbors += time.perf_counter() - t0
        if moved + reach > 0.5 * self.list_skin:
            # the list then holds every pair the margin can activate (skin + 2 reach); at a
            # steady reach the next rebuild comes once a particle has moved half the skin
            self._rebuild(self.skin + 2.0 * reach)
            return 0.0
        return moved

    def _compute_forces(self) -> None:
        s = self.state
        t0 = time.perf_counter()
        _body_forces(self.F, self.T, self.m_buoyant, self.gravity, s.f_ext, s.t_ext)
        tb = self.table
        self.n_contacts, self.max_overlap = contact_forces(
            s.x,
            s.v,
            s.w,
            s.r,
            self.m,
            self.I,
            s.type,
            self.pi,
            self.pj,
            self.hist,
            self.wall_p,
            self.wall_n,
            self.wall_hist,
            tb.E_star,
            tb.G_star,
            tb.beta,
            tb.mu_f,
            tb.mu_r,
            self.kn_lin,
            self.model,
            self.dt,
            self.F,
            self.T,
            self.contact_point,
            self.state.dim == 2 and self.law_2d == "bead_row",
        )
        if not self.rotation:
            self.T[:] = 0.0
        self.timings.contacts += time.perf_counter() - t0

    def step(self, n: int = 1) -> None:
        """Advance n time steps with the current external forces held fixed."""
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 0:
            raise ValueError(f"step takes a number of steps n >= 0 (an integer), got {n!r}")
        if self.state.n == 0:  # every particle gone (e.g. through an outlet)
            self.t += n * self.dt
            self.timings.steps += n
            return
        if self.contact == "soft":
            self._step_soft(n)
        else:
            self._step_nonsmooth(n)

    def _step_soft(self, n: int) -> None:
        s = self.state
        h = 0.5 * self.dt
        if not self._forces_ready:
            self._compute_forces()
            self._forces_ready = True
        for _ in range(n):
            t0 = time.perf_counter()
            _kick(s.v, s.w, self.F, self.T, self.m, self.I, h, s.dim)
            _drift(s.x, s.v, self.dt)
            self.timings.integration += time.perf_counter() - t0
            self._maybe_rebuild()
            self._compute_forces()
            t0 = time.perf_counter()
            _kick(s.v, s.w, self.F, self.T, self.m, self.I, h, s.dim)
            self.timings.integration += time.perf_counter() - t0
            self.t += self.dt
            self.timings.steps += 1

    def _step_nonsmooth(self, n: int) -> None:
        s = self.state
        dmin = 2.0 * s.r.min()
        for _ in range(n):
            t0 = time.perf_counter()
            _body_forces(self.F, self.T, self.m_buoyant, self.gravity, s.f_ext, s.t_ext)
            _kick(s.v, s.w, self.F, self.T, self.m, self.I, self.dt, s.dim)
            self.timings.integration += time.perf_counter() - t0
            it, res = self._solve_contacts(dmin)
            self.last_nonsmooth = (it, res)
            self.timings.nonsmooth_iterations.add(it)
            if res >= self.tol * dmin and not self._warned_cap:
                warnings.warn(
                    f"non-smooth contact solver hit its cap of {self.max_iterations} iterations "
                    f"at t = {self.t:.4g} s with residual {res:.3g} m "
                    f"({res / dmin:.2e} d); raise max_iterations or omega",
                    stacklevel=2,
                )
                self._warned_cap = True
            t0 = time.perf_counter()
            _drift(s.x, s.v, self.dt)
            self.timings.integration += time.perf_counter() - t0
            self.t += self.dt
            self.timings.steps += 1

    def _solve_contacts(self, dmin: float) -> tuple[int, float]:
        """The contact velocities of one non-smooth step (in place in ``state.v``).

        The constraints are every listed pair and wall whose gap is below the skin plus
        twice the step's reach, the farthest a particle goes in the step, so a particle
        faster than skin / dt does not run into a neighbour or through a wall unseen
        (and pop out the next step). The reach is first taken from the predicted
        velocities; if the contacts make a particle faster than that by more than half
        the skin (an overlap pushed out, one squeezed between two), the step is solved
        again with the larger reach."""
        s = self.state
        t0 = time.perf_counter()
        v_pred = s.v.copy()
        reach = self.dt * _max_speed(v_pred)
        for _ in range(4):
            if not np.isfinite(reach):
                raise FloatingPointError(
                    f"a particle's velocity is not finite at t = {self.t:.6g} s (before the "
                    "contacts): check the forces on the particles (f_ext) and the time step"
                )
            if reach > REACH_LIMIT * 2.0 * s.r.max():
                raise StepTooLarge(
                    f"a particle would move {reach / (2.0 * s.r.max()):.3g} diameters in one "
                    f"DEM step at t = {self.t:.6g} s (speed {reach / self.dt:.3g} m/s, dt "
                    f"{self.dt:.3g} s), more than {REACH_LIMIT}: the contacts would have to "
                    "search too far; lower dt (or add DEM sub-steps) or check the forces"
                )
            moved = self._maybe_rebuild(reach)
            f_pair, f_wall = self.f_pair.copy(), self.f_wall.copy()  # this list's warm start
            it, res = nonsmooth_velocities(
                s.x,
                s.v,
                s.r,
                self.m,
                self.pi,
                self.pj,
                self.f_pair[:, 0],
                self.wall_p,
                self.wall_n,
                self.f_wall,
                self.dt,
                self.omega,
                self.tol * dmin,
                self.max_iterations,
                self.skin + 2.0 * reach,
            )
            if s.dim == 2:
                s.v[:, 2] = 0.0
            # safe if no particle went more than half a skin beyond the reach (the margin
            # holds every pair it can close) and the list still holds all such pairs
            reach_end = self.dt * _max_speed(s.v)
            if reach_end <= reach + 0.5 * self.skin and moved + reach_end <= 0.5 * self.list_skin:
                break
            # solve again from the prediction, with the pairs the faster motion can close
            s.v[:] = v_pred
            self.f_pair[:] = f_pair
            self.f_wall[:] = f_wall
            reach = 1.25 * reach_end
            self.timings.contact_retries += 1
        self.timings.contacts += time.perf_counter() - t0
        return it, res

    def set_external(self, force: np.ndarray, torque: np.ndarray, added_mass=None) -> None:
        """Set the held external force and torque (N, 3), e.g. the hydrodynamic ones.

        ``added_mass`` (N,) (kg; None: none): inertia the particles carry on top of their
        mass in translation until the next call (removed particles take theirs along;
        ``add`` and a restore drop it): the implicit part of the added-mass and history forces
        (``fem_dem.coupling.unsteady``), which then act through ``m + added_mass`` in the
        integration and the contacts; their weight stays ``(m - rho_f V) g``.

        With soft contacts the forces of the current positions are already known (the
        velocity-Verlet start of the next step): they are updated by the change of the
        external part, so the next step starts from the new force without recomputing
        (and so without advancing) the contact histories."""
        s = self.state
        if added_mass is None:
            self.m = s.mass
        else:
            added_mass = np.asarray(added_mass, dtype=float)
            if added_mass.shape != (s.n,) or not np.all(added_mass >= 0):
                raise ValueError(
                    f"set_external: added_mass must be (N,) = ({s.n},) values >= 0, got "
                    f"shape {added_mass.shape}"
                )
            self.m = s.mass + added_mass
        force, torque = self._external_arrays(force, torque)
        if self._forces_ready:
            self.F += force - s.f_ext
            if self.rotation:
                self.T += torque - s.t_ext
        s.f_ext[:] = force
        s.t_ext[:] = torque

    def _external_arrays(self, force, torque) -> tuple[np.ndarray, np.ndarray]:
        """``set_external``'s force and torque as (N, 3) arrays; a ValueError naming the
        one whose size is not 3 N."""
        n = self.state.n
        force = np.asarray(force, dtype=float)
        torque = np.asarray(torque, dtype=float)
        for name, a in (("force", force), ("torque", torque)):
            if a.size != 3 * n:
                raise ValueError(
                    f"set_external: {name} must have shape (N, 3) = ({n}, 3), got {a.shape}"
                )
        return force.reshape(n, 3), torque.reshape(n, 3)

    # ------------------------------------------------------------- restarts
    _STATE_ARRAYS = ("x", "v", "w", "r", "rho", "type", "id", "f_ext", "t_ext")
    _DEM_ARRAYS = ("F", "T", "wall_hist", "f_wall", "keys", "hist", "f_pair", "pi", "pj", "x_ref")

    def state_dict(self) -> dict:
        """Everything needed to continue this run exactly (arrays and scalars)."""
        s = self.state
        out = {f"state_{k}": np.array(getattr(s, k)) for k in self._STATE_ARRAYS}
        out.update({f"dem_{k}": np.array(getattr(self, k)) for k in self._DEM_ARRAYS})
        out.update(
            dem_t=self.t,
            dem_steps=self.timings.steps,
            dem_forces_ready=self._forces_ready,
            dem_n_walls=len(self.wall_p),
            dem_dt=self.dt,
            dem_next_id=self._next_id,
            dem_initial=self._initial,
            dem_list_skin=self.list_skin,
            dem_skin=self.skin,
        )
        return out

    def load_state_dict(self, d: dict) -> None:
        """Continue from ``state_dict()`` of a run set up the same way (same walls and
        materials; the particle count may have changed)."""
        if str(d.get("dem_engine", "numba")) != self.engine:
            raise ValueError(
                f"the checkpoint was written by the {d.get('dem_engine', 'numba')} DEM engine, "
                f"this is the {self.engine} one: their contact histories differ; resume with "
                "the engine that wrote it (contacts.engine)"
            )
        if int(d["dem_n_walls"]) != len(self.wall_p):
            raise ValueError(
                f"the checkpoint has {int(d['dem_n_walls'])} walls, this DEM "
                f"{len(self.wall_p)}: set the case up as it was before restoring"
            )
        if not np.isclose(float(d["dem_dt"]), self.dt, rtol=1e-12):
            raise ValueError(f"the checkpoint's DEM step is {float(d['dem_dt'])}, this {self.dt}")
        if "dem_initial" in d and str(d["dem_initial"]) != self._initial:
            raise ValueError(
                "the checkpoint was written by a run that started from other particles than "
                f"this DEM's ({self.state.n} particles at the start here): restoring would "
                "silently replace them; set the particles up as that run did before restoring"
            )
        s = self.state
        for k in self._STATE_ARRAYS:
            setattr(s, k, np.ascontiguousarray(d[f"state_{k}"]))
        self.m = s.mass
        self.I = s.inertia
        self.m_buoyant = self.m - self.fluid_density * s.volume
        for k in self._DEM_ARRAYS:
            setattr(self, k, np.ascontiguousarray(d[f"dem_{k}"]))
        if "dem_skin" in d:  # an injection run's skin is set by its first add()
            self.skin = float(d["dem_skin"])
        elif self._default_skin and s.n:
            self.skin = _skin_of(s.r)
        self.list_skin = float(d["dem_list_skin"]) if "dem_list_skin" in d else self.skin
        self.t = float(d["dem_t"])
        self.timings.steps = int(d["dem_steps"])
        if "dem_next_id" in d:
            self._next_id = int(d["dem_next_id"])
        self._forces_ready = bool(d["dem_forces_ready"])

    def set_fluid_density(self, rho_f: float) -> None:
        """Gravity acts as the buoyant weight ``(m - rho_f V) g`` from now on."""
        if rho_f < 0:
            raise ValueError(f"fluid density must be >= 0, got {rho_f}")
        self.fluid_density = float(rho_f)
        self.m_buoyant = self.state.mass - self.fluid_density * self.state.volume
        self._forces_ready = False

    def remove(self, mask: np.ndarray) -> None:
        """Remove the particles where ``mask`` is True (e.g. past an outlet).

        The others keep their ids, contact histories and wall histories.
        """
        mask = np.asarray(mask, dtype=bool)
        if not mask.any():
            return
        s = self.state
        keep = ~mask
        new_index = np.full(s.n, -1, dtype=np.int64)
        new_index[keep] = np.arange(int(keep.sum()))
        for name in ("x", "v", "w", "r", "rho", "type", "id", "f_ext", "t_ext"):
            setattr(s, name, np.ascontiguousarray(getattr(s, name)[keep]))
        for name in ("m", "I", "m_buoyant", "F", "T", "wall_hist", "f_wall", "x_ref"):
            setattr(self, name, np.ascontiguousarray(getattr(self, name)[keep]))
        alive = keep[self.pi] & keep[self.pj]
        ni, nj = new_index[self.pi[alive]], new_index[self.pj[alive]]
        keys = ni * s.n + nj
        order = np.argsort(keys, kind="mergesort")
        self.pi = ni[order].astype(np.int32)
        self.pj = nj[order].astype(np.int32)
        self.keys = keys[order]
        self.hist = np.ascontiguousarray(self.hist[alive][order])
        self.f_pair = np.ascontiguousarray(self.f_pair[alive][order])
        self._forces_ready = False

    def add(self, new: ParticleState) -> np.ndarray:
        """Add particles (injection): they get fresh ids (above every id this run has
        used), no contact history and the buoyant weight; the others keep theirs. The
        neighbour lists are rebuilt at once. Returns the new particles' ids.

        The new particles must not overlap each other, the others or the walls (the
        caller places them; ``overlaps_of`` tells).
        """
        s = self.state
        if not isinstance(new, ParticleState):
            raise TypeError(f"add takes a ParticleState, got {type(new).__name__}")
        if new.dim != s.dim:
            raise ValueError(f"the new particles are {new.dim}D, this DEM's are {s.dim}D")
        if new.n == 0:
            return np.zeros(0, dtype=np.int64)
        if new.type.min() < 0 or new.type.max() >= len(self.materials):
            raise ValueError(
                f"particle types must lie in 0..{len(self.materials) - 1} (one per material), "
                f"got {sorted(set(new.type.tolist()))}"
            )
        if self.contact == "soft":  # refused before anything changes
            self.rayleigh_ratio = self._rayleigh_ratio(
                np.concatenate([s.r, new.r]),
                np.concatenate([s.rho, new.rho]),
                np.concatenate([s.type, new.type]),
            )
        bad = self.overlaps_of(new)
        if len(bad):
            raise ValueError(
                f"{len(bad)} new particle(s) overlap another particle or a wall (first: "
                f"index {bad[0]} at {new.x[bad[0]].tolist()}): place them apart"
            )
        n1 = s.n + new.n
        if self._default_skin:  # 0.2 of the smallest diameter, the new ones included
            self.skin = _skin_of(np.concatenate([s.r, new.r]))
        first = max(self._next_id, int(s.id.max(initial=-1)) + 1)
        ids = np.arange(first, first + new.n, dtype=np.int64)
        self._next_id = first + new.n
        for name in ("x", "v", "w", "r", "rho", "type", "f_ext", "t_ext"):
            setattr(
                s,
                name,
                np.ascontiguousarray(np.concatenate([getattr(s, name), getattr(new, name)])),
            )
        s.id = np.concatenate([s.id, ids])
        self.m = s.mass
        self.I = s.inertia
        self.m_buoyant = self.m - self.fluid_density * s.volume
        nw = len(self.wall_p)
        # the new particles touch nothing (overlaps are refused): their held force is
        # their buoyant weight and external force; the others' forces and contact
        # histories stay as they are (no extra spring update)
        F_new = self.m_buoyant[s.n - new.n :, None] * self.gravity + new.f_ext
        self.F = np.concatenate([self.F, F_new])
        self.T = np.concatenate([self.T, np.array(new.t_ext, dtype=float)])
        self.wall_hist = np.concatenate([self.wall_hist, np.zeros((new.n, nw, 3))])
        self.f_wall = np.concatenate([self.f_wall, np.zeros((new.n, nw))])
        # the old pairs keep their indices: re-key them for the new count, then rebuild
        self.keys = self.pi.astype(np.int64) * n1 + self.pj
        self._rebuild()
        return ids

    def neighbour_pairs(self) -> tuple[np.ndarray, np.ndarray]:
        """The candidate pairs of the neighbour list: particle indices ``(i, j)``, each of
        shape (M,), every pair whose gap was below ``list_skin`` at the last rebuild
        (a superset of the touching pairs; read-only views)."""
        i, j = self.pi.view(), self.pj.view()
        i.flags.writeable = j.flags.writeable = False
        return i, j

    def overlaps_of(self, new: ParticleState) -> np.ndarray:
        """Indices of the particles of ``new`` that overlap one another, a particle of
        this DEM or a wall (by more than 1e-9 of their radius)."""
        s = self.state
        x = np.concatenate([s.x, new.x])
        r = np.concatenate([s.r, new.r])
        pi, pj, _ = build_pairs(x, r, 0.0, s.dim)
        gap = np.linalg.norm(x[pj] - x[pi], axis=1) - r[pi] - r[pj]
        hit = gap < -1e-9 * np.minimum(r[pi], r[pj])
        bad = set((pi[hit][pi[hit] >= s.n] - s.n).tolist()) | set(
            (pj[hit][pj[hit] >= s.n] - s.n).tolist()
        )
        for p, nrm in zip(self.wall_p, self.wall_n, strict=True):
            d = (new.x - p) @ nrm  # signed distance, positive inside
            bad |= set(np.flatnonzero(d < new.r * (1 - 1e-9)).tolist())
        return np.array(sorted(bad), dtype=np.int64)

    # ------------------------------------------------------------ diagnostics
    def coordination_number(self) -> float:
        """Mean number of particle-particle contacts per particle (touching pairs x 2 / N)."""
        s = self.state
        d = np.linalg.norm(s.x[self.pj] - s.x[self.pi], axis=1)
        touching = np.count_nonzero(d < s.r[self.pi] + s.r[self.pj])
        return 2.0 * touching / max(s.n, 1)
