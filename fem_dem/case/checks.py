"""The checks across keys and sections (``check``): geometry, particles, the filter,
time steps, contact costs; each problem names its key and the fix. The checks of the
particles and the injection are in ``particle_checks``, what the checks share in
``check_context``."""

from __future__ import annotations

import dataclasses
import difflib
import importlib.util
import math

import numpy as np

from fem_dem import environment
from fem_dem.case.adapters import coupling_values, fluid_parameters
from fem_dem.case.check_context import CheckContext, bears_on, refused
from fem_dem.case.estimates import (
    MEMORY_PER_DOF,
    MEMORY_PER_RANK,
    estimate_memory,
    fmt_bytes,
    fmt_time,
    machine_memory,
    particle_count,
    rayleigh,
    substeps,
    velocity_scale,
)
from fem_dem.case.geometry import MeshInfo, behind, mesh_info
from fem_dem.case.heat_checks import check_heat
from fem_dem.case.particle_checks import check_injection, check_particles
from fem_dem.case.particle_checks import lattice_capacity as lattice_capacity  # re-exported
from fem_dem.case.schema import BOX, DEM_DEFAULTS, Case, CouplingSection, Problem
from fem_dem.coupling.parameters import CouplingParameters
from fem_dem.dem.state import Material

# the inputs of the CFL estimate: velocity scale (inflow, settling, injection), smallest
# cell, dt and its limit
_CFL_INPUTS = (
    "mesh",
    "boundary",
    "fluid.density",
    "fluid.viscosity",
    "particles.kind",
    "particles.diameter",
    "particles.density",
    "particles.file",
    "particles.gravity",
    "injection.enabled",
    "injection.diameter",
    "injection.density",
    "injection.velocity",
    "coupling.drag_law",
    "time.dt",
    "time.cfl_max",
)
# problems of check() that leave one of those unusable
_CFL_SPOILERS = (
    "particles.file",
    "particles.gravity",
    "injection.velocity",
    "coupling.drag_law",
)
# the particles' sizes, densities and materials (Rayleigh time, smallest diameter)
_PARTICLE_INPUTS = (
    "particles.kind",
    "particles.diameter",
    "particles.density",
    "particles.material",
    "particles.file",
    "injection.enabled",
    "injection.diameter",
    "injection.diameter_spread",
    "injection.density",
    "injection.material",
)
# contacts.tol: the smallest gap tolerance is this many times the round-off of a position
# (machine epsilon x the largest coordinate of the domain), in smallest diameters
TOL_SAFETY = 100.0
# the cost of one fluid step's contacts: a non-smooth step that runs to its iteration cap
# costs about 50 ns per particle and sweep (its few contacts and walls, and the residual,
# on one core), a soft DEM step about 0.3 us per particle (estimate_wall_time). Above
# these many particle-sweeps (cap x particles x DEM steps) or particle-steps (particles x
# DEM steps) per fluid step, about a minute each, the cap or the sub-steps are refused.
# The shipped cases: at most 1000 x 200 sweeps (settling_box), 81 x 59 soft steps.
MAX_SWEEPS = 1e9
MAX_PARTICLE_STEPS = 2e8


def steps_of(t_end: float, dt: float) -> int | None:
    """The number of steps of ``dt`` that make ``t_end`` (to round-off: within 1e-9 of a
    step), or None if it is not a whole number of steps."""
    n = round(t_end / dt)
    tol = max(1e-9 * dt, 8 * np.finfo(float).eps * t_end)
    return n if n >= 1 and abs(t_end - n * dt) <= tol else None


def check(case: Case) -> list[Problem]:
    """The checks across keys and sections (a loaded case's keys are already typed and
    bounded): geometry, boundary tags, particles in their regions (a particle file's
    overlaps), materials, drag law, the end time a whole number of steps, the time step
    against the Rayleigh time and the CFL limit, the non-smooth solver's tolerance and
    iteration cap. A check that needs a value ``load`` refused is skipped (that value
    is a problem already; its default stands in). Returns every problem."""
    info = mesh_info(case)
    if info.error:
        return [Problem("mesh.file", info.error)]
    ctx = CheckContext.of(case, info)
    _check_mesh(ctx)
    if ctx.problems:  # the other checks need the mesh
        return ctx.problems
    _check_boundary(ctx)
    if ctx.geo:
        ctx.problems += _check_memory(case, info)
    _check_filter(ctx)
    check_particles(ctx)
    check_injection(ctx)
    _check_contacts(ctx)
    _check_coupling(ctx)
    check_heat(ctx, _largest_diameter(ctx))
    _check_fluid(ctx)
    _check_end_time(ctx)
    _check_rayleigh(ctx)
    _check_contact_cost(ctx)
    _check_cfl(ctx)
    return ctx.problems


