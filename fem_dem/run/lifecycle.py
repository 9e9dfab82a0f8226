"""One run of a case into an output folder (Run): set-up, the steps, outputs,
checkpoints, running checks, the end."""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import sys
import time
import traceback
import warnings
from pathlib import Path

import numpy as np
from mpi4py import MPI

from fem_dem import case as cs
from fem_dem.checks import ParticleOutsideFluid
from fem_dem.coupling.sinks import REGISTRY
from fem_dem.dem.engine import StepTooLarge
from fem_dem.fluid.probes import SectionProbe
from fem_dem.run.build import (
    boundary_conditions,
    build_dem,
    build_heat,
    build_injectors,
    build_mesh,
    initial_particles,
)
from fem_dem.run.diagnostics import diagnostics_of
from fem_dem.run.errors import (
    EXIT_CASE,
    EXIT_ERROR,
    EXIT_OK,
    EXIT_SIGNAL,
    EXIT_STOPPED,
    SPEED_FACTOR,
    CaseError,
    Stop,
)
from fem_dem.run.folder import (
    NothingToDo,
    SetupInterrupted,
    earlier_outputs,
    fresh_folder_problem,
    interrupt_setup,
    nothing_to_do,
    outside_checkout,
    restore_newest_valid,
)
from fem_dem.run.outputs import (
    atomic_write,
    memory_mb,
    plot_timeseries,
    read_pvd,
    series_summary,
    snapshot,
    versions,
    write_fields_collection,
    write_pvd,
    write_vtp,
)
from fem_dem.run.report import fmt_eta, summary_lines
from fem_dem.run.running_checks import RunningChecks
from fem_dem.run.signals import (
    FORWARDED,
    STOP_SIGNALS,
    SignalStops,
    StopNow,
    interrupt_setup_forwarded,
    started_by_mpi_launcher,
)


