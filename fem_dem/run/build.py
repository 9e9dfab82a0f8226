"""A case's objects: the mesh, boundary conditions, particles, DEM and injectors."""

from __future__ import annotations

import math

import numpy as np

from fem_dem import case as cs
from fem_dem.run.errors import CaseError


# ----------------------------------------------------------------------- building
def build_mesh(case: cs.Case, comm):
    """The TaggedMesh, {boundary tag name: facet tag}, and the filter's cell tag (or None)."""
    from dolfinx import mesh as dmesh

    from fem_dem import mesh as fm

    m, f = case.mesh, case.filter
    names = {"inlet": fm.Tags.INLET, "outlet": fm.Tags.OUTLET, "wall": fm.Tags.WALL}
    if m.kind == "rectangle":
        tm = fm.rectangle(comm, m.lo, m.hi, tuple(m.cells), diagonal=m.diagonal)
    elif m.kind == "box":
        tm = fm.box(comm, m.lo, m.hi, tuple(m.cells))
    elif m.kind == "filter_channel":
        tm = fm.filter_channel(
            comm,
            length_up=f.x,
            length_down=m.length - f.x - f.thickness,
            height=m.height,
            filter_thickness=f.thickness,
            h_filter=m.h_filter,
            h_coarse=m.h_coarse,
            fine_width=m.fine_width,
            fine_width_down=cs.fine_down(m),
            h_band=m.h_band or None,
            depth=m.depth,
            half_depth=m.half_depth,
        )
        if m.half_depth:
            names["symmetry"] = fm.Tags.SYMMETRY
        return tm, names, (fm.Tags.FILTER if f.enabled else None)
    else:
        from dolfinx.io import gmshio

        info = cs.mesh_info(case)
        msh, _, facet_tags = gmshio.read_from_msh(str(case.resolve(m.file)), comm, 0, info.dim)
        msh.topology.create_connectivity(msh.topology.dim - 1, msh.topology.dim)
        tm = fm.TaggedMesh(msh, facet_tags, None)
        names = dict(info.tag_ids)
    if not f.enabled:
        return tm, names, None
    # the band x in [x, x + thickness]: the cells whose midpoint lies in it
    msh = tm.mesh
    tdim = msh.topology.dim
    n = msh.topology.index_map(tdim).size_local + msh.topology.index_map(tdim).num_ghosts
    cells = np.arange(n, dtype=np.int32)
    mid = dmesh.compute_midpoints(msh, tdim, cells)
    inside = (mid[:, 0] >= f.x) & (mid[:, 0] <= f.x + f.thickness)
    values = np.where(inside, fm.Tags.FILTER, fm.Tags.FLUID).astype(np.int32)
    tm = fm.TaggedMesh(msh, tm.facet_tags, dmesh.meshtags(msh, tdim, cells, values))
    return tm, names, fm.Tags.FILTER


def boundary_conditions(case: cs.Case, names: dict) -> dict:
    from fem_dem.fluid import Inlet, Outlet, Symmetry, Wall

    out = {}
    for tag, bc in case.boundary.items():
        if bc.type == "inlet":
            cond = Inlet(
                U=bc.velocity,
                profile=bc.profile,
                ramp_time=bc.ramp_time,
                exact_flow_rate=bc.exact_flow_rate,
            )
        elif bc.type == "outlet":
            cond = Outlet(backflow=bc.backflow)
        else:
            cond = {"wall": Wall, "symmetry": Symmetry}[bc.type]()
        out[names[tag]] = cond
    return out


def build_heat(case: cs.Case, names: dict):
    """The factory of the run's ``CoupledHeat`` (``Simulation(heat_factory=...)``), or
    None without ``[heat]``: the conditions by tag (a boundary's ``temperature``, an
    inlet's default ``heat.temperature``, a ``heat_flux``, else adiabatic)."""
    h = case.heat
    if not h.enabled:
        return None
    from fem_dem.coupling.coupled_heat import CoupledHeat
    from fem_dem.coupling.heat_exchange import ParticleHeat
    from fem_dem.fluid.heat import Adiabatic, FixedTemperature, HeatFlux, HeatParameters

    conditions = {}
    for tag, bc in case.boundary.items():
        if bc.temperature > 0:
            conditions[names[tag]] = FixedTemperature(bc.temperature)
        elif bc.type == "inlet":
            conditions[names[tag]] = FixedTemperature(h.temperature)
        elif bc.heat_flux != 0:
            conditions[names[tag]] = HeatFlux(bc.heat_flux)
        else:
            conditions[names[tag]] = Adiabatic()
    f = case.fluid
    params = HeatParameters(rho_cp=f.density * h.specific_heat, k=h.conductivity, degree=h.degree)

    def factory(sim):
        particles = ParticleHeat(
            h.particle_specific_heat,
            h.particle_conductivity,
            f.density,
            f.viscosity,
            h.specific_heat,
            h.conductivity,
            closure=h.closure,
            T0=h.particle_temperature,
        )
        return CoupledHeat(sim.fluid, sim.probe, conditions, params, particles, h.temperature)

    return factory