def _check_mesh(ctx: CheckContext) -> None:
    """The box's vectors of the mesh's dimension, hi above lo; the filter channel's cell
    sizes in order."""
    case, info = ctx.case, ctx.info
    problems = ctx.problems
    m = case.mesh
    if m.kind in BOX:
        nd = info.dim
        for key in ("lo", "hi", "cells"):
            if len(getattr(m, key)) != nd and not refused(case, "mesh.kind", f"mesh.{key}"):
                problems.append(
                    Problem(f"mesh.{key}", f"needs {nd} components for a {m.kind} ({nd}D)")
                )
        if (
            not problems
            and not refused(case, "mesh.lo", "mesh.hi")
            and not np.all(np.array(m.hi, float) > np.array(m.lo, float))
        ):
            problems.append(Problem("mesh.hi", "must be above mesh.lo on every axis"))
    if (
        m.kind == "filter_channel"
        and m.h_filter > m.h_coarse
        and not refused(case, "mesh.h_filter", "mesh.h_coarse")
    ):
        problems.append(
            Problem(
                "mesh.h_filter",
                f"({m.h_filter:g} m) must not exceed mesh.h_coarse ({m.h_coarse:g} m)",
            )
        )
    if m.kind == "filter_channel" and m.half_depth and m.depth == 0:
        problems.append(
            Problem(
                "mesh.half_depth",
                "needs a 3D channel: give mesh.depth (e.g. the rig's 0.0314 m), or "
                "remove half_depth",
            )
        )
    if (
        m.kind == "filter_channel"
        and m.h_band >= m.h_filter
        and not refused(case, "mesh.h_band", "mesh.h_filter")
    ):
        problems.append(
            Problem(
                "mesh.h_band",
                f"({m.h_band:g} m) is not below mesh.h_filter ({m.h_filter:g} m): it would "
                "change nothing; make it smaller, or remove it",
            )
        )


def _check_boundary(ctx: CheckContext) -> None:
    """Every tag of the mesh a condition, no unknown tag; then the flow (``_check_flow``)."""
    case, info = ctx.case, ctx.info
    if refused(case, "mesh.kind", "mesh.file"):
        return  # the tags of another mesh than the case's
    problems = []
    for tag in case.boundary:
        if tag not in info.tags:
            near = difflib.get_close_matches(tag, info.tags, 1, 0.5)
            hint = f"did you mean '{near[0]}'? " if near else ""
            problems.append(
                Problem(
                    f"boundary.{tag}",
                    f"the mesh has no boundary tag {tag!r}; {hint}its "
                    f"tags: {', '.join(info.tags)}",
                )
            )
    for tag in info.tags:
        if tag not in case.boundary and not refused(case, f"boundary.{tag}"):
            problems.append(
                Problem(
                    f"boundary.{tag}",
                    f"the mesh's boundary tag {tag!r} has no condition: "
                    f'add {tag} = {{ type = "wall" }} (or inlet, outlet, symmetry)',
                )
            )
    if not problems:
        problems += _check_flow(case)
    ctx.problems += problems


