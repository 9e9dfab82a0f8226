"""The test suite's own MPI helper: a check that fails on rank 0 fails on every rank."""

from __future__ import annotations

import pytest
from mpi4py import MPI

from .conftest import on_rank0


@pytest.mark.mpi
@pytest.mark.skipif(MPI.COMM_WORLD.size < 2, reason="needs mpirun -n 2")
def test_a_check_failing_on_rank_0_fails_on_every_rank():
    def bad():
        assert 1 == 2, "rank 0's check"

    with pytest.raises(AssertionError, match="rank 0's check"):
        on_rank0(bad)
    on_rank0(lambda: None)  # a passing check passes everywhere
    MPI.COMM_WORLD.barrier()  # and nobody is left behind
