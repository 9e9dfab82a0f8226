"""The deposit's diagnostics (docs/method.md 7): which particles are deposited, its
spread, and its porosity in the region it occupies, on arrangements whose answers are
known from geometry."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from mpi4py import MPI

from fem_dem import case as cs
from fem_dem.dem import DEM, Material, ParticleState
from fem_dem.run import deposit_metrics, deposit_region
from fem_dem.run.diagnostics import closed_region, face_coverage

R, H, XF = 1e-3, 0.04, 0.15  # radius, channel height, filter face
CASES = Path(__file__).resolve().parents[1] / "demos" / "filter_clogging"


def square_block(rows, cols, x_face=XF, y0=0.0):
    """Disks in a square lattice touching the face x_face and the line y = y0."""
    i, j = np.meshgrid(np.arange(cols), np.arange(rows), indexing="ij")
    x = np.stack([x_face - R - 2 * R * i.ravel(), y0 + R + 2 * R * j.ravel()], 1)
    return x, np.full(len(x), R)


def test_square_block_filling_the_channel_height():
    """20 rows (the whole 40 mm height) by 12 columns against the face: the region is the
    block, less part of the gaps between the free upstream column's disks and its
    tangent line (a disk of radius r fits half way into each, 0 to 0.429 r^2 per row).
    So the porosity lies between 1 - pi/4 (region = the whole block) and the value with
    all those gaps open."""
    x, r = square_block(20, 12)
    area, eps = deposit_region(x, r, XF, 0.0, H)
    block = 12 * 2 * R * H
    gap = 20 * (2 - np.pi / 2) * R**2
    assert block - gap < area <= block * (1 + 1e-3)
    assert 1 - np.pi * 240 * R**2 / (block - gap) < eps < 1 - np.pi / 4 + 1e-3


def test_hexagonal_patch_is_denser_than_the_square_block():
    """A hexagonal patch on the bottom wall against the face: interior porosity
    1 - pi / (2 sqrt 3) = 0.093; the patch's free edges add to it, but it stays far
    below the square lattice's 0.215 and above the hexagonal value."""
    pts = []
    for j in range(10):
        y = R + j * np.sqrt(3) * R
        shift = R if j % 2 else 0.0
        for i in range(12):
            xc = XF - R - shift - 2 * R * i
            pts.append((xc, y))
    x, r = np.array(pts), np.full(len(pts), R)
    _, eps = deposit_region(x, r, XF, 0.0, H)
    assert 1 - np.pi / (2 * np.sqrt(3)) < eps < 0.16


def cubic_block(layers, rows, cols, x_face=XF):
    """Spheres in a simple cubic lattice against the face x_face and the walls y = 0,
    z = 0: ``layers`` deep along x, ``rows`` along y, ``cols`` along z."""
    i, j, k = np.meshgrid(np.arange(layers), np.arange(rows), np.arange(cols), indexing="ij")
    x = np.stack([x_face - R - 2 * R * i.ravel(), R + 2 * R * j.ravel(), R + 2 * R * k.ravel()], 1)
    return x, np.full(len(x), R)


def test_3d_cubic_block_porosity_and_face_coverage():
    """A simple cubic block of spheres, 4 deep, filling 40 mm x 30 mm of a 40 mm x 31.4 mm
    face: the region the 3D closing finds is the block less part of the gaps of its free
    upstream layer (a ball of radius r reaches half way into them), so its porosity lies
    between the packing's 1 - pi/6 with a share of that layer's gaps open and the
    packing's; the face behind the block is covered at pi/4 of the block's share of it
    (the disks of a square lattice), within the raster's 1 %."""
    x, r = cubic_block(4, 20, 15)
    vol, eps = closed_region(x, r, XF, [0.0, 0.0], [H, 0.0314], 6)
    block = 4 * 2 * R * H * 0.030
    packing = 1 - np.pi / 6
    assert 0.9 * block < vol <= block * (1 + 2e-2)
    assert packing - 0.03 < eps < packing + 0.01
    cover = face_coverage(x, r, [0.0, 0.0], [H, 0.0314])
    assert cover == pytest.approx(np.pi / 4 * 0.030 / 0.0314, rel=1e-2)


def test_an_l_shaped_deposit_does_not_count_its_empty_corner():
    """A row of disks on the bottom wall and a column against the face (the wedge's two
    legs): the region is the two legs, not the triangle between them (their convex hull
    would give a porosity of about 0.8). Each disk of a single row against a wall brings
    4 r^2 of strip less the open part of its free-side gap (0 to (2 - pi/2) r^2), so the
    porosity lies between 1 - pi / (4 - (2 - pi/2)) = 0.120 and 1 - pi/4 = 0.215."""
    row = np.array([[XF - R - 2 * R * i, R] for i in range(15)])
    col = np.array([[XF - R, R + 2 * R * j] for j in range(1, 14)])
    x = np.vstack([row, col])
    _, eps = deposit_region(x, np.full(len(x), R), XF, 0.0, H)
    assert 1 - np.pi / (4 - (2 - np.pi / 2)) < eps < 1 - np.pi / 4


