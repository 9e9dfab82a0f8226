"""The coupled Brinkman CFD-DEM time loop (docs/method.md section 6).

One coupled step of size ``dt``:

1. particles -> mesh: the DG0 fields of the particles' sink (``HydrodynamicForces.prepare``):
   chi_s and u_s of the resolved particles' Brinkman penalty, and the point-force
   fields (beta_h, m_p) of the unresolved ones' drag reaction;
2. fluid step t^n -> t^{n+1} (``FluidSolver.step``);
3. mesh -> particles: u(x_i), grad p(x_i), hydrodynamic force and torque
   (``HydrodynamicForces``), stored in ``state.f_ext``/``state.t_ext``;
4. ``n_sub`` DEM sub-steps of ``dt / n_sub`` with that force held fixed;
5. particles past the outlet plane are removed and counted; any other particle whose
   centre left the fluid mesh stops the run (``fem_dem.checks.ParticleOutsideFluid``).

Before 1, the injectors (``fem_dem.coupling.injection``) add the particles due at the
step's start time; until the first comes the fluid runs alone.

The DEM gets the fluid density, so its gravity is the buoyant weight
``(m - rho_f V) g`` (``p`` is the hydrodynamic pressure). Collective.
"""

from __future__ import annotations

import json
import os
import shutil
import time
import warnings
from collections.abc import Iterator
from pathlib import Path

import numpy as np
from mpi4py import MPI

from fem_dem.checks import check_particles_in_fluid
from fem_dem.constants import reached
from fem_dem.coupling.forces import ForceReport, HydrodynamicForces
from fem_dem.coupling.injection import Injector
from fem_dem.coupling.parameters import CouplingParameters
from fem_dem.coupling.probe import ParticleProbe
from fem_dem.coupling.solid_fraction import SolidProjector
from fem_dem.profile import StepProfile

__all__ = ["Simulation"]