def _check_filter(ctx: CheckContext) -> None:
    """The filter band inside the channel (a filter_channel's even with the filter
    disabled: its mesh is built around it), its pressure sections (``_check_probes``),
    at least a cell thick."""
    case, info, problems = ctx.case, ctx.info, ctx.problems
    m, f = case.mesh, case.filter
    if m.kind == "filter_channel" and not f.enabled and ctx.geo and ctx.band:
        if not (0 < f.x and f.x + f.thickness < m.length):
            section = any(k.startswith("filter.") for k in case.given)
            problems.append(
                Problem(
                    "filter.x" if section else "mesh.kind",
                    "the filter_channel mesh is built around the [filter] band (its fine "
                    "cells about it), even with no filter, and "
                    + (
                        f"the band [{f.x:g}, {f.x + f.thickness:g}] m lies"
                        if section
                        else "the case has no [filter]: the band falls back to the default "
                        f"x = {f.x:g} m, which lies"
                    )
                    + f" outside the {m.length:g} m channel. "
                    + ("Move filter.x" if section else "Add a [filter] section with x")
                    + " inside the channel (enabled = false: the band is plain liquid), or "
                    'use mesh.kind = "rectangle" (with lo, hi, cells)',
                )
            )
    if not (f.enabled and ctx.geo and ctx.band):
        return
    if m.kind == "filter_channel":
        ok = 0 < f.x and f.x + f.thickness < m.length
    else:
        ok = info.lo[0] < f.x and f.x + f.thickness < info.hi[0]
    if not ok:
        problems.append(
            Problem(
                "filter.x",
                f"the band [{f.x:g}, {f.x + f.thickness:g}] m lies outside "
                f"the channel (x from {info.lo[0]:g} to {info.hi[0]:g} m): move it inside "
                "or set filter.enabled = false",
            )
        )
    elif not refused(case, "filter.probe_distance", "filter.probe_behind"):
        _check_probes(ctx)
    if m.kind in BOX and f.thickness < (info.hi[0] - info.lo[0]) / m.cells[0]:
        problems.append(
            Problem(
                "filter.thickness",
                f"({f.thickness:g} m) is thinner than a cell "
                f"({(info.hi[0] - info.lo[0]) / m.cells[0]:g} m): no cell would be in "
                "the band; refine mesh.cells or thicken the band",
            )
        )


def _check_probes(ctx: CheckContext) -> None:
    """The pressure sections about the filter band inside the channel."""
    case, info = ctx.case, ctx.info
    m, f = case.mesh, case.filter
    x0, x1 = (info.lo[0], info.hi[0]) if m.kind != "filter_channel" else (0, m.length)
    if f.probe_distance >= f.x - x0:
        ctx.problems.append(
            Problem(
                "filter.probe_distance",
                f"({f.probe_distance:g} m) puts the upstream pressure section "
                f"before the inlet (the band's face is {f.x - x0:g} m from it): "
                "make it smaller",
            )
        )
    if behind(f) >= x1 - f.x - f.thickness:
        key = "filter.probe_behind" if f.probe_behind else "filter.probe_distance"
        ctx.problems.append(
            Problem(
                key,
                f"({behind(f):g} m) puts the downstream pressure section behind "
                f"the outlet (the band ends {x1 - f.x - f.thickness:g} m before "
                "it): make it smaller"
                + ("" if f.probe_behind else ", or give filter.probe_behind"),
            )
        )


def _check_contacts(ctx: CheckContext) -> None:
    """The linear model's stiffness; each material's own validation (``Material``)."""
    case = ctx.case
    c = case.contacts
    if c.model == "linear" and not c.k_linear > 0 and not refused(case, "contacts.k_linear"):
        ctx.problems.append(
            Problem("contacts.k_linear", "the linear model needs k_linear > 0 (N/m)")
        )
    for i, mat in enumerate(c.material):
        try:
            Material(**dataclasses.asdict(mat)).validate()
        except ValueError as e:
            ctx.problems.append(Problem(f"contacts.material.{i}", str(e)))
    if c.engine == "lammps" and not refused(case, "contacts.engine"):
        ctx.problems += _lammps_problems(case)


def _lammps_problems(case) -> list[Problem]:
    """What the LAMMPS engine does not carry (``fem_dem.dem.lammps_engine``), and LAMMPS
    not installed."""
    c, out = case.contacts, []

    def no(why: str, fix: str) -> None:
        out.append(Problem("contacts.engine", f"lammps: {why}; {fix}"))

    if importlib.util.find_spec("lammps") is None:
        no(
            "LAMMPS's Python module is not installed",
            "install the Debian 13 package python3-lammps (tools/run provides it), or use "
            "engine = 'numba'",
        )
    if case.dim == 2:
        no("2D disks need the numba engine's bead-row contact law", "use engine = 'numba'")
    if c.model == "nonsmooth":
        no("non-smooth contacts are the numba engine's only", "use engine = 'numba'")
    unsteady = sorted({"virtual_mass", "basset"} & set(case.coupling.forces))
    if unsteady:
        no(
            f"coupling.forces {unsteady} act through an added mass the LAMMPS engine does "
            "not carry",
            "use engine = 'numba' or leave them out",
        )
    if not c.rotation and any(m.rolling_friction > 0 for m in c.material):
        no("rolling resistance needs rotation", "set rotation = true or rolling_friction = 0")
    return out


