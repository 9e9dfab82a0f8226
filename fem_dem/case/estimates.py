"""Numbers derived from a case without running it (``derived``): particle counts,
Reynolds numbers, d/h, the CFL number, the DEM step, an estimate of the wall time."""

from __future__ import annotations

import math

import numpy as np

from fem_dem.case.adapters import materials
from fem_dem.case.geometry import mesh_info
from fem_dem.case.particle_file import read_particle_file
from fem_dem.case.schema import Case
from fem_dem.constants import G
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


def settling_velocity(case: Case, d: float, rho_p: float) -> float:
    """Terminal settling speed of one particle (drag-law ODE's root, m/s); 0 if it is
    not heavier than the liquid."""
    from fem_dem.coupling.drag import LAWS, terminal_velocity

    law = case.coupling.drag_law
    if law not in LAWS or LAWS[law].dense:
        law = CouplingParameters.drag_law  # a single-particle law for one particle
    g = float(np.linalg.norm(case.gravity))
    if rho_p <= case.fluid.density or g == 0:
        return 0.0
    # terminal_velocity takes g = 9.81; scale the buoyant weight to this gravity
    rho_eff = case.fluid.density + (rho_p - case.fluid.density) * g / G
    return terminal_velocity(d, rho_eff, case.fluid.density, case.fluid.viscosity, case.dim, law)


def velocity_scale(case: Case) -> tuple[float, dict]:
    """The case's velocity scale (m/s): the largest of peak inflow, settling and
    injection speeds; and each of them."""
    parts = {}
    peak = {"uniform": 1.0, "parabolic": 1.5 if case.dim == 2 else 2.25}
    inl = [b.velocity * peak[b.profile] for b in case.boundary.values() if b.type == "inlet"]
    if inl:
        parts["inflow"] = max(inl)
    d, rho, _ = _particle_kinds(case)
    for dd, rr in zip(d, rho, strict=True):
        parts["settling"] = max(parts.get("settling", 0.0), settling_velocity(case, dd, rr))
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
    info = mesh_info(case)
    dofs = int(info.cells * (4.5 if info.dim == 2 else 4.2))
    steps = math.ceil(case.time.t_end / case.time.dt - 1e-9)
    n = particle_count(case)
    fluid = 1.5e-5 * dofs * (dofs / 7.6e4) ** 0.35 / max(ranks, 1) ** 0.7 + 5e-3
    per_step = fluid + 1e-5 * n + 3e-7 * n * substeps(case)
    return 5.0 + per_step * steps, dofs, steps


def particle_count(case: Case) -> int:
    n = 0
    p = case.particles
    if p.kind == "lattice":
        n += p.count
    elif p.kind == "file":
        pts, err = read_particle_file(case)
        n += 0 if err else len(pts)
    if case.injection.enabled:
        n += case.injection.count
    return n


def derived(case: Case, ranks: int = 1) -> list[tuple[str, str]]:
    """The numbers ``fem-dem check`` prints: (label, value with its meaning)."""
    info = mesh_info(case)
    fl = case.fluid
    out = []
    n0 = (
        case.particles.count
        if case.particles.kind == "lattice"
        else (particle_count(case) - (case.injection.count if case.injection.enabled else 0))
    )
    ninj = case.injection.count if case.injection.enabled else 0
    out.append(("particles", f"{n0 + ninj} ({n0} at t = 0, {ninj} injected)"))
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
        v = settling_velocity(case, d, rho)
        re_p = fl.density * v * d / fl.viscosity
        h = info.h_at(case, lo, hi)
        reg = "resolved" if d / h > case.coupling.resolved_ratio else "unresolved"
        out.append((f"{label}", f"d = {d:g} m, settling speed {v:.3g} m/s, Re_p = {re_p:.3g}"))
        out.append(("  d/h where they start", f"{d / h:.3g} ({reg}; h = {h:.3g} m)"))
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
    return out


def fmt_time(s: float) -> str:
    if s < 120:
        return f"{s:.0f} s"
    if s < 7200:
        return f"{s / 60:.0f} min"
    return f"{s / 3600:.1f} h"
