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
    assert probe.n_fallback == 300  # first call: every particle searched for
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


def boundary_points(dim):
    """Every vertex of the probe mesh and the midpoints of consecutive vertices (most of
    them mesh edges): points on the faces, edges and vertices that cells share."""
    tm = solver_with_fields(MPI.COMM_SELF, dim).mesh
    X = tm.geometry.x[:, :dim]
    return np.vstack([X, 0.5 * (X[:-1] + X[1:])])


def chosen_cells(probe, x):
    """The original index of the cell each point went to, from the rank that owns it,
    and how many ranks claimed it."""
    pts = np.zeros((len(x), 3))
    pts[:, : x.shape[1]] = x
    cells = probe.locate(pts)
    mine = cells >= 0
    key = np.where(mine, probe.loc.key[np.maximum(cells, 0)], 0)
    comm = probe.solver.comm
    return comm.allreduce(key, op=MPI.SUM), comm.allreduce(mine.astype(int), op=MPI.SUM)


@pytest.mark.parametrize("dim", [2, 3])
def test_point_on_cell_boundaries_goes_to_smallest_original_index(dim):
    """A point on a shared face, edge or vertex belongs to the cell with the smallest
    original index among those that hold it (checked against a brute-force search)."""
    s = solver_with_fields(MPI.COMM_SELF, dim)
    probe = ParticleProbe(s)
    x = boundary_points(dim)
    key, claims = chosen_cells(probe, x)
    assert np.all(claims == 1)
    loc = probe.loc
    for i in range(0, len(x), 7):
        bary = np.einsum("cad,cd->ca", loc.invJ, x[i] - loc.x0)
        holds = (bary.min(axis=1) > -1e-9) & (bary.sum(axis=1) < 1 + 1e-9)
        assert key[i] == loc.key[holds].min()


@pytest.mark.mpi
@pytest.mark.skipif(MPI.COMM_WORLD.size < 2, reason="needs mpirun -n 2")
@pytest.mark.parametrize("dim", [2, 3])
def test_point_on_cell_boundaries_one_owner_on_two_ranks(dim):
    """Points on mesh vertices, edges and faces, many on the partition boundary: on 2
    ranks each one is claimed by exactly one rank, in the same cell as serially, so that
    cell-wise fields read there (grad p, the cell size that classifies a particle as
    resolved, the solid fraction) agree with the serial run."""
    x = boundary_points(dim)
    par = ParticleProbe(solver_with_fields(MPI.COMM_WORLD, dim))
    ser = ParticleProbe(solver_with_fields(MPI.COMM_SELF, dim))
    kp, claims = chosen_cells(par, x)
    ks, _ = chosen_cells(ser, x)
    assert np.all(claims == 1)
    np.testing.assert_array_equal(kp, ks)
    for _ in range(2):  # the cached cells (second call) give the same answer
        kp2, claims2 = chosen_cells(par, x)
        np.testing.assert_array_equal(kp2, ks)
        assert np.all(claims2 == 1)
