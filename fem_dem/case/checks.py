"""The checks across keys and sections (``check``): geometry, particles, the filter,
time steps, contact costs; each problem names its key and the fix."""

from __future__ import annotations

import dataclasses
import difflib
import math

import numpy as np

from fem_dem import environment
from fem_dem.case.adapters import coupling_values, fluid_parameters, injection_parameters
from fem_dem.case.estimates import (
    MEMORY_PER_DOF,
    MEMORY_PER_RANK,
    estimate_memory,
    fmt_bytes,
    fmt_time,
    injected_count,
    machine_memory,
    particle_count,
    rayleigh,
    step_count,
    substeps,
    velocity_scale,
)
from fem_dem.case.geometry import MeshInfo, behind, mesh_info
from fem_dem.case.particle_file import particle_file_rows
from fem_dem.case.schema import (
    BOX,
    DEM_DEFAULTS,
    Case,
    CouplingSection,
    FilterSection,
    ParticlesSection,
    Problem,
)
from fem_dem.coupling.parameters import CouplingParameters
from fem_dem.dem.state import Material


# ------------------------------------------------------------------------ checks
def _vec(case, key: str, v, problems) -> np.ndarray | None:
    d = case.dim
    if len(v) != d:
        problems.append(
            Problem(key, f"has {len(v)} components but the mesh is {d}D: give {d} numbers")
        )
        return None
    return np.asarray(v, float)


def _box(case, prefix, lo, hi, problems):
    a = _vec(case, f"{prefix}.lo", lo, problems)
    b = _vec(case, f"{prefix}.hi", hi, problems)
    if a is None or b is None:
        return None
    if not np.all(b > a):
        k = int(np.argmax(~(b > a)))
        problems.append(
            Problem(
                f"{prefix}.hi",
                f"must be above {prefix}.lo on every axis (axis {k}: lo {a[k]:g} >= hi "
                f"{b[k]:g}): swap or fix them",
            )
        )
        return None
    return a, b


def _inside(box, info: MeshInfo) -> bool:
    eps = 1e-12 * float(np.max(info.hi - info.lo))
    return bool(np.all(box[0] >= info.lo - eps) and np.all(box[1] <= info.hi + eps))


def lattice_capacity(p: ParticlesSection, lo, hi) -> tuple[int, np.ndarray]:
    """How many particles the lattice of ``p`` fits in [lo, hi], and per axis."""
    d, s = p.diameter, p.spacing * p.diameter
    per = np.floor((np.asarray(hi) - np.asarray(lo) - d * (1 + p.jitter)) / s + 1 + 1e-9)
    per = np.maximum(per, 0).astype(int)
    return int(np.prod(per)), per


def _bears_on(key: str, keys) -> bool:
    """Whether ``key`` is one of ``keys``, a key inside one, or a table holding one."""
    return any(key == k or key.startswith(k + ".") or k.startswith(key + ".") for k in keys)


