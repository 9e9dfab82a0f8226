"""gmsh geometry scripts: the filter channel (docs/method.md section 7) and DFG 2D-1.

Each function builds a meshed gmsh model on the calling rank (``gmsh`` must be
initialized) with physical groups named and numbered as in ``fem_dem.tags``.
They are called by ``fem_dem.mesh`` on rank 0 only; ``python3 meshes/geometries.py``
writes both meshes to ``.msh`` files for inspection in gmsh.
"""

from __future__ import annotations

import gmsh

from fem_dem.cases.filter_geometry import FilterGeometry
from fem_dem.tags import NAMES, Tags

INLET, OUTLET, WALL, CYLINDER = Tags.INLET, Tags.OUTLET, Tags.WALL, Tags.CYLINDER
SYMMETRY = Tags.SYMMETRY
FLUID, FILTER = Tags.FLUID, Tags.FILTER


def _boundary_groups(dim_tags_of_curve, x_min, x_max, y_min, y_max, tol):
    """Sort boundary curves of a rectangle-like domain into inlet/outlet/wall/other."""
    groups = {INLET: [], OUTLET: [], WALL: [], CYLINDER: []}
    for _, c in dim_tags_of_curve:
        xc, yc, _ = gmsh.model.occ.getCenterOfMass(1, c)
        if abs(xc - x_min) < tol:
            groups[INLET].append(c)
        elif abs(xc - x_max) < tol:
            groups[OUTLET].append(c)
        elif abs(yc - y_min) < tol or abs(yc - y_max) < tol:
            groups[WALL].append(c)
        else:
            groups[CYLINDER].append(c)
    return groups


def dfg_channel(h_cylinder: float = 0.005, h_max: float = 0.04, order: int = 2) -> None:
    """DFG 2D-1 channel [0, 2.2] x [0, 0.41] with a cylinder of diameter 0.1 at (0.2, 0.2).

    Args:
        h_cylinder: cell size on the cylinder (m).
        h_max: cell size far from it (m).
        order: geometry order (2: curved, isoparametric cells on the cylinder).
    """
    L, H, xc, yc, r = 2.2, 0.41, 0.2, 0.2, 0.05
    gmsh.model.add("dfg_2d1")
    rect = gmsh.model.occ.addRectangle(0, 0, 0, L, H)
    disk = gmsh.model.occ.addDisk(xc, yc, 0, r, r)
    fluid, _ = gmsh.model.occ.cut([(2, rect)], [(2, disk)])
    gmsh.model.occ.synchronize()
    surf = [s for _, s in fluid]
    gmsh.model.addPhysicalGroup(2, surf, FLUID, name=NAMES[FLUID])
    curves = gmsh.model.getBoundary(fluid, oriented=False)
    groups = _boundary_groups(curves, 0.0, L, 0.0, H, 1e-8)
    for tag, cs in groups.items():
        gmsh.model.addPhysicalGroup(1, cs, tag, name=NAMES[tag])

    # Fine near the cylinder, growing linearly with distance; a wake band kept finer.
    f_dist = gmsh.model.mesh.field.add("Distance")
    gmsh.model.mesh.field.setNumbers(f_dist, "CurvesList", groups[CYLINDER])
    gmsh.model.mesh.field.setNumber(f_dist, "Sampling", 200)
    f_thr = gmsh.model.mesh.field.add("Threshold")
    gmsh.model.mesh.field.setNumber(f_thr, "InField", f_dist)
    gmsh.model.mesh.field.setNumber(f_thr, "SizeMin", h_cylinder)
    gmsh.model.mesh.field.setNumber(f_thr, "SizeMax", h_max)
    gmsh.model.mesh.field.setNumber(f_thr, "DistMin", 0.25 * r)
    gmsh.model.mesh.field.setNumber(f_thr, "DistMax", 6 * r)
    f_box = gmsh.model.mesh.field.add("Box")
    gmsh.model.mesh.field.setNumber(f_box, "VIn", min(h_max, 4 * h_cylinder))
    gmsh.model.mesh.field.setNumber(f_box, "VOut", h_max)
    for k, v in {"XMin": xc - 2 * r, "XMax": xc + 12 * r, "YMin": 0.0, "YMax": H}.items():
        gmsh.model.mesh.field.setNumber(f_box, k, v)
    gmsh.model.mesh.field.setNumber(f_box, "Thickness", 4 * r)
    f_min = gmsh.model.mesh.field.add("Min")
    gmsh.model.mesh.field.setNumbers(f_min, "FieldsList", [f_thr, f_box])
    gmsh.model.mesh.field.setAsBackgroundMesh(f_min)
    _mesh_2d(order)


_RIG = FilterGeometry()  # the rig's channel: the defaults


