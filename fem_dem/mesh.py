"""Meshes with named tags: built-in rectangles/boxes and the gmsh channels of ``meshes/``.

Every builder is collective (all ranks of ``comm`` call it) and returns a
``TaggedMesh``: the dolfinx mesh, its facet tags (``Tags.INLET`` ...) and cell
tags (``Tags.FLUID``, ``Tags.FILTER``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from dolfinx import mesh as dmesh
from mpi4py import MPI

from fem_dem.cases.filter_geometry import FilterGeometry
from fem_dem.tags import Tags
from meshes import geometries

__all__ = [
    "TaggedMesh",
    "Tags",
    "box",
    "dfg_channel",
    "filter_channel",
    "rectangle",
    "retag_walls",
]

_RIG = FilterGeometry()  # the rig's channel: the filter channel's defaults


@dataclass
class TaggedMesh:
    mesh: dmesh.Mesh
    facet_tags: dmesh.MeshTags
    cell_tags: dmesh.MeshTags | None = None


def _tag_box_facets(msh: dmesh.Mesh, lo, hi) -> dmesh.MeshTags:
    """INLET at x = lo[0], OUTLET at x = hi[0], WALL on every other side."""
    fdim = msh.topology.dim - 1
    msh.topology.create_connectivity(fdim, msh.topology.dim)
    tol = 1e-10 * max(h - l for l, h in zip(lo, hi, strict=True))
    markers = [
        (Tags.INLET, lambda x: np.isclose(x[0], lo[0], atol=tol)),
        (Tags.OUTLET, lambda x: np.isclose(x[0], hi[0], atol=tol)),
    ]
    facets, values = [], []
    taken = np.zeros(0, dtype=np.int32)
    for tag, m in markers:
        f = dmesh.locate_entities_boundary(msh, fdim, m)
        facets.append(f)
        values.append(np.full_like(f, tag))
        taken = np.union1d(taken, f)
    walls = np.setdiff1d(dmesh.exterior_facet_indices(msh.topology), taken)
    facets.append(walls)
    values.append(np.full_like(walls, Tags.WALL))
    f = np.concatenate(facets)
    v = np.concatenate(values)
    order = np.argsort(f)
    return dmesh.meshtags(msh, fdim, f[order].astype(np.int32), v[order].astype(np.int32))


def retag_walls(tm: TaggedMesh, planes: dict) -> TaggedMesh:
    """``tm`` with the WALL facets on each axis-aligned plane ``x[axis] = pos`` retagged,
    ``planes = {tag: (axis, pos)}``: e.g. one tag per free-slip side (a Symmetry
    condition holds on one plane). Collective."""
    msh, tags = tm.mesh, tm.facet_tags
    fdim = msh.topology.dim - 1
    values = tags.values.copy()
    for tag, (axis, pos) in planes.items():
        f = dmesh.locate_entities_boundary(msh, fdim, lambda x, a=axis, p=pos: np.isclose(x[a], p))
        values[np.isin(tags.indices, f) & (values == Tags.WALL)] = tag
    return TaggedMesh(msh, dmesh.meshtags(msh, fdim, tags.indices, values), tm.cell_tags)


def rectangle(comm: MPI.Comm, lo, hi, n, diagonal: str = "right") -> TaggedMesh:
    """Triangulated rectangle ``[lo, hi]``, ``n = (nx, ny)`` cells; inlet x = lo, outlet x = hi."""
    diag = {"right": dmesh.DiagonalType.right, "crossed": dmesh.DiagonalType.crossed}[diagonal]
    msh = dmesh.create_rectangle(
        comm,
        [np.asarray(lo, float), np.asarray(hi, float)],
        n,
        dmesh.CellType.triangle,
        diagonal=diag,
    )
    return TaggedMesh(msh, _tag_box_facets(msh, lo, hi))


def box(comm: MPI.Comm, lo, hi, n) -> TaggedMesh:
    """Tetrahedral box ``[lo, hi]`` with ``n = (nx, ny, nz)`` cells; inlet x = lo, outlet x = hi."""
    msh = dmesh.create_box(
        comm, [np.asarray(lo, float), np.asarray(hi, float)], n, dmesh.CellType.tetrahedron
    )
    return TaggedMesh(msh, _tag_box_facets(msh, lo, hi))


def _from_gmsh(comm: MPI.Comm, build, gdim: int = 2, **kwargs) -> TaggedMesh:
    import gmsh
    from dolfinx.io import gmshio

    own = not gmsh.isInitialized()
    if own:
        gmsh.initialize(interruptible=False)
    gmsh.option.setNumber("General.Terminal", 0)
    try:
        if comm.rank == 0:
            build(**kwargs)
        msh, cell_tags, facet_tags = gmshio.model_to_mesh(gmsh.model, comm, 0, gdim=gdim)
    finally:
        if comm.rank == 0:
            gmsh.model.remove()
        if own:
            gmsh.finalize()
    msh.topology.create_connectivity(msh.topology.dim - 1, msh.topology.dim)
    return TaggedMesh(msh, facet_tags, cell_tags)


def dfg_channel(
    comm: MPI.Comm, h_cylinder: float = 0.005, h_max: float = 0.04, order: int = 2
) -> TaggedMesh:
    """DFG 2D-1 channel (2.2 m x 0.41 m, cylinder D = 0.1 m at (0.2, 0.2)), gmsh.

    Args:
        h_cylinder: cell size on the cylinder (m); h_max: far-field size (m).
        order: geometry order; 2 gives curved cells on the cylinder.
    """
    if not (0 < h_cylinder <= h_max):
        raise ValueError(f"need 0 < h_cylinder <= h_max, got {h_cylinder=} {h_max=}")
    return _from_gmsh(comm, geometries.dfg_channel, h_cylinder=h_cylinder, h_max=h_max, order=order)


def filter_channel(
    comm: MPI.Comm,
    length_up: float = _RIG.length_up,
    length_down: float = _RIG.length_down,
    height: float = _RIG.height,
    filter_thickness: float = _RIG.filter_thickness,
    h_filter: float = _RIG.h_filter,
    h_coarse: float = _RIG.h_coarse,
    fine_width: float = _RIG.fine_width,
    fine_width_down: float | None = None,
    h_band: float | None = None,
    depth: float = 0.0,
    half_depth: bool = False,
) -> TaggedMesh:
    """The filter channel of docs/method.md section 7 (graded gmsh mesh, FILTER cell tag).

    Lengths in m. The filter band starts at ``x = length_up``. ``depth > 0``: the 3D
    channel, ``z in [0, depth]`` (``half_depth``: ``[0, depth / 2]``, the mid-depth plane
    tagged ``Tags.SYMMETRY``); ``depth = 0``: the 2D channel.
    """
    if depth < 0:
        raise ValueError(f"filter_channel: depth must be >= 0 (0: 2D), got {depth}")
    if half_depth and depth == 0:
        raise ValueError("filter_channel: half_depth needs a depth > 0 (a 3D channel)")
    for name, v in dict(
        length_up=length_up,
        length_down=length_down,
        height=height,
        filter_thickness=filter_thickness,
        h_filter=h_filter,
        h_coarse=h_coarse,
    ).items():
        if not v > 0:
            raise ValueError(f"filter_channel: {name} must be > 0, got {v}")
    if h_filter > h_coarse:
        raise ValueError(
            f"filter_channel: h_filter ({h_filter}) must not exceed h_coarse ({h_coarse})"
        )
    return _from_gmsh(
        comm,
        geometries.filter_channel,
        gdim=3 if depth > 0 else 2,
        length_up=length_up,
        length_down=length_down,
        height=height,
        filter_thickness=filter_thickness,
        h_filter=h_filter,
        h_coarse=h_coarse,
        fine_width=fine_width,
        fine_width_down=fine_width_down,
        h_band=h_band,
        depth=depth,
        half_depth=half_depth,
    )