def _refused(case: Case, *keys) -> bool:
    """Whether ``load`` refused one of ``keys`` (its default stands in): a check that
    needs it is skipped, the refused value is a problem already."""
    return any(_bears_on(r, keys) for r in case.refused)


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
    problems: list[Problem] = []
    info = mesh_info(case)
    if info.error:
        return [Problem("mesh.file", info.error)]
    m = case.mesh
    # the mesh's extent and cells are its keys' (not defaults standing in for refused ones)
    geo = not _refused(case, "mesh")
    if m.kind in BOX:
        nd = info.dim
        for key in ("lo", "hi", "cells"):
            if len(getattr(m, key)) != nd and not _refused(case, "mesh.kind", f"mesh.{key}"):
                problems.append(
                    Problem(f"mesh.{key}", f"needs {nd} components for a {m.kind} ({nd}D)")
                )
        if (
            not problems
            and not _refused(case, "mesh.lo", "mesh.hi")
            and not np.all(np.array(m.hi, float) > np.array(m.lo, float))
        ):
            problems.append(Problem("mesh.hi", "must be above mesh.lo on every axis"))
    if (
        m.kind == "filter_channel"
        and m.h_filter > m.h_coarse
        and not _refused(case, "mesh.h_filter", "mesh.h_coarse")
    ):
        problems.append(
            Problem(
                "mesh.h_filter",
                f"({m.h_filter:g} m) must not exceed mesh.h_coarse ({m.h_coarse:g} m)",
            )
        )
    if (
        m.kind == "filter_channel"
        and m.h_band >= m.h_filter
        and not _refused(case, "mesh.h_band", "mesh.h_filter")
    ):
        problems.append(
            Problem(
                "mesh.h_band",
                f"({m.h_band:g} m) is not below mesh.h_filter ({m.h_filter:g} m): it would "
                "change nothing; make it smaller, or remove it",
            )
        )
    if problems:
        return problems
    # boundary: every tag a condition, no unknown tag (the tags of the mesh given)
    if not _refused(case, "mesh.kind", "mesh.file"):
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
            if tag not in case.boundary and not _refused(case, f"boundary.{tag}"):
                problems.append(
                    Problem(
                        f"boundary.{tag}",
                        f"the mesh's boundary tag {tag!r} has no condition: "
                        f'add {tag} = {{ type = "wall" }} (or inlet, outlet, symmetry)',
                    )
                )
        if not problems:
            problems += _check_flow(case)
    if geo:
        problems += _check_memory(case, info)
    # fluid parameters (FluidParameters.validate has the last word)
    # filter
    f = case.filter
    band = not _refused(case, "filter.enabled", "filter.x", "filter.thickness")
    # the filter's particle wall: its face, normal upstream (fem_dem.run.build_dem)
    face = f.enabled and f.face_wall and band and not _refused(case, "filter.face_wall")
    if m.kind == "filter_channel" and not f.enabled and geo and band:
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
    if f.enabled and geo and band:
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
        elif not _refused(case, "filter.probe_distance", "filter.probe_behind"):
            x0, x1 = (info.lo[0], info.hi[0]) if m.kind != "filter_channel" else (0, m.length)
            if f.probe_distance >= f.x - x0:
                problems.append(
                    Problem(
                        "filter.probe_distance",
                        f"({f.probe_distance:g} m) puts the upstream pressure section "
                        f"before the inlet (the band's face is {f.x - x0:g} m from it): "
                        "make it smaller",
                    )
                )
            if behind(f) >= x1 - f.x - f.thickness:
                key = "filter.probe_behind" if f.probe_behind else "filter.probe_distance"
                problems.append(
                    Problem(
                        key,
                        f"({behind(f):g} m) puts the downstream pressure section behind "
                        f"the outlet (the band ends {x1 - f.x - f.thickness:g} m before "
                        "it): make it smaller"
                        + ("" if f.probe_behind else ", or give filter.probe_behind"),
                    )
                )
        if m.kind in BOX and f.thickness < (info.hi[0] - info.lo[0]) / m.cells[0]:
            problems.append(
                Problem(
                    "filter.thickness",
                    f"({f.thickness:g} m) is thinner than a cell "
                    f"({(info.hi[0] - info.lo[0]) / m.cells[0]:g} m): no cell would be in "
                    "the band; refine mesh.cells or thicken the band",
                )
            )

    def behind_face(key: str, box, what: str, d_max: float) -> None:
        """A region must leave room for a particle upstream of the filter's face wall."""
        if not face or _overlaps_band(box, f):  # (overlapping the band: a problem already)
            return
        room = min(box[1][0], f.x) - box[0][0]
        if room >= d_max:
            return
        where = "lies behind" if room <= 0 else "leaves no room for a particle before"
        problems.append(
            Problem(
                key,
                f"{what} {_fmt_box(box)} {where} the filter's particle wall (filter.face_wall: "
                f"the band's face x = {f.x:g} m stops the particles; they stay upstream of "
                f"it): no particle of {d_max:g} m could be placed there. Move the region "
                f"upstream, x from lo to at most {f.x:g} m and at least {d_max:g} m wide "
                "(or set filter.face_wall = false)",
            )
        )

    # materials
    nmat = len(case.contacts.material)
    # particles
    p = case.particles
    diameters, densities, mats = [], [], []
    d_small = []  # the smallest diameter of each kind (the non-smooth tolerance's unit)

    def material(section, index):  # a material index past the [[contacts.material]] list
        if index >= nmat and not _refused(case, f"{section}.material", "contacts.material"):
            problems.append(
                Problem(
                    f"{section}.material",
                    f"is {index} but there are {nmat} [[contacts.material]] (indices from 0)",
                )
            )

    if p.kind != "none":
        diameters.append(p.diameter)
        densities.append(p.density)
        mats.append(p.material)
        material("particles", p.material)
        if p.kind == "lattice":
            d_small.append(p.diameter)
    if ("particles.gravity" in case.given or case.dim == 2) and not _refused(
        case, "particles.gravity"
    ):
        _vec(case, "particles.gravity", p.gravity, problems)
    if p.kind == "lattice" and not _refused(case, "particles.lo", "particles.hi"):
        box = _box(case, "particles", p.lo, p.hi, problems)
        if box is not None:
            if geo and not _inside(box, info):
                problems.append(
                    Problem(
                        "particles.lo",
                        f"the region {_fmt_box(box)} reaches outside the "
                        f"fluid {_fmt_box((info.lo, info.hi))}: move it inside",
                    )
                )
            if f.enabled and band and _overlaps_band(box, f):
                problems.append(
                    Problem(
                        "particles.lo",
                        f"the region {_fmt_box(box)} overlaps the filter band "
                        f"x in [{f.x:g}, {f.x + f.thickness:g}] m: move it upstream",
                    )
                )
            if not _refused(case, "particles.diameter", "particles.jitter"):
                behind_face("particles.lo", box, "the region", p.diameter * (1 + p.jitter))
            lattice_keys = ("particles.spacing", "particles.jitter", "particles.diameter")
            if p.spacing < 1 + p.jitter and not _refused(case, *lattice_keys):
                problems.append(
                    Problem(
                        "particles.spacing",
                        f"({p.spacing:g} diameters) must be at least "
                        f"1 + jitter = {1 + p.jitter:g}, or neighbours overlap",
                    )
                )
            cap, per = lattice_capacity(p, *box)
            if p.count > cap and not _refused(case, "particles.count", *lattice_keys):
                problems.append(
                    Problem(
                        "particles.count",
                        f"{p.count} particles of {p.diameter:g} m do not "
                        f"fit the region {_fmt_box(box)} (at most {cap} = "
                        f"{' x '.join(map(str, per))} at spacing {p.spacing:g} d): enlarge "
                        "the region, or lower count, diameter or spacing",
                    )
                )
    elif p.kind == "file" and not _refused(case, "particles.file"):
        _check_particle_file(case, info, face, geo, problems, diameters, d_small)
    # injection
    inj = case.injection
    if inj.enabled:
        diameters.append(inj.diameter)
        densities.append(inj.density)
        mats.append(inj.material)
        d_small.append(inj.diameter * (1 - inj.diameter_spread))
        material("injection", inj.material)
        box = None
        if not _refused(case, "injection.lo", "injection.hi"):
            box = _box(case, "injection", inj.lo, inj.hi, problems)
        if not isinstance(inj.velocity, str) and not _refused(case, "injection.velocity"):
            _vec(case, "injection.velocity", inj.velocity, problems)
        size_keys = ("injection.diameter", "injection.diameter_spread")
        if box is not None:
            if geo and not _inside(box, info):
                problems.append(
                    Problem(
                        "injection.lo",
                        f"the injection region {_fmt_box(box)} reaches "
                        f"outside the fluid {_fmt_box((info.lo, info.hi))}: move it inside",
                    )
                )
            if f.enabled and band and _overlaps_band(box, f):
                problems.append(
                    Problem(
                        "injection.hi",
                        f"the injection region {_fmt_box(box)} overlaps the "
                        f"filter band x in [{f.x:g}, {f.x + f.thickness:g}] m: keep it "
                        "upstream of the filter",
                    )
                )
            d_max = inj.diameter * (1 + inj.diameter_spread)
            size = box[1] - box[0]
            if _refused(case, *size_keys):
                pass
            elif np.any(size < d_max):
                problems.append(
                    Problem(
                        "injection.diameter",
                        f"particles of {inj.diameter:g} m do not fit "
                        f"the injection region {_fmt_box(box)} (size "
                        f"{', '.join(f'{s:g}' for s in size)} m): enlarge it or use smaller "
                        "particles",
                    )
                )
            else:
                behind_face("injection.lo", box, "the injection region", d_max)
                # one step's batch must fit loosely (area/volume fraction 0.3)
                vol = float(np.prod(size))
                vp = (math.pi / 4 if case.dim == 2 else math.pi / 6) * inj.diameter**case.dim
                per_step = max(1, math.ceil(inj.rate * case.time.dt))
                if per_step * vp > 0.3 * vol and not _refused(case, "injection.rate", "time.dt"):
                    problems.append(
                        Problem(
                            "injection.rate",
                            f"{per_step} particles per step of "
                            f"{inj.diameter:g} m do not fit the injection region "
                            f"{_fmt_box(box)} (more than 30 % of its volume): lower the "
                            "rate or enlarge the region",
                        )
                    )
        if (
            box is not None
            and not _refused(case, "injection")
            and not any(q.key.startswith("injection.") for q in problems)
        ):
            try:
                injection_parameters(inj)
            except ValueError as e:
                problems.append(
                    Problem("injection", str(e).replace("InjectionParameters.", "injection."))
                )
        timing = ("injection.t_start", "injection.rate", "injection.count", "time")
        if inj.t_start >= case.time.t_end and not _refused(case, "injection.t_start", "time.t_end"):
            problems.append(
                Problem(
                    "injection.t_start",
                    f"({inj.t_start:g} s) is not before time.t_end "
                    f"({case.time.t_end:g} s): nothing would be injected",
                )
            )
        elif (
            injected_count(case) == 0
            and case.time.t_end > case.time.dt  # (else a problem of its own)
            and not _refused(case, *timing)
        ):
            t_last = (step_count(case) - 1) * case.time.dt
            problems.append(
                Problem(
                    "injection.rate",
                    f"({inj.rate:g} particles/s) injects nothing by time.t_end: the first "
                    f"particle is due at t_start + 1/rate = {inj.t_start + 1 / inj.rate:.6g} s, "
                    f"after the last step's start ({t_last:.6g} s). Raise the rate, start "
                    "earlier (injection.t_start) or run longer (time.t_end)",
                )
            )
    # contacts
    c = case.contacts
    if c.model == "linear" and not c.k_linear > 0 and not _refused(case, "contacts.k_linear"):
        problems.append(Problem("contacts.k_linear", "the linear model needs k_linear > 0 (N/m)"))
    for i, mat in enumerate(c.material):
        try:
            Material(**dataclasses.asdict(mat)).validate()
        except ValueError as e:
            problems.append(Problem(f"contacts.material.{i}", str(e)))
    # coupling: CouplingParameters' own validation, key by key
    problems += _check_coupling(case.coupling)
    L = case.coupling.smoothing_length
    ext = info.hi - info.lo
    if (
        L > float(ext.min())
        and geo
        and not _refused(case, "coupling.smoothing_length")
        and not any(q.key == "coupling.smoothing_length" for q in problems)
    ):
        k = int(np.argmin(ext))
        usual = f"usually 2 d = {2 * max(diameters):g} m" if diameters else "usually 2 d"
        problems.append(
            Problem(
                "coupling.smoothing_length",
                f"({L:g} m) is larger than the domain's smallest extent ({float(ext[k]):g} m, "
                f"along {'xyz'[k]}): the averaging ball, of that radius, would spread a "
                f"particle over more than the whole domain. Give it in metres, {usual} "
                "(twice the particles' diameter)",
            )
        )
    # fluid: FluidParameters' own validation
    try:
        fluid_parameters(case).validate()
    except ValueError as e:
        problems.append(Problem("fluid", str(e)))
    if (
        case.fluid.scheme == "projection"
        and case.coupling.unresolved_sink == "vans"
        and not _refused(case, "fluid.scheme", "coupling.method", "coupling.unresolved_sink")
    ):
        problems.append(
            Problem(
                "fluid.scheme",
                "the projection scheme is not available for the VANS fluid "
                "(coupling.method = 'vans'): set fluid.scheme = 'coupled'",
            )
        )
    # time: the end a whole number of steps; the step against Rayleigh and CFL
    dt, t_end = case.time.dt, case.time.t_end
    if not _refused(case, "time.dt", "time.t_end"):
        if t_end <= dt:
            problems.append(Problem("time.t_end", f"({t_end:g} s) must exceed time.dt ({dt:g} s)"))
        elif steps_of(t_end, dt) is None:
            n = math.floor(t_end / dt)
            lo_t, hi_t = f"{n * dt:.12g}", f"{(n + 1) * dt:.12g}"
            problems.append(
                Problem(
                    "time.t_end",
                    f"({t_end:.12g} s) is not a whole number of steps of time.dt = {dt:.12g} "
                    f"s ({t_end / dt:.12g} steps): the run would go on to {hi_t} s. Use "
                    f"t_end = {lo_t} or {hi_t} s (the nearest whole numbers of steps, {n} "
                    f"and {n + 1}), or a dt that divides t_end",
                )
            )
    particles_ok = not _refused(case, *_PARTICLE_INPUTS)
    if (
        c.model != "nonsmooth"
        and diameters
        and c.substeps > 0
        and particles_ok
        and not _refused(case, "time.dt", "contacts")
        and not any(q.key.startswith("contacts.material") for q in problems)
    ):
        tr = rayleigh(case, diameters, densities, mats)
        if tr is not None and dt / c.substeps > c.rayleigh_fraction * tr:
            need = math.ceil(dt / (c.rayleigh_fraction * tr))
            problems.append(
                Problem(
                    "contacts.substeps",
                    f"the DEM step dt / substeps = {dt / c.substeps:.3g} s "
                    f"is {dt / c.substeps / tr:.0%} of the Rayleigh time {tr:.3g} s, above "
                    f"contacts.rayleigh_fraction = {c.rayleigh_fraction:g}: soft contacts "
                    f"would not be resolved; use substeps >= {need} (or 0: automatic), a "
                    'smaller E, or model = "nonsmooth"',
                )
            )
    if not _refused(case, "contacts.model"):
        problems += _check_contact_cost(case, info, d_small, geo and particles_ok, problems)
    if not _refused(case, *_CFL_INPUTS) and not any(
        q.key == "fluid" or _bears_on(q.key, _CFL_SPOILERS) for q in problems
    ):
        scale, _ = velocity_scale(case)
        cfl = scale * dt / info.h_min
        dt_cfl = case.time.cfl_max * info.h_min / scale
        if cfl > case.time.cfl_max:
            problems.append(
                Problem(
                    "time.dt",
                    f"CFL = {cfl:.3g} (velocity scale {scale:.3g} m/s x dt "
                    f"{dt:g} s / smallest cell {info.h_min:.3g} m) is above time.cfl_max = "
                    f"{case.time.cfl_max:g}: use dt <= {dt_cfl:.3g} s",
                )
            )
    return problems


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