def filter_channel(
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
) -> None:
    """The filter channel: a channel with a porous filter band across it, 2D or 3D.

    The band ``x in [length_up, length_up + filter_thickness]`` is its own surface
    (tag FILTER); cells are ``h_filter`` within ``fine_width`` upstream of the band
    (``fine_width_down`` downstream, default the same) and grow to ``h_coarse`` over
    three times that distance. ``h_band`` (below ``h_filter``): cells of that size in
    the band itself, growing to ``h_filter`` over ``2 h_filter`` on either side (a VANS
    mesh keeps its cells of 1.5 d at the deposit while the band, whose Darcy flow has a
    wall layer of ``sqrt(K_f)``, loses less flow to the cells at the walls).

    ``depth > 0``: the channel extruded to ``z in [0, depth]`` (tetrahedra; the band a
    slab across the whole cross-section, walls at y and z), the size fields the same
    for every z. ``half_depth``: only ``z in [0, depth / 2]``, the plane
    ``z = depth / 2`` tagged SYMMETRY (the mid-depth plane of a symmetric flow).
    """
    down_w = fine_width if fine_width_down is None else fine_width_down
    L = length_up + filter_thickness + length_down
    dim = 3 if depth > 0 else 2
    z1 = 0.5 * depth if half_depth else depth
    gmsh.model.add("filter_channel")
    occ = gmsh.model.occ
    if dim == 2:
        up = occ.addRectangle(0, 0, 0, length_up, height)
        band = occ.addRectangle(length_up, 0, 0, filter_thickness, height)
        down = occ.addRectangle(length_up + filter_thickness, 0, 0, length_down, height)
    else:
        up = occ.addBox(0, 0, 0, length_up, height, z1)
        band = occ.addBox(length_up, 0, 0, filter_thickness, height, z1)
        down = occ.addBox(length_up + filter_thickness, 0, 0, length_down, height, z1)
    out, out_map = occ.fragment([(dim, up), (dim, down)], [(dim, band)])
    occ.synchronize()
    band_parts = [s for _, s in out_map[2]]
    fluid_parts = [s for _, s in out if s not in band_parts]
    gmsh.model.addPhysicalGroup(dim, fluid_parts, FLUID, name=NAMES[FLUID])
    gmsh.model.addPhysicalGroup(dim, band_parts, FILTER, name=NAMES[FILTER])
    faces = gmsh.model.getBoundary(out, oriented=False, combined=True)
    if dim == 2:
        groups = _boundary_groups(faces, 0.0, L, 0.0, height, 1e-9)
    else:
        groups = {INLET: [], OUTLET: [], WALL: [], SYMMETRY: []}
        for _, f in faces:
            xc, _, zc = occ.getCenterOfMass(2, f)
            if abs(xc) < 1e-9:
                groups[INLET].append(f)
            elif abs(xc - L) < 1e-9:
                groups[OUTLET].append(f)
            elif half_depth and abs(zc - z1) < 1e-9:
                groups[SYMMETRY].append(f)
            else:
                groups[WALL].append(f)
    for tag in (INLET, OUTLET, WALL) + ((SYMMETRY,) if half_depth and dim == 3 else ()):
        gmsh.model.addPhysicalGroup(dim - 1, groups[tag], tag, name=NAMES[tag])

    z_range = {"ZMin": -1.0, "ZMax": z1 + 1.0} if dim == 3 else {}
    f_box = gmsh.model.mesh.field.add("Box")
    gmsh.model.mesh.field.setNumber(f_box, "VIn", h_filter)
    gmsh.model.mesh.field.setNumber(f_box, "VOut", h_coarse)
    x0, x1 = length_up - fine_width, length_up + filter_thickness + down_w
    for k, v in {"XMin": x0, "XMax": x1, "YMin": -1.0, "YMax": height + 1.0, **z_range}.items():
        gmsh.model.mesh.field.setNumber(f_box, k, v)
    gmsh.model.mesh.field.setNumber(f_box, "Thickness", 3 * fine_width)
    field = f_box
    if h_band is not None and h_band < h_filter:
        f_band = gmsh.model.mesh.field.add("Box")
        gmsh.model.mesh.field.setNumber(f_band, "VIn", h_band)
        gmsh.model.mesh.field.setNumber(f_band, "VOut", h_coarse)
        x0, x1 = length_up, length_up + filter_thickness
        box = {"XMin": x0, "XMax": x1, "YMin": -1.0, "YMax": height + 1.0, **z_range}
        for k, v in box.items():
            gmsh.model.mesh.field.setNumber(f_band, k, v)
        gmsh.model.mesh.field.setNumber(f_band, "Thickness", 2 * h_filter)
        field = gmsh.model.mesh.field.add("Min")
        gmsh.model.mesh.field.setNumbers(field, "FieldsList", [f_box, f_band])
    gmsh.model.mesh.field.setAsBackgroundMesh(field)
    if dim == 2:
        _mesh_2d(1)
    else:
        _mesh_3d()


def _mesh_sizes_from_field() -> None:
    gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)
    gmsh.option.setNumber("Mesh.MeshSizeFromPoints", 0)
    gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 0)


def _mesh_3d() -> None:
    """Tetrahedra from the size field: Delaunay with gmsh's quality optimisation, one
    thread (the same mesh every run)."""
    _mesh_sizes_from_field()
    gmsh.option.setNumber("Mesh.Algorithm", 6)
    gmsh.option.setNumber("Mesh.Algorithm3D", 1)  # Delaunay
    gmsh.option.setNumber("General.NumThreads", 1)
    gmsh.option.setNumber("Mesh.Optimize", 1)
    gmsh.model.mesh.generate(3)


def _mesh_2d(order: int) -> None:
    _mesh_sizes_from_field()
    gmsh.option.setNumber("Mesh.Algorithm", 6)  # Frontal-Delaunay
    gmsh.model.mesh.generate(2)
    if order > 1:
        gmsh.model.mesh.setOrder(order)
        gmsh.model.mesh.optimize("HighOrder")


if __name__ == "__main__":
    gmsh.initialize()
    dfg_channel()
    gmsh.write("dfg_2d1.msh")
    filter_channel()
    gmsh.write("filter_channel.msh")
    gmsh.finalize()