# the largest d/h of an unresolved particle with point forces (no smoothing length)
# above which the added mass is refused: the particle's own point force then disturbs
# the liquid's acceleration at its centre as much as the liquid drives it. Measured on
# demos/cases/filter_small.toml (its unresolved particles reach d/h <= 2 at the
# filter), with the added mass: beads reaching d/h 0.8 ran, 1.5 and 2 blew up within
# 0.09 s (and ran with a smoothing length of 2 d); the history force alone ran at 1.5
# and 2.
UNSTEADY_POINT_DH = 1.0


def _check_coupling(ctx: CheckContext) -> None:
    """CouplingParameters' own validation, key by key (``_coupling_problems``); a
    smoothing length within the domain; the added mass with point forces only where the
    unresolved particles stay small against the cells."""
    case, info, problems = ctx.case, ctx.info, ctx.problems
    problems += _coupling_problems(case.coupling)
    c = case.coupling
    if (
        "virtual_mass" in c.forces
        and c.unresolved_sink == "drag"
        and c.method == "brinkman"
        and c.smoothing_length == 0
        and _largest_diameter(ctx) > 0
        and ctx.geo
        and not refused(case, "coupling.forces", "coupling.resolved_ratio")
    ):
        # the largest d/h an unresolved particle reaches: up to the resolved threshold
        d_max = _largest_diameter(ctx)
        dh = min(d_max / info.h_min, c.resolved_ratio)
        if dh > UNSTEADY_POINT_DH:
            problems.append(
                Problem(
                    "coupling.forces",
                    "virtual_mass reads the liquid's acceleration at the particle's "
                    "centre, and with point forces the particle's own force disturbs it: "
                    f"unresolved particles here reach d/h = {dh:.3g} (above "
                    f"{UNSTEADY_POINT_DH:g}, where they blew up on a test case). Give "
                    f"coupling.smoothing_length (about 2 d = {2 * d_max:g} m), "
                    "or keep d/h small, or leave these forces out",
                )
            )
    L = case.coupling.smoothing_length
    ext = info.hi - info.lo
    if (
        L > float(ext.min())
        and ctx.geo
        and not refused(case, "coupling.smoothing_length")
        and not any(q.key == "coupling.smoothing_length" for q in problems)
    ):
        k = int(np.argmin(ext))
        d = ctx.diameters
        usual = f"usually 2 d = {2 * max(d):g} m" if d else "usually 2 d"
        problems.append(
            Problem(
                "coupling.smoothing_length",
                f"({L:g} m) is larger than the domain's smallest extent ({float(ext[k]):g} m, "
                f"along {'xyz'[k]}): the averaging ball, of that radius, would spread a "
                f"particle over more than the whole domain. Give it in metres, {usual} "
                "(twice the particles' diameter)",
            )
        )


def _largest_diameter(ctx: CheckContext) -> float:
    """The largest particle diameter of the case: the injection's with its spread, the
    lattice's, a particle file's largest (0 without particles)."""
    case = ctx.case
    ds = [0.0]
    inj = case.injection
    if inj.enabled:
        ds.append(inj.diameter * (1.0 + inj.diameter_spread))
    p = case.particles
    if p.kind == "lattice":
        ds.append(p.diameter)
    elif p.kind == "file":
        from fem_dem.case.particle_file import read_particle_file

        pts, err = read_particle_file(case)
        if not err and len(pts):
            ds.append(float(pts[:, -1].max()))
    return max(ds)


def _check_fluid(ctx: CheckContext) -> None:
    """FluidParameters' own validation."""
    try:
        fluid_parameters(ctx.case).validate()
    except ValueError as e:
        ctx.problems.append(Problem("fluid", str(e)))


