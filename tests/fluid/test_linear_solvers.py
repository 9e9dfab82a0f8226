"""The iterative (Schur fieldsplit + AMG) solver gives the direct solver's answer."""

from __future__ import annotations

import numpy as np
import pytest
from mpi4py import MPI

from fem_dem.cases.filter_channel import FilterChannel, FilterGeometry


def filter_steps(linear_solver, comm, n=4):
    c = FilterChannel(
        U=0.885,
        ramp_time=0.002,
        comm=comm,
        linear_solver=linear_solver,
        geometry=FilterGeometry(h_filter=1e-3, h_coarse=8e-3),
    )
    its = [c.solver.step(1e-3).iterations for _ in range(n)]
    return c.pressure_drop()["filter"], c.max_speed(), its


def test_iterative_equals_direct():
    d = filter_steps("direct", MPI.COMM_WORLD)
    i = filter_steps("iterative", MPI.COMM_WORLD)
    print("direct", d, "iterative", i)
    np.testing.assert_allclose(i[:2], d[:2], rtol=1e-6)
    # the start from rest (BDF1, no convection yet) costs 120-230 iterations; once the
    # flow is established the count is what the benchmark reports (~30 on this mesh)
    assert max(i[2][1:]) < 60


@pytest.mark.mpi
@pytest.mark.skipif(MPI.COMM_WORLD.size < 2, reason="needs mpirun -n 2")
def test_iterative_parallel_equals_direct_serial():
    d = filter_steps("direct", MPI.COMM_SELF)
    i = filter_steps("iterative", MPI.COMM_WORLD)
    np.testing.assert_allclose(i[:2], d[:2], rtol=1e-6)
