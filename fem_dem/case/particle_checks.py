"""The checks of ``check`` on the particles: the [particles] lattice or file and the
[injection] region, inside the fluid, clear of the filter band and upstream of its
particle wall, with their materials; the lattice's capacity (``lattice_capacity``)."""

from __future__ import annotations

import math

import numpy as np

from fem_dem.case.adapters import injection_parameters
from fem_dem.case.check_context import (
    CheckContext,
    fmt_box,
    inside,
    overlaps_band,
    refused,
    region,
    vector,
)
from fem_dem.case.estimates import injected_count, step_count
from fem_dem.case.particle_file import particle_file_rows
from fem_dem.case.schema import DEM_DEFAULTS, ParticlesSection, Problem


def lattice_capacity(p: ParticlesSection, lo, hi) -> tuple[int, np.ndarray]:
    """How many particles the lattice of ``p`` fits in [lo, hi], and per axis."""
    d, s = p.diameter, p.spacing * p.diameter
    per = np.floor((np.asarray(hi) - np.asarray(lo) - d * (1 + p.jitter)) / s + 1 + 1e-9)
    per = np.maximum(per, 0).astype(int)
    return int(np.prod(per)), per


def check_particles(ctx: CheckContext) -> None:
    """[particles]: its material, gravity of the mesh's dimension, and the lattice
    (``_check_lattice``) or the particle file (``_check_particle_file``)."""
    case = ctx.case
    p = case.particles
    if p.kind != "none":
        ctx.diameters.append(p.diameter)
        ctx.densities.append(p.density)
        ctx.mats.append(p.material)
        _check_material(ctx, "particles", p.material)
        if p.kind == "lattice":
            ctx.d_small.append(p.diameter)
    if ("particles.gravity" in case.given or case.dim == 2) and not refused(
        case, "particles.gravity"
    ):
        vector(ctx, "particles.gravity", p.gravity)
    if p.kind == "lattice" and not refused(case, "particles.lo", "particles.hi"):
        box = region(ctx, "particles", p.lo, p.hi)
        if box is not None:
            _check_lattice(ctx, box)
    elif p.kind == "file" and not refused(case, "particles.file"):
        _check_particle_file(ctx)


def check_injection(ctx: CheckContext) -> None:
    """[injection], when enabled: its material, region (``_check_injection_region``),
    velocity, ``InjectionParameters``' own validation, and that it injects something
    before time.t_end."""
    case = ctx.case
    inj = case.injection
    if not inj.enabled:
        return
    ctx.diameters.append(inj.diameter)
    ctx.densities.append(inj.density)
    ctx.mats.append(inj.material)
    ctx.d_small.append(inj.diameter * (1 - inj.diameter_spread))
    _check_material(ctx, "injection", inj.material)
    box = None
    if not refused(case, "injection.lo", "injection.hi"):
        box = region(ctx, "injection", inj.lo, inj.hi)
    if not isinstance(inj.velocity, str) and not refused(case, "injection.velocity"):
        vector(ctx, "injection.velocity", inj.velocity)
    if box is not None:
        _check_injection_region(ctx, box)
    if (
        box is not None
        and not refused(case, "injection")
        and not any(q.key.startswith("injection.") for q in ctx.problems)
    ):
        try:
            injection_parameters(inj)
        except ValueError as e:
            ctx.problems.append(
                Problem("injection", str(e).replace("InjectionParameters.", "injection."))
            )
    _check_injection_timing(ctx)


def _check_material(ctx: CheckContext, section: str, index: int) -> None:
    """A material index within the [[contacts.material]] list."""
    nmat = len(ctx.case.contacts.material)
    if index >= nmat and not refused(ctx.case, f"{section}.material", "contacts.material"):
        ctx.problems.append(
            Problem(
                f"{section}.material",
                f"is {index} but there are {nmat} [[contacts.material]] (indices from 0)",
            )
        )


