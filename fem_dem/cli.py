"""The ``fem-dem`` command line: environment facts and case runners."""

from __future__ import annotations

import argparse
import sys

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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="fem-dem", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("info", help="versions of the stack and what PETSc offers").set_defaults(
        func=_info
    )
    args = parser.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
