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