def _check_particle_file(case, info, face, geo, problems, diameters, d_small) -> None:
    """``particles.file``: readable, of the mesh's dimension, inside the fluid, upstream
    of the filter's particle wall, and no two particles overlapping (more than the DEM
    accepts at the start)."""
    pts, lines, err = particle_file_rows(case)
    if err:
        problems.append(Problem("particles.file", err))
        return
    x, dd = pts[:, :-1], pts[:, -1]
    r = dd / 2
    path = case.resolve(case.particles.file)
    diameters.append(float(dd.min()))
    d_small.append(float(dd.min()))

    def lines_of(idx, k=3) -> str:
        return ", ".join(str(int(lines[i])) for i in idx[:k]) + (", ..." if len(idx) > k else "")

    if geo:
        out = np.flatnonzero(np.any((x - r[:, None] < info.lo) | (x + r[:, None] > info.hi), 1))
        if len(out):
            problems.append(
                Problem(
                    "particles.file",
                    f"{len(out)} particle(s) of {str(path)!r} reach outside the fluid "
                    f"{_fmt_box((info.lo, info.hi))}, line(s) {lines_of(out)} (e.g. line "
                    f"{lines[out[0]]}: centre {x[out[0]].tolist()}, diameter {dd[out[0]]:g} m): "
                    "move them inside in the file",
                )
            )
    tol = float(DEM_DEFAULTS["overlap_tolerance"])  # what the DEM accepts at the start
    f = case.filter
    if face:
        beyond = np.flatnonzero(f.x - x[:, 0] < r * (1 - tol))
        if len(beyond):
            problems.append(
                Problem(
                    "particles.file",
                    f"{len(beyond)} particle(s) of {str(path)!r} are not upstream of the "
                    f"filter's particle wall (filter.face_wall at x = {f.x:g} m: the particles "
                    f"stay before it), line(s) {lines_of(beyond)}: move them upstream in the "
                    "file (x + radius <= the face), or set filter.face_wall = false",
                )
            )
    if len(x) < 2:
        return
    from fem_dem.dem.neighbors import build_pairs

    x3 = np.zeros((len(x), 3))
    x3[:, : x.shape[1]] = x
    pi, pj, _ = build_pairs(x3, r, 0.0, case.dim)
    if not len(pi):
        return
    dist = np.linalg.norm(x3[pj] - x3[pi], axis=1)
    depth = (r[pi] + r[pj] - dist) / np.minimum(r[pi], r[pj])
    bad = np.flatnonzero(depth > tol)
    if not len(bad):
        return
    bad = bad[np.lexsort((pj[bad], pi[bad]))]  # in the file's order
    pairs = "; ".join(
        f"lines {lines[pi[k]]} and {lines[pj[k]]} (overlap {depth[k]:.3g})" for k in bad[:3]
    )
    problems.append(
        Problem(
            "particles.file",
            f"{len(bad)} pair(s) of particles of {str(path)!r} overlap by more than "
            f"{tol:g} of the smaller radius (what the DEM accepts at the start; the "
            f"contacts would push them apart violently): {pairs}"
            f"{'; ...' if len(bad) > 3 else ''}. Move them apart in the file (centres at "
            "least the sum of the radii apart)",
        )
    )