def initial_particles(case: cs.Case):
    """The ParticleState at t = 0 (lattice, file or none)."""
    from fem_dem.dem import ParticleState

    p, dim = case.particles, case.dim
    if p.kind == "lattice":
        x = lattice(p, dim)
        d = np.full(len(x), p.diameter)
    elif p.kind == "file":
        rows, err = cs.read_particle_file(case)
        if err:
            raise CaseError(f"particles.file: {err}")
        x = np.zeros((len(rows), 3))
        x[:, :dim] = rows[:, :dim]
        d = rows[:, -1]
    else:
        x, d = np.zeros((0, 3)), np.zeros(0)
    return ParticleState(
        x=x,
        v=np.zeros_like(x),
        w=np.zeros_like(x),
        r=d / 2,
        rho=p.density,
        type=p.material,
        dim=dim,
    )


def lattice(p: cs.ParticlesSection, dim: int) -> np.ndarray:
    """``p.count`` centres on a jittered lattice of spacing ``p.spacing`` diameters in
    the box [lo, hi]: columns from lo up along the first axes, rows from the top (hi) of
    the last axis down, each centre shifted by up to ``p.jitter`` diameters, filled
    column by column (the order of demos/settling_box.py's cloud)."""
    rng = np.random.default_rng(p.seed)
    d, s = p.diameter, p.spacing
    lo, hi = np.asarray(p.lo, float), np.asarray(p.hi, float)
    _, per = cs.lattice_capacity(p, lo, hi)
    ntot = int(np.prod(per[:-1]))
    per = per.copy()
    per[-1] = max(1, math.ceil(p.count / max(ntot, 1)))
    idx = np.meshgrid(*[np.arange(k) for k in per], indexing="ij")
    m = int(np.prod(per))
    x = np.zeros((m, 3))
    for k in range(dim):
        i = idx[k].ravel()
        if k < dim - 1:
            x[:, k] = (lo[k] + d / 2) + i * s * d + p.jitter * d * rng.random(m)
        else:
            x[:, k] = (hi[k] - d / 2) - i * s * d - p.jitter * d * rng.random(m)
    return x[: p.count]


def _face_tags(case: cs.Case) -> list:
    """Built-in meshes: [(axis, side, tag name, coordinate)] of the box faces in the
    order of DEM.add_box (x lo, x hi, y lo, y hi, ...)."""
    info = cs.mesh_info(case)
    out = []
    for k in range(info.dim):
        for side, coord in (("lo", info.lo[k]), ("hi", info.hi[k])):
            tag = "wall" if k else ("inlet" if side == "lo" else "outlet")
            if k == 2 and side == "hi" and "symmetry" in info.tags:  # the mid-depth plane
                tag = "symmetry"
            out.append((k, side, tag, float(coord)))
    return out


def build_dem(case: cs.Case, state, n_sub: int, comm=None):
    """The case's DEM (``contacts.engine``: the numba ``DEM``, or ``LammpsDEM`` on the
    ranks of ``comm``, default COMM_WORLD) with its walls."""
    from fem_dem.dem import DEM

    c = case.contacts
    soft = c.model != "nonsmooth"
    kw = dict(
        gravity=tuple(case.gravity),
        dt=case.time.dt / n_sub,
        contact="soft" if soft else "nonsmooth",
        model=c.model if soft else "hertz",
        rayleigh_fraction=c.rayleigh_fraction,
        omega=c.omega,
        tol=c.tol,
        max_iterations=c.max_iterations,
        rotation=c.rotation,
        law_2d=c.law_2d,
    )
    if c.model == "linear":
        kw["k_linear"] = c.k_linear
    if c.engine == "lammps":  # decomposed over the ranks, in the mesh's box
        from fem_dem.dem.lammps_engine import LammpsDEM

        info = cs.mesh_info(case)
        box = (np.resize(info.lo, 3), np.resize(info.hi, 3))
        dem = LammpsDEM(state, cs.materials(case), box=box, comm=comm, **kw)
    else:
        dem = DEM(state, cs.materials(case), **kw)
    if case.mesh.kind != "gmsh":  # walls where the liquid has walls (symmetry too)
        dim = case.dim
        for k, side, tag, coord in _face_tags(case):
            if case.boundary[tag].type in ("wall", "symmetry"):
                p, n = np.zeros(dim), np.zeros(dim)
                p[k] = coord
                n[k] = 1.0 if side == "lo" else -1.0
                dem.add_wall(p, n)
    f = case.filter
    if f.enabled and f.face_wall:
        p, n = np.zeros(case.dim), np.zeros(case.dim)
        p[0], n[0] = f.x, -1.0
        dem.add_wall(p, n)
    return dem


def build_injectors(case: cs.Case) -> list:
    inj = case.injection
    if not inj.enabled:
        return []
    from fem_dem.coupling.injection import Injector

    return [Injector(cs.injection_parameters(inj))]
