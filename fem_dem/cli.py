"""The ``fem-dem`` command line: environment facts, case files and case runners.

fem-dem defaults > case.toml         # a complete case, every key explained
fem-dem check case.toml              # every problem at once (exit 2), or the numbers
fem-dem run case.toml [--out DIR] [--set section.key=value ...] [--resume | --overwrite]
fem-dem settle [--dim 2] [--d 2e-4] ...  # one particle settling; exit 2 bad values, 3 stopped
"""

from __future__ import annotations

import argparse
import inspect
import signal
import sys

import numpy as np

__all__ = ["main"]


def _info(args) -> int:
    import basix
    import dolfinx
    import numba
    import ufl
    from mpi4py import MPI
    from petsc4py import PETSc

    import fem_dem

    print(f"fem-dem {fem_dem.__version__}")
    print(f"dolfinx {dolfinx.__version__}, basix {basix.__version__}, ufl {ufl.__version__}")
    print(
        f"petsc4py {PETSc.Sys.getVersion()}, hypre: {PETSc.Sys.hasExternalPackage('hypre')}, "
        f"mumps: {PETSc.Sys.hasExternalPackage('mumps')}"
    )
    print(
        f"numba {numba.__version__}, MPI ranks {MPI.COMM_WORLD.size}, "
        f"python {sys.version.split()[0]}"
    )
    return 0


def _settle(args) -> int:
    from mpi4py import MPI

    from fem_dem.cases.settling import run_settling
    from fem_dem.checks import ParticleOutsideFluid
    from fem_dem.coupling.parameters import CouplingParameters

    try:
        coupling = CouplingParameters(
            drag_law=args.drag_law, unresolved_sink=args.sink, smoothing_length=args.smoothing
        )
        r = run_settling(
            dim=args.dim,
            d=args.d,
            rho_p=args.rho_p,
            box_size=args.box,
            n_cells=args.cells,
            n_tau=args.n_tau,
            steps_per_tau=args.steps_per_tau,
            coupling=coupling,
        )
    except ParticleOutsideFluid as e:  # a running check: no result to print
        if MPI.COMM_WORLD.rank == 0:
            print(f"fem-dem settle: stopped: {e}", file=sys.stderr)
        return 3
    except (ValueError, TypeError) as e:
        if MPI.COMM_WORLD.rank == 0:
            print(f"fem-dem settle: {e}", file=sys.stderr)
        return 2
    if MPI.COMM_WORLD.rank == 0:
        print(
            f"{args.dim}D, d = {args.d:g} m, rho_p = {args.rho_p:g} kg/m^3, d/h = {r.d_over_h:.4f}"
        )
        print(f"drag-law terminal velocity {r.v_terminal:.6g} m/s, tau = {r.tau:.4g} s")
        print(f"{'t s':>10} {'v m/s':>12} {'ODE m/s':>12} {'v/ODE-1':>9}")
        for k in np.unique(np.linspace(0, len(r.t) - 1, 9).astype(int)):
            print(
                f"{r.t[k]:10.5f} {r.v[k]:12.6g} {r.v_ode[k]:12.6g} {r.v[k] / r.v_ode[k] - 1:+9.4f}"
            )
        print(f"final speed / terminal velocity - 1 = {r.error:+.4f}")
    return 0


def _check(args) -> int:
    # no MPI, dolfinx or PETSc here: checking a case is instant
    from fem_dem import environment
    from fem_dem.case import derived, load_checked

    case, problems = load_checked(args.case, args.set, "check")
    if problems:
        return 2
    if environment.launched_rank() == 0:
        print(f"{args.case}: ok")
        rows = derived(case, ranks=environment.launched_size())
        w = max(len(k) for k, _ in rows)
        for k, v in rows:
            print(f"  {k:<{w}}  {v}")
    return 0


def _defaults(args) -> int:
    from fem_dem.case import case_to_toml, default_case

    try:
        sys.stdout.write(case_to_toml(default_case(), comments=True))
        sys.stdout.flush()
    except OSError as e:  # a full disk, a closed pipe: say so, no traceback
        print(f"fem-dem defaults: cannot write the case ({e.strerror or e})", file=sys.stderr)
        return 1
    return 0


def _run(args) -> int:
    from fem_dem.run import run_command

    return run_command(args)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="fem-dem", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("info", help="versions of the stack and what PETSc offers").set_defaults(
        func=_info
    )
    st = sub.add_parser(
        "settle",
        help="one particle settling in a closed water box (Brinkman coupling, unresolved) "
        "against its drag-law ODE",
    )
    # the defaults are run_settling's and CouplingParameters' (one place each)
    from fem_dem.cases.settling import run_settling
    from fem_dem.coupling.parameters import SINKS, CouplingParameters

    case = {k: v.default for k, v in inspect.signature(run_settling).parameters.items()}
    cp = CouplingParameters()
    st.add_argument("--dim", type=int, choices=(2, 3), default=case["dim"])
    st.add_argument("--d", type=float, default=case["d"], help="particle diameter (m)")
    st.add_argument("--rho-p", type=float, default=case["rho_p"], help="particle density (kg/m^3)")
    st.add_argument("--box", type=float, default=case["box_size"], help="box side (m)")
    st.add_argument("--cells", type=int, default=case["n_cells"], help="cells per box side")
    st.add_argument(
        "--n-tau", type=float, default=case["n_tau"], help="duration, in response times"
    )
    st.add_argument("--steps-per-tau", type=float, default=case["steps_per_tau"])
    st.add_argument("--drag-law", default=cp.drag_law)
    st.add_argument("--sink", choices=SINKS, default=cp.unresolved_sink)
    st.add_argument(
        "--smoothing", type=float, default=cp.smoothing_length, help="smoothing length (m)"
    )
    st.set_defaults(func=_settle)

    overrides = dict(
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUE",
        help="override a key of the case (TOML value), e.g. --set time.t_end=0.5; repeatable",
    )
    ck = sub.add_parser(
        "check", help="validate a case file without running it: every problem, or its numbers"
    )
    ck.add_argument("case", help="the case file (TOML)")
    ck.add_argument("--set", **overrides)
    ck.set_defaults(func=_check)
    sub.add_parser(
        "defaults", help="print a complete case file: every key, its default and meaning"
    ).set_defaults(func=_defaults)
    rn = sub.add_parser("run", help="run a case file (also under mpirun)")
    rn.add_argument("case", help="the case file (TOML)")
    rn.add_argument("--out", help="output folder (default: output/<case name>)")
    rn.add_argument("--set", **overrides)
    rn.add_argument(
        "--resume",
        action="store_true",
        help="continue from the newest valid checkpoint in the output folder",
    )
    rn.add_argument(
        "--overwrite",
        action="store_true",
        help="replace the outputs of an earlier run in the output folder (removed once the "
        "new run is set up); without it such a folder is refused",
    )
    rn.set_defaults(func=_run)
    args = parser.parse_args(argv)
    # tools/run's mpirun turns Ctrl-C / SIGTERM into SIGUSR1 / SIGUSR2 for the ranks (Open
    # MPI's cannot pass them on); until a command installs its own handling (fem-dem run
    # does), they interrupt like Ctrl-C instead of killing the process
    old = {sig: signal.signal(sig, _interrupted) for sig in (signal.SIGUSR1, signal.SIGUSR2)}
    try:
        return args.func(args)
    except KeyboardInterrupt:
        print(f"fem-dem {args.command}: interrupted", file=sys.stderr)
        return 130
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)


def _interrupted(signum, frame):
    raise KeyboardInterrupt


if __name__ == "__main__":
    sys.exit(main())
