"""Particles injected while a run goes on: N particles in a box region at a rate.

    inj = Injector(InjectionParameters(lo=(0.005, 0.004), hi=(0.015, 0.008), count=100,
                                       rate=500.0, t_start=0.05, diameter=2e-4,
                                       density=2500.0, velocity="fluid", seed=1))
    sim = Simulation(fluid, dem, dt=2e-3, injectors=[inj])  # or sim.add_injector(inj)

Before each coupled step at time t the injector places the particles due by t,
``min(count, floor(rate (t - t_start) + 1e-9))`` (0 before ``t_start``; the first one
comes at ``t_start + 1/rate``), less those it has placed. Each is placed by random
sequential addition: a diameter ``diameter (1 + diameter_spread U(-1, 1))``, then up to
``max_tries`` centres uniform in the region shrunk by the radius, the first that
overlaps no particle and no DEM wall taken. When none fits (the region is full) the
rest wait for the next steps (a warning says so, once; and says when a wall leaves no
room at all, the region behind or against it). The draws come from a numpy
Generator seeded by ``seed``, drawn on rank 0 and broadcast: every rank gets the same
particles, and the Generator's state is in ``Simulation.checkpoint``, so a resumed run
injects the same particles as an uninterrupted one. Until the first particle comes
the fluid runs alone.
"""

from __future__ import annotations

import json
import warnings

import numpy as np
from mpi4py import MPI

from fem_dem.coupling.parameters import InjectionParameters
from fem_dem.coupling.probe import ParticleProbe
from fem_dem.dem.state import ParticleState

__all__ = ["InjectionParameters", "Injector"]

# centre candidates tested at once (all max_tries are drawn first, so the Generator's
# sequence does not depend on how many were needed)
_CHUNK = 32