def test_deposit_metrics_count_spread_and_what_is_not_deposited(tmp_path):
    """A square block at rest against the face is deposited; a disk touching it but
    moving, and one at rest away from it, are not. Spread x and y are the block's."""
    x, r = square_block(4, 3)
    x = np.vstack([x, [[XF - 7 * R, 3 * R], [XF - 20 * R, 20 * R]]])
    v = np.zeros((len(x), 2))
    v[-2] = [0.5, 0.0]  # touching the block's free side, but moving
    s = ParticleState(
        x=x, v=v, w=np.zeros((len(x), 3)), r=np.full(len(x), R), rho=2500.0, type=0, dim=2
    )
    dem = DEM(s, [Material()], gravity=(0, 0, 0), dt=1e-4, contact="nonsmooth")
    case_file = tmp_path / "c.toml"
    case_file.write_text(
        "[mesh]\nkind = 'filter_channel'\n[particles]\nkind = 'none'\n[filter]\nx = 0.15\n"
    )
    case, problems = cs.load(case_file)
    assert not problems
    m = deposit_metrics(case, dem)
    assert m["deposited"] == 12
    assert m["deposit_x"] == pytest.approx(6 * R)
    assert m["deposit_y"] == pytest.approx(8 * R)
    assert 0.2 < m["deposit_porosity"] < 1 - np.pi / 4 + 1e-3
    assert m["deposit_porosity_3d"] > m["deposit_porosity"]
    assert deposit_metrics(case, dem, porosity=False)["deposit_porosity"] == ""


# ----------------------------------------------------------- the deposit's Darcy bound
def _blocked_channel(tmp_path, height_fraction, h=1e-3, comm=None):
    """The filter channel on a coarse mesh, the liquid alone in Stokes flow (linear: the
    regime of Darcy's minimum-dissipation principle), with and without a penalized block
    (chi = 1) 5 mm thick against the filter face over the lower ``height_fraction`` of the
    channel. Returns the measured share of the block, the bound, and the clean values."""
    from fem_dem.run import Run, darcy_column_bound

    case, problems = cs.load(
        CASES / "brinkman_4ml.toml",
        [
            f"mesh.h_filter={h!r}",
            "mesh.fine_width=0.01",
            "injection.enabled=false",
            "output.snapshots=false",
        ],
    )
    assert not problems, problems
    run = Run(case, tmp_path, comm=comm or MPI.COMM_WORLD, quiet=True)
    sim = run.build()
    fl = sim.fluid
    lo, hi = run.probes["dp_filter"]

    def share_of_stokes():
        fl.solution.x.array[:] = 0.0
        fl.solve_steady(convection=False)
        p = fl.p
        return lo.mean(p) - hi.mean(p)

    clean = share_of_stokes()
    clean_bound = darcy_column_bound(fl, case)
    V = fl.chi.function_space
    msh = fl.mesh
    n = msh.topology.index_map(2).size_local + msh.topology.index_map(2).num_ghosts
    from dolfinx.mesh import compute_midpoints

    mid = compute_midpoints(msh, 2, np.arange(n, dtype=np.int32))
    block = (mid[:, 0] > XF - 5e-3) & (mid[:, 0] < XF) & (mid[:, 1] < height_fraction * H)
    fl.chi.x.array[V.dofmap.list[:n, 0]] = block.astype(float)
    with_block = share_of_stokes()
    bound = darcy_column_bound(fl, case)
    return with_block - clean, bound, clean, clean_bound


def test_darcy_bound_is_exact_for_a_layer_across_the_channel(tmp_path):
    """A penalized layer over the whole height: the flow through it is one-dimensional,
    so the strips of uniform flux are the flow itself, and the bound is the layer's
    pressure drop, mu U L / K = 1106 Pa. The clean filter's bound is Darcy's law
    mu U t / K_f = 4425 Pa, and the Stokes flow's drop across it agrees. On the case's
    0.5 mm cells the layer's share is 0.997 of its bound (on 1 mm cells 0.985: the layer
    is the cells whose midpoints lie in it, and its jagged upstream edge lets the flow
    shift between strips, which the bound forbids)."""
    share, bound, clean, cb = _blocked_channel(tmp_path, 1.0, h=5e-4)
    assert cb["dp_bound_clean"] == pytest.approx(4425.0, rel=1e-9)
    assert clean == pytest.approx(4425.0, rel=1e-2)
    b = bound["dp_deposit_bound"]
    print(f"layer: clean {clean:.2f} Pa, share {share:.1f} Pa, bound {b:.1f} Pa")
    assert b == pytest.approx(1e-3 * 0.885 * 5e-3 / 4e-9, rel=1e-2)
    assert b * (1 - 1e-2) < share <= b


