"""The fluid verification under mpirun -n 2 gives the serial answers (to 1e-8 relative).

Each test computes the same case on MPI.COMM_WORLD (2 ranks) and on MPI.COMM_SELF
(serial, on every rank) and compares. ``make test`` runs these under mpirun -n 2.
"""

from __future__ import annotations

import numpy as np
import pytest
from dolfinx import fem
from mpi4py import MPI

from fem_dem.cases.dfg import run_dfg
from fem_dem.cases.filter_channel import FilterChannel, FilterGeometry
from fem_dem.fluid.probes import evaluate
from fem_dem.mesh import rectangle

from .test_mms import steady_errors, transient_error

pytestmark = [
    pytest.mark.mpi,
    pytest.mark.skipif(MPI.COMM_WORLD.size < 2, reason="needs mpirun -n 2"),
]
RTOL = 1e-8


def test_mms_steady_parallel_equals_serial():
    for dim, N in ((2, 16), (3, 4)):
        par = steady_errors(dim, N, True, comm=MPI.COMM_WORLD)
        ser = steady_errors(dim, N, True, comm=MPI.COMM_SELF)
        np.testing.assert_allclose(par, ser, rtol=RTOL)


def test_mms_transient_parallel_equals_serial():
    par = transient_error(0.1, comm=MPI.COMM_WORLD)
    ser = transient_error(0.1, comm=MPI.COMM_SELF)
    assert par == pytest.approx(ser, rel=RTOL)


def test_dfg_parallel_equals_serial():
    par = run_dfg(h_cylinder=0.01, h_max=0.04, comm=MPI.COMM_WORLD)
    ser = run_dfg(h_cylinder=0.01, h_max=0.04, comm=MPI.COMM_SELF)
    for k in ("c_D", "c_L", "dp"):
        assert getattr(par, k) == pytest.approx(getattr(ser, k), rel=RTOL), k


def test_filter_steps_parallel_equal_serial():
    def run(comm):
        c = FilterChannel(U=0.885, comm=comm, geometry=FilterGeometry(h_filter=1e-3, h_coarse=8e-3))
        for _ in range(5):
            c.solver.step(2e-3)
        return c.pressure_drop()["filter"], c.max_speed()

    par, ser = run(MPI.COMM_WORLD), run(MPI.COMM_SELF)
    np.testing.assert_allclose(par, ser, rtol=RTOL)


def test_point_evaluation_exact_across_ranks():
    tm = rectangle(MPI.COMM_WORLD, (0, 0), (1, 1), (7, 5))
    V = fem.functionspace(tm.mesh, ("Lagrange", 2))
    f = fem.Function(V)
    f.interpolate(lambda x: 1 + x[0] ** 2 - 3 * x[0] * x[1])
    rng = np.random.default_rng(1)
    pts = rng.random((200, 2))
    v = evaluate(f, pts)[:, 0]
    np.testing.assert_allclose(v, 1 + pts[:, 0] ** 2 - 3 * pts[:, 0] * pts[:, 1], atol=1e-12)


def test_mesh_partition_is_reproducible():
    """The same mesh on 2 ranks gets the same partition every time it is built (PT-SCOTCH
    on one thread, set by importing fem_dem; threaded, 6 builds of this box gave 6
    different partitions), so a parallel run repeats bitwise."""
    from fem_dem.mesh import box

    owned = []
    for _ in range(4):
        msh = box(MPI.COMM_WORLD, (0, 0, 0), (1, 1, 1), (10, 10, 10)).mesh
        n = msh.topology.index_map(3).size_local
        owned.append(np.sort(np.asarray(msh.topology.original_cell_index)[:n]))
    for o in owned[1:]:
        np.testing.assert_array_equal(o, owned[0])