def _check_end_time(ctx: CheckContext) -> None:
    """time.t_end after time.dt, a whole number of steps."""
    case = ctx.case
    dt, t_end = case.time.dt, case.time.t_end
    if refused(case, "time.dt", "time.t_end"):
        return
    if t_end <= dt:
        ctx.problems.append(Problem("time.t_end", f"({t_end:g} s) must exceed time.dt ({dt:g} s)"))
    elif steps_of(t_end, dt) is None:
        n = math.floor(t_end / dt)
        lo_t, hi_t = f"{n * dt:.12g}", f"{(n + 1) * dt:.12g}"
        ctx.problems.append(
            Problem(
                "time.t_end",
                f"({t_end:.12g} s) is not a whole number of steps of time.dt = {dt:.12g} "
                f"s ({t_end / dt:.12g} steps): the run would go on to {hi_t} s. Use "
                f"t_end = {lo_t} or {hi_t} s (the nearest whole numbers of steps, {n} "
                f"and {n + 1}), or a dt that divides t_end",
            )
        )


def _check_rayleigh(ctx: CheckContext) -> None:
    """Soft contacts with fixed sub-steps: the DEM step within rayleigh_fraction of the
    Rayleigh time."""
    case = ctx.case
    c, dt = case.contacts, case.time.dt
    if not (
        c.model != "nonsmooth"
        and ctx.diameters
        and c.substeps > 0
        and not refused(case, *_PARTICLE_INPUTS)
        and not refused(case, "time.dt", "contacts")
        and not any(q.key.startswith("contacts.material") for q in ctx.problems)
    ):
        return
    tr = rayleigh(case, ctx.diameters, ctx.densities, ctx.mats)
    if tr is not None and dt / c.substeps > c.rayleigh_fraction * tr:
        need = math.ceil(dt / (c.rayleigh_fraction * tr))
        ctx.problems.append(
            Problem(
                "contacts.substeps",
                f"the DEM step dt / substeps = {dt / c.substeps:.3g} s "
                f"is {dt / c.substeps / tr:.0%} of the Rayleigh time {tr:.3g} s, above "
                f"contacts.rayleigh_fraction = {c.rayleigh_fraction:g}: soft contacts "
                f"would not be resolved; use substeps >= {need} (or 0: automatic), a "
                'smaller E, or model = "nonsmooth"',
            )
        )


def _check_cfl(ctx: CheckContext) -> None:
    """time.dt within the CFL limit time.cfl_max (velocity scale x dt / smallest cell)."""
    case, info = ctx.case, ctx.info
    if refused(case, *_CFL_INPUTS) or any(
        q.key == "fluid" or bears_on(q.key, _CFL_SPOILERS) for q in ctx.problems
    ):
        return
    dt = case.time.dt
    scale, _ = velocity_scale(case)
    cfl = scale * dt / info.h_min
    dt_cfl = case.time.cfl_max * info.h_min / scale
    if cfl > case.time.cfl_max:
        ctx.problems.append(
            Problem(
                "time.dt",
                f"CFL = {cfl:.3g} (velocity scale {scale:.3g} m/s x dt "
                f"{dt:g} s / smallest cell {info.h_min:.3g} m) is above time.cfl_max = "
                f"{case.time.cfl_max:g}: use dt <= {dt_cfl:.3g} s",
            )
        )