def test_darcy_bound_holds_when_the_liquid_goes_round(tmp_path):
    """A penalized block over the lower half of the height: the liquid passes over it,
    and the block's share stays below the bound (strips of uniform flux cannot turn);
    the filter (4425 Pa against the block's few hundred) keeps the flux nearly even,
    so the share is still most of the bound: measured 0.869. The floor asserted, 1 - L/Y
    = 0.75 for the block's thickness L = 5 mm and height Y = 20 mm, is an estimate, not a
    bound: the liquid can leave the block sideways only within about one thickness of
    its free top edge; below that it crosses the whole block."""
    share, bound, _, _ = _blocked_channel(tmp_path, 0.5)
    b = bound["dp_deposit_bound"]
    print(f"half block: share {share:.1f} Pa, bound {b:.1f} Pa ({share / b:.3f})")
    assert (1 - 5e-3 / 20e-3) * b < share < b


@pytest.mark.mpi
@pytest.mark.skipif(MPI.COMM_WORLD.size < 2, reason="needs mpirun -n 2")
def test_darcy_bound_on_two_ranks_equals_one(mpi_tmp_path):
    """The half-height block on 2 ranks: the bound (the strips' sums gathered over the
    ranks) and the measured share equal the serial ones (rank 0, COMM_SELF)."""
    from .conftest import on_rank0

    two = _blocked_channel(mpi_tmp_path / "two", 0.5)

    def check():
        one = _blocked_channel(mpi_tmp_path / "one", 0.5, comm=MPI.COMM_SELF)
        assert two[0] == pytest.approx(one[0], rel=1e-8)
        for k in ("dp_bound", "dp_bound_clean", "dp_deposit_bound"):
            assert two[1][k] == pytest.approx(one[1][k], rel=1e-12)

    on_rank0(check)


def _moments_of_measure_below(h):
    """The first two moments of the height over a simplex with sorted vertex heights h,
    from ``_measure_below``'s distribution F: int (1 - F) dc and int 2 (c - h0) (1 - F) dc
    from h0 to the top, by 3-point Gauss-Legendre on each piece between vertex heights
    (F is a polynomial of degree <= 3 on each: exact)."""
    from fem_dem.run.diagnostics import _measure_below

    g, w = np.polynomial.legendre.leggauss(3)
    m1 = m2 = 0.0
    for a, b in zip(h[:-1], h[1:], strict=True):
        if b <= a:
            continue
        c = 0.5 * (a + b) + 0.5 * (b - a) * g
        one_minus = np.array([1.0 - _measure_below(h[None, :], ci)[0] for ci in c])
        m1 += 0.5 * (b - a) * np.sum(w * one_minus)
        m2 += 0.5 * (b - a) * np.sum(w * 2 * (c - h[0]) * one_minus)
    return m1, m2


@pytest.mark.parametrize("nv", [3, 4])
def test_measure_below_has_the_simplex_moments(nv):
    """The fraction of a triangle or tetrahedron below a plane (the Darcy bound's strips):
    its distribution has the simplex's exact moments, E[Y - h0] = mean(h) - h0 and
    E[(Y - h0)^2] = ((sum g)^2 + sum g^2) / (nv (nv + 1)) with g = h - h0 (the integrals
    of the barycentric coordinates' products), for random heights and for heights with
    ties (vertices at one level: no division by their zero difference)."""
    rng = np.random.default_rng(3)
    cases = [np.sort(rng.random(nv)) for _ in range(20)]
    cases += [np.array(v[:nv], float) for v in ([0, 0, 1, 1], [0, 0, 0, 1], [0, 1, 1, 1])]
    cases += [np.array([0.2, 0.2, 0.7, 0.9][:nv])]
    for h in cases:
        m1, m2 = _moments_of_measure_below(h)
        gg = h - h[0]
        assert m1 == pytest.approx(gg.mean(), rel=1e-12, abs=1e-15)
        assert m2 == pytest.approx((gg.sum() ** 2 + (gg**2).sum()) / (nv * (nv + 1)), rel=1e-12)


def test_darcy_bound_of_the_clean_3d_filter_is_darcys_law(tmp_path):
    """The 3D channel (a coarse mesh of the VANS case, no particles): the clean filter's
    bound, from the slabs cut along y and along z, is Darcy's law mu U t / K_f = 4425 Pa
    to round-off (the tetrahedra's exact shares of each slab), and with no particles the
    deposit's bound is 0."""
    from fem_dem.run import Run, darcy_column_bound

    case, problems = cs.load(
        CASES / "3d" / "vans_4ml.toml",
        ["mesh.h_filter=0.006", "mesh.h_coarse=0.012", "mesh.h_band=0.006"]
        + ["injection.enabled=false", "output.snapshots=false"],
    )
    assert not problems, problems
    run = Run(case, tmp_path, quiet=True)
    sim = run.build()
    b = darcy_column_bound(sim.fluid, case, columns=20)
    assert b["dp_bound_clean"] == pytest.approx(1e-3 * 0.885 * 5e-4 / 1e-10, rel=1e-9)
    assert b["dp_deposit_bound"] == pytest.approx(0.0, abs=1e-9 * b["dp_bound_clean"])
