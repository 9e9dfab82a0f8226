"""Particles -> mesh: solid volume conservation, boundary cuts, rigid motion, MPI."""

from __future__ import annotations

import numpy as np
import pytest
from dolfinx import fem
from dolfinx import mesh as dmesh
from mpi4py import MPI

from fem_dem.coupling import SolidProjector
from fem_dem.coupling.geometry import cap_inside_volume, particle_quadrature
from fem_dem.dem import ParticleState
from fem_dem.mesh import box, rectangle


def particles(n, dim, d, lo, hi, seed=0, rotate=True):
    rng = np.random.default_rng(seed)
    x = np.zeros((n, 3))
    x[:, :dim] = rng.uniform(lo, hi, (n, dim))
    v = np.zeros((n, 3))
    v[:, :dim] = rng.normal(size=(n, dim))
    w = np.zeros((n, 3))
    if rotate:
        if dim == 2:
            w[:, 2] = rng.normal(size=n)
        else:
            w[:] = rng.normal(size=(n, 3))
    return ParticleState(x=x, v=v, w=w, r=np.full(n, d / 2), rho=2500.0, type=0, dim=dim)


def total(P, state, comm):
    vol, _ = P.volumes(state)
    return comm.allreduce(vol[: P.loc.num_owned].sum(), op=MPI.SUM)


@pytest.mark.parametrize("cells_per_d", [0.5, 1.0, 4.0, 10.0])
def test_interior_particles_conserve_volume_2d(cells_per_d):
    comm = MPI.COMM_WORLD
    N = 20
    d = cells_per_d / N
    tm = rectangle(comm, (0, 0), (1, 1), (N, N))
    s = particles(100, 2, d, 0.51 * d + 1e-3, 1 - 0.51 * d - 1e-3)
    P = SolidProjector(tm.mesh, order=4)
    assert total(P, s, comm) == pytest.approx(s.volume.sum(), rel=1e-12)


@pytest.mark.parametrize("cells_per_d", [1.0, 4.0])
def test_interior_particles_conserve_volume_3d(cells_per_d):
    comm = MPI.COMM_WORLD
    N = 8
    d = cells_per_d / N
    tm = box(comm, (0, 0, 0), (1, 1, 1), (N, N, N))
    s = particles(30, 3, d, 0.51 * d + 1e-3, 1 - 0.51 * d - 1e-3)
    P = SolidProjector(tm.mesh, order=4)
    assert total(P, s, comm) == pytest.approx(s.volume.sum(), rel=1e-12)


def inside_area(r, a):
    """Area of a disk of radius r whose centre is at distance a (|a| < r) inside a wall."""
    seg = r**2 * np.arccos(a / r) - a * np.sqrt(r**2 - a**2)
    return np.pi * r**2 - seg


@pytest.mark.validation
def test_boundary_cut_exact_2d():
    """A disk cut by the wall at 4 cells per diameter: exact inside area (2D overlaps are
    closed-form), for any quadrature order."""
    comm = MPI.COMM_WORLD
    N, d = 40, 0.1  # h = 0.025 = d / 4
    tm = rectangle(comm, (0, 0), (1, 1), (N, N))
    a = 0.3 * d / 2  # centre inside, 0.3 r from the wall x = 0
    s = ParticleState(
        x=[[a, 0.5, 0]],
        v=np.zeros((1, 3)),
        w=np.zeros((1, 3)),
        r=[d / 2],
        rho=2500.0,
        type=0,
        dim=2,
    )
    exact = inside_area(d / 2, a)
    for q in (2, 4):
        assert total(SolidProjector(tm.mesh, order=q), s, comm) == pytest.approx(exact, rel=1e-12)


@pytest.mark.validation
def test_boundary_cut_exact_3d():
    """Spheres cut by one planar wall at 4 cells per diameter (centre inside, near and
    outside the wall, on walls x = 0 and z = 1): the deposited total is the exact
    spherical-cap volume for q >= 4; at box edges and corners the sliced volume (1e-8)."""
    comm = MPI.COMM_WORLD
    tm = box(comm, (0, 0, 0), (1, 1, 1), (12, 12, 12))
    r = 2 / 12
    cases = [([0.3 * r, 0.5, 0.5], 0.3 * r), ([-0.5 * r, 0.4, 0.6], -0.5 * r)]
    cases.append(([0.55, 0.45, 1 - 0.9 * r], 0.9 * r))
    for x, a in cases:
        s = ParticleState(
            x=[x], v=np.zeros((1, 3)), w=np.zeros((1, 3)), r=[r], rho=2500.0, type=0, dim=3
        )
        hcap = r - a
        exact = 4 / 3 * np.pi * r**3 - np.pi * hcap**2 * (3 * r - hcap) / 3
        for q in (4, 8):
            assert total(SolidProjector(tm.mesh, order=q), s, comm) == pytest.approx(
                exact, rel=1e-12
            )
    # two and three planes (edges, corners): exact references by symmetry
    V, b = 4 / 3 * np.pi * r**3, 0.4 * r
    cases = [([0, 0, 0], V / 8), ([0, 0, 0.5], V / 4), ([0.5, 0, 1], V / 4)]
    cases += [([0, b, 0.5], cap_inside_volume(r, b) / 2), ([0, 0, b], cap_inside_volume(r, b) / 4)]
    for x, exact in cases:
        s = ParticleState(
            x=[x], v=np.zeros((1, 3)), w=np.zeros((1, 3)), r=[r], rho=2500.0, type=0, dim=3
        )
        assert total(SolidProjector(tm.mesh, order=4), s, comm) == pytest.approx(exact, rel=1e-8)


