"""``fem-dem run``: the case loaded and checked, then a Run."""

from __future__ import annotations

import sys
from pathlib import Path

from mpi4py import MPI

from fem_dem import case as cs
from fem_dem.run.errors import EXIT_CASE, EXIT_OK
from fem_dem.run.folder import nothing_to_do
from fem_dem.run.lifecycle import Run


# ----------------------------------------------------------------------- the command
def run_command(args, on_start=None, on_step=None) -> int:
    """``fem-dem run CASE [--out DIR] [--set ...] [--resume | --overwrite]``."""
    if args.resume:  # a finished run resumed: nothing to do, whatever the case's checks say
        case, _ = cs.load(args.case, args.set)
        if case is not None:
            done = nothing_to_do(case, Path(args.out) if args.out else Path("output") / case.name)
            if done:
                if MPI.COMM_WORLD.rank == 0:
                    print(f"fem-dem run: {done}")
                return EXIT_OK
    case, problems = cs.load_checked(args.case, args.set)
    if problems:
        return EXIT_CASE
    out = Path(args.out) if args.out else Path("output") / case.name
    argv = [str(args.case)] + (["--out", str(args.out)] if args.out else [])
    if args.resume and args.overwrite:
        if MPI.COMM_WORLD.rank == 0:
            print(
                "fem-dem run: --resume continues the run in the output folder and --overwrite "
                "replaces it: give one of them",
                file=sys.stderr,
            )
        return EXIT_CASE
    argv += [f"--set {s}" for s in args.set] + (["--resume"] if args.resume else [])
    argv += ["--overwrite"] if args.overwrite else []
    run = Run(
        case,
        out,
        resume=args.resume,
        on_start=on_start,
        on_step=on_step,
        argv=argv,
        overwrite=args.overwrite,
    )
    return run.execute()
