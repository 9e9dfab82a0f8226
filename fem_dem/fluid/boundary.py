"""Boundary conditions by named facet tags: inlet, no-slip wall, outlet, symmetry.

A case states its boundaries as a mapping ``{tag: condition}``::

    {Tags.INLET: Inlet(U=0.885, profile="uniform", ramp_time=0.05),
     Tags.WALL: Wall(), Tags.OUTLET: Outlet()}

``Outlet`` is the traction-free ("do-nothing") boundary ``mu grad(u) n - p n = 0``,
the natural condition of the weak form: it needs no Dirichlet data and fixes the
pressure level. ``Symmetry`` sets the normal velocity to zero on an axis-aligned
boundary (free slip).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np
import ufl
from dolfinx import fem
from dolfinx import mesh as dmesh
from mpi4py import MPI

from fem_dem import kernels
from fem_dem.tags import tag_name

__all__ = ["Inlet", "Outlet", "Symmetry", "Wall", "build_dirichlet"]


@dataclass
class Inlet:
    """Prescribed inflow velocity along +x (or any field given by ``profile``).

    Args:
        U: mean inflow speed (m/s).
        profile: "uniform", "parabolic" (mean U: 1.5 U on the axis in 2D), or a
            callable ``profile(x, t) -> array (gdim, n)`` of velocities at points
            ``x`` (shape (3, n)) at time t (then ``U`` is ignored).
        ramp_time: the inflow grows smoothly, ``sin^2(pi t / (2 ramp_time))``, from 0
            to its full value over this time (s); 0 = no ramp.
        exact_flow_rate: for "uniform" and "parabolic", rescale the discrete inflow so
            that its flux is exactly ``U`` times the inlet area. A uniform profile
            meets the no-slip walls in a jump, and the corner cells would otherwise
            lose about h/3 of the inlet height per wall (4 % on a coarse inlet).
    """

    U: float = 1.0
    profile: str | Callable = "uniform"
    ramp_time: float = 0.0
    exact_flow_rate: bool = True

    def __post_init__(self):
        if not callable(self.profile) and self.profile not in ("uniform", "parabolic"):
            raise ValueError(
                f"Inlet profile must be 'uniform', 'parabolic' or a callable, got {self.profile!r}"
            )
        for name in ("U", "ramp_time"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float | np.integer | np.floating):
                raise TypeError(f"Inlet {name} must be a number, got {v!r}")
            if not np.isfinite(v):
                raise ValueError(f"Inlet {name} must be finite, got {v!r}")
        if self.ramp_time < 0:
            raise ValueError(f"Inlet ramp_time must be >= 0, got {self.ramp_time}")

    def ramp(self, t: float) -> float:
        if self.ramp_time <= 0 or t >= self.ramp_time:
            return 1.0
        return math.sin(0.5 * math.pi * max(t, 0.0) / self.ramp_time) ** 2


@dataclass
class Wall:
    """No-slip wall (u = 0)."""


@dataclass
class Outlet:
    """Outlet with a prescribed traction ``mu grad(u) n - p n = g`` (natural condition).

    Args:
        traction: None for traction-free ("do-nothing", g = 0), or a callable
            ``traction(x, t) -> UFL vector`` of the spatial coordinate and time
            Constant (e.g. ``-p_out * n`` or a manufactured traction).
        backflow: ``beta`` of the backflow stabilization (Esmaily Moghadam et al.
            2011): the transient steps add ``-beta rho/2 min(b.n, 0) (u, v)_ds``
            (b: the extrapolated velocity), which takes out the kinetic energy that
            liquid flowing back in through the outlet brings, and which otherwise
            diverges (a recirculation behind a clogged filter reaching the outlet);
            zero where the liquid leaves. 1 (default) cancels that energy; 0: off
            (the plain traction condition, e.g. for manufactured solutions with
            inflow through a traction boundary).
    """

    traction: Callable | None = None
    backflow: float = 1.0

    def __post_init__(self):
        b = self.backflow
        if isinstance(b, bool) or not isinstance(b, int | float) or not (0 <= b < float("inf")):
            raise ValueError(f"Outlet.backflow must be a number >= 0 (1: on, 0: off), got {b!r}")


@dataclass
class Symmetry:
    """Free slip: zero normal velocity on an axis-aligned boundary."""


def _bounding_box(msh, facets, comm):
    """Global bounding box (2, gdim) of the given facets' vertices."""
    fdim = msh.topology.dim - 1
    gdim = msh.geometry.dim
    if len(facets):
        nodes = dmesh.entities_to_geometry(msh, fdim, facets)
        x = msh.geometry.x[nodes.reshape(-1), :gdim]
        lo, hi = x.min(axis=0), x.max(axis=0)
    else:
        lo, hi = np.full(gdim, np.inf), np.full(gdim, -np.inf)
    glo, ghi = np.empty(gdim), np.empty(gdim)
    comm.Allreduce(np.ascontiguousarray(lo, dtype=float), glo, op=MPI.MIN)
    comm.Allreduce(np.ascontiguousarray(hi, dtype=float), ghi, op=MPI.MAX)
    return np.array([glo, ghi])