def cut_errors(dim, orders):
    comm = MPI.COMM_WORLD
    if dim == 2:
        tm, d = rectangle(comm, (0, 0), (1, 1), (40, 40)), 0.1
    else:
        tm, d = box(comm, (0, 0, 0), (1, 1, 1), (12, 12, 12)), 4 / 12
    r, a = d / 2, 0.3 * d / 2
    x = [[a, 0.5, 0]] if dim == 2 else [[a, 0.5, 0.5]]
    s = ParticleState(
        x=x, v=np.zeros((1, 3)), w=np.zeros((1, 3)), r=[r], rho=2500.0, type=0, dim=dim
    )
    if dim == 2:
        exact = inside_area(r, a)
    else:
        hcap = r - a
        exact = 4 / 3 * np.pi * r**3 - np.pi * hcap**2 * (3 * r - hcap) / 3
    return [
        abs(total(SolidProjector(tm.mesh, order=q, exact=False), s, comm) / exact - 1)
        for q in orders
    ]


@pytest.mark.validation
@pytest.mark.parametrize("dim", [2, 3])
def test_quadrature_volumes_converge_with_order(dim):
    """The quadrature path (3D, or 2D with exact=False) converges with the order."""
    errs = cut_errors(dim, (4, 8, 16))
    print(f"{dim}D boundary-cut relative errors of the quadrature, q = 4, 8, 16:", errs)
    assert errs[2] < errs[0] / 3


@pytest.mark.validation
def test_per_cell_fractions_converge_with_order():
    comm = MPI.COMM_WORLD
    tm = rectangle(comm, (0, 0), (1, 1), (20, 20))
    s = particles(40, 2, 0.2, 0.15, 0.85, seed=3)
    ref = SolidProjector(tm.mesh).volumes(s)[0]  # exact overlaps
    errs = [
        np.abs(SolidProjector(tm.mesh, order=q, exact=False).volumes(s)[0] - ref).sum()
        for q in (2, 4, 8, 16, 32)
    ]
    errs = [comm.allreduce(e) / s.volume.sum() for e in errs]
    print("per-cell L1 errors of the quadrature vs exact, q = 2..32:", errs)
    assert all(e2 < e1 for e1, e2 in zip(errs, errs[1:], strict=False))


def test_rigid_translation_gives_exact_u_s():
    comm = MPI.COMM_WORLD
    tm = rectangle(comm, (0, 0), (1, 1), (16, 16))
    s = particles(10, 2, 0.15, 0.1, 0.9, rotate=False)
    s.v[:] = [0.3, -0.7, 0.0]
    V0 = fem.functionspace(tm.mesh, ("DG", 0))
    V0v = fem.functionspace(tm.mesh, ("DG", 0, (2,)))
    chi, us = fem.Function(V0), fem.Function(V0v)
    SolidProjector(tm.mesh).project(s, chi, us)
    covered = chi.x.array > 0
    vals = us.x.array.reshape(-1, 2)[covered]
    np.testing.assert_allclose(vals, np.tile([0.3, -0.7], (len(vals), 1)), atol=1e-13)


@pytest.mark.validation
def test_rigid_rotation_u_s_converges():
    """One large rotating disk: in cells wholly inside it u_s -> w x (centroid - x_i).

    The nodes' mean over a cell converges like a first-order rule (the nodes in a cell
    are not a quadrature of that cell), so a factor 4 in q gives a factor ~2.6."""
    comm = MPI.COMM_WORLD
    tm = rectangle(comm, (0, 0), (1, 1), (16, 16))
    msh = tm.mesh
    s = ParticleState(
        x=[[0.5, 0.5, 0]], v=np.zeros((1, 3)), w=[[0, 0, 2.0]], r=[0.4], rho=2500.0, type=0, dim=2
    )
    V0 = fem.functionspace(msh, ("DG", 0))
    V0v = fem.functionspace(msh, ("DG", 0, (2,)))
    n = msh.topology.index_map(2).size_local
    mid = dmesh.compute_midpoints(msh, 2, np.arange(n, dtype=np.int32))
    errs = []
    for q in (8, 32):
        chi, us = fem.Function(V0), fem.Function(V0v)
        SolidProjector(msh, order=q).project(s, chi, us)
        full = chi.x.array[:n] > 1 - 1e-9
        exact = np.column_stack([-2.0 * (mid[:, 1] - 0.5), 2.0 * (mid[:, 0] - 0.5)])
        e = np.abs(us.x.array.reshape(-1, 2)[:n][full] - exact[full]).max(initial=0.0)
        errs.append(comm.allreduce(e, op=MPI.MAX))
    print("rotation u_s max errors, q = 8, 32:", errs)
    assert errs[1] < errs[0] / 2


