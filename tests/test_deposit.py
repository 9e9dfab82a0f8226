"""The deposit's diagnostics (docs/method.md 7): which particles are deposited, its
spread, and its porosity in the region it occupies, on arrangements whose answers are
known from geometry."""

from __future__ import annotations

import numpy as np
import pytest

from fem_dem import case as cs
from fem_dem.dem import DEM, Material, ParticleState
from fem_dem.runner import deposit_metrics, deposit_region

R, H, XF = 1e-3, 0.04, 0.15  # radius, channel height, filter face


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
