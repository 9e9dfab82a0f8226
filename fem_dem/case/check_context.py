"""What the checks of ``check`` share: the case under check with its mesh and the
problems found so far (``CheckContext``), which keys ``load`` refused, and the tests of
vectors and regions against the mesh and the filter band."""

from __future__ import annotations

import dataclasses

import numpy as np

from fem_dem.case.geometry import MeshInfo
from fem_dem.case.schema import Case, FilterSection, Problem


def bears_on(key: str, keys) -> bool:
    """Whether ``key`` is one of ``keys``, a key inside one, or a table holding one."""
    return any(key == k or key.startswith(k + ".") or k.startswith(key + ".") for k in keys)


def refused(case: Case, *keys) -> bool:
    """Whether ``load`` refused one of ``keys`` (its default stands in): a check that
    needs it is skipped, the refused value is a problem already."""
    return any(bears_on(r, keys) for r in case.refused)


@dataclasses.dataclass
class CheckContext:
    """One case under ``check``: its mesh, the problems found so far (in the order they
    are reported), and what the particle sections collect for the later checks."""

    case: Case
    info: MeshInfo
    problems: list[Problem] = dataclasses.field(default_factory=list)
    # the mesh's extent and cells are its keys' (not defaults standing in for refused ones)
    geo: bool = True
    # the filter band's place and thickness are its keys'
    band: bool = True
    # the filter's particle wall: its face, normal upstream (fem_dem.run.build_dem)
    face: bool = False
    # the diameter, density and material of each kind of particle (the Rayleigh time);
    # a particle file adds its smallest diameter
    diameters: list[float] = dataclasses.field(default_factory=list)
    densities: list[float] = dataclasses.field(default_factory=list)
    mats: list[int] = dataclasses.field(default_factory=list)
    # the smallest diameter of each kind (the non-smooth tolerance's unit)
    d_small: list[float] = dataclasses.field(default_factory=list)

    @classmethod
    def of(cls, case: Case, info: MeshInfo) -> CheckContext:
        """The context of ``case`` on its mesh ``info``, no problem found yet."""
        f = case.filter
        band = not refused(case, "filter.enabled", "filter.x", "filter.thickness")
        face = f.enabled and f.face_wall and band and not refused(case, "filter.face_wall")
        return cls(case, info, geo=not refused(case, "mesh"), band=band, face=face)


def vector(ctx: CheckContext, key: str, v) -> np.ndarray | None:
    """``v`` as an array if it has one component per axis of the mesh, else a problem."""
    d = ctx.case.dim
    if len(v) != d:
        ctx.problems.append(
            Problem(key, f"has {len(v)} components but the mesh is {d}D: give {d} numbers")
        )
        return None
    return np.asarray(v, float)


def region(ctx: CheckContext, prefix: str, lo, hi) -> tuple[np.ndarray, np.ndarray] | None:
    """The box ``{prefix}.lo`` - ``{prefix}.hi`` if both are vectors of the mesh's
    dimension and hi is above lo on every axis, else a problem."""
    a = vector(ctx, f"{prefix}.lo", lo)
    b = vector(ctx, f"{prefix}.hi", hi)
    if a is None or b is None:
        return None
    if not np.all(b > a):
        k = int(np.argmax(~(b > a)))
        ctx.problems.append(
            Problem(
                f"{prefix}.hi",
                f"must be above {prefix}.lo on every axis (axis {k}: lo {a[k]:g} >= hi "
                f"{b[k]:g}): swap or fix them",
            )
        )
        return None
    return a, b


def inside(box, info: MeshInfo) -> bool:
    eps = 1e-12 * float(np.max(info.hi - info.lo))
    return bool(np.all(box[0] >= info.lo - eps) and np.all(box[1] <= info.hi + eps))


def overlaps_band(box, f: FilterSection) -> bool:
    return bool(box[0][0] < f.x + f.thickness and box[1][0] > f.x)


def fmt_box(box) -> str:
    lo, hi = box
    return f"[{', '.join(f'{v:g}' for v in lo)}] - [{', '.join(f'{v:g}' for v in hi)}] m"
