"""Particles settling in a liquid-filled box: the Brinkman CFD-DEM loop end to end.

A 2D box of water (20 mm x 40 mm, no-slip walls all round) holds a loose cloud of
glass disks (d = 1 mm, rho = 2500 kg/m^3) that settles under gravity onto the floor.

    fluid:     rho_f (du/dt + u.grad u) = -grad p + mu lap u - sum_i F_drag,i delta(x - x_i)
    particles: m dv/dt = (m - rho_f V) g + F_drag + F_p + contacts (non-smooth, inelastic)

The disks (d/h = 0.7) are unresolved: each coupled step projects them onto the DG0
solid fraction (exact disk-triangle overlaps, an output here), evaluates u and grad p
at the disks, turns the drag law (Schiller-Naumann, 2D-equivalent area) into point
forces on the fluid (implicit, their reaction exactly), advances the fluid
(Taylor-Hood, BDF2) and then the particles with perfectly inelastic hard contacts,
whose time step is the fluid's. Particles larger than two cells would be penalized
(chi_s^2 mu/K (u - u_s)) instead.

    tools/run python3 demos/settling_box.py [--particles N] [--t-end T]

The case is the case file demos/cases/settling_box.toml, run by the same code as
``fem-dem run demos/cases/settling_box.toml`` (fem_dem.run); this script sets its
options as overrides (--particles: particles.count, --t-end: time.t_end, --every:
output.every and output.checkpoint_every, --contact soft: contacts.model = "hertz") and
adds the demo's own series and targets. A checkpoint is written at every output
(output/settling/checkpoint); ``--resume`` continues an interrupted run from the last
one, appending to the outputs.

Outputs in output/settling/: those of fem-dem run (fields.xdmf: u, p, chi_s (penalized
solid, zero here) and solid_fraction over time; particles.pvd: the particles over time;
snapshot_NNNNNNNN.png: solid fraction and particles, rendered off-screen;
timeseries.csv, summary.json, run.log, case.toml), and series.csv (t, particle count,
mean and max particle speed, bed height).

Targets at the end of the run (``check``): every particle still there and inside the box
(its centre: more than a radius past a wall is through it), at rest (max speed below
1e-3 m/s) and settled on the floor (top of the bed below the height of the particles'
area spread over the width at a solid fraction of 0.5, plus one d). ``--no-rest-check``
keeps only the first, for runs too short to settle. The last line is "all targets met"
(exit 0) or "FAILED: ..." on stderr (exit 1), the same exit code on every rank.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from mpi4py import MPI

from fem_dem.case import load_checked
from fem_dem.io import TimeSeries
from fem_dem.run import Run
from fem_dem.verdict import report_targets

CASE = Path(__file__).resolve().parent / "cases" / "settling_box.toml"
OUT = Path("output/settling")  # relative to the working directory (the checkout)
REST_SPEED = 1e-3  # m/s: at rest below this max speed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--particles", type=int, default=200)
    parser.add_argument("--t-end", type=float, default=0.6)
    parser.add_argument("--every", type=int, default=50, help="output every N steps")
    parser.add_argument("--out", type=Path, default=OUT, help="output folder")
    parser.add_argument(
        "--contact",
        choices=("nonsmooth", "soft"),
        default="nonsmooth",
        help="non-smooth (one DEM step per fluid step) or soft Hertz-Mindlin (DEM sub-steps "
        "of a fifth of the Rayleigh time)",
    )
    parser.add_argument(
        "--no-checkpoint", action="store_true", help="no checkpoints (else at every output)"
    )
    parser.add_argument(
        "--resume", action="store_true", help="continue from OUT/checkpoint (same options)"
    )
    parser.add_argument(
        "--overwrite", action="store_true", help="replace an earlier run's outputs in OUT"
    )
    parser.add_argument(
        "--no-rest-check",
        action="store_true",
        help="check only that every particle is still in the box (for runs too short to settle)",
    )
    args = parser.parse_args()
    if args.particles < 1 or args.t_end <= 0 or args.every < 1:
        parser.error("need --particles >= 1, --t-end > 0 and --every >= 1")
    if args.resume and not (args.out / "checkpoint" / "latest").exists():
        parser.error(f"--resume: no checkpoint in {args.out / 'checkpoint'}")
    comm = MPI.COMM_WORLD
    overrides = [
        f"particles.count={args.particles}",
        f"time.t_end={args.t_end!r}",
        f"output.every={args.every}",
        f"output.checkpoint_every={0 if args.no_checkpoint else args.every}",
        f"contacts.model={'hertz' if args.contact == 'soft' else 'nonsmooth'}",
    ]
    case, problems = load_checked(CASE, overrides, "settling_box.py")
    if problems:
        raise SystemExit(2)
    columns = ["t", "n", "mean_speed", "max_speed", "bed_top"]
    series = {}

    def on_start(run, restored):
        out = run.out
        if restored is not None and comm.rank == 0:  # rows after the checkpoint go again
            lines = (out / "series.csv").read_text().splitlines(keepends=True)
            dt = case.time.dt
            keep = [ln for ln in lines[1:] if float(ln.split(",")[0]) <= restored + 1e-9 * dt]
            (out / "series.csv").write_text(lines[0] + "".join(keep))
        series["csv"] = TimeSeries(out / "series.csv", columns, comm, append=restored is not None)

    def on_step(run, step, output):
        state = run.sim.dem.state
        sp = np.linalg.norm(state.v, axis=1)
        series["csv"].write(
            t=run.sim.t,
            n=state.n,
            mean_speed=sp.mean(),
            max_speed=sp.max(),
            bed_top=(state.x[:, 1] + state.r).max(),
        )
        if output and comm.rank == 0:
            dem = run.sim.dem
            print(
                f"t = {run.sim.t:.3f} s: mean speed {sp.mean():.4f} m/s, max "
                f"{sp.max():.4f} m/s, top of the particles {(state.x[:, 1]).max():.4f} m,"
                + (
                    f" contact solver {dem.last_nonsmooth[0]} iterations"
                    if args.contact == "nonsmooth"
                    else f" {run.n_sub} DEM sub-steps"
                ),
                flush=True,
            )

    run = Run(
        case,
        args.out,
        comm,
        resume=args.resume,
        overwrite=args.overwrite,
        on_start=on_start,
        on_step=on_step,
        argv=["demos/settling_box.py", *overrides],
    )
    code = run.execute()
    if "csv" in series:
        series["csv"].close()
    if run.sim is None:
        raise SystemExit(code)
    state = run.sim.dem.state
    if comm.rank == 0:
        print(f"wrote {args.out}/fields.xdmf, particles.pvd, snapshot_*.png, series.csv")
    W, H = case.mesh.hi
    misses = None
    if comm.rank == 0:
        misses = check(
            state, args.particles, (W, H), case.particles.diameter, rest=not args.no_rest_check
        )
        if code != 0:
            misses.append(f"the run did not finish: {run.message}")
    sp = np.linalg.norm(state.v, axis=1).max(initial=0.0)
    top = (state.x[:, 1] + state.r).max(initial=0.0)
    summary = f"{state.n} particles in the box, max speed {sp:.1e} m/s, bed top "
    summary += f"{top * 1e3:.2f} mm"
    if args.no_rest_check:
        summary += "; at-rest check skipped"
    report_targets(misses, comm, summary)


def check(state, n_start: int, box, D: float, rest: bool = True) -> list[str]:
    """The targets the final ``state`` misses (an empty list if it meets them all):
    all ``n_start`` particles there, finite and inside the ``box`` (W, H); with
    ``rest``, also at rest and settled onto the floor."""
    W, H = box
    misses = []
    n = state.n
    x, r = state.x[:, :2], state.r
    if n != n_start:
        misses.append(f"{n} particles at the end, {n_start} at the start")
    if not (np.isfinite(x).all() and np.isfinite(state.v).all()):
        misses.append("non-finite particle positions or velocities")
        return misses
    # outside: the centre past a wall (a contact overlap is less than a radius)
    outside = np.flatnonzero(np.any((x < 0) | (x > np.array([W, H])), axis=1))
    if outside.size:
        k = outside[0]
        misses.append(
            f"{outside.size} particle(s) outside the box, e.g. particle {k} at "
            f"({x[k, 0]:.4g}, {x[k, 1]:.4g}) m (box {W} x {H} m)"
        )
    if rest and n:
        vmax = float(np.linalg.norm(state.v, axis=1).max())
        if not vmax < REST_SPEED:
            misses.append(f"not at rest: max speed {vmax:.2e} m/s >= {REST_SPEED:.0e} m/s")
        top = float((x[:, 1] + r).max())
        bed = float(np.sum(np.pi * r**2)) / (0.5 * W) + D  # loose bed + one d
        if not top <= bed:
            misses.append(f"not settled: top of the bed {top * 1e3:.2f} mm > {bed * 1e3:.2f} mm")
    return misses


if __name__ == "__main__":
    main()