class Simulation:
    """Brinkman-coupled fluid and particles.

    The fluid may have been stepped alone before (the liquid runs before the particles
    come); the particles' sink is set up here.

    Args:
        fluid: FluidSolver (affine mesh).
        dem: DEM on the particles; its ``dt`` must be ``dt / n_sub``.
        dt: fluid (coupling) time step (s).
        n_sub: DEM sub-steps per fluid step.
        coupling: CouplingParameters (drag law, resolved ratio, sink, smoothing,
            quadrature orders); None: the defaults.
        outlet_x: particles whose centre passes x > outlet_x are removed (None: never).
        injectors: Injectors that add particles at the start of each step (see
            ``add_injector``); the DEM may start with no particle.
        heat_factory: a callable taking the Simulation and returning its ``CoupledHeat``
            (the liquid's and particles' temperatures, on this fluid and ``probe``:
            ``self.heat``), or None (no heat).
    """

    def __init__(
        self,
        fluid,
        dem,
        dt: float,
        n_sub: int = 1,
        coupling: CouplingParameters | None = None,
        outlet_x: float | None = None,
        injectors: list[Injector] | None = None,
        heat_factory=None,
    ):
        if not (dt > 0 and n_sub >= 1):
            raise ValueError(f"need dt > 0 and n_sub >= 1, got dt={dt}, n_sub={n_sub}")
        if abs(dem.dt * n_sub - dt) > 1e-12 * dt:
            raise ValueError(
                f"the DEM step {dem.dt:g} s times n_sub = {n_sub} must equal the fluid step "
                f"{dt:g} s: create the DEM with dt = dt_fluid / n_sub"
            )
        if dem.state.dim != fluid.mesh.geometry.dim:
            raise ValueError(
                f"particles are {dem.state.dim}D but the fluid mesh is "
                f"{fluid.mesh.geometry.dim}D"
            )
        if coupling is not None and not isinstance(coupling, CouplingParameters):
            raise TypeError(f"coupling must be CouplingParameters, got {type(coupling).__name__}")
        self.coupling = coupling or CouplingParameters()
        self.fluid, self.dem, self.dt, self.n_sub = fluid, dem, dt, n_sub
        self.outlet_x = outlet_x
        self.projector = SolidProjector(fluid.mesh, order=self.coupling.projection_order)
        self.probe = ParticleProbe(fluid)
        self.profile = StepProfile()  # the steps' wall time by part (fem_dem.profile)
        self.forces = HydrodynamicForces(
            fluid, self.projector, self.probe, self.coupling, profile=self.profile, dt=dt
        )
        dem.set_fluid_density(float(fluid.rho.value))
        self.removed = 0
        self.last_report: ForceReport | None = None
        self.last_fluid_step = None  # the fluid's StepInfo of the last step (its costs)
        # a particle outside the fluid would get no fluid force and fall on silently
        check_particles_in_fluid(fluid.mesh, dem.state)
        self.injectors: list[Injector] = []
        for inj in injectors or []:
            self.add_injector(inj)
        self.heat = heat_factory(self) if heat_factory is not None else None

    @property
    def t(self) -> float:
        return self.fluid.t

    def add_injector(self, injector: Injector) -> None:
        """Inject particles from now on: ``injector.inject(self)`` at the start of every
        step. Refuses an injection region outside the fluid mesh's bounding box (and one
        of another dimension, or a material the DEM lacks). Collective."""
        if not isinstance(injector, Injector):
            raise TypeError(f"add_injector takes an Injector, got {type(injector).__name__}")
        if any(injector is other for other in self.injectors):
            raise ValueError(f"{injector!r} is already attached to this Simulation")
        injector.attach(self)
        self.injectors.append(injector)

    def step(self) -> None:
        """One coupled step (docs/method.md section 6): injection, particles -> sink,
        fluid step, sink + new fluid -> forces, DEM sub-steps, outlet removal. Its parts'
        wall times accumulate in ``profile``."""
        prof = self.profile
        s = self.dem.state
        with prof.part("injection"):
            before = s.id.copy()
            for inj in self.injectors:
                inj.inject(self)
            s = self.dem.state
            new = ~np.isin(s.id, before) if s.n > len(before) else None
        sink = self.forces.prepare(s, new)  # with no particles: every sink field emptied
        t0 = time.perf_counter()
        self.last_fluid_step = info = self.fluid.step(self.dt)
        prof.add("fluid.assembly", info.t_assemble)
        prof.add("fluid.solve", info.t_solve)
        prof.add("fluid.other", time.perf_counter() - t0 - info.t_assemble - info.t_solve)
        if s.n > 0:
            F, T, self.last_report = self.forces.compute(s, sink)
            self.dem.set_external(F, T, added_mass=self.last_report.added_mass)
        if self.heat is not None:
            with prof.part("heat"):
                rep = self.last_report if s.n > 0 else None
                self.heat.step(
                    s,
                    rep.void_fraction if rep else np.zeros(0),
                    self.dt,
                    kernel=sink.kernel,
                    u=rep.fluid_velocity if rep else None,
                )
        dem_before = self._dem_parts()
        t0 = time.perf_counter()
        self.dem.step(self.n_sub)
        dem_parts = {k: v - dem_before[k] for k, v in self._dem_parts().items()}
        for k, v in dem_parts.items():
            prof.add(k, v)
        prof.add("dem.other", time.perf_counter() - t0 - sum(dem_parts.values()))
        with prof.part("outlet_and_checks"):
            if self.outlet_x is not None and s.n > 0:
                out = s.x[:, 0] > self.outlet_x
                if out.any():
                    self.removed += int(out.sum())
                    # VANS: out of the void fraction's history too (no mass sink next step)
                    self.forces.remove_from_void_fraction_history(s, sink, out)
                    self.dem.remove(out)
            # only the outlet lets particles out (ParticleOutsideFluid otherwise)
            check_particles_in_fluid(self.fluid.mesh, s, t=self.t, outlet_x=self.outlet_x)

    def _dem_parts(self) -> dict:
        """The DEM's accumulated seconds by part (``DEM.timings``)."""
        t = self.dem.timings
        return {
            "dem.neighbours": t.neighbors,
            "dem.contacts": t.contacts,
            "dem.integration": t.integration,
        }

    def reached(self, t_end: float) -> bool:
        """Whether the time has reached ``t_end`` (``fem_dem.constants.reached``: up to
        the round-off of adding steps)."""
        return reached(self.t, t_end, self.dt)

    def advance(self, t_end: float) -> Iterator[float]:
        """The steps to ``t_end``: each ``next()`` takes one step (``step``) and gives
        the new time; it ends when the time has ``reached`` t_end. What a step raises
        comes out of that ``next()`` (and ends the steps). ``run`` and ``fem-dem run``
        step through it."""
        while not self.reached(t_end):
            self.step()
            yield self.t

    def run(
        self,
        t_end: float,
        callback=None,
        checkpoint_every: int | None = None,
        checkpoint_dir: str | Path | None = None,
    ) -> None:
        """Step until ``t >= t_end``; ``callback(sim)`` after every step; a checkpoint
        in ``checkpoint_dir`` every ``checkpoint_every`` steps (and at the end)."""
        if (checkpoint_every is None) != (checkpoint_dir is None):
            raise ValueError("give both checkpoint_every and checkpoint_dir, or neither")
        if checkpoint_every is not None and checkpoint_every < 1:
            raise ValueError(f"checkpoint_every must be >= 1, got {checkpoint_every}")
        k = 0
        for k, _ in enumerate(self.advance(t_end), start=1):
            if callback is not None:
                callback(self)
            if checkpoint_every is not None and k % checkpoint_every == 0:
                self.checkpoint(checkpoint_dir)
        if checkpoint_every is not None and k % checkpoint_every != 0:
            self.checkpoint(checkpoint_dir)

    # ------------------------------------------------------------------ restarts
    def checkpoint(self, directory: str | Path, keep: int = 2) -> Path:
        """Write everything needed to continue (fluid, particles, counters) to
        ``directory/step_NNNNNNNN/``; ``directory/latest`` names the newest complete one
        only once it is complete, so a crash while writing keeps the previous one. The
        ``keep`` newest are kept. Collective. Returns the step folder.

        The fluid goes to ``fluid.npz`` cell by cell (``FluidSolver.state_dict``: the
        values at each cell's dofs, keyed by the cell's original input index, gathered on
        rank 0), so the checkpoint restores on any number of ranks. Writing one changes
        nothing in the run: what the fluid's solvers keep from step to step is in it too
        (the projection scheme's velocity preconditioner as what its matrix was
        assembled from, ``FluidSolver.state_dict``), so a run resumed from it continues
        as the run that wrote it does, to the last bit on the same number of ranks."""
        comm = self.fluid.comm
        root = Path(directory)
        sub = root / f"step_{self.fluid.n_steps:08d}"
        if comm.rank == 0:
            sub.mkdir(parents=True, exist_ok=True)
        fluid = {}
        heat = self.heat.state_dict() if self.heat is not None else {}
        for key, value in {**self.fluid.state_dict(), **heat}.items():
            if key.startswith("fluid_w"):  # this partition's dof arrays
                continue
            value = np.asarray(value)
            fluid[key] = value if value.ndim == 0 else _gather_rows(comm, value)
        particles = self.dem.state_dict()  # collective with a distributed DEM engine
        comm.barrier()
        if comm.rank == 0:
            order = np.argsort(fluid["fluid_cells"], kind="stable")
            np.savez(
                sub / "fluid.npz",
                **{k: (v if v.ndim == 0 else v[order]) for k, v in fluid.items()},
            )
            inj = {
                f"inj{k}_{key}": value
                for k, injector in enumerate(self.injectors)
                for key, value in injector.state_dict().items()
            }
            np.savez(
                sub / "particles.npz",
                **particles,
                **self.forces.state_dict(),
                **(self.heat.particles.state_dict() if self.heat is not None else {}),
                sim_removed=self.removed,
                sim_injectors=len(self.injectors),
                **inj,
            )
            meta = dict(ranks=comm.size, t=self.t, steps=self.fluid.n_steps, n=self.dem.state.n)
            (sub / "meta.json").write_text(json.dumps(meta))
        comm.barrier()
        if comm.rank == 0:
            tmp = root / "latest.tmp"
            tmp.write_text(sub.name)
            os.replace(tmp, root / "latest")
            for old in sorted(root.glob("step_*"))[:-keep]:
                shutil.rmtree(old, ignore_errors=True)
        comm.barrier()
        return sub

    def restore(self, directory: str | Path) -> float:
        """Continue from the newest checkpoint in ``directory`` (written by a run set up
        the same way, on any number of ranks; one in the per-rank format (a
        ``fluid_rank{r}.npz`` per rank, no ``fluid.npz``) on the number of ranks that wrote
        it). If the one ``latest`` names does not load (damaged, truncated), the
        newest older one that does is used, with a warning, and ``latest`` then names it.
        Returns its time. Collective."""
        root = Path(directory)
        comm = self.fluid.comm
        steps = sorted(root.glob("step_*"), reverse=True)
        latest = root / "latest"
        name = latest.read_text().strip() if latest.exists() else None
        if name is None and not steps:
            raise FileNotFoundError(f"no checkpoint in {root} (none written)")
        # the one 'latest' names first, then the older ones (without 'latest': all)
        candidates = [root / name] if name else []
        candidates += [s for s in steps if name is None or s.name < name]
        for sub in candidates:
            if checkpoint_loads(sub, comm):
                break
        else:
            if name:
                _refuse_other_rank_count(root / name, comm)
            raise ValueError(
                f"no checkpoint in {root} loads: the {len(candidates)} there are damaged or "
                "incomplete"
            )
        if sub.name != name:
            warnings.warn(
                f"checkpoint {name or '(latest: none)'} does not load (damaged or incomplete) "
                f"in {root}: restoring {sub.name}",
                stacklevel=2,
            )
            comm.barrier()
            if comm.rank == 0:  # 'latest' names the checkpoint the run continues from
                tmp = root / "latest.tmp"
                tmp.write_text(sub.name)
                os.replace(tmp, latest)
            comm.barrier()
        per_rank = not (sub / "fluid.npz").exists()  # the per-rank format
        with np.load(sub / "particles.npz") as d:
            particles = dict(d)
        # a checkpoint that holds no injectors (no sim_injectors): these start afresh
        n_inj = int(particles.get("sim_injectors", 0))
        if n_inj and n_inj != len(self.injectors):
            raise ValueError(
                f"the checkpoint in {sub} has {n_inj} injector(s), this Simulation "
                f"{len(self.injectors)}: set the case up as it was before restoring"
            )
        fluid_file = sub / (f"fluid_rank{comm.rank}.npz" if per_rank else "fluid.npz")
        with np.load(fluid_file) as d:
            fluid_d = dict(d)
        self.fluid.load_state_dict(fluid_d)
        if self.heat is not None:
            self.heat.load_state_dict(fluid_d, particles)
        self.dem.load_state_dict(particles)
        self.forces.load_state_dict(particles)
        self.removed = int(particles["sim_removed"])
        for k, injector in enumerate(self.injectors[:n_inj]):
            prefix = f"inj{k}_"
            injector.load_state_dict(
                {key[len(prefix) :]: v for key, v in particles.items() if key.startswith(prefix)}
            )
        return self.t