class Injector:
    """Places the particles of an InjectionParameters into a DEM as time goes on.

    ``Simulation(..., injectors=[inj])`` (or ``sim.add_injector(inj)``) calls
    ``inject(sim)`` at the start of every coupled step; ``inject_dem`` does the same for
    a DEM alone. State: ``placed`` (particles added so far), the Generator and whether
    the region-full warning was given (``state_dict``/``load_state_dict``, in the
    Simulation's checkpoints).

    Args:
        params: InjectionParameters.
    """

    def __init__(self, params: InjectionParameters):
        if not isinstance(params, InjectionParameters):
            raise TypeError(f"Injector takes InjectionParameters, got {type(params).__name__}")
        self.params = params
        self.placed = 0
        self.rng = np.random.default_rng(params.seed)
        self.warned = False
        self.waiting = 0  # due but not placed after the last call (the region was full)
        self._sim = None  # the Simulation attached to, and its probe for "fluid"
        self._probe = None

    def __repr__(self) -> str:
        p = self.params
        return f"Injector(region {list(p.lo)}..{list(p.hi)}, {self.placed}/{p.count} placed)"

    # ----------------------------------------------------------------- set-up
    def attach(self, sim) -> None:
        """Check the injector against a Simulation and prepare its fluid probe. Refuses
        a region of another dimension than the particles, a material the DEM does not
        have, and a region not inside the fluid mesh's bounding box (over all ranks).
        Collective (``Simulation.add_injector`` calls it); one Simulation per injector."""
        p = self.params
        if self._sim is not None and self._sim is not sim:
            raise ValueError(
                f"{self!r} is attached to another Simulation already: give each its own"
            )
        self._check_dem(sim.dem)
        msh = sim.fluid.mesh
        g = msh.geometry.dim
        xg = msh.geometry.x[:, :g]
        comm = sim.fluid.comm
        lo_m, hi_m = np.empty(g), np.empty(g)
        comm.Allreduce(np.ascontiguousarray(xg.min(axis=0, initial=np.inf)), lo_m, op=MPI.MIN)
        comm.Allreduce(np.ascontiguousarray(xg.max(axis=0, initial=-np.inf)), hi_m, op=MPI.MAX)
        tol = 1e-12 * float(np.max(hi_m - lo_m))
        if np.any(np.array(p.lo) < lo_m - tol) or np.any(np.array(p.hi) > hi_m + tol):
            raise ValueError(
                f"injection region lo={list(p.lo)}, hi={list(p.hi)} is not inside the fluid "
                f"mesh's extent lo={lo_m.tolist()}, hi={hi_m.tolist()}: move it into the mesh"
            )
        if self._sim is not sim:
            # its own probe: the Simulation's keeps the particles' cells between steps
            self._probe = ParticleProbe(sim.fluid) if p.velocity == "fluid" else None
            self._sim = sim

    def _check_dem(self, dem) -> None:
        p = self.params
        if p.dim != dem.state.dim:
            raise ValueError(
                f"the injection region has {p.dim} coordinates but the particles are "
                f"{dem.state.dim}D: give lo, hi (and a given velocity) {dem.state.dim} each"
            )
        if p.material >= len(dem.materials):
            raise ValueError(
                f"InjectionParameters.material = {p.material} but the DEM has "
                f"{len(dem.materials)} material(s): use a type in 0..{len(dem.materials) - 1}"
            )

    # ------------------------------------------------------------- injection
    def inject(self, sim) -> int:
        """Add the particles due at the Simulation's time ``sim.t`` (before its step),
        with the fluid velocity at their centres when ``velocity="fluid"``. Returns how
        many were added (the same on every rank). Collective."""
        if self._sim is not sim:
            self.attach(sim)
        return self.inject_dem(
            sim.dem, sim.t, velocity_at=self._fluid_velocity, comm=sim.fluid.comm
        )

    def _fluid_velocity(self, x: np.ndarray) -> np.ndarray:
        u, _ = self._probe.evaluate(x)
        return u

    def inject_dem(self, dem, t: float | None = None, velocity_at=None, comm=None) -> int:
        """Add the particles due at time ``t`` (s) to ``dem`` (``DEM.add``). Returns how
        many were added.

        Args:
            dem: the DEM (the same particles and walls on every rank of ``comm``).
            t: the time (s); None: the DEM's ``dem.t``.
            velocity_at: for ``velocity="fluid"``, a function of the centres (n, 3) that
                returns the velocities (n, dim) (called on every rank with the same
                centres: it may be collective); NaN rows (a centre outside the fluid)
                are refused.
            comm: the MPI communicator the DEM is replicated on: the centres are drawn
                on its rank 0 and broadcast (collective then); None: drawn here.
        """
        p = self.params
        self._check_dem(dem)
        t = dem.t if t is None else float(t)
        if p.velocity == "fluid" and velocity_at is None:
            raise ValueError(
                "velocity='fluid' needs the fluid: attach the injector to a Simulation or "
                "pass velocity_at"
            )
        n_due = p.due(t) - self.placed
        if n_due <= 0:  # the same on every rank (t and placed are)
            self.waiting = 0
            return 0
        if comm is None or comm.size == 1:
            x, r = self._draw(dem, n_due)
        else:
            x, r, state = comm.bcast(
                (*self._draw(dem, n_due), self.rng.bit_generator.state) if comm.rank == 0 else None,
                root=0,
            )
            self.rng.bit_generator.state = state
        n = len(r)
        self.waiting = n_due - n
        if self.waiting and not self.warned:
            waiting = f"{self.waiting} particle(s) waiting ({self.placed + n} of {p.count} placed)"
            wall = self._blocking_wall(dem)
            if wall is None:
                msg = (
                    f"injection region {list(p.lo)}..{list(p.hi)} is full at t = {t:.6g} s: "
                    f"{waiting}; they are placed when room frees up"
                )
            else:
                point, normal, beyond = wall
                where = "lies behind" if beyond else "lies against (within a radius of)"
                msg = (
                    f"injection region {list(p.lo)}..{list(p.hi)} has no room for a particle "
                    f"at t = {t:.6g} s: it {where} the DEM wall through {point} with inward "
                    f"normal {normal} (a filter's face wall, a box wall); {waiting}, and none can "
                    "be placed: move the region to the wall's inner side, at least a diameter "
                    "from it"
                )
            warnings.warn(msg, stacklevel=2)
            self.warned = True
        if n == 0:
            return 0
        if p.velocity == "fluid":
            v = np.asarray(velocity_at(x), dtype=float).reshape(n, -1)
            if np.isnan(v).any():
                i = int(np.flatnonzero(np.isnan(v).any(axis=1))[0])
                raise ValueError(
                    f"injected particle centre {x[i].tolist()} is outside the fluid mesh (no "
                    "fluid velocity there): put the injection region inside the fluid"
                )
        else:
            v = np.broadcast_to(np.array(p.velocity), (n, p.dim))
        vel = np.zeros((n, 3))
        vel[:, : v.shape[1]] = v
        if dem.state.dim == 2:
            vel[:, 2] = 0.0
        new = ParticleState(
            x=x,
            v=vel,
            w=np.zeros((n, 3)),
            r=r,
            rho=p.density,
            type=p.material,
            dim=dem.state.dim,
        )
        dem.add(new)
        self.placed += n
        return n

    def _blocking_wall(self, dem):
        """A DEM wall that leaves no room for even the smallest particle anywhere in the
        region, as (point, normal, whether the whole region lies behind it); None if
        there is none (the region is full of particles)."""
        p = self.params
        dim = p.dim
        r = 0.5 * p.diameter * (1 - p.diameter_spread)
        lo, hi = np.array(p.lo), np.array(p.hi)
        for q in range(len(dem.wall_p)):
            w, nv = dem.wall_p[q, :dim], dem.wall_n[q, :dim]
            # the farthest inside a centre (the box shrunk by r) and a point of the box get
            far_c = float(np.where(nv > 0, hi - r, lo + r) @ nv - w @ nv)
            far_b = float(np.where(nv > 0, hi, lo) @ nv - w @ nv)
            if far_c < r:
                fmt = [round(float(v), 12) + 0.0 for v in w], [float(v) + 0.0 for v in nv]
                return (*fmt, far_b <= 0)
        return None

    def _draw(self, dem, n_due: int) -> tuple[np.ndarray, np.ndarray]:
        """Centres (n, 3) and radii (n,) of up to ``n_due`` particles by random
        sequential addition; stops at the first that does not fit in ``max_tries``."""
        p = self.params
        dim = p.dim
        s = dem.state
        lo, hi = np.array(p.lo), np.array(p.hi)
        r_max = 0.5 * p.diameter * (1 + p.diameter_spread)
        # the particles that can touch a new one (and, as new ones come, those)
        reach = r_max + s.r.max(initial=0.0)
        near = np.all((s.x[:, :dim] > lo - reach) & (s.x[:, :dim] < hi + reach), axis=1)
        X = [s.x[near, :dim]]
        R = [s.r[near]]
        wall_p, wall_n = dem.wall_p[:, :dim], dem.wall_n[:, :dim]
        out_x, out_r = [], []
        for _ in range(n_due):
            r = 0.5 * p.diameter * (1 + p.diameter_spread * self.rng.uniform(-1.0, 1.0))
            cand = self.rng.uniform(lo + r, hi - r, size=(p.max_tries, dim))
            Xa, Ra = np.concatenate(X), np.concatenate(R)
            found = None
            for c0 in range(0, p.max_tries, _CHUNK):
                c = cand[c0 : c0 + _CHUNK]
                # signed distances to the walls (positive inside) at least the radius
                dw = np.einsum("wkd,wd->kw", c[None, :, :] - wall_p[:, None, :], wall_n)
                ok = np.all(dw >= r, axis=1)
                if len(Ra):
                    gap = np.linalg.norm(c[:, None, :] - Xa[None], axis=2) - Ra[None] - r
                    ok &= np.all(gap >= 0.0, axis=1)
                if ok.any():
                    found = c[np.argmax(ok)]
                    break
            if found is None:
                break  # the region is full: this one and the rest wait
            out_x.append(found)
            out_r.append(r)
            X.append(found[None])
            R.append(np.array([r]))
        x = np.zeros((len(out_r), 3))
        if out_r:
            x[:, :dim] = np.array(out_x)
        return x, np.array(out_r, dtype=float)

    # ------------------------------------------------------------- restarts
    def state_dict(self) -> dict:
        """The injector's state: placed count, region-full warning given, and the
        Generator's state (as JSON text, its integers exceed 64 bits)."""
        return dict(
            placed=self.placed,
            warned=self.warned,
            rng=json.dumps(self.rng.bit_generator.state),
        )

    def load_state_dict(self, d: dict) -> None:
        """Continue from ``state_dict()`` of an injector with the same parameters."""
        placed = int(d["placed"])
        if not 0 <= placed <= self.params.count:
            raise ValueError(
                f"the checkpoint's injector placed {placed} particles, this one injects "
                f"{self.params.count}: set the injectors up as they were before restoring"
            )
        self.placed = placed
        self.warned = bool(d["warned"])
        self.rng.bit_generator.state = json.loads(str(d["rng"]))
        self.waiting = 0
