"""The mesh markers, once: facet tags of the boundaries and cell tags of the regions,
with their gmsh physical-group names. Light module (no dolfinx, no gmsh): the gmsh
scripts of ``meshes/``, the mesh builders of ``fem_dem.mesh`` and the boundary
conditions' messages read it.
"""

from __future__ import annotations

__all__ = ["FACETS", "NAMES", "Tags", "tag_name"]


class Tags:
    """Named boundary (facet) and cell markers used across fem-dem."""

    INLET = 1  # x = x_min
    OUTLET = 2  # x = x_max
    WALL = 3  # y = y_min, y = y_max (and z in 3D)
    CYLINDER = 4  # the DFG 2D-1 cylinder
    SYMMETRY = 5  # a symmetry plane (the 3D filter channel's mid-depth, half-depth case)
    FLUID = 10  # cells of the liquid
    FILTER = 11  # cells of the filter band (its Darcy term)


#: the gmsh physical-group name of each tag
NAMES = {
    Tags.INLET: "inlet",
    Tags.OUTLET: "outlet",
    Tags.WALL: "wall",
    Tags.CYLINDER: "cylinder",
    Tags.SYMMETRY: "symmetry",
    Tags.FLUID: "fluid",
    Tags.FILTER: "filter",
}


FACETS = (Tags.INLET, Tags.OUTLET, Tags.WALL, Tags.CYLINDER, Tags.SYMMETRY)  # the boundary tags


def tag_name(tag) -> str:
    """A facet tag with its name for messages: ``"1 (Tags.INLET)"``; another as is."""
    return f"{tag} (Tags.{NAMES[tag].upper()})" if tag in FACETS else str(tag)