def _refuse_other_rank_count(sub: Path, comm) -> None:
    """A checkpoint in the per-rank format (no fluid.npz) written on another number of ranks is
    refused with that number (it is not damaged)."""
    try:
        meta = json.loads((Path(sub) / "meta.json").read_text())
    except Exception:
        return
    if not (Path(sub) / "fluid.npz").exists() and meta.get("ranks") != comm.size:
        raise ValueError(
            f"the checkpoint in {sub} has the fluid per rank (the format before "
            f"fluid.npz), written by {meta['ranks']} ranks; restore it with mpirun -n "
            f"{meta['ranks']} (this run has {comm.size})"
        )


def checkpoint_loads(sub: Path, comm) -> bool:
    """Every file of the checkpoint folder ``sub`` loads (the fluid, the particles, the
    meta data) on every rank; a checkpoint in the per-rank fluid format (no fluid.npz) only on the
    number of ranks that wrote it. Collective."""
    ok = True
    try:
        meta = json.loads((Path(sub) / "meta.json").read_text())
        fluid = "fluid.npz"
        if not (Path(sub) / fluid).exists():  # the per-rank format: a file per rank
            ok = meta.get("ranks") == comm.size
            fluid = f"fluid_rank{comm.rank}.npz"
        for name in (fluid, "particles.npz"):
            with np.load(Path(sub) / name, allow_pickle=False) as d:
                for k in d.files:
                    np.asarray(d[k])
    except Exception:  # any unreadable, truncated or missing file
        ok = False
    return bool(comm.allreduce(int(not ok), op=MPI.MAX) == 0)


def _gather_rows(comm, a: np.ndarray) -> np.ndarray | None:
    """The arrays ``a`` of all ranks stacked along their first axis, on rank 0 (None on
    the others). Their other axes and dtype must agree. Collective."""
    a = np.ascontiguousarray(a)
    counts = comm.gather(a.size, root=0)
    if comm.rank != 0:
        comm.Gatherv(a, None, root=0)
        return None
    row = int(np.prod(a.shape[1:], dtype=np.int64))
    out = np.empty((sum(counts) // max(row, 1), *a.shape[1:]), dtype=a.dtype)
    comm.Gatherv(a, (out, counts), root=0)
    return out
