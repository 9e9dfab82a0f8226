"""Shared fixtures. Tests run serially (make test) or under mpirun -n 2 (-m mpi)."""

from __future__ import annotations

import pytest
from mpi4py import MPI

import fem_dem  # noqa: F401  (sets the one-thread, reproducible mesh partitioner first)


@pytest.fixture
def comm():
    return MPI.COMM_WORLD


@pytest.fixture
def mpi_tmp_path(tmp_path_factory):
    """A temporary folder shared by all ranks (rank 0 makes it, the others get its name)."""
    comm = MPI.COMM_WORLD
    path = tmp_path_factory.mktemp("mpi") if comm.rank == 0 else None
    return comm.bcast(path, root=0)


def on_rank0(check, comm=MPI.COMM_WORLD) -> None:
    """Run ``check()`` on rank 0 only and fail on every rank if it fails: a failure on
    rank 0 alone would leave the other ranks waiting in the next collective (a hung
    suite instead of a failed test)."""
    err = None
    if comm.rank == 0:
        try:
            check()
        except Exception as e:  # any failure is reported on every rank
            err = f"{type(e).__name__}: {e}"
    err = comm.bcast(err, root=0)
    if err is not None:
        raise AssertionError(f"on rank 0: {err}")