def _check_flow(case: Case) -> list[Problem]:
    """Where the liquid comes in it must go out (it is incompressible): an inlet needs an
    outlet; on the built-in meshes an inlet on their sides (the 'wall' tag, parallel to
    the inflow along +x) lets nothing in."""
    out = []
    bcs = case.boundary
    tags = [r for r in case.refused if r == "boundary" or r.startswith("boundary.")]
    if any(r.count(".") <= 1 or r.endswith(".type") for r in tags):
        return out  # a boundary condition refused: its type is unknown
    inlets = [t for t, bc in bcs.items() if bc.type == "inlet"]
    builtin = case.mesh.kind != "gmsh"
    if builtin and "wall" in inlets:
        sides = "y = const" if case.dim == 2 else "y and z = const"
        out.append(
            Problem(
                "boundary.wall",
                f"is an inlet, but the built-in {case.mesh.kind} mesh's 'wall' tag is its "
                f"sides ({sides}), parallel to the inflow, which is along +x: no liquid "
                "would flow in through them (they would be walls sliding along +x, and with "
                "exact_flow_rate the run stops on a division by their zero flux). The inflow "
                "comes in through the 'inlet' tag (x = min): make wall = "
                '{ type = "wall" }, or use a gmsh mesh with an inlet where you want it',
            )
        )
    if not inlets or any(bc.type == "outlet" for bc in bcs.values()):
        return out
    names = ", ".join(f"boundary.{t}" for t in inlets)
    others = ", ".join(f"boundary.{t} ({bc.type})" for t, bc in bcs.items() if bc.type != "inlet")
    against = ""
    if builtin and "outlet" in inlets and "inlet" in inlets:
        against = " boundary.outlet, the channel's x = max end, is an inlet too: " + (
            "its flux is rescaled to flow in (exact_flow_rate), so it pushes along -x "
            "against boundary.inlet's inflow."
            if bcs["outlet"].exact_flow_rate
            else "with exact_flow_rate = false its velocity along +x forces an outflow "
            "there, which would have to match the inflow exactly; an outlet takes what comes."
        )
    fix = "outlet" if builtin and "outlet" in bcs else "<tag>"
    out.append(
        Problem(
            "boundary",
            f"liquid comes in through {names} (type inlet) and no boundary is an outlet "
            f"(the others: {others or 'none'}): the velocity is prescribed all around, so "
            f"the incompressible liquid that comes in has nowhere to go, and the flow has "
            f"no solution.{against} Make the boundary where it leaves an outlet: "
            f'{fix} = {{ type = "outlet" }}',
        )
    )
    return out


def _check_memory(case: Case, info: MeshInfo) -> list[Problem]:
    """The mesh must fit this machine's memory: refused if even the least memory its
    dofs need (``estimate_memory``, a lower bound) exceeds MemTotal."""
    total = machine_memory()
    ranks = environment.launched_size()
    need, dofs = estimate_memory(case, ranks)
    if total is None or need <= total:
        return []
    m = case.mesh
    ext = info.hi - info.lo
    size = " x ".join(f"{e:g}" for e in ext) + " m"
    if m.kind == "filter_channel":
        key, cells = (
            "mesh.length",
            (
                f"a {size} channel (mesh.length, mesh.height) with cells of "
                f"{info.h_min:g} to {m.h_coarse:g} m (mesh.h_filter, mesh.h_band, mesh.h_coarse)"
            ),
        )
    elif m.kind in BOX:
        key, cells = (
            "mesh.cells",
            (
                f"a {size} box (mesh.lo, mesh.hi) cut into {' x '.join(map(str, m.cells))} "
                f"(mesh.cells), cells of {info.h_min:g} m"
            ),
        )
    else:
        key, cells = "mesh.file", f"the {size} mesh of {m.file!r} with {info.cells} cells"
    cause = (
        "lengths in millimetres typed as metres (the domain is "
        f"{float(ext.max()):g} m long: 0.001 times that?) or cells far too small"
        if ext.max() > 1.0
        else "cells far too small for the domain"
    )
    on = f" on {ranks} ranks" if ranks > 1 else ""
    return [
        Problem(
            key,
            f"the mesh would not fit this machine's memory: ~{dofs} dofs need at least "
            f"{fmt_bytes(need)}{on} ({MEMORY_PER_DOF / 1e3:g} kB per dof, half the least "
            f"measured, + {fmt_bytes(MEMORY_PER_RANK)} per rank), and the machine has "
            f"{fmt_bytes(total)} (MemTotal of /proc/meminfo). It is {cells}: likely "
            f"{cause}. Give the lengths in metres and cells that give at most about "
            f"{int((total - MEMORY_PER_RANK * ranks) / MEMORY_PER_DOF):.3g} dofs",
        )
    ]