class InletFunction:
    """The inlet velocity as a P2 Function, re-interpolated when t changes."""

    def __init__(self, V: fem.FunctionSpace, inlet: Inlet, box: np.ndarray, tag: int, facet_tags):
        self.V, self.inlet, self.box, self.tag = V, inlet, box, tag
        self.u = fem.Function(V, name="u_inlet")
        self._t = None
        self.wall_dofs = np.zeros(0, dtype=np.int32)  # set by build_dirichlet
        msh = V.mesh
        ds = ufl.Measure("ds", domain=msh, subdomain_data=facet_tags)
        n = ufl.FacetNormal(msh)
        self._flux = kernels.form(-ufl.dot(self.u, n) * ds(tag))
        area = fem.assemble_scalar(kernels.form(1.0 * ds(tag)))
        self._area = msh.comm.allreduce(area, op=MPI.SUM)

    def _values(self, x, t):
        gdim = self.V.mesh.geometry.dim
        inlet = self.inlet
        if callable(inlet.profile):
            return np.asarray(inlet.profile(x, t), dtype=float).reshape(gdim, -1)
        vals = np.zeros((gdim, x.shape[1]))
        shape = np.ones(x.shape[1])
        if inlet.profile == "parabolic":
            for k in range(1, gdim):  # normal axis is x: parabolas across y (and z)
                a, b = self.box[0, k], self.box[1, k]
                s = (x[k] - a) / (b - a)
                shape *= 6.0 * s * (1.0 - s)
        vals[0] = inlet.U * shape
        return vals

    def invalidate(self) -> None:
        """The next ``update`` recomputes the inflow even at the same time (a caller that
        rescales the values, e.g. by a void fraction that changed)."""
        self._t = None

    def update(self, t: float, steady: bool = False) -> None:
        """Interpolate the inflow at time t (``steady``: at its full, ramped-up value)."""
        key = (t, steady)
        if key == self._t:
            return
        r = 1.0 if steady else self.inlet.ramp(t)
        self.u.interpolate(lambda x: r * self._values(x, t))
        bs = self.V.dofmap.index_map_bs
        for k in range(bs):  # the walls win at shared (corner) nodes
            self.u.x.array[bs * self.wall_dofs + k] = 0.0
        if self.inlet.exact_flow_rate and not callable(self.inlet.profile) and r > 0:
            flux = self.V.mesh.comm.allreduce(fem.assemble_scalar(self._flux), op=MPI.SUM)
            self.u.x.array[:] *= r * self.inlet.U * self._area / flux
        self._t = key


def _exterior_tags(msh, facet_tags, comm) -> tuple[set, int]:
    """The tags found on the mesh's exterior facets (all ranks) and the number of
    exterior facets without a tag. Collective."""
    tdim = msh.topology.dim
    msh.topology.create_connectivity(tdim - 1, tdim)
    ext = dmesh.exterior_facet_indices(msh.topology)
    nloc = msh.topology.index_map(tdim - 1).size_local
    ext = ext[ext < nloc]  # owned facets: each counted once
    tagged = np.isin(ext, facet_tags.indices)
    values = facet_tags.values[np.searchsorted(facet_tags.indices, ext[tagged])]
    tags = set().union(*comm.allgather(set(np.unique(values).tolist())))
    return tags, comm.allreduce(int(np.count_nonzero(~tagged)))


