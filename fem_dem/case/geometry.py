"""The case's mesh as the checks see it, without building it: dimension, bounds, the
tags, the cell size at a place (``mesh_info``); a gmsh file read with gmsh's API."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fem_dem.case.files import file_problem
from fem_dem.case.schema import BOX, Case, FilterSection, MeshSection


# ------------------------------------------------------------------------ geometry
@dataclass
class MeshInfo:
    """What the checks need to know about the mesh without building it."""

    dim: int
    lo: np.ndarray  # bounding box
    hi: np.ndarray
    tags: list  # boundary tag names
    h_min: float  # smallest cell size (CFL)
    h_coarse: float  # cell size (longest edge) away from the filter
    h_fine: float  # cell size near the filter
    cells: int  # number of cells (estimate for the filter channel)
    error: str | None = None
    tag_ids: dict = field(default_factory=dict)  # gmsh: boundary name -> physical tag

    def h_at(self, case: Case, lo, hi) -> float:
        """Cell size in the box [lo, hi] (the fine size where it is near the filter)."""
        if case.mesh.kind == "filter_channel":
            f = case.filter
            w, wd = case.mesh.fine_width, fine_down(case.mesh)
            if hi[0] > f.x - w and lo[0] < f.x + f.thickness + wd:
                return self.h_fine
        return self.h_coarse


def behind(f: FilterSection) -> float:
    """The downstream pressure section's distance behind the band."""
    return f.probe_behind or f.probe_distance


def fine_down(m: MeshSection) -> float:
    """The fine zone's width downstream of the band."""
    return m.fine_width_down or m.fine_width


_MESH_INFO_CACHE: dict = {}

# cells per h^2 (2D) and per h^3 (3D) that gmsh's graded meshes hold (measured on the
# filter channel: 2D triangles about 0.3 h^2, 3D tetrahedra about 0.11 h^3)
_CELL_SIZE = {2: 0.3, 3: 0.11}


def _filter_channel_info(case: Case) -> MeshInfo:
    """The filter channel's bounds, tags and an estimate of its cell count (fine zone,
    coarse rest, the band's own cells and the layers about it), in 2D or 3D."""
    m = case.mesh
    dim = 3 if m.depth > 0 else 2
    span = [m.length, m.height] + ([0.5 * m.depth if m.half_depth else m.depth] if dim == 3 else [])
    lo, hi = np.zeros(dim), np.array(span)
    cross = float(np.prod(span[1:]))  # the cross-section (2D: the height)
    c = _CELL_SIZE[dim]
    fine = min(m.fine_width + fine_down(m) + case.filter.thickness, m.length)
    cells = fine * cross / (c * m.h_filter**dim) + (m.length - fine) * cross / (c * m.h_coarse**dim)
    h_min = min(m.h_filter, m.h_band) if m.h_band > 0 else m.h_filter
    if h_min < m.h_filter:  # the band's own cells, and the layers around it
        ring = 4 * m.h_filter * cross / (c * (0.5 * (h_min + m.h_filter)) ** dim)
        cells += case.filter.thickness * cross / (c * h_min**dim) + ring
    tags = ["inlet", "outlet", "wall"] + (["symmetry"] if dim == 3 and m.half_depth else [])
    return MeshInfo(dim, lo, hi, tags, h_min, m.h_coarse, m.h_filter, int(cells))


def mesh_info(case: Case) -> MeshInfo:
    m = case.mesh
    if m.kind in BOX:
        dim = 2 if m.kind == "rectangle" else 3
        lo = np.array(m.lo + [0.0] * 3)[:dim] if len(m.lo) >= dim else np.zeros(dim)
        hi = np.array(m.hi + [1.0] * 3)[:dim] if len(m.hi) >= dim else np.ones(dim)
        n = np.array((list(m.cells) + [1] * 3)[:dim], dtype=float)
        dx = np.abs(hi - lo) / np.maximum(n, 1)
        h = float(np.sqrt((dx**2).sum()))
        cells = int(np.prod(n)) * (2 if dim == 2 else 6)
        tags = ["inlet", "outlet", "wall"]
        return MeshInfo(dim, lo, hi, tags, float(dx.min()), h, h, cells)
    if m.kind == "filter_channel":
        return _filter_channel_info(case)
    # gmsh file
    path = case.resolve(m.file) if m.file else None
    key = (str(path), path.stat().st_mtime if path and path.exists() else None)
    if key in _MESH_INFO_CACHE:
        return _MESH_INFO_CACHE[key]
    info = _gmsh_info(path)
    _MESH_INFO_CACHE[key] = info
    return info


def _gmsh_info(path: Path | None) -> MeshInfo:
    bad = MeshInfo(2, np.zeros(2), np.ones(2), [], 1.0, 1.0, 1.0, 0)
    if path is None:
        bad.error = "mesh.kind = 'gmsh' needs mesh.file = \"path/to/mesh.msh\""
        return bad
    err = file_problem(path, "mesh file", "fix mesh.file (a .msh file, relative to the case file)")
    if err is not None:
        bad.error = err
        return bad
    import gmsh

    own = not gmsh.isInitialized()
    if own:
        gmsh.initialize(interruptible=False)
    gmsh.option.setNumber("General.Terminal", 0)
    try:
        gmsh.open(str(path))
        groups = gmsh.model.getPhysicalGroups()
        if not groups:
            bad.error = f"{path} has no physical groups: name the boundaries and the domain"
            return bad
        dim = gmsh.model.getDimension()  # the mesh's: its highest entities'
        if dim < 2 or not any(d == dim for d, _ in groups):
            have = ", ".join(
                f"{gmsh.model.getPhysicalName(d, t) or t!s} (dimension {d})" for d, t in groups
            )
            top = "2 or 3" if dim < 2 else str(dim)
            what = "Physical Volume" if dim == 3 else "Physical Surface"
            bad.error = (
                f"{path} has no physical group of dimension {top}, the fluid's cells (its "
                f"physical groups: {have}): gmsh saves only the elements of physical groups, "
                "so the boundary groups alone are no mesh, and their tags are not found. "
                f'Add one in gmsh, e.g. {what}("fluid") = {{...}}; '
                f"(gmsh.model.addPhysicalGroup({max(dim, 2)}, [...]) in Python), and save the "
                "mesh again"
            )
            return bad
        ids = {gmsh.model.getPhysicalName(d, t) or str(t): t for d, t in groups if d == dim - 1}
        tags = list(ids)
        box = gmsh.model.getBoundingBox(-1, -1)
        lo, hi = np.array(box[:3])[:dim], np.array(box[3:])[:dim]
        etypes, etags, _ = gmsh.model.mesh.getElements(dim)
        et = np.concatenate([np.asarray(t) for t in etags]) if len(etags) else np.zeros(0)
        if not len(et):
            bad.error = f"{path} has no {dim}D elements: mesh it (gmsh -{dim})"
            return bad
        emin = np.asarray(gmsh.model.mesh.getElementQualities(et, "minEdge"))
        emax = np.asarray(gmsh.model.mesh.getElementQualities(et, "maxEdge"))
        return MeshInfo(
            dim,
            lo,
            hi,
            tags,
            float(emin.min()),
            float(np.median(emax)),
            float(emax.min()),
            len(et),
            tag_ids=ids,
        )
    except Exception as e:  # gmsh raises plain Exceptions
        bad.error = f"cannot read {path} with gmsh ({e})"
        return bad
    finally:
        gmsh.clear()
        if own:
            gmsh.finalize()
