"""Numbers derived from a case without running it (``derived``): particle counts,
Reynolds numbers, d/h, the CFL number, the DEM step, an estimate of the wall time."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from fem_dem.case.adapters import materials
from fem_dem.case.geometry import mesh_info
from fem_dem.case.particle_file import read_particle_file
from fem_dem.case.schema import Case
from fem_dem.constants import G
from fem_dem.coupling.heat_exchange import BIOT_LIMIT, biot_number, ranz_marshall
from fem_dem.coupling.parameters import CouplingParameters
from fem_dem.dem.state import rayleigh_time


def rayleigh(case: Case, diameters, densities, mats) -> float | None:
    """The smallest Rayleigh time of the case's particles (s)."""
    ms = materials(case)
    out = [
        rayleigh_time(d / 2, rho, ms[k])
        for d, rho, k in zip(diameters, densities, mats, strict=True)
        if k < len(ms)
    ]
    return min(out) if out else None


def substeps(case: Case) -> int:
    """DEM steps per fluid step: as given, or enough for the Rayleigh rule (soft)."""
    c = case.contacts
    if c.substeps > 0:
        return c.substeps
    if c.model == "nonsmooth":
        return 1
    d, rho, mats = _particle_kinds(case)
    tr = rayleigh(case, d, rho, mats)
    if tr is None:
        return 1
    return max(1, math.ceil(case.time.dt / (c.rayleigh_fraction * tr)))


def _particle_kinds(case):
    d, rho, mats = [], [], []
    p = case.particles
    if p.kind != "none":
        dd = p.diameter
        if p.kind == "file":
            pts, err = read_particle_file(case)
            if not err and len(pts):
                dd = float(pts[:, -1].min())
        d.append(dd)
        rho.append(p.density)
        mats.append(p.material)
    if case.injection.enabled:
        d.append(case.injection.diameter)
        rho.append(case.injection.density)
        mats.append(case.injection.material)
    return d, rho, mats


def terminal_speed(case: Case, d: float, rho_p: float) -> float:
    """Terminal speed of one particle under its weight less its buoyancy (drag-law
    ODE's root, m/s), sinking or rising: the speed a drag of |rho_p - rho_f| V g holds
    (the drag does not depend on the particle's density); 0 if it is as dense as the
    liquid, or without gravity."""
    from fem_dem.coupling.drag import LAWS, terminal_velocity

    law = case.coupling.drag_law
    if law not in LAWS or LAWS[law].dense:
        law = CouplingParameters.drag_law  # a single-particle law for one particle
    g = float(np.linalg.norm(case.gravity))
    rho_f = case.fluid.density
    if rho_p == rho_f or g == 0:
        return 0.0
    # terminal_velocity takes g = 9.81 and a heavy particle: the same net force
    rho_eff = rho_f + abs(rho_p - rho_f) * g / G
    return terminal_velocity(d, rho_eff, rho_f, case.fluid.viscosity, case.dim, law)


def settling_velocity(case: Case, d: float, rho_p: float) -> float:
    """Terminal settling speed of one particle (m/s); 0 if it is not heavier than the
    liquid (``rising_velocity``: a lighter one's)."""
    return terminal_speed(case, d, rho_p) if rho_p > case.fluid.density else 0.0


def rising_velocity(case: Case, d: float, rho_p: float) -> float:
    """Terminal rising speed of a particle lighter than the liquid (m/s); else 0."""
    return terminal_speed(case, d, rho_p) if rho_p < case.fluid.density else 0.0


def velocity_scale(case: Case) -> tuple[float, dict]:
    """The case's velocity scale (m/s): the largest of peak inflow, settling, rising
    (particles lighter than the liquid) and injection speeds; and each of them."""
    parts = {}
    peak = {"uniform": 1.0, "parabolic": 1.5 if case.dim == 2 else 2.25}
    inl = [b.velocity * peak[b.profile] for b in case.boundary.values() if b.type == "inlet"]
    if inl:
        parts["inflow"] = max(inl)
    d, rho, _ = _particle_kinds(case)
    for dd, rr in zip(d, rho, strict=True):
        kind = "rising" if rr < case.fluid.density else "settling"
        parts[kind] = max(parts.get(kind, 0.0), terminal_speed(case, dd, rr))
    inj = case.injection
    if inj.enabled and not isinstance(inj.velocity, str):
        parts["injection"] = float(np.linalg.norm(inj.velocity))
    scale = max(parts.values(), default=0.0)
    return (scale if scale > 0 else 1e-3), parts