def build_dirichlet(W, V, facet_tags, conditions: dict, comm):
    """Dirichlet BCs on the mixed space ``W`` (velocity block ``W.sub(0)`` ~ ``V``).

    Every boundary tag of the mesh must have a condition (ValueError naming the ones
    that have none, or a tag the mesh lacks). Collective.

    Returns:
        (bcs, inlets, natural_facets, tractions): the DirichletBC list, the
        InletFunction objects to update every step, the local facets of the outlets
        (which fix the pressure level; empty everywhere if the pressure is free), and
        ``[(tag, traction)]`` of the outlets with a prescribed non-zero traction.
    """
    msh = W.mesh
    fdim = msh.topology.dim - 1
    gdim = msh.geometry.dim
    if not isinstance(conditions, Mapping):
        raise TypeError(
            "boundary conditions must be a dict {facet tag: Inlet | Wall | Outlet | Symmetry}, "
            f"got {type(conditions).__name__}"
        )
    present = set(np.unique(facet_tags.values).tolist())
    present = set().union(*comm.allgather(present))
    unknown = set(conditions) - present
    if unknown:
        raise ValueError(
            f"boundary conditions name facet tags {sorted(unknown)} that the mesh does not have "
            f"(it has {sorted(present)}); fix the tags in the case's boundary conditions"
        )
    boundary_tags, untagged = _exterior_tags(msh, facet_tags, comm)
    missing = sorted(boundary_tags - set(conditions))
    if missing:
        names = ", ".join(tag_name(t) for t in missing)
        raise ValueError(
            f"the mesh's boundary tag(s) {names} have no boundary condition (the conditions "
            f"give {sorted(conditions)}): a boundary left out would silently be traction-free; "
            f"give each one Inlet, Wall, Outlet or Symmetry, e.g. conditions[{missing[0]}] = Wall()"
        )
    if untagged:
        raise ValueError(
            f"{untagged} boundary facet(s) of the mesh carry no facet tag, so no boundary "
            "condition: they would silently be traction-free; tag every boundary of the mesh "
            "(a physical group in gmsh) and give each tag a condition"
        )
    bcs, inlets, natural, tractions = [], [], [], []
    zero = fem.Function(V)
    for tag, cond in conditions.items():
        facets = facet_tags.find(tag)
        if isinstance(cond, Outlet):
            natural.append(facets)
            if cond.traction is not None:
                tractions.append((tag, cond.traction))
            continue
        if isinstance(cond, Wall):
            dofs = fem.locate_dofs_topological((W.sub(0), V), fdim, facets)
            bcs.append(fem.dirichletbc(zero, dofs, W.sub(0)))
        elif isinstance(cond, Inlet):
            f = InletFunction(V, cond, _bounding_box(msh, facets, comm), tag, facet_tags)
            dofs = fem.locate_dofs_topological((W.sub(0), V), fdim, facets)
            bcs.append(fem.dirichletbc(f.u, dofs, W.sub(0)))
            inlets.append(f)
        elif isinstance(cond, Symmetry):
            box = _bounding_box(msh, facets, comm)
            flat = [k for k in range(gdim) if box[1, k] - box[0, k] < 1e-12 * np.ptp(box)]
            if len(flat) != 1:
                raise ValueError(
                    f"Symmetry on tag {tag}: the boundary is not a plane normal to an axis; "
                    "only axis-aligned symmetry planes are supported"
                )
            k = flat[0]
            Vk, _ = V.sub(k).collapse()
            dofs = fem.locate_dofs_topological((W.sub(0).sub(k), Vk), fdim, facets)
            bcs.append(fem.dirichletbc(fem.Function(Vk), dofs, W.sub(0).sub(k)))
        else:
            raise TypeError(
                f"unknown boundary condition {cond!r} for tag {tag}: "
                "use Inlet, Wall, Outlet or Symmetry"
            )
    wall_nodes = [
        fem.locate_dofs_topological(V, fdim, facet_tags.find(tag))
        for tag, cond in conditions.items()
        if isinstance(cond, Wall)
    ]
    for f in inlets:
        inlet_nodes = fem.locate_dofs_topological(V, fdim, facet_tags.find(f.tag))
        f.wall_dofs = np.intersect1d(
            inlet_nodes, np.concatenate(wall_nodes + [np.zeros(0, np.int32)])
        )
    natural = np.concatenate(natural).astype(np.int32) if natural else np.zeros(0, np.int32)
    return bcs, inlets, natural, tractions