def _check_region(
    ctx: CheckContext, box, what: str, outside_key: str, band_key: str, fix: str
) -> None:
    """A region (``what``, e.g. "the region") inside the fluid and clear of the filter
    band; ``fix`` says how to clear it."""
    f, info = ctx.case.filter, ctx.info
    if ctx.geo and not inside(box, info):
        ctx.problems.append(
            Problem(
                outside_key,
                f"{what} {fmt_box(box)} reaches outside the fluid "
                f"{fmt_box((info.lo, info.hi))}: move it inside",
            )
        )
    if f.enabled and ctx.band and overlaps_band(box, f):
        ctx.problems.append(
            Problem(
                band_key,
                f"{what} {fmt_box(box)} overlaps the filter band "
                f"x in [{f.x:g}, {f.x + f.thickness:g}] m: {fix}",
            )
        )


def _check_behind_face(ctx: CheckContext, key: str, box, what: str, d_max: float) -> None:
    """A region must leave room for a particle upstream of the filter's face wall."""
    f = ctx.case.filter
    if not ctx.face or overlaps_band(box, f):  # (overlapping the band: a problem already)
        return
    room = min(box[1][0], f.x) - box[0][0]
    if room >= d_max:
        return
    where = "lies behind" if room <= 0 else "leaves no room for a particle before"
    ctx.problems.append(
        Problem(
            key,
            f"{what} {fmt_box(box)} {where} the filter's particle wall (filter.face_wall: "
            f"the band's face x = {f.x:g} m stops the particles; they stay upstream of "
            f"it): no particle of {d_max:g} m could be placed there. Move the region "
            f"upstream, x from lo to at most {f.x:g} m and at least {d_max:g} m wide "
            "(or set filter.face_wall = false)",
        )
    )


def _check_lattice(ctx: CheckContext, box) -> None:
    """The lattice's region ``box`` (inside the fluid, clear of the filter), its
    spacing, and room in it for particles.count."""
    case = ctx.case
    p = case.particles
    _check_region(ctx, box, "the region", "particles.lo", "particles.lo", "move it upstream")
    if not refused(case, "particles.diameter", "particles.jitter"):
        _check_behind_face(ctx, "particles.lo", box, "the region", p.diameter * (1 + p.jitter))
    lattice_keys = ("particles.spacing", "particles.jitter", "particles.diameter")
    if p.spacing < 1 + p.jitter and not refused(case, *lattice_keys):
        ctx.problems.append(
            Problem(
                "particles.spacing",
                f"({p.spacing:g} diameters) must be at least "
                f"1 + jitter = {1 + p.jitter:g}, or neighbours overlap",
            )
        )
    cap, per = lattice_capacity(p, *box)
    if p.count > cap and not refused(case, "particles.count", *lattice_keys):
        ctx.problems.append(
            Problem(
                "particles.count",
                f"{p.count} particles of {p.diameter:g} m do not "
                f"fit the region {fmt_box(box)} (at most {cap} = "
                f"{' x '.join(map(str, per))} at spacing {p.spacing:g} d): enlarge "
                "the region, or lower count, diameter or spacing",
            )
        )


