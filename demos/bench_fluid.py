"""Fluid solver benchmark on the filter channel: time per step, Krylov iterations, memory.

For three meshes of the filter channel (docs/method.md section 7, U = 0.885 m/s, dt = 1 ms)
and each solver (the coupled scheme with MUMPS "direct", gathered onto one rank when
parallel, the baseline; "direct-distributed", MUMPS across the ranks; the
Schur-fieldsplit "iterative"; and the "projection" scheme), serial and with 2 MPI
ranks, it runs a few BDF2 steps in a fresh process and prints per step: the assembly
time, the linear-solve time, the Krylov iterations (projection: velocity components +
pressure), and the peak resident memory (summed over ranks). The means are over steps
6-10: the start-up (symbolic set-up, form compilation, the 2 ms inflow ramp, the first
factorizations) is left out. For each mesh and rank count with both, one line
``fluid-bench mesh=<name> ranks=<n> dofs=<n> baseline=<s> new=<s> speedup=<x>``
compares "direct" (baseline) with "projection" (new), in seconds per step.
``--baseline-dir DIR`` (a checkout of an older revision) repeats each projection run
with that revision's code right after this one's and prints ``fluid-bench-step
mesh=.. ranks=.. dofs=.. old=<s> new=<s> speedup=<x>`` (seconds per step, assembly and
solve). ``--3d`` adds a 3D channel with a penalized Darcy slab (projection scheme; the coupled
MUMPS step on the smallest box only), of ``--3d-sizes`` boxes across (16: 276k dofs; 25:
1.05M). A line ``fluid-bench-dof mesh=.. ranks=.. dofs=.. us_per_dof_step=..`` per
projection run gives its cost per dof and step (core-microseconds).

    tools/run python3 demos/bench_fluid.py --solvers direct,projection   # ~10 min
    tools/run python3 demos/bench_fluid.py --quick    # the two coarser meshes only

The timings are figures, not targets; the benchmark fails (``check``) if a run failed
(a ``failed:`` row) or gave a non-finite pressure drop. The last line is
"all targets met" (exit 0) or "FAILED: ..." on stderr (exit 1).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import subprocess
import sys
import time

MESHES = {"coarse": 1e-3, "medium": 0.5e-3, "fine": 0.25e-3}  # h at the filter (m)
WARMUP = 5  # steps of start-up (the 2 ms inflow ramp, the first factorizations)
STEPS = 5  # measured steps after the start-up


def check(runs: list[tuple[str, dict | None]]) -> list[str]:
    """The failed runs of ``[(label, result or None if it failed), ...]``: no result, or a
    non-finite pressure drop; an empty list if every run went through."""
    misses = [] if runs else ["no run (none of the meshes chosen)"]
    for label, r in runs:
        if r is None:
            misses.append(f"{label} failed")
        elif not label.startswith("3d-") and not math.isfinite(r["dp_filter_Pa"]):
            misses.append(f"{label}: pressure drop {r['dp_filter_Pa']}")
    return misses


def worker(h_filter: float, linear_solver: str) -> None:
    from mpi4py import MPI

    from fem_dem.cases.filter_channel import FilterChannel, FilterGeometry
    from fem_dem.fluid import FluidParameters

    comm = MPI.COMM_WORLD
    t0 = time.perf_counter()
    scheme = "projection" if linear_solver == "projection" else "coupled"
    case = FilterChannel(
        U=0.885,
        ramp_time=0.002,
        geometry=FilterGeometry(h_filter=h_filter, h_coarse=4 * h_filter),
        linear_solver="direct" if scheme == "projection" else linear_solver,
        fluid=FluidParameters(rho=998.0, mu=1e-3, scheme=scheme),
    )
    setup = time.perf_counter() - t0
    infos = [case.solver.step(1e-3) for _ in range(WARMUP + STEPS)]
    report(comm, case.solver, infos[WARMUP:], setup, case.pressure_drop()["filter"])


def worker_3d(n: int, scheme: str) -> None:
    """A 3D channel 100 x 40 x 40 mm, (2.5n, n, n) boxes of 6 tetrahedra, 0.885 m/s in,
    with a penalized slab (chi = 1, K = 1e-10 m^2, two cell layers thick: a Darcy
    filter)."""
    import numpy as np
    from mpi4py import MPI

    from fem_dem.fluid import FluidParameters, FluidSolver, Inlet, Outlet, Wall
    from fem_dem.mesh import Tags, box

    scheme = "projection" if scheme == "projection" else "coupled"
    comm = MPI.COMM_WORLD
    t0 = time.perf_counter()
    tm = box(comm, (0, 0, 0), (0.1, 0.04, 0.04), (int(2.5 * n), n, n))
    s = FluidSolver(
        tm,
        {Tags.INLET: Inlet(U=0.885, ramp_time=0.002), Tags.WALL: Wall(), Tags.OUTLET: Outlet()},
        FluidParameters(rho=998.0, mu=1e-3, K=1e-10, scheme=scheme),
    )
    h = 0.1 / int(2.5 * n)  # the slab: the two layers of cells either side of x = 50 mm
    s.chi.interpolate(lambda x: (np.abs(x[0] - 0.05) < h).astype(float))
    setup = time.perf_counter() - t0
    infos = [s.step(1e-3) for _ in range(WARMUP + STEPS)]
    report(comm, s, infos[WARMUP:], setup, float("nan"))


def report(comm, s, infos, setup, dp) -> None:
    import numpy as np

    rss = comm.allreduce(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0)
    res = {
        "dofs": s.W.dofmap.index_map.size_global,
        "setup_s": setup,
        "assemble_s": float(np.mean([i.t_assemble for i in infos])),
        "solve_s": float(np.mean([i.t_solve for i in infos])),
        "iterations": float(np.mean([i.iterations for i in infos])),
        "max_iterations": int(max(i.iterations for i in infos)),
        "memory_MB": rss,
        "dp_filter_Pa": dp,
    }
    if comm.rank == 0:
        print("RESULT " + json.dumps(res), flush=True)


def run_case(name: str, solver: str, ranks: int, tree: str | None = None) -> dict:
    """One worker run in a fresh process; ``tree``: a checkout of another revision whose
    code (its fem_dem, forms and this script) runs instead of this one's."""
    script = __file__ if tree is None else os.path.join(tree, "demos", "bench_fluid.py")
    env = None if tree is None else {**os.environ, "PYTHONPATH": os.path.abspath(tree)}
    if name.startswith("3d-"):
        cmd = [sys.executable, script, "--worker-3d", name[3:], solver]
    else:
        cmd = [sys.executable, script, "--worker", str(MESHES[name]), solver]
    if ranks > 1:
        cmd = ["mpirun", "-n", str(ranks)] + cmd
    out = subprocess.run(cmd, capture_output=True, text=True, check=False, env=env)
    for line in out.stdout.splitlines():
        if line.startswith("RESULT "):
            return json.loads(line[7:])
    raise RuntimeError(f"benchmark run {cmd} failed:\n{out.stdout[-2000:]}\n{out.stderr[-2000:]}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="skip the fine mesh")
    parser.add_argument(
        "--solvers",
        default="direct,direct-distributed,iterative,projection",
        help="comma-separated: direct, direct-distributed, iterative, projection",
    )
    parser.add_argument(
        "--3d", dest="three_d", action="store_true", help="add the 3D channel (projection)"
    )
    parser.add_argument(
        "--3d-sizes",
        dest="sizes_3d",
        default="16",
        help="with --3d: the projection runs' box counts n across (2.5n x n x n boxes; "
        "16: 276k dofs, 25: 1.05M)",
    )
    parser.add_argument(
        "--baseline-dir",
        help="a checkout of an older revision (git worktree add DIR REV): each projection "
        "run is repeated with its code, right after this one's, and a fluid-bench-step "
        "line compares the two",
    )
    parser.add_argument("--worker-3d", nargs=2, help=argparse.SUPPRESS)
    parser.add_argument("--meshes", default=",".join(MESHES), help="comma-separated subset")
    parser.add_argument("--worker", nargs=2, metavar=("H_FILTER", "SOLVER"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        worker(float(args.worker[0]), args.worker[1])
        return
    if args.worker_3d:
        worker_3d(int(args.worker_3d[0]), args.worker_3d[1])
        return
    meshes = [m for m in args.meshes.split(",") if not (args.quick and m == "fine")]
    unknown = set(meshes) - set(MESHES)
    if unknown:
        parser.error(f"unknown meshes {sorted(unknown)}; choose from {list(MESHES)}")
    print(
        f"filter channel, U = 0.885 m/s, dt = 1 ms, means over steps {WARMUP + 1}-"
        f"{WARMUP + STEPS} (after {WARMUP} steps of start-up)"
    )
    head = (
        f"{'mesh':>7} {'dofs':>8} {'solver':>18} {'ranks':>5} {'assemble s':>10} "
        f"{'solve s':>8} {'krylov':>6} {'max':>5} {'memory MB':>9} {'dp filter Pa':>12}"
    )
    print(head)
    print("-" * len(head))
    runs, per_step, old_steps = [], {}, {}
    jobs = [(m, solver) for m in meshes for solver in args.solvers.split(",")]
    if args.three_d:
        jobs += [("3d-8", "direct"), ("3d-8", "projection")]
        jobs += [(f"3d-{n}", "projection") for n in args.sizes_3d.split(",") if n != "8"]
    for m, solver in jobs:
        for ranks in (1, 2):
            label = f"{m} {solver} {ranks} rank(s)"
            try:
                r = run_case(m, solver, ranks)
            except RuntimeError as err:
                last = str(err).strip().splitlines()[-1]
                print(f"{m:>7} {'':>8} {solver:>18} {ranks:5d} failed: {last}", flush=True)
                runs.append((label, None))
                continue
            runs.append((label, r))
            per_step[(m, solver, ranks)] = (r["dofs"], r["assemble_s"] + r["solve_s"])
            if args.baseline_dir and solver == "projection":
                try:
                    old = run_case(m, solver, ranks, args.baseline_dir)
                except RuntimeError as err:
                    runs.append((f"{label} (baseline)", None))
                    print(f"{m:>7} baseline failed: {str(err).strip().splitlines()[-1]}")
                else:
                    old_steps[(m, ranks)] = old["assemble_s"] + old["solve_s"]
            print(
                f"{m:>7} {r['dofs']:8d} {solver:>18} {ranks:5d} {r['assemble_s']:10.3f} "
                f"{r['solve_s']:8.3f} {r['iterations']:6.1f} {r['max_iterations']:5d} "
                f"{r['memory_MB']:9.0f} {r['dp_filter_Pa']:12.2f}",
                flush=True,
            )
    for m in meshes:
        for ranks in (1, 2):
            base, new = per_step.get((m, "direct", ranks)), per_step.get((m, "projection", ranks))
            if base and new:
                print(
                    f"fluid-bench mesh={m} ranks={ranks} dofs={base[0]} baseline={base[1]:.3f} "
                    f"new={new[1]:.3f} speedup={base[1] / new[1]:.1f}"
                )
    for (m, ranks), old in old_steps.items():  # the same step, this code against the baseline's
        dofs, new = per_step[(m, "projection", ranks)]
        print(
            f"fluid-bench-step mesh={m} ranks={ranks} dofs={dofs} old={old:.3f} new={new:.3f} "
            f"speedup={old / new:.2f}"
        )
    for (m, solver, ranks), (dofs, step) in per_step.items():  # the cost per dof
        if solver == "projection":
            print(
                f"fluid-bench-dof mesh={m} ranks={ranks} dofs={dofs} "
                f"us_per_dof_step={1e6 * step * ranks / dofs:.3f}"
            )
    misses = check(runs)
    if misses:
        print(f"FAILED: {len(misses)} of {len(runs)} runs: " + "; ".join(misses), file=sys.stderr)
        sys.exit(1)
    print(f"all targets met (all {len(runs)} runs completed)")


if __name__ == "__main__":
    main()
