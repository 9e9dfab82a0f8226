"""Mesh -> particles: point evaluation exact for linear and quadratic fields, cached cells,
the same values serially and under mpirun -n 2."""

from __future__ import annotations

import numpy as np
import pytest
from mpi4py import MPI

from fem_dem.coupling import ParticleProbe
from fem_dem.fluid import FluidSolver, Outlet, Wall
from fem_dem.mesh import Tags, box, rectangle


def solver_with_fields(comm, dim):
    tm = (
        rectangle(comm, (0, 0), (1, 1), (9, 7))
        if dim == 2
        else box(comm, (0, 0, 0), (1, 1, 1), (4, 5, 3))
    )
    s = FluidSolver(tm, {Tags.INLET: Outlet(), Tags.WALL: Wall(), Tags.OUTLET: Outlet()})
    u = s.solution.sub(0).collapse()
    if dim == 2:  # quadratic velocity (in P2), linear pressure (in P1)
        u.interpolate(lambda x: np.vstack([1 + x[0] ** 2 - x[0] * x[1], 2 * x[1] ** 2 - x[0]]))
    else:
        u.interpolate(lambda x: np.vstack([x[0] * x[2], x[1] ** 2, 1 - x[0] + x[2] ** 2]))
    p = s.solution.sub(1).collapse()
    p.interpolate(lambda x: 3 * x[0] - 2 * x[1] + (x[2] if dim == 3 else 0))
    s.set_solution(u, p)
    return s


def exact(x, dim):
    if dim == 2:
        u = np.column_stack([1 + x[:, 0] ** 2 - x[:, 0] * x[:, 1], 2 * x[:, 1] ** 2 - x[:, 0]])
        return u, np.tile([3.0, -2.0], (len(x), 1))
    u = np.column_stack([x[:, 0] * x[:, 2], x[:, 1] ** 2, 1 - x[:, 0] + x[:, 2] ** 2])
    return u, np.tile([3.0, -2.0, 1.0], (len(x), 1))


@pytest.mark.parametrize("dim", [2, 3])
def test_point_evaluation_exact_and_cached(dim):
    s = solver_with_fields(MPI.COMM_WORLD, dim)
    probe = ParticleProbe(s)
    rng = np.random.default_rng(0)
    x = rng.random((300, dim))
    u, gp = probe.evaluate(x)
    ue, ge = exact(x, dim)
    np.testing.assert_allclose(u, ue, atol=1e-12)
    np.testing.assert_allclose(gp, ge, atol=1e-12)
    assert probe.n_fallback == 300  # first call: every particle located by the tree
    x += 1e-4  # small moves: almost every particle is still in its cell
    u, gp = probe.evaluate(x)
    np.testing.assert_allclose(u, exact(x, dim)[0], atol=1e-12)
    assert probe.n_fallback < 30
    u, _ = probe.evaluate(np.full((1, dim), 2.0))
    assert np.all(np.isnan(u))  # outside the mesh


@pytest.mark.mpi
@pytest.mark.skipif(MPI.COMM_WORLD.size < 2, reason="needs mpirun -n 2")
@pytest.mark.parametrize("dim", [2, 3])
def test_point_evaluation_parallel_equals_serial(dim):
    x = np.random.default_rng(1).random((200, dim))
    par = ParticleProbe(solver_with_fields(MPI.COMM_WORLD, dim)).evaluate(x)
    ser = ParticleProbe(solver_with_fields(MPI.COMM_SELF, dim)).evaluate(x)
    np.testing.assert_allclose(par[0], ser[0], atol=1e-13)
    np.testing.assert_allclose(par[1], ser[1], atol=1e-13)