def _check_particle_file(ctx: CheckContext) -> None:
    """``particles.file``: readable, of the mesh's dimension, inside the fluid, upstream
    of the filter's particle wall, and no two particles overlapping (more than the DEM
    accepts at the start)."""
    case, info = ctx.case, ctx.info
    pts, lines, err = particle_file_rows(case)
    if err:
        ctx.problems.append(Problem("particles.file", err))
        return
    x, dd = pts[:, :-1], pts[:, -1]
    r = dd / 2
    path = case.resolve(case.particles.file)
    ctx.diameters.append(float(dd.min()))
    ctx.d_small.append(float(dd.min()))

    def lines_of(idx, k=3) -> str:
        return ", ".join(str(int(lines[i])) for i in idx[:k]) + (", ..." if len(idx) > k else "")

    if ctx.geo:
        out = np.flatnonzero(np.any((x - r[:, None] < info.lo) | (x + r[:, None] > info.hi), 1))
        if len(out):
            ctx.problems.append(
                Problem(
                    "particles.file",
                    f"{len(out)} particle(s) of {str(path)!r} reach outside the fluid "
                    f"{fmt_box((info.lo, info.hi))}, line(s) {lines_of(out)} (e.g. line "
                    f"{lines[out[0]]}: centre {x[out[0]].tolist()}, diameter {dd[out[0]]:g} m): "
                    "move them inside in the file",
                )
            )
    tol = float(DEM_DEFAULTS["overlap_tolerance"])  # what the DEM accepts at the start
    f = case.filter
    if ctx.face:
        beyond = np.flatnonzero(f.x - x[:, 0] < r * (1 - tol))
        if len(beyond):
            ctx.problems.append(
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
    ctx.problems.append(
        Problem(
            "particles.file",
            f"{len(bad)} pair(s) of particles of {str(path)!r} overlap by more than "
            f"{tol:g} of the smaller radius (what the DEM accepts at the start; the "
            f"contacts would push them apart violently): {pairs}"
            f"{'; ...' if len(bad) > 3 else ''}. Move them apart in the file (centres at "
            "least the sum of the radii apart)",
        )
    )


def _check_injection_region(ctx: CheckContext, box) -> None:
    """The injection region ``box``: inside the fluid, clear of the filter, room for a
    particle (upstream of the filter's particle wall) and for one step's batch."""
    case = ctx.case
    inj = case.injection
    _check_region(
        ctx,
        box,
        "the injection region",
        "injection.lo",
        "injection.hi",
        "keep it upstream of the filter",
    )
    d_max = inj.diameter * (1 + inj.diameter_spread)
    size = box[1] - box[0]
    if refused(case, "injection.diameter", "injection.diameter_spread"):
        return
    if np.any(size < d_max):
        ctx.problems.append(
            Problem(
                "injection.diameter",
                f"particles of {inj.diameter:g} m do not fit "
                f"the injection region {fmt_box(box)} (size "
                f"{', '.join(f'{s:g}' for s in size)} m): enlarge it or use smaller "
                "particles",
            )
        )
        return
    _check_behind_face(ctx, "injection.lo", box, "the injection region", d_max)
    # one step's batch must fit loosely (area/volume fraction 0.3)
    vol = float(np.prod(size))
    vp = (math.pi / 4 if case.dim == 2 else math.pi / 6) * inj.diameter**case.dim
    per_step = max(1, math.ceil(inj.rate * case.time.dt))
    if per_step * vp > 0.3 * vol and not refused(case, "injection.rate", "time.dt"):
        ctx.problems.append(
            Problem(
                "injection.rate",
                f"{per_step} particles per step of "
                f"{inj.diameter:g} m do not fit the injection region "
                f"{fmt_box(box)} (more than 30 % of its volume): lower the "
                "rate or enlarge the region",
            )
        )


def _check_injection_timing(ctx: CheckContext) -> None:
    """The injection starts before time.t_end and places a particle by then."""
    case = ctx.case
    inj = case.injection
    timing = ("injection.t_start", "injection.rate", "injection.count", "time")
    if inj.t_start >= case.time.t_end and not refused(case, "injection.t_start", "time.t_end"):
        ctx.problems.append(
            Problem(
                "injection.t_start",
                f"({inj.t_start:g} s) is not before time.t_end "
                f"({case.time.t_end:g} s): nothing would be injected",
            )
        )
    elif (
        injected_count(case) == 0
        and case.time.t_end > case.time.dt  # (else a problem of its own)
        and not refused(case, *timing)
    ):
        t_last = (step_count(case) - 1) * case.time.dt
        ctx.problems.append(
            Problem(
                "injection.rate",
                f"({inj.rate:g} particles/s) injects nothing by time.t_end: the first "
                f"particle is due at t_start + 1/rate = {inj.t_start + 1 / inj.rate:.6g} s, "
                f"after the last step's start ({t_last:.6g} s). Raise the rate, start "
                "earlier (injection.t_start) or run longer (time.t_end)",
            )
        )