def _check_contact_cost(case: Case, info: MeshInfo, d_small, ok: bool, problems) -> list[Problem]:
    """Non-smooth contacts: a gap tolerance within reach of double precision, and an
    iteration cap that cannot make one step take minutes; soft contacts: sub-steps that
    cannot either."""
    out = []
    c = case.contacts
    if c.model == "nonsmooth" and ok and d_small and not _refused(case, "contacts.tol"):
        d_min = min(d_small)
        reach = float(np.max(np.abs(np.concatenate([info.lo, info.hi]))))
        eps = float(np.finfo(float).eps)
        tol_min = TOL_SAFETY * eps * reach / d_min
        if c.tol < tol_min:
            out.append(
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
    if _refused(case, *count_keys) or any(
        q.key == "particles.file" or q.key.startswith("contacts.material") for q in problems
    ):
        return out
    n = particle_count(case)
    if not n:
        return out
    if c.model == "nonsmooth":
        nsub = c.substeps if c.substeps > 0 else 1
        sweeps = float(c.max_iterations) * n * nsub
        if sweeps > MAX_SWEEPS:
            cap = max(1, int(MAX_SWEEPS // (n * nsub)))
            out.append(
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
    elif ok and not _refused(case, "time.dt"):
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
            out.append(
                Problem(
                    key,
                    f"soft contacts take {nsub} DEM steps per fluid step for {n} particles: "
                    f"{work:.2g} particle-steps, about {fmt_time(3e-7 * work)} per fluid step "
                    f"at ~0.3 us each; the bound is {MAX_PARTICLE_STEPS:.0e} (about a minute "
                    f'per step): {fix}, or model = "nonsmooth"',
                )
            )
    return out


def _check_coupling(cs: CouplingSection) -> list[Problem]:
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


def _overlaps_band(box, f: FilterSection) -> bool:
    return bool(box[0][0] < f.x + f.thickness and box[1][0] > f.x)


def _fmt_box(box) -> str:
    lo, hi = box
    return f"[{', '.join(f'{v:g}' for v in lo)}] - [{', '.join(f'{v:g}' for v in hi)}] m"


# the columns of a particle file, by header name (any order, any case)