# ----------------------------------------------------------------------- the run
class Run(RunningChecks, SignalStops):
    """One run of a case into an output folder.

    Args:
        case: a loaded, checked ``Case``.
        out: the output folder.
        resume: continue from its checkpoint (the same case, t_end may differ).
        on_start: ``on_start(run, restored_time or None)`` once the simulation is set up.
        on_step: ``on_step(run, step, output)`` after every step (``output``: this step
            wrote the fields and particles).
        argv: the command line, for the log and summary.
        quiet: print only errors (the log file gets everything).
        overwrite: a fresh run may replace an earlier run's outputs in ``out`` (removed
            once the new run is set up); without it such a folder is refused.
    """

    def __init__(
        self,
        case,
        out,
        comm=MPI.COMM_WORLD,
        resume=False,
        on_start=None,
        on_step=None,
        argv=None,
        quiet=False,
        overwrite=False,
    ):
        self.case, self.out, self.comm = case, Path(out), comm
        self.overwrite = overwrite
        self._started = False  # the output folder has been taken over by this run
        self._pending: list[str] = []  # log lines from before run.log is opened
        self.memory_setup = 0.0  # MB, measured once set up
        self._profiled = None  # (wall, step, profile snapshot) at the start of the steps
        self._time_by_part = None  # summary.json's time_by_part, once the steps end
        self.resume, self.on_start, self.on_step = resume, on_start, on_step
        self.argv = argv or []
        self.quiet = quiet
        self.rank0 = comm.rank == 0
        self._signal = 0
        self._logf = None
        self.sim = None
        self.status, self.message = "running", ""
        self.rows = 0
        self.last_row: dict = {}

    # --------------------------------------------------------------- logging
    def log(self, msg: str, err: bool = False) -> None:
        if not self.rank0:
            return
        if not self.quiet or err:
            print(msg, file=sys.stderr if err else sys.stdout, flush=True)
        if self._logf is None:
            self._pending.append(msg)
            return
        if self._pending:
            self._logf.write("".join(m + "\n" for m in self._pending))
            self._pending.clear()
        self._logf.write(msg + "\n")
        self._logf.flush()

    def _showwarning(self, message, category, filename, lineno, file=None, line=None):
        self.log(f"warning: {message}", err=True)

    # --------------------------------------------------------------- set-up
    def _check_folder(self) -> None:
        """Decide, before anything is built or written, whether the run may use its output
        folder: a resume needs a checkpoint of this case; a fresh run needs a folder that
        holds no earlier run's outputs (unless ``overwrite``) and that can be written.
        Nothing is deleted here. Raises CaseError (every rank) or NothingToDo."""
        out = self.out
        ck = out / "checkpoint"
        if self.rank0:
            error = outside_checkout(out)
            if error is None and self.resume:
                error = self._resume_problem(ck)
            elif error is None:
                error = fresh_folder_problem(out, self.overwrite)
        else:
            error = None
        error = self.comm.bcast(error, root=0)
        if isinstance(error, NothingToDo):
            raise error
        if error is not None:
            raise CaseError(error)

    def _resume_problem(self, ck: Path):
        """What stops a resume from ``ck`` (a message), a NothingToDo when the checkpoint
        is at or past t_end already, or None."""
        if ck.exists() and not ck.is_dir():
            return f"--resume: {ck} is not a folder; nothing to resume from"
        if not (ck / "latest").exists() and not list(ck.glob("step_*")):
            return f"--resume: no checkpoint in {ck}; run without --resume first"
        if not (ck / "case.json").exists():
            return f"--resume: {ck} has no case.json: it was not written by fem-dem run"
        try:
            stored = json.loads((ck / "case.json").read_text())
            stored["fingerprint"], stored["items"]
        except (OSError, ValueError, KeyError, TypeError) as e:
            return (
                f"--resume: {ck / 'case.json'} is damaged ({type(e).__name__}: {e}), so the "
                "case its checkpoints belong to is unknown; start afresh without --resume "
                "(with --overwrite), or restore that file"
            )
        now = cs.fingerprint_items(self.case)
        if stored["fingerprint"] != cs.fingerprint(self.case):
            was = stored["items"]
            r = cs.toml_repr
            diff = [
                f"{k}: {r(was.get(k, '(none)'))} -> {r(now.get(k, '(none)'))}"
                for k in sorted(set(was) | set(now))
                if was.get(k) != now.get(k)
            ]
            return (
                f"--resume: the checkpoint in {ck} belongs to another case; it differs in "
                + "; ".join(diff)
                + ". Resume with the case it was written by (only time.t_end, the running "
                "checks and [output] may change), or start afresh without --resume"
            )
        done = nothing_to_do(self.case, self.out)
        return NothingToDo(done) if done else None

    def _start_folder(self) -> None:
        """Once the run is set up: the earlier run's outputs removed (only with
        ``overwrite``), the checkpoint folder and the case's fingerprint written."""
        out = self.out
        ck = out / "checkpoint"
        if self.rank0:
            if self.overwrite:
                for p in earlier_outputs(out):
                    if p.is_dir():
                        shutil.rmtree(p)
                    else:
                        p.unlink()
            ck.mkdir(parents=True)
            atomic_write(
                ck / "case.json",
                json.dumps(
                    {
                        "fingerprint": cs.fingerprint(self.case),
                        "items": cs.fingerprint_items(self.case),
                    },
                    indent=1,
                ),
            )
        self.comm.barrier()

    def build(self):
        from fem_dem.coupling import Simulation
        from fem_dem.fluid import FluidSolver, VANSSolver

        case = self.case
        tm, names, filter_tag = build_mesh(case, self.comm)
        # the VANS coupling needs the volume-averaged fluid
        vans = REGISTRY[case.coupling.unresolved_sink].volume_averaged
        fluid = (VANSSolver if vans else FluidSolver)(
            tm,
            boundary_conditions(case, names),
            cs.fluid_parameters(case),
            filter_tag=filter_tag,
            linear_solver=case.fluid.linear_solver,
            **({"model": case.coupling.vans_model} if vans else {}),
        )
        self.n_sub = cs.substeps(case)
        from fem_dem.checks import check_particles_in_fluid

        try:  # what the case checker cannot see: overlaps, walls, holes of the mesh
            state = initial_particles(case)
            dem = build_dem(case, state, self.n_sub, self.comm)
            check_particles_in_fluid(fluid.mesh, state)
        except ValueError as e:
            raise CaseError(f"particles: {e}") from None
        info = cs.mesh_info(case)
        outlet_x = None
        if any(b.type == "outlet" for b in case.boundary.values()):
            if case.mesh.kind == "gmsh" or case.boundary["outlet"].type == "outlet":
                outlet_x = float(info.hi[0])
        self.outlet_x = outlet_x
        kw = {}
        injectors = build_injectors(case)
        if injectors:
            kw["injectors"] = injectors
        heat = build_heat(case, names)
        if heat is not None:
            kw["heat_factory"] = heat
        self.sim = Simulation(
            fluid,
            dem,
            case.time.dt,
            n_sub=self.n_sub,
            coupling=cs.coupling_parameters(case),
            outlet_x=outlet_x,
            **kw,
        )
        self.injectors = injectors
        self.info = info
        lo, hi = info.lo, info.hi
        self.plugins = diagnostics_of(case, names)
        self.probes = {}  # pressure drops: the plug-ins' first, then inlet - outlet
        for plugin in self.plugins:
            self.probes.update(plugin.sections(fluid, lo, hi))
        self.probes["dp_inlet_outlet"] = (
            SectionProbe(fluid.mesh, lo[0] + 1e-9 * (hi[0] - lo[0]), lo, hi),
            SectionProbe(fluid.mesh, hi[0] - 1e-9 * (hi[0] - lo[0]), lo, hi),
        )
        scale, _ = cs.velocity_scale(case)
        self.speed_limit = case.time.speed_limit or SPEED_FACTOR * scale
        self._capped = 0  # consecutive steps at the contact solver's cap
        self.scale = scale
        return self.sim

    # --------------------------------------------------------------- outputs
    def columns(self) -> list:
        cols = ["t", "step", *self.probes, "particles", "injected", "removed"]
        for plugin in self.plugins:
            cols += plugin.columns()
        cols += [
            "kinetic_energy",
            "max_particle_speed",
            "max_fluid_speed",
            "contact_iterations",
            "fluid_assembly_s",
            "fluid_solve_s",
            "step_wall_s",
        ]
        return cols

    def row(self, wall: float, output: bool = True) -> dict:
        """One time-series row; the deposit's porosity (a raster computation) only on
        ``output`` steps."""
        sim, s = self.sim, self.sim.dem.state
        p = sim.fluid.p
        r = {"t": sim.t, "step": sim.fluid.n_steps}
        for name, (a, b) in self.probes.items():
            r[name] = a.mean(p) - b.mean(p)
        r["particles"] = s.n
        r["injected"] = sum(i.placed for i in self.injectors)
        r["removed"] = sim.removed
        for plugin in self.plugins:
            r.update(plugin.values(sim, output))
        r["kinetic_energy"] = s.kinetic_energy()
        r["max_particle_speed"] = float(np.linalg.norm(s.v, axis=1).max(initial=0.0))
        u = sim.fluid.velocity_values()
        local = float(np.sqrt((u**2).sum(axis=1)).max(initial=0.0))
        r["max_fluid_speed"] = self.comm.allreduce(
            local if np.isfinite(local) else np.inf, op=MPI.MAX
        )
        r["contact_iterations"] = (
            sim.dem.last_nonsmooth[0] if self.case.contacts.model == "nonsmooth" else ""
        )
        si = sim.last_fluid_step  # the fluid's assembly and solve times
        r["fluid_assembly_s"] = si.t_assemble if si else ""
        r["fluid_solve_s"] = si.t_solve if si else ""
        r["step_wall_s"] = wall
        return r

    def write_output(self, step: int, final: bool = False) -> None:
        from fem_dem.io import FieldWriter

        o, out, sim = self.case.output, self.out, self.sim
        t = sim.t
        if o.fields:
            rel = f"fields/fields_{step:08d}.xdmf"
            extra = [sim.heat.liquid.T] if sim.heat is not None else []
            with FieldWriter(sim.fluid, out / rel, extra=extra) as fw:
                fw.write(t)
            if self.rank0:
                self.field_files = [f for f in self.field_files if f != rel] + [rel]
                self._grids.pop(rel, None)  # written again (a resumed step): parse it anew
                write_fields_collection(out, self.field_files, self._grids)
        if self.rank0 and o.particles:
            rel = f"particles/particles_{step:08d}.vtp"
            (out / "particles").mkdir(exist_ok=True)
            temps = None
            if sim.heat is not None:
                temps = {"temperature": sim.heat.particles.temperatures(sim.dem.state)}
            write_vtp(out / rel, sim.dem.state, temps)
            self.pvd = [e for e in self.pvd if e[1] != rel] + [(t, rel)]
            write_pvd(out / "particles.pvd", self.pvd)
        if o.snapshots and (final or step % (o.every * o.snapshot_every) == 0):
            ok = 1
            try:
                face = self.case.filter.x if self.case.filter.enabled else None
                snapshot(sim, out / f"snapshot_{step:08d}.png", self.comm, face)
            except Exception as e:  # no display, no pyvista: the run goes on
                self.log(f"warning: no snapshot ({e})", err=True)
                ok = 0
            if not self.comm.allreduce(ok, op=MPI.MIN):
                o.snapshots = False
        self.comm.barrier()

    def _cut_series(self, ts: Path, t_max: float) -> None:
        """The time series of a resumed run: its rows up to ``t_max`` (whole rows only,
        read row by row), and a warning naming the steps that are missing (a damaged,
        truncated or deleted file: they are not recomputed, and the summary's means
        cover only the rows there). Rank 0."""
        columns = self.columns()
        header = ",".join(columns) + "\n"
        k_step = columns.index("step")
        done = self.sim.fluid.n_steps
        have = np.zeros(done + 1, bool)
        tmp = ts.with_name(ts.name + ".tmp")
        with open(tmp, "w") as dst:
            dst.write(header)
            if ts.exists():
                with open(ts) as src:
                    first = src.readline()
                    for ln in src if first == header else ():
                        fields = ln.rstrip("\n").split(",")
                        if not ln.endswith("\n") or len(fields) != len(columns):
                            continue  # a torn or foreign row
                        try:
                            t, k = float(fields[0]), int(fields[k_step])
                        except ValueError:
                            continue
                        if t <= t_max and 0 < k <= done and not have[k]:
                            have[k] = True
                            dst.write(ln)
        os.replace(tmp, ts)
        missing = np.flatnonzero(~have[1:]) + 1
        if len(missing):
            self.log(
                f"warning: timeseries.csv lacks {len(missing)} of the {done} rows before the "
                f"checkpoint (steps {missing[0]} to {missing[-1]}; the file was damaged, cut "
                "or deleted): they are not recomputed, and the summary's means and clean-filter "
                "values cover only the rows there",
                err=True,
            )

    def _cut_outputs(self, t: float) -> None:
        """After a restore at time t: drop what the interrupted run wrote after t."""
        out, tol = self.out, 1e-9 * self.case.time.dt
        if self.rank0:
            self._cut_series(out / "timeseries.csv", t + tol)
            self.pvd = [(tt, f) for tt, f in read_pvd(out / "particles.pvd") if tt <= t + tol]
            write_pvd(out / "particles.pvd", self.pvd)
            for f in (out / "particles").glob("*.vtp"):
                if f"particles/{f.name}" not in [e[1] for e in self.pvd]:
                    f.unlink()
            steps = round(t / self.case.time.dt)
            self.field_files = []
            for f in sorted((out / "fields").glob("fields_*.xdmf")):
                if int(f.stem.split("_")[1]) <= steps:
                    self.field_files.append(f"fields/{f.name}")
                else:
                    f.unlink()
                    f.with_suffix(".h5").unlink(missing_ok=True)
            write_fields_collection(out, self.field_files, self._grids)
            for f in out.glob("snapshot_*.png"):
                if int(f.stem.split("_")[1]) > steps:
                    f.unlink()
        self.comm.barrier()

    # --------------------------------------------------------------- the loop
    def execute(self) -> int:
        """Set up, run to t_end, write everything. Returns the exit code.

        Nothing in the output folder changes before the run is set up (mesh, fluid,
        particles built): a refused case, an error or a signal during set-up leaves an
        earlier run's outputs as they were."""
        t_wall0 = time.perf_counter()
        old_handlers = {}
        old_show = warnings.showwarning
        code = EXIT_ERROR
        for sig in STOP_SIGNALS:  # during set-up: stop at once
            setup = interrupt_setup_forwarded if sig in FORWARDED else interrupt_setup
            old_handlers[sig] = signal.signal(sig, setup)
        try:
            self._check_folder()
            if self.resume and self.rank0:
                self._logf = open(self.out / "run.log", "a")
            warnings.showwarning = self._showwarning
            self.log(f"fem-dem run {' '.join(self.argv)}".rstrip())
            self.log(f"case {self.case.path} -> {self.out} ({self.comm.size} rank(s))")
            self.build()
            if not self.resume:
                self._start_folder()
                if self.rank0:
                    self._logf = open(self.out / "run.log", "a")
            self._started = True
            self.memory_setup = memory_mb()[0]
            if self.rank0:
                atomic_write(
                    self.out / "case.toml",
                    f"# the case as run: {self.case.path}"
                    + (f" with {' '.join(self.argv)}" if self.argv else "")
                    + "\n"
                    + cs.case_to_toml(self.case),
                )
            self.field_files, self.pvd = [], []
            self._grids: dict = {}  # the parsed grids of fields.xdmf
            restored = None
            if self.resume:
                restored = restore_newest_valid(self.sim, self.out / "checkpoint")
                self._cut_outputs(restored)
                self.log(f"resumed at t = {restored:.3f} s (step {self.sim.fluid.n_steps})")
            self._running = self._stopping_now = False  # _on_signal's state
            self._under_launcher = started_by_mpi_launcher()
            if self._logf is not None and getattr(self, "_pending", None):
                # run.log up to date before _on_signal appends to it with os.write
                self._logf.write("".join(m + "\n" for m in self._pending))
                self._logf.flush()
                self._pending.clear()
            self._exit_comm = self.comm.Dup() if self.comm.size > 1 else None  # _stop_now's
            for sig in STOP_SIGNALS:
                signal.signal(sig, self._on_signal)
            code = self._loop(restored, t_wall0)
        except NothingToDo as e:
            self.log(f"fem-dem run: {e}")
            self.status, self.message = "nothing to do", str(e)
            return EXIT_OK
        except CaseError as e:
            self.log(f"fem-dem run: {e}", err=True)
            self.status, self.message = "refused", str(e)
            return EXIT_CASE
        except SetupInterrupted as e:
            name = signal.Signals(e.signum).name
            kept = (
                "the outputs written so far are kept"
                if self._started
                else "nothing was written and the output folder is as it was"
            )
            self.status, self.message = f"interrupted ({name})", f"{name} during set-up: {kept}"
            self.log(f"fem-dem run: {self.message}", err=True)
            return EXIT_SIGNAL.get(e.signum, EXIT_ERROR)
        except Exception as e:  # unexpected: one line on stderr, the traceback in run.log
            self.status, self.message = "error", f"{type(e).__name__}: {e}"
            where = f"traceback in {self.out / 'run.log'}" if self._logf else "traceback below"
            self.log(f"fem-dem run: error: {type(e).__name__}: {e} ({where})", err=True)
            if self._logf is not None:
                self._logf.write(traceback.format_exc())
            elif self.rank0:
                traceback.print_exc()
            code = EXIT_ERROR
            if self.sim is not None and self._started:
                self._finish(code, t_wall0, checkpoint=False)
        finally:
            for sig, h in old_handlers.items():
                signal.signal(sig, h)
            warnings.showwarning = old_show
            if self._logf is not None:
                self._logf.close()
                self._logf = None
        return code

    def _loop(self, restored, t_wall0) -> int:
        """The steps (``_steps``); after a second signal, the stop at once (``_stop_now``)."""
        self._running = True
        self._start = (self.sim.t, self.sim.fluid.n_steps)  # _stop_now's, before a step
        try:
            return self._steps(restored, t_wall0)
        except StopNow as e:
            return self._stop_now(e, t_wall0)
        except SystemError as e:  # a StopNow raised in a callback of a compiled call
            if isinstance(e.__cause__, StopNow):
                return self._stop_now(e.__cause__, t_wall0)
            raise
        finally:
            self._running = False

    def _steps(self, restored, t_wall0) -> int:
        from fem_dem.io import TimeSeries

        case, sim, comm = self.case, self.sim, self.comm
        o = case.output
        t_end, dt = case.time.t_end, case.time.dt
        series = TimeSeries(
            self.out / "timeseries.csv", self.columns(), comm, append=restored is not None
        )
        self.series = series
        if self.on_start is not None:
            self.on_start(self, restored)
        if restored is None:
            self.write_output(0)
        step = sim.fluid.n_steps
        first_step = step
        self._t_begin = sim.t  # this process's first simulated time (a resume's checkpoint)
        t_loop0 = time.perf_counter()
        self._profiled = (t_loop0, first_step, sim.profile.snapshot())  # time_by_part's start
        prof = sim.profile
        last_progress = t_loop0
        code, ckpt = EXIT_OK, True
        self.status = "finished"
        steps = sim.advance(t_end)
        try:
            while True:
                t0 = time.perf_counter()
                nan, left, too_far = 0, None, None
                try:
                    next(steps)
                except StopIteration:
                    break
                except FloatingPointError as e:
                    nan, self.message = 1, str(e)
                except ParticleOutsideFluid as e:  # the step is complete: report it below
                    left = e
                except StepTooLarge as e:  # every rank's DEM refuses alike; half a step
                    too_far = e
                step += 1
                done = sim.reached(t_end)
                output = step % o.every == 0 or done
                with prof.part("run.series"):
                    row = self.row(time.perf_counter() - t0, output=output)
                    series.write(**row)
                self.last_row = row
                if comm.allreduce(nan, op=MPI.MAX):
                    raise Stop(
                        (self.message or f"a non-finite value at t = {sim.t:.6g} s")
                        + "; reduce time.dt or check the boundary conditions",
                        finite=False,
                    )
                if too_far is not None:
                    raise Stop(str(too_far), finite=False)
                with prof.part("run.checks"):
                    self.check_state()  # names the boundary the particle left through
                if left is not None:
                    raise Stop(str(left))
                if output:
                    with prof.part("run.output"):
                        self.write_output(step, final=done)
                if o.checkpoint_every and step % o.checkpoint_every == 0 and not done:
                    with prof.part("run.checkpoint"):
                        sim.checkpoint(self.out / "checkpoint")
                if self.on_step is not None:
                    self.on_step(self, step, output)
                now = time.perf_counter()
                if now - last_progress >= o.progress_every or output or done:
                    last_progress = now
                    rate = (now - t_loop0) / max(step - first_step, 1)
                    eta = rate * max(0, math.ceil((t_end - sim.t) / dt - 1e-9))
                    self.log(self._progress(row, eta))
                sig = comm.allreduce(self._signal, op=MPI.MAX)
                if sig and not done:
                    name = signal.Signals(sig).name
                    self.status = f"interrupted ({name})"
                    self.message = (
                        f"{name} at t = {sim.t:.6g} s (step {step}): checkpoint "
                        "written; continue with --resume"
                    )
                    code = EXIT_SIGNAL.get(sig, EXIT_ERROR)
                    self.write_output(step)
                    break
        except Stop as e:
            self.status, self.message = "stopped", str(e)
            code, ckpt = EXIT_STOPPED, e.finite
            self.log(f"fem-dem run: stopped: {e}", err=True)
            try:
                if ckpt:
                    self.write_output(step)
            except Exception as e2:  # keep what is there
                self.log(f"warning: no output of the stopped state ({e2})", err=True)
        self._finish(code, t_wall0, checkpoint=ckpt)
        if code == EXIT_OK:
            self.log(f"finished: t = {sim.t:.6g} s, {step} steps; outputs in {self.out}")
        elif code != EXIT_STOPPED:
            self.log(f"fem-dem run: {self.message}", err=True)
        return code

    def _progress(self, row, eta) -> str:
        t_end = self.case.time.t_end
        dps = [f"{k[3:]} {row[k]:.4g} Pa" for k in self.probes]
        return (
            f"t = {row['t']:.4f} / {t_end:g} s ({row['t'] / t_end:4.0%}), step {row['step']}, "
            f"{row['particles']} particles, dp {', '.join(dps)}, max speed "
            f"{row['max_particle_speed']:.3g} m/s, ETA {fmt_eta(eta)}"
        )

    def summary(self, code, t_wall0, t, steps, final, diag, memory=None) -> dict:
        """What summary.json holds: how the run ended, at which time and step, its costs,
        the last row (``final``), the time series' diagnostics, versions, the case."""
        sim = self.sim
        out = {
            "status": self.status,
            "exit_code": code,
            "message": self.message,
            "case_file": str(self.case.path),
            "command": self.argv,
            "fingerprint": cs.fingerprint(self.case),
            "t": t,
            # where this process's steps began (0, or the checkpoint a resume began
            # from): wall_time_s is this process's, for the simulated time t - t_start
            "t_start": getattr(self, "_t_begin", 0.0),
            "steps": steps,
            "dem_steps": sim.dem.timings.steps,
            "contact_retries": sim.dem.timings.contact_retries,
            "substeps": self.n_sub,
            "ranks": self.comm.size,
            "wall_time_s": time.perf_counter() - t_wall0,
            "dofs": sim.fluid.num_dofs,
        }
        if memory is not None:
            out["memory_mb"] = memory
        if self._time_by_part is not None:
            out["time_by_part"] = self._time_by_part
        out.update(final=final, diagnostics=diag, versions=versions(), case=self.case.to_dict())
        return out

    def _finish(self, code: int, t_wall0: float, checkpoint: bool = True) -> None:
        sim = self.sim
        if self._profiled is not None:  # rank 0's steps in this process, by part
            t_loop0, first, since = self._profiled
            self._time_by_part = sim.profile.report(
                time.perf_counter() - t_loop0, sim.fluid.n_steps - first, since
            )
        if checkpoint:
            sim.checkpoint(self.out / "checkpoint")
        if getattr(self, "series", None) is not None:
            self.series.close()
        now, peak = memory_mb()
        memory = {  # the largest rank's, MB
            "after_setup": self.comm.allreduce(self.memory_setup, op=MPI.MAX),
            "end": self.comm.allreduce(now, op=MPI.MAX),
            "peak": self.comm.allreduce(peak, op=MPI.MAX),
        }
        extra = {}
        if checkpoint:  # not after a failure: the state may be broken; collective
            for plugin in self.plugins:
                extra.update(plugin.summary(sim))
        if self.rank0:
            if self.case.output.plots and (self.out / "timeseries.csv").exists():
                try:
                    plot_timeseries(self.out / "timeseries.csv", self.out / "timeseries.png")
                except Exception as e:  # a plot is a bonus
                    self.log(f"warning: no plot ({e})", err=True)
            final = {k: v for k, v in self.last_row.items() if v != ""}
            diag = {}
            if (self.out / "timeseries.csv").exists():
                try:
                    diag = series_summary(self.out / "timeseries.csv", self.case)
                except Exception as e:  # the summary is written whatever happens
                    self.log(f"warning: no diagnostics in the summary ({e})", err=True)
            diag.update(extra)
            summary = self.summary(code, t_wall0, sim.t, sim.fluid.n_steps, final, diag, memory)
            atomic_write(self.out / "summary.json", json.dumps(summary, indent=1, default=str))
            try:  # a report, not a result: never let it fail the run
                for line in summary_lines(summary, self.out):
                    self.log(line)
            except Exception as e:
                self.log(f"warning: no summary report ({e})", err=True)
        self.comm.barrier()