def _check_contact_cost(ctx: CheckContext) -> None:
    """Non-smooth contacts: a gap tolerance within reach of double precision, and an
    iteration cap that cannot make one step take minutes; soft contacts: sub-steps that
    cannot either."""
    case, info, d_small = ctx.case, ctx.info, ctx.d_small
    if refused(case, "contacts.model"):
        return
    ok = ctx.geo and not refused(case, *_PARTICLE_INPUTS)
    c = case.contacts
    if c.model == "nonsmooth" and ok and d_small and not refused(case, "contacts.tol"):
        d_min = min(d_small)
        reach = float(np.max(np.abs(np.concatenate([info.lo, info.hi]))))
        eps = float(np.finfo(float).eps)
        tol_min = TOL_SAFETY * eps * reach / d_min
        if c.tol < tol_min:
            ctx.problems.append(
                Problem(
                    "contacts.tol",
                    f"({c.tol:g} smallest diameters, {c.tol * d_min:.3g} m) is below what "
                    "double precision resolves here: the gaps are differences of positions "
                    f"up to {reach:g} m, each rounded to machine epsilon x {reach:g} m = "
                    f"{eps * reach:.2g} m, so a gap tolerance needs at least {TOL_SAFETY:g} "
                    f"times that, {tol_min:.2g} diameters of {d_min:g} m; below it the "
                    "solver never converges and runs to contacts.max_iterations every step. "
                    f"Use tol >= {tol_min:.2g} (the default {DEM_DEFAULTS['tol']:g} is ample)",
                )
            )
    count_keys = ("particles", "injection.enabled", "injection.count", "contacts")
    if refused(case, *count_keys) or any(
        q.key == "particles.file" or q.key.startswith("contacts.material") for q in ctx.problems
    ):
        return
    n = particle_count(case)
    if not n:
        return
    if c.model == "nonsmooth":
        nsub = c.substeps if c.substeps > 0 else 1
        sweeps = float(c.max_iterations) * n * nsub
        if sweeps > MAX_SWEEPS:
            cap = max(1, int(MAX_SWEEPS // (n * nsub)))
            ctx.problems.append(
                Problem(
                    "contacts.max_iterations",
                    f"({c.max_iterations}) lets one fluid step take {c.max_iterations} "
                    f"sweeps x {n} particles x {nsub} DEM step(s) = {sweeps:.2g} particle "
                    f"updates, about {fmt_time(5e-8 * sweeps)} at ~50 ns each, where the "
                    f"solver does not converge; the bound is {MAX_SWEEPS:.0e} (about a "
                    f"minute per step). Use max_iterations <= {cap} (the default "
                    f"{DEM_DEFAULTS['max_iterations']} is what the shipped cases use; the "
                    "solver stops earlier once it reaches contacts.tol)",
                )
            )
    elif ok and not refused(case, "time.dt"):
        nsub = substeps(case)
        work = float(nsub) * n
        if work > MAX_PARTICLE_STEPS:
            most = max(1, int(MAX_PARTICLE_STEPS // n))
            if c.substeps > 0:
                key, fix = "contacts.substeps", f"use substeps <= {most}"
            else:
                key = "contacts.rayleigh_fraction"
                fix = (
                    f"the Rayleigh rule asks for {nsub} sub-steps: a softer material (smaller "
                    "E), a smaller dt or a larger rayleigh_fraction"
                )
            ctx.problems.append(
                Problem(
                    key,
                    f"soft contacts take {nsub} DEM steps per fluid step for {n} particles: "
                    f"{work:.2g} particle-steps, about {fmt_time(3e-7 * work)} per fluid step "
                    f"at ~0.3 us each; the bound is {MAX_PARTICLE_STEPS:.0e} (about a minute "
                    f'per step): {fix}, or model = "nonsmooth"',
                )
            )


def _coupling_problems(cs: CouplingSection) -> list[Problem]:
    """The section as a whole first (keys that only go together, e.g. the vans sink and a
    smoothing length); if it fails, the keys whose default would mend it are named with
    the section's message, else each key that fails alone, else the section."""

    def problem(values):
        try:
            CouplingParameters(**values)
            return None
        except ValueError as e:
            return str(e).replace("CouplingParameters.", "coupling.")

    values = coupling_values(cs)
    whole = problem(values)
    if whole is None:
        return []
    default = dataclasses.asdict(CouplingParameters())
    culprits = [
        k
        for k, v in values.items()
        if v != default[k] and problem({**values, k: default[k]}) is None
    ]
    if culprits:
        return [Problem(f"coupling.{k}", whole) for k in culprits]
    alone = [(k, problem({k: v})) for k, v in values.items()]
    return [Problem(f"coupling.{k}", m) for k, m in alone if m] or [Problem("coupling", whole)]
