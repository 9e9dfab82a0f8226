"""Input checks of the DEM driver: its arguments, the walls, the particles' overlaps at
the start, and the digest of the start that a restore must match.

Each check raises ValueError or TypeError naming the bad input, before anything runs.
Never imports dolfinx.
"""

from __future__ import annotations

import hashlib

import numpy as np

from fem_dem.dem.contacts import LAWS_2D
from fem_dem.dem.neighbors import build_pairs
from fem_dem.dem.state import Material, ParticleState

__all__ = [
    "as_vector",
    "check_arguments",
    "check_number",
    "check_overlaps",
    "check_wall",
    "fingerprint",
    "fmt_point",
    "is_real",
    "wall_plane",
]


def is_real(v) -> bool:
    return not isinstance(v, bool) and isinstance(v, int | float | np.integer | np.floating)


def check_number(v, name: str, rule: str, ok) -> None:
    if not is_real(v):
        raise TypeError(f"{name} must be a number {rule}, got {v!r}")
    if not (np.isfinite(v) and ok(v)):
        raise ValueError(f"{name} must be a finite number {rule}, got {v!r}")


def as_vector(v, name: str, unit: str, min_len: int = 1) -> np.ndarray:
    """1 to 3 finite components (the rest zero) as a (3,) array."""
    try:
        a = np.asarray(v, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a vector of numbers, got {v!r}") from None
    if a.ndim != 1 or not min_len <= len(a) <= 3:
        need = f"{min_len} to 3" if min_len < 3 else "3"
        raise ValueError(f"{name} must be a vector of {need} components ({unit}), got {v!r}")
    if not np.isfinite(a).all():
        raise ValueError(f"{name} must be finite, got {a.tolist()}")
    out = np.zeros(3)
    out[: len(a)] = a
    return out


def fmt_point(x, dim: int) -> str:
    return "(" + ", ".join(f"{v + 0.0:.4g}" for v in np.asarray(x)[:dim]) + ")"


def check_arguments(
    state,
    materials,
    *,
    gravity,
    dt,
    skin,
    contact,
    model,
    k_linear,
    rayleigh_fraction,
    omega,
    tol,
    max_iterations,
    fluid_density,
    overlap_tolerance,
    law_2d,
) -> np.ndarray:
    """Check the arguments of ``DEM`` (named as there), then the particles' overlaps;
    returns the gravity as a (3,) array."""
    if not isinstance(state, ParticleState):
        raise TypeError(f"DEM state must be a ParticleState, got {type(state).__name__}")
    if contact not in ("soft", "nonsmooth"):
        raise ValueError(f"contact must be 'soft' or 'nonsmooth', got {contact!r}")
    if law_2d not in LAWS_2D:
        raise ValueError(f"law_2d must be one of {', '.join(map(repr, LAWS_2D))}, got {law_2d!r}")
    if model not in ("hertz", "linear"):
        raise ValueError(f"model must be 'hertz' or 'linear', got {model!r}")
    if model == "linear" and not (is_real(k_linear) and np.isfinite(k_linear) and k_linear > 0):
        raise ValueError(
            f"the linear spring-dashpot model needs k_linear > 0 (N/m), got {k_linear!r}"
        )
    if not (is_real(dt) and dt > 0 and np.isfinite(dt)):
        raise ValueError(f"dt must be positive and finite, got {dt!r}")
    if isinstance(materials, Material) or not hasattr(materials, "__len__"):
        raise TypeError(
            f"materials must be a list of Material (one per particle type), got {materials!r}"
        )
    ntypes = int(state.type.max()) + 1 if state.n else 1
    if len(materials) < ntypes:
        raise ValueError(
            f"particle types go up to {ntypes - 1} but only {len(materials)} materials given"
        )
    gravity = as_vector(gravity, "gravity", "m/s^2")
    if state.dim == 2 and gravity[2] != 0:
        raise ValueError(f"gravity has a z component {gravity[2]!r} in 2D: use (gx, gy, 0)")
    check_number(fluid_density, "fluid_density", ">= 0 (kg/m^3)", lambda v: v >= 0)
    if skin is not None:
        check_number(skin, "skin", ">= 0 (m)", lambda v: v >= 0)
    check_number(rayleigh_fraction, "rayleigh_fraction", "> 0", lambda v: v > 0)
    check_number(omega, "omega", "in (0, 2) (relaxation)", lambda v: 0 < v < 2)
    check_number(tol, "tol", "> 0 (fraction of the smallest diameter)", lambda v: v > 0)
    check_number(overlap_tolerance, "overlap_tolerance", ">= 0", lambda v: v >= 0)
    if isinstance(max_iterations, bool) or not isinstance(max_iterations, int | np.integer):
        raise TypeError(f"max_iterations must be an integer, got {max_iterations!r}")
    if max_iterations < 1:
        raise ValueError(f"max_iterations must be >= 1, got {max_iterations}")
    check_overlaps(state, float(overlap_tolerance))
    return gravity


def check_overlaps(state: ParticleState, tolerance: float) -> None:
    """Refuse particles that overlap by more than ``tolerance`` of the smaller radius."""
    s = state
    if s.n < 2:
        return
    pi, pj, _ = build_pairs(s.x, s.r, 0.0, s.dim)
    if not len(pi):
        return
    rmin = np.minimum(s.r[pi], s.r[pj])
    depth = (s.r[pi] + s.r[pj] - np.linalg.norm(s.x[pj] - s.x[pi], axis=1)) / rmin
    bad = np.flatnonzero(depth > tolerance)
    if not len(bad):
        return
    k = int(bad[np.argmax(depth[bad])])
    i, j = int(pi[k]), int(pj[k])
    raise ValueError(
        f"{len(bad)} pair(s) of particles overlap at the start by more than "
        f"overlap_tolerance = {tolerance:g} of the smaller radius; the deepest: particles {i} "
        f"and {j} (ids {int(s.id[i])}, {int(s.id[j])}) at {fmt_point(s.x[i], s.dim)} and "
        f"{fmt_point(s.x[j], s.dim)} m, radii {s.r[i]:.3g} and {s.r[j]:.3g} m, overlap "
        f"{depth[k]:.3g} of the smaller radius. The contacts would push them apart "
        "violently: place them apart (for a settled bed from Python, a larger "
        "DEM(overlap_tolerance=...))"
    )


def wall_plane(point, normal, dim: int) -> tuple[np.ndarray, np.ndarray]:
    """The point and unit normal of a wall, as (3,) arrays (in 2D a line of the x-y plane)."""
    p = as_vector(point, "wall point", "m")
    nvec = as_vector(normal, "wall normal", "")
    nn = np.linalg.norm(nvec)
    if nn == 0:
        raise ValueError(f"wall normal must be non-zero, got {np.asarray(normal).tolist()}")
    nvec = nvec / nn
    if dim == 2 and nvec[2] != 0:
        raise ValueError(
            f"wall normal {np.asarray(normal).tolist()} has a z component: in 2D the "
            "walls are lines of the x-y plane, give (nx, ny)"
        )
    return p, nvec


def check_wall(state: ParticleState, p, nvec, tolerance: float, what: str = "wall") -> None:
    """Refuse a wall (``what`` names it) beyond which a particle's centre lies, or that a
    particle penetrates by more than ``tolerance`` of its radius."""
    s = state
    if s.n == 0:
        return
    d = (s.x - p) @ nvec  # signed distance of the centres, positive inside
    bad = np.flatnonzero(d < s.r * (1.0 - tolerance))
    if not len(bad):
        return
    k = int(bad[np.argmin(d[bad] / s.r[bad])])
    where = (
        f"its centre lies {-d[k]:.3g} m beyond it"
        if d[k] < 0
        else f"it penetrates it by {1 - d[k] / s.r[k]:.3g} of its radius "
        f"(more than overlap_tolerance = {tolerance:g})"
    )
    raise ValueError(
        f"{len(bad)} particle(s) lie outside the {what} through "
        f"{fmt_point(p, s.dim)} with inward normal {fmt_point(nvec, s.dim)}: particle {k} "
        f"(id {int(s.id[k])}) at {fmt_point(s.x[k], s.dim)}, radius {s.r[k]:.3g} m: {where}; "
        "move the particles inside, or the wall (is its normal pointing into the domain?)"
    )


def fingerprint(s: ParticleState) -> str:
    """A digest of the particles' start (count, dim, positions, velocities, radii,
    densities, types, ids)."""
    h = hashlib.sha1(f"{s.n} {s.dim}".encode())
    for a in (s.x, s.v, s.w, s.r, s.rho, s.type, s.id):
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()