# Expected wall time: a rough model, per coupled step, fitted to this project's
# measurements on one core (README: filter channel 76k dofs 0.56 s per direct solve;
# 362k dofs 5.8 s per fluid step; fem-dem run: 6.4k dofs 0.04 s assembly + 0.03 s solve
# on a loaded machine; coupling ~10 us per particle; DEM ~3e6 particle-steps/s):
#   fluid  = 1.5e-5 s x dofs x (dofs / 7.6e4)^0.35 + 5 ms   (assembly + MUMPS)
#   coupling = 1e-5 s x particles;  DEM = 3e-7 s x particles x substeps
# plus 5 s of start-up; the fluid part divided by ranks^0.7. Within about 2x.
def estimate_wall_time(case: Case, ranks: int = 1) -> tuple[float, int, int]:
    """Rough wall time (s), number of dofs and of steps."""
    dofs = estimate_dofs(case)
    steps = step_count(case)
    n = particle_count(case)
    fluid = 1.5e-5 * dofs * (dofs / 7.6e4) ** 0.35 / max(ranks, 1) ** 0.7 + 5e-3
    per_step = fluid + 1e-5 * n + 3e-7 * n * substeps(case)
    return 5.0 + per_step * steps, dofs, steps


def estimate_dofs(case: Case) -> int:
    """The fluid's degrees of freedom (Taylor-Hood P2-P1: about 4.5 per triangle, 4.2
    per tetrahedron), from the mesh's cells (estimated for the filter channel)."""
    info = mesh_info(case)
    return int(info.cells * (4.5 if info.dim == 2 else 4.2))


# Memory: the least a run needs, a lower bound (check refuses a case above the machine's
# memory; a case near it may still not fit). Measured (summary.json's memory_mb, the
# largest rank's peak, less the ~270 MB each rank holds after importing dolfinx, PETSc,
# numba): filter_small 6418 dofs +27 MB (4.2 kB per dof), brinkman_4ml 122951 dofs on 2
# ranks 2 x +352 MB (5.7 kB), vans_2ml 13208 dofs +290 MB (22 kB); the direct solver's
# factors grow faster than the dofs. Half the least of them per dof, plus the libraries:
MEMORY_PER_DOF = 2e3  # bytes
MEMORY_PER_RANK = 2.5e8  # bytes


def estimate_memory(case: Case, ranks: int = 1) -> tuple[float, int]:
    """The least memory the run needs (bytes, a lower bound: ``MEMORY_PER_DOF``), and
    the dofs it is from."""
    dofs = estimate_dofs(case)
    return MEMORY_PER_DOF * dofs + MEMORY_PER_RANK * max(ranks, 1), dofs


def machine_memory() -> float | None:
    """This machine's memory (bytes: MemTotal of /proc/meminfo), None if unknown."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal:"):
                return float(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def fmt_bytes(b: float) -> str:
    for unit, size in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6)):
        if b >= size:
            return f"{b / size:.3g} {unit}"
    return f"{b / 1e3:.3g} kB"


def step_count(case: Case) -> int:
    """The run's steps: as many as ``Simulation.run`` takes to reach t_end."""
    return max(1, math.ceil(case.time.t_end / case.time.dt - 1e-6))


def injected_count(case: Case) -> int:
    """The particles injected by t_end: ``injection.count``, or fewer if the rate does
    not bring them all in time. The injector places those due at the start of each step
    (t = k dt, the last at t_end - dt): ``floor(rate (t - t_start) + 1e-9)``, up to the
    count (``InjectionParameters.due``). 0 without [injection]."""
    inj = case.injection
    if not inj.enabled:
        return 0
    t_last = (step_count(case) - 1) * case.time.dt
    if t_last < inj.t_start:
        return 0
    return min(inj.count, int(math.floor(inj.rate * (t_last - inj.t_start) + 1e-9)))


def particle_count(case: Case) -> int:
    """The most particles the run has: those at t = 0 and those injected by t_end."""
    n = 0
    p = case.particles
    if p.kind == "lattice":
        n += p.count
    elif p.kind == "file":
        pts, err = read_particle_file(case)
        n += 0 if err else len(pts)
    return n + injected_count(case)


def _heat_numbers(case: Case, d: float, rho: float, re_p: float) -> str:
    """A particle's Biot number and thermal response time at its settling slip
    (Ranz-Marshall, a lone sphere: ``fem_dem.coupling.heat_exchange``), with a warning
    where the lumped temperature does not hold."""
    h_s, fl = case.heat, case.fluid
    pr = h_s.specific_heat * fl.viscosity / h_s.conductivity
    h = float(ranz_marshall(re_p, pr)) * h_s.conductivity / d
    bi = float(biot_number(h, d / 2, h_s.particle_conductivity))
    tau = rho * h_s.particle_specific_heat * d / (6.0 * h)
    text = (
        f"Biot {bi:.3g}, thermal response time {tau:.3g} s (Ranz-Marshall at the {re_p:.3g} Re_p)"
    )
    if bi > BIOT_LIMIT:
        text += (
            f"; above {BIOT_LIMIT:g}: the particle's inside is not at one temperature and "
            "the lumped model overstates its exchange"
        )
    return text