@pytest.mark.mpi
@pytest.mark.skipif(MPI.COMM_WORLD.size < 2, reason="needs mpirun -n 2")
def test_parallel_projection_equals_serial():
    """Particles straddling the partition boundary contribute on both ranks; cell by cell
    the solid fraction equals the serial one."""

    def chi_by_midpoint(comm):
        tm = rectangle(comm, (0, 0), (1, 1), (24, 24))
        s = particles(60, 2, 0.12, 0.07, 0.93, seed=5)
        V0 = fem.functionspace(tm.mesh, ("DG", 0))
        chi = fem.Function(V0)
        SolidProjector(tm.mesh).project(s, chi)
        n = tm.mesh.topology.index_map(2).size_local
        mid = dmesh.compute_midpoints(tm.mesh, 2, np.arange(n, dtype=np.int32))
        rows = np.column_stack([np.round(mid[:, :2], 12), chi.x.array[:n]])
        rows = np.vstack(comm.allgather(rows))
        return rows[np.lexsort((rows[:, 1], rows[:, 0]))]

    par = chi_by_midpoint(MPI.COMM_WORLD)
    ser = chi_by_midpoint(MPI.COMM_SELF)
    np.testing.assert_allclose(par, ser, atol=1e-13)
    assert np.count_nonzero(par[:, 2]) > 50


@pytest.mark.parametrize("dim", [2, 3])
def test_particle_quadrature_weights_sum_to_the_volume(dim):
    """Every accepted order's weights sum to the unit disk's / ball's volume; the order
    that cannot (one radial point in 3D) is refused."""
    vol = np.pi if dim == 2 else 4 * np.pi / 3
    for q in range(1 if dim == 2 else 2, 9):
        pts, w = particle_quadrature(dim, q)
        assert w.sum() == pytest.approx(vol, rel=1e-14)
        assert np.all(np.linalg.norm(pts, axis=1) < 1)
    with pytest.raises(ValueError, match=">= 2 in 3D" if dim == 3 else ">= 1 in 2D"):
        particle_quadrature(dim, 1 if dim == 3 else 0)


@pytest.mark.parametrize("dim", [2, 3])
def test_node_cells_walk_finds_the_located_cell(dim):
    """The quadrature nodes' cells found by walking from the previous node's cell over
    the cells' neighbours are the ones the bin search (``locate_points``) gives, node by
    node, on a mesh with cells of several sizes (particles larger and smaller than them,
    some cut by the boundary); and every neighbour pair shares a face."""
    from fem_dem.coupling.geometry import node_cells
    from fem_dem.locate import locate_points

    comm = MPI.COMM_SELF
    if dim == 2:
        msh = rectangle(comm, (0, 0), (1, 1), (13, 9), diagonal="crossed").mesh
    else:
        msh = box(comm, (0, 0, 0), (1, 1, 1), (7, 5, 6)).mesh
    P = SolidProjector(msh, order=6)
    L = P.loc
    nbr = L.neighbours
    for c in range(0, L.num_cells, 7):  # neighbours across the face opposite vertex k
        for k, b in enumerate(nbr[c]):
            if b >= 0:
                shared = set(L.cells[c]) & set(L.cells[b])
                assert len(shared) == dim and L.cells[c, k] not in shared
    assert (nbr >= 0).sum() > 0.8 * nbr.size
    state = particles(60, dim, 0.5, -0.1, 1.1, seed=3)
    state.r[:] = np.random.default_rng(4).uniform(0.02, 0.3, state.n)
    args = (state.x, state.r, state.id, P.ref_pts, dim, *L.kernel_args)
    walked = node_cells(*args, nbr)
    none = np.full_like(nbr, -1)  # no neighbours: only the previous node's cell is tried
    alone = node_cells(*args, none)
    assert np.array_equal(walked, alone)
    pts = np.zeros((walked.size, dim))  # and locate_points on the nodes themselves
    ref = P.ref_pts
    for i in range(state.n):
        a = (state.id[i] * 0.6180339887498949) % 1.0 * 2.0 * np.pi  # the rule's turn
        ca, sa = np.cos(a), np.sin(a)
        off = np.column_stack(
            [ca * ref[:, 0] - sa * ref[:, 1], sa * ref[:, 0] + ca * ref[:, 1], ref[:, 2]]
        )[:, :dim]
        pts[i * len(ref) : (i + 1) * len(ref)] = state.x[i, :dim] + state.r[i] * off
    assert np.array_equal(walked.ravel(), locate_points(pts, *L.kernel_args))
    assert (walked >= 0).mean() > 0.5