def derived(case: Case, ranks: int = 1) -> list[tuple[str, str]]:
    """The numbers ``fem-dem check`` prints: (label, value with its meaning)."""
    info = mesh_info(case)
    fl = case.fluid
    out = []
    ninj = injected_count(case)
    n0 = particle_count(case) - ninj
    inj = case.injection
    if inj.enabled and ninj < inj.count:
        what = (
            f"{ninj} of {inj.count} injected by t_end: {inj.rate:g} per second from "
            f"t_start = {inj.t_start:g} s"
        )
    else:
        what = f"{ninj} injected"
    out.append(("particles", f"{n0 + ninj} ({n0} at t = 0, {what})"))
    scale, parts = velocity_scale(case)
    # channel Reynolds number: inflow x height (extent across the flow)
    height = float(info.hi[1] - info.lo[1])
    if "inflow" in parts:
        re_c = fl.density * parts["inflow"] * height / fl.viscosity
        out.append(("channel Reynolds number", f"{re_c:.4g} (rho U H / mu, H = {height:g} m)"))
    else:
        out.append(("channel Reynolds number", "0 (no inflow)"))
    regions = []
    p = case.particles
    if p.kind == "lattice":
        regions.append(("initial particles", p.diameter, p.density, p.lo, p.hi))
    if case.injection.enabled:
        inj = case.injection
        regions.append(("injected particles", inj.diameter, inj.density, inj.lo, inj.hi))
    for label, d, rho, lo, hi in regions:
        v = terminal_speed(case, d, rho)
        re_p = fl.density * v * d / fl.viscosity
        h = info.h_at(case, lo, hi)
        reg = "resolved" if d / h > case.coupling.resolved_ratio else "unresolved"
        how = "rising" if rho < fl.density else "settling"
        note = " (lighter than the liquid)" if rho < fl.density else ""
        out.append((label, f"d = {d:g} m, {how} speed {v:.3g} m/s{note}, Re_p = {re_p:.3g}"))
        out.append(("  d/h where they start", f"{d / h:.3g} ({reg}; h = {h:.3g} m)"))
        if case.heat.enabled:
            out.append(("  heat", _heat_numbers(case, d, rho, re_p)))
        if case.filter.enabled and case.mesh.kind != "gmsh":
            hf = info.h_fine
            reg = "resolved" if d / hf > case.coupling.resolved_ratio else "unresolved"
            out.append(("  d/h at the filter", f"{d / hf:.3g} ({reg}; h = {hf:.3g} m)"))
    dt = case.time.dt
    out.append(
        (
            "CFL",
            f"{scale * dt / info.h_min:.3g} (velocity scale {scale:.3g} m/s from "
            f"{', '.join(f'{k} {v:.3g}' for k, v in parts.items()) or 'none'}; smallest cell "
            f"{info.h_min:.3g} m; limit {case.time.cfl_max:g})",
        )
    )
    d, rho, mats = _particle_kinds(case)
    tr = rayleigh(case, d, rho, mats)
    nsub = substeps(case)
    if tr is not None:
        what = (
            "non-smooth contacts: no Rayleigh limit"
            if case.contacts.model == "nonsmooth"
            else f"limit {case.contacts.rayleigh_fraction:g}"
        )
        out.append(
            (
                "DEM step",
                f"{dt / nsub:.3g} s = {dt / nsub / tr:.3g} Rayleigh times ({nsub} "
                f"per fluid step; {what}; t_R = {tr:.3g} s)",
            )
        )
    wall, dofs, steps = estimate_wall_time(case, ranks)
    out.append(
        (
            "expected wall time",
            f"~{fmt_time(wall)} on {ranks} rank(s) ({steps} steps, ~{dofs} " "dofs; rough, +-2x)",
        )
    )
    limit = DIRECT_DOFS_LIMIT[info.dim]
    if case.fluid.scheme == "coupled" and dofs > limit:
        out.append(
            (
                "warning",
                f"the coupled scheme factorizes ~{dofs} dofs with MUMPS gathered onto one "
                f"rank: beyond ~{limit:.0e} dofs in {info.dim}D that neither fits nor "
                "scales; set fluid.scheme = 'projection' (distributed Krylov solves)",
            )
        )
    return out


# the coupled scheme's direct solve (MUMPS, gathered onto one rank): the largest meshes
# measured to carry it on this 2-core machine's 7.8 GB (3D: 37k dofs in 6 s per step,
# 276k did not fit; 2D: 294k in 4.9 s and 1.3 GB), docs/performance.md
DIRECT_DOFS_LIMIT = {2: 1e6, 3: 1e5}


YEAR = 365.25 * 86400  # s


def fmt_time(s: float) -> str:
    """A duration for people: s, min, h, days or years (of 365.25 days)."""
    if s < 120:
        return f"{s:.0f} s"
    if s < 7200:
        return f"{s / 60:.0f} min"
    if s < 2 * 86400:
        return f"{s / 3600:.1f} h"
    if s < 2 * YEAR:
        return f"{s / 86400:.1f} days"
    return f"{s / YEAR:.3g} years"
