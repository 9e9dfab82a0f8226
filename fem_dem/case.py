"""Case files: a TOML description of one coupled run, its schema, loader and checks.

A case has the sections ``[mesh]``, ``[boundary]``, ``[fluid]``, ``[particles]``,
``[injection]``, ``[contacts]`` (with ``[[contacts.material]]``), ``[coupling]``,
``[filter]``, ``[time]`` and ``[output]``. Each is a dataclass below whose fields are
the keys, with their defaults, units and meaning in one place; where the Python API
has a default (``FluidParameters``, ``CouplingParameters``, ``Material``, ``DEM``,
``FilterGeometry``, ``FilterChannel``) the case reads it from there. ``fem-dem
defaults`` prints them all as a case file (``case_to_toml(default_case(), comments=True)``).

    case, problems = load("demos/cases/settling_box.toml", overrides=["time.t_end=0.1"])
    problems += check(case)          # cross-section checks (geometry, time step, ...)
    numbers = derived(case)          # particle count, Reynolds numbers, d/h, CFL, ...

``load`` and ``check`` never raise on a bad case: they return every problem found, each
naming the key and what to do (``Problem``). Nothing here imports dolfinx, PETSc or MPI
(the defaults come from the light parameter modules), so checking a case is instant; a
gmsh file is read with gmsh's API.
"""

from __future__ import annotations

import dataclasses
import difflib
import hashlib
import inspect
import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fem_dem import environment
from fem_dem.cases.filter_geometry import (
    INLET_VELOCITY,
    PROBE_DISTANCE,
    RAMP_TIME,
    FilterGeometry,
)
from fem_dem.constants import G
from fem_dem.coupling.parameters import KERNELS, SINKS, CouplingParameters, InjectionParameters
from fem_dem.dem.engine import DEM, LAWS_2D
from fem_dem.dem.state import Material, rayleigh_time
from fem_dem.fluid.parameters import LINEAR_SOLVERS, SCHEMES, FluidParameters

__all__ = [
    "Case",
    "Problem",
    "case_to_toml",
    "check",
    "default_case",
    "derived",
    "fingerprint",
    "load",
    "load_checked",
]

_DEM_DEFAULTS = {k: p.default for k, p in inspect.signature(DEM.__init__).parameters.items()}
_INJ = {f.name: f.default for f in dataclasses.fields(InjectionParameters)}
_FG = FilterGeometry()


def K(default, doc: str, unit: str = "", kind: str | None = None, **rules):
    """A case key: its default, meaning, unit and checks.

    kind: "float", "int", "bool", "str", "vec" (numbers, one per axis), "ivec"
    (integers, one per axis), "vel" ("fluid" or a vec); default: from the default's type.
    rules: gt, ge, lt, le (bounds), choices, applies (the mesh/particle kinds it is for).
    """
    if kind is None:
        kind = {bool: "bool", int: "int", float: "float", str: "str"}[type(default)]
    meta = dict(doc=doc, unit=unit, kind=kind, **rules)
    if isinstance(default, list):
        return field(default_factory=lambda: list(default), metadata=meta)
    return field(default=default, metadata=meta)


# --------------------------------------------------------------------------- sections
MESH_KINDS = ("rectangle", "box", "filter_channel", "gmsh")
BOX = ("rectangle", "box")


@dataclass
class MeshSection:
    """The geometry: a built-in mesh or a gmsh ``.msh`` file with physical groups."""

    kind: str = K(
        "filter_channel",
        "rectangle (2D, triangles), box (3D, tetrahedra), filter_channel (2D, graded gmsh "
        "mesh fitted to the [filter] band) or gmsh (a .msh file)",
        choices=MESH_KINDS,
    )
    lo: list = K([0.0, 0.0], "lower corner", "m", "vec", applies=BOX)
    hi: list = K([0.2, 0.04], "upper corner", "m", "vec", applies=BOX)
    cells: list = K([100, 20], "cells per axis", "", "ivec", applies=BOX)
    diagonal: str = K(
        "right", "triangle diagonals", choices=("right", "crossed"), applies=("rectangle",)
    )
    length: float = K(
        _FG.length_up + _FG.filter_thickness + _FG.length_down,
        "channel length (inlet at x = 0, outlet at x = length)",
        "m",
        gt=0,
        applies=("filter_channel",),
    )
    height: float = K(_FG.height, "channel height (y)", "m", gt=0, applies=("filter_channel",))
    h_filter: float = K(
        _FG.h_filter, "cell size near the filter band", "m", gt=0, applies=("filter_channel",)
    )
    h_coarse: float = K(
        _FG.h_coarse, "cell size far from the filter", "m", gt=0, applies=("filter_channel",)
    )
    fine_width: float = K(
        _FG.fine_width,
        "width of the fine zone upstream of the band (and downstream, unless "
        "fine_width_down is given)",
        "m",
        gt=0,
        applies=("filter_channel",),
    )
    h_band: float = K(
        0.0,
        "cell size inside the filter band, if below h_filter (0: h_filter); e.g. a VANS "
        "mesh, whose cells at the deposit are 1.5 d",
        "m",
        ge=0,
        applies=("filter_channel",),
    )
    fine_width_down: float = K(
        0.0,
        "width of the fine zone downstream of the band (0: fine_width); the cells grow to "
        "h_coarse over 3 fine_width on both sides",
        "m",
        ge=0,
        applies=("filter_channel",),
    )
    file: str = K(
        "",
        "the .msh file (relative to the case file); its boundary physical groups are "
        "the [boundary] tag names",
        applies=("gmsh",),
    )


BC_TYPES = ("inlet", "wall", "outlet", "symmetry")


@dataclass
class BoundaryCondition:
    """One boundary tag's condition: ``tag = { type = "...", ... }`` in ``[boundary]``."""

    type: str = K(
        "wall", "inlet, wall (no slip), outlet (traction free), symmetry", choices=BC_TYPES
    )
    velocity: float = K(
        INLET_VELOCITY, "inlet: mean inflow speed along +x (no inflow: a wall)", "m/s", gt=0
    )
    profile: str = K("uniform", "inlet: uniform or parabolic", choices=("uniform", "parabolic"))
    ramp_time: float = K(RAMP_TIME, "inlet: smooth start of the inflow over this time", "s", ge=0)
    exact_flow_rate: bool = K(True, "inlet: rescale the discrete inflow to the exact flux")
    backflow: float = K(
        1.0, "outlet: backflow stabilization beta (1: on, 0: off; fem_dem.fluid.Outlet)", ge=0
    )


_INLET_ONLY = ("velocity", "profile", "ramp_time", "exact_flow_rate")


def _default_boundary() -> dict:
    return {
        "inlet": BoundaryCondition(type="inlet"),
        "wall": BoundaryCondition(type="wall"),
        "outlet": BoundaryCondition(type="outlet"),
    }


@dataclass
class FluidSection:
    """The liquid and its solver (``FluidParameters``)."""

    density: float = K(FluidParameters.rho, "liquid density", "kg/m^3", gt=0)
    viscosity: float = K(FluidParameters.mu, "dynamic viscosity", "Pa s", gt=0)
    permeability: float = K(
        FluidParameters.K,
        "permeability of the penalized (resolved) particles' material: the Brinkman "
        "penalty (small: impermeable)",
        "m^2",
        gt=0,
    )
    penalty_exponent: float = K(FluidParameters.eta, "eta in chi_s^eta mu / K", gt=0)
    stabilization: bool = K(FluidParameters.stabilization, "SUPG + grad-div stabilization")
    linear_solver: str = K(
        "direct",
        "the coupled scheme's linear solver: direct, direct-distributed or iterative",
        choices=LINEAR_SOLVERS,
    )
    scheme: str = K(
        FluidParameters.scheme,
        "transient step: coupled (one velocity-pressure solve) or projection "
        "(incremental pressure correction, faster)",
        choices=SCHEMES,
    )


PARTICLE_KINDS = ("none", "lattice", "file")
_LATTICE = ("lattice",)


@dataclass
class ParticlesSection:
    """The particles at t = 0, and gravity (which acts on every particle)."""

    kind: str = K(
        "none",
        "none, lattice (a jittered lattice filling the box [lo, hi] from its top) or file "
        "(a CSV with a header line: x,y[,z],diameter)",
        choices=PARTICLE_KINDS,
    )
    count: int = K(200, "number of particles", ge=0, applies=_LATTICE)
    diameter: float = K(2e-3, "diameter", "m", gt=0, applies=("lattice", "file"))
    density: float = K(2500.0, "density", "kg/m^3", gt=0, applies=("lattice", "file"))
    lo: list = K(
        [0.005, 0.005], "lower corner of the region they fill", "m", "vec", applies=_LATTICE
    )
    hi: list = K([0.045, 0.035], "upper corner of that region", "m", "vec", applies=_LATTICE)
    spacing: float = K(
        1.3, "lattice spacing in diameters (>= 1 + jitter: no overlaps)", gt=0, applies=_LATTICE
    )
    jitter: float = K(0.2, "random shift of each particle, in diameters", ge=0, applies=_LATTICE)
    seed: int = K(0, "random seed of the jitter", ge=0, applies=_LATTICE)
    file: str = K(
        "",
        "CSV file (relative to the case) whose first line names the columns, in any order: "
        "x, y[, z] and diameter (or d) or radius (or r), e.g. x,y,diameter",
        applies=("file",),
    )
    material: int = K(
        0, "material (index into [[contacts.material]])", ge=0, applies=("lattice", "file")
    )
    gravity: list = K(
        [0.0, -G],
        "gravity, one component per axis (3D: [0, 0, -9.81] unless given)",
        "m/s^2",
        "vec",
    )


@dataclass
class InjectionSection:
    """Particles injected while the run goes on (``fem_dem.coupling.injection``: N
    particles at a rate from t_start, placed at random in the box [lo, hi] apart from
    the others and the walls). The region, count, rate, diameter and density default to
    the filter case of docs/method.md 7 (2 mL of 2 mm glass beads); the rest are
    ``InjectionParameters``' defaults."""

    enabled: bool = K(True, "inject particles (a case without [injection] has none)")
    lo: list = K([0.005, 0.005], "lower corner of the injection region", "m", "vec")
    hi: list = K([0.045, 0.035], "upper corner of the injection region", "m", "vec")
    count: int = K(20, "particles to inject in all", ge=1)
    rate: float = K(200.0, "injection rate", "particles/s", gt=0)
    t_start: float = K(
        _INJ["t_start"], "injection starts (the liquid runs alone before)", "s", ge=0
    )
    diameter: float = K(2e-3, "mean diameter", "m", gt=0)
    diameter_spread: float = K(
        _INJ["diameter_spread"], "relative spread of the diameters (uniform)", ge=0, lt=1
    )
    density: float = K(2500.0, "density", "kg/m^3", gt=0)
    material: int = K(_INJ["material"], "material (index into [[contacts.material]])", ge=0)
    velocity: str | list = K(
        _INJ["velocity"],
        'initial velocity: "fluid" (the local liquid\'s) or a vector',
        "m/s",
        "vel",
    )
    seed: int = K(_INJ["seed"], "random seed of the diameters and positions", ge=0)
    max_tries: int = K(_INJ["max_tries"], "positions tried per particle before waiting", ge=1)


@dataclass
class MaterialSection:
    """One particle material (``Material``); the walls take the first."""

    E: float = K(Material.E, "Young's modulus", "Pa", gt=0)
    nu: float = K(Material.nu, "Poisson's ratio", ge=0, lt=0.5)
    restitution: float = K(Material.restitution, "normal restitution", gt=0, le=1)
    friction: float = K(Material.friction, "Coulomb friction coefficient", ge=0)
    rolling_friction: float = K(Material.rolling_friction, "rolling friction (0: off)", ge=0)


CONTACT_MODELS = ("hertz", "linear", "nonsmooth")


@dataclass
class ContactsSection:
    """Contacts (``DEM``): soft Hertz-Mindlin or linear with sub-steps, or non-smooth."""

    model: str = K(
        _DEM_DEFAULTS["model"],
        "hertz (Hertz-Mindlin), linear (spring-dashpot) or nonsmooth (hard, perfectly "
        "inelastic, one DEM step per fluid step unless substeps says more)",
        choices=CONTACT_MODELS,
    )
    substeps: int = K(
        0,
        "DEM steps per fluid step (0: soft contacts take enough for rayleigh_fraction, "
        "non-smooth 1)",
        ge=0,
    )
    rayleigh_fraction: float = K(
        _DEM_DEFAULTS["rayleigh_fraction"], "soft contacts: largest DEM step / Rayleigh time", gt=0
    )
    k_linear: float = K(0.0, "linear model: spring stiffness", "N/m", ge=0)
    omega: float = K(_DEM_DEFAULTS["omega"], "non-smooth solver relaxation", gt=0, lt=2)
    tol: float = K(_DEM_DEFAULTS["tol"], "non-smooth gap tolerance, in smallest diameters", gt=0)
    max_iterations: int = K(_DEM_DEFAULTS["max_iterations"], "non-smooth iteration cap", ge=1)
    rotation: bool = K(_DEM_DEFAULTS["rotation"], "particles rotate")
    law_2d: str = K(
        _DEM_DEFAULTS["law_2d"],
        "2D Hertz: bead_row (each disk a row of beads along the depth: the force per unit "
        "depth) or per_disk (the sphere's force on a metre of disk: far too soft)",
        choices=LAWS_2D,
    )
    material: list = field(default_factory=lambda: [MaterialSection()])


_CP = CouplingParameters()
METHODS = ("brinkman", "vans")


@dataclass
class CouplingSection:
    """How particles and liquid act on each other (``CouplingParameters``)."""

    method: str = K(
        "brinkman",
        "brinkman (Navier-Stokes with the penalized, resolved particles; unresolved ones "
        "by unresolved_sink) or vans (volume-averaged Navier-Stokes, every particle "
        "unresolved: unresolved_sink = vans)",
        choices=METHODS,
    )
    vans_model: str = K(
        "A",
        "vans: A (the pressure gradient and the stress on both phases; the particles get "
        "the pressure-gradient force and the drag) or B (on the liquid alone; the particles "
        "get the drag over the void fraction)",
        choices=("A", "B"),
    )
    drag_law: str = K(_CP.drag_law, "drag law of unresolved particles (fem_dem.coupling.drag)")
    resolved_ratio: float = K(
        _CP.resolved_ratio, "d/h above which a particle is resolved (penalized)", gt=0
    )
    unresolved_sink: str = K(
        _CP.unresolved_sink,
        "drag (point forces), penalty, averaged (dense regions: spread over a ball), or "
        "vans (the volume-averaged fluid and coupling)",
        choices=SINKS,
    )
    void_fraction_kernel: str = K(
        _CP.void_fraction_kernel,
        "averaged / vans: spread a particle over a ball (of radius smoothing_length), into "
        "the cell of its centre, or by its exact overlaps with the cells",
        choices=KERNELS,
    )
    smoothing_length: float = K(
        _CP.smoothing_length, "radius of the drag's averaging ball (0: point forces)", "m", ge=0
    )
    kernel_order: int = K(_CP.kernel_order, "quadrature order of that ball", ge=1, le=16)
    ball_order: int = K(
        _CP.ball_order, "3D quadrature order of the averaged sink's ball", ge=1, le=16
    )
    void_fraction_filter: float = K(
        _CP.void_fraction_filter, "vans: Helmholtz filter length of the void fraction", "m", ge=0
    )
    projection_order: int = K(
        _CP.projection_order, "quadrature order of the 3D solid fraction", ge=1, le=16
    )
    min_void_fraction: float = K(
        _CP.min_void_fraction, "lower bound of the void fraction of dense closures", gt=0, lt=1
    )
    void_fraction_3d: bool = K(_CP.void_fraction_3d, "2D: give closures the 3D-equivalent void")


@dataclass
class FilterSection:
    """A porous filter band across the channel, x in [x, x + thickness] (Darcy)."""

    enabled: bool = K(True, "a filter band (a case without [filter] has none)")
    x: float = K(_FG.length_up, "upstream face of the band", "m")
    thickness: float = K(_FG.filter_thickness, "band thickness", "m", gt=0)
    permeability: float = K(FluidParameters.K_f, "filter permeability K_f", "m^2", gt=0)
    face_wall: bool = K(True, "the upstream face stops the particles (a DEM wall)")
    probe_distance: float = K(
        PROBE_DISTANCE,
        "pressure drop: the upstream cross-section this far before the band's face (place "
        "it upstream of the deposit's furthest extent), and the downstream one as far "
        "behind the band (unless probe_behind is given)",
        "m",
        gt=0,
    )
    probe_behind: float = K(
        0.0,
        "pressure drop: the downstream cross-section this far behind the band (0: "
        "probe_distance)",
        "m",
        ge=0,
    )
    deposit_speed: float = K(
        0.01, "deposited: slower than this and touching the face or the deposit", "m/s", gt=0
    )


@dataclass
class TimeSection:
    """Time stepping."""

    dt: float = K(2e-4, "fluid (coupling) time step", "s", gt=0)
    t_end: float = K(5.0, "end time", "s", gt=0)
    cfl_max: float = K(
        1.0, "largest accepted CFL number (velocity scale x dt / smallest cell)", gt=0
    )
    speed_limit: float = K(
        0.0,
        "the run stops if a particle or the liquid goes faster (0: 20 x the case's velocity "
        "scale, the larger of inflow, settling and injection speeds)",
        "m/s",
        ge=0,
    )


@dataclass
class OutputSection:
    """What the run writes (``fem-dem run --out DIR``; default output/<case name>)."""

    every: int = K(50, "fields and particles every N steps (and at the end)", ge=1)
    checkpoint_every: int = K(500, "a checkpoint every N steps (0: only at the end)", ge=0)
    fields: bool = K(True, "XDMF of u, p, chi_s, solid_fraction")
    particles: bool = K(True, "particles as .vtp files + a .pvd collection")
    snapshots: bool = K(
        False, "PNG snapshots (pyvista, off-screen): liquid speed, pressure, particles"
    )
    snapshot_every: int = K(1, "a snapshot every N output steps (and at the end)", ge=1)
    plots: bool = K(True, "PNG plots of the time series at the end (matplotlib)")
    progress_every: float = K(10.0, "a progress line every this many seconds", "s", gt=0)
    mean_window: float = K(
        0.5, "summary.json: the means over the last this many seconds of the run", "s", gt=0
    )


SECTIONS = {
    "mesh": MeshSection,
    "boundary": None,
    "fluid": FluidSection,
    "particles": ParticlesSection,
    "injection": InjectionSection,
    "contacts": ContactsSection,
    "coupling": CouplingSection,
    "filter": FilterSection,
    "time": TimeSection,
    "output": OutputSection,
}


@dataclass
class Case:
    """A whole case; ``path``: its file (relative paths in it start from its folder)."""

    mesh: MeshSection = field(default_factory=MeshSection)
    boundary: dict = field(default_factory=_default_boundary)
    fluid: FluidSection = field(default_factory=FluidSection)
    particles: ParticlesSection = field(default_factory=ParticlesSection)
    injection: InjectionSection = field(default_factory=InjectionSection)
    contacts: ContactsSection = field(default_factory=ContactsSection)
    coupling: CouplingSection = field(default_factory=CouplingSection)
    filter: FilterSection = field(default_factory=FilterSection)
    time: TimeSection = field(default_factory=TimeSection)
    output: OutputSection = field(default_factory=OutputSection)
    path: Path | None = None
    given: set = field(default_factory=set)  # the keys the file (or --set) gave
    # the keys whose value ``load`` refused (their defaults stand in): the checks that
    # need one of them are skipped rather than judge the default
    refused: set = field(default_factory=set, compare=False, repr=False)

    @property
    def name(self) -> str:
        return self.path.stem if self.path else "case"

    def resolve(self, p: str) -> Path:
        """A path of the case, relative to the case file's folder."""
        q = Path(p)
        if not q.is_absolute() and self.path is not None:
            q = self.path.parent / q
        return q

    @property
    def dim(self) -> int:
        return mesh_info(self).dim

    @property
    def gravity(self) -> np.ndarray:
        d = self.dim
        g = np.zeros(3)
        if "particles.gravity" not in self.given and d == 3:
            g[2] = -G
        else:
            v = self.particles.gravity
            g[: len(v)] = v
        return g

    def to_dict(self) -> dict:
        """The case as plain data (what ``case_to_toml`` writes; JSON-able)."""
        out = {}
        for name in SECTIONS:
            sec = getattr(self, name)
            if name == "boundary":
                out[name] = {t: _bc_dict(bc) for t, bc in sec.items()}
            else:
                d = dataclasses.asdict(sec)
                out[name] = {k: v for k, v in d.items() if _applies(sec, k)}
        return out


def default_case() -> Case:
    """The case every key defaults to: the filter-clogging case of docs/method.md 7."""
    return Case()


@dataclass
class Problem:
    """One problem of a case: the key (``section.key``) and what is wrong and the fix."""

    key: str
    message: str
    refers: str = ""  # the key it bears on, if not its own (an unknown key's nearest name)

    def __str__(self) -> str:
        return f"{self.key}: {self.message}"


# ------------------------------------------------------------------------ loading
def _kind_name(kind: str) -> str:
    return {
        "float": "a number",
        "int": "an integer",
        "bool": "true or false",
        "str": "a string",
        "vec": "a list of numbers, one per axis",
        "ivec": "a list of integers, one per axis",
        "vel": '"fluid" or a list of numbers, one per axis',
    }[kind]


def toml_repr(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(toml_repr(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {toml_repr(x)}" for k, x in v.items()) + " }"
    return json.dumps(str(v))


def _is_num(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _convert(key: str, value, meta: dict, problems: list) -> object:
    """The value of one key, type-checked and bounds-checked (problems appended)."""
    kind = meta["kind"]
    bad = None
    if kind == "float":
        if not _is_num(value):
            bad = f"must be {_kind_name(kind)}{_unit(meta)}, got {toml_repr(value)}"
        else:
            value = float(value)
    elif kind == "int":
        if not (isinstance(value, int) and not isinstance(value, bool)):
            bad = f"must be {_kind_name(kind)}, got {toml_repr(value)}"
    elif kind == "bool":
        if not isinstance(value, bool):
            bad = f"must be true or false, got {toml_repr(value)}"
    elif kind == "str":
        if not isinstance(value, str):
            bad = f"must be a string (in quotes), got {toml_repr(value)}"
    elif kind in ("vec", "ivec", "vel"):
        if kind == "vel" and isinstance(value, str):
            if value != "fluid":
                bad = f'must be "fluid" or a list of numbers, got {toml_repr(value)}'
        elif not (isinstance(value, list) and value):
            bad = f"must be {_kind_name(kind)}{_unit(meta)}, got {toml_repr(value)}"
        elif kind == "ivec" and not all(
            isinstance(x, int) and not isinstance(x, bool) for x in value
        ):
            bad = f"must be a list of integers, got {toml_repr(value)}"
        elif not all(_is_num(x) for x in value):
            bad = f"must be a list of numbers{_unit(meta)}, got {toml_repr(value)}"
        elif kind != "ivec":
            value = [float(x) for x in value]
    if bad is None:
        nums = [value] if _is_num(value) else value if isinstance(value, list) else []
        if any(not math.isfinite(x) for x in nums):
            bad = f"must be finite, got {toml_repr(value)}: give a number"
    if bad is None and "choices" in meta and value not in meta["choices"]:
        near = difflib.get_close_matches(str(value), [str(c) for c in meta["choices"]], 1)
        hint = f" (did you mean {near[0]!r}?)" if near else ""
        bad = f"must be one of {list(meta['choices'])}, got {toml_repr(value)}{hint}"
    if bad is None:
        nums = [value] if _is_num(value) else value if isinstance(value, list) else []
        for x in nums:
            if "gt" in meta and not x > meta["gt"]:
                bad = f"must be > {meta['gt']}{_unit(meta)}, got {toml_repr(value)}"
            elif "ge" in meta and not x >= meta["ge"]:
                bad = f"must be >= {meta['ge']}{_unit(meta)}, got {toml_repr(value)}"
            elif "lt" in meta and not x < meta["lt"]:
                bad = f"must be < {meta['lt']}{_unit(meta)}, got {toml_repr(value)}"
            elif "le" in meta and not x <= meta["le"]:
                bad = f"must be <= {meta['le']}{_unit(meta)}, got {toml_repr(value)}"
            if bad:
                break
        if kind == "ivec" and bad is None and any(x < 1 for x in value):
            bad = f"must be integers >= 1, got {toml_repr(value)}"
    if bad is not None:
        problems.append(Problem(key, f"{bad} ({meta['doc']})"))
        return None
    return value


def _unit(meta) -> str:
    return f" ({meta['unit']})" if meta.get("unit") else ""


def _unknown(key: str, valid, what: str = "key") -> Problem:
    prefix, _, name = key.rpartition(".")
    near = difflib.get_close_matches(name, list(valid), 1, 0.6)
    hint = f"did you mean '{near[0]}'? " if near else ""
    refers = (f"{prefix}.{near[0]}" if prefix else near[0]) if near else ""
    return Problem(key, f"unknown {what}; {hint}valid: {', '.join(valid)}", refers)


def _fill(cls, raw, prefix: str, problems: list, given: set, skip=()):
    """An instance of the section dataclass ``cls`` from the table ``raw``."""
    if not isinstance(raw, dict):
        problems.append(Problem(prefix, f"must be a table ([{prefix}]), got {toml_repr(raw)}"))
        return cls()
    fields = {f.name: f for f in dataclasses.fields(cls)}
    values = {}
    for k, v in raw.items():
        key = f"{prefix}.{k}"
        if k in skip:
            continue
        if k not in fields:
            problems.append(_unknown(key, list(fields)))
            continue
        got = _convert(key, v, fields[k].metadata, problems)
        if got is not None:
            values[k] = got
            given.add(key)
    return cls(**values)


def _applies(sec, name: str) -> bool:
    """Whether a key of a section applies to its kind (mesh kinds, particle kinds)."""
    f = {f.name: f for f in dataclasses.fields(sec)}[name]
    applies = f.metadata.get("applies")
    return applies is None or getattr(sec, "kind", None) in applies


def _bc_dict(bc: BoundaryCondition) -> dict:
    """The keys of the condition's type: an inlet's own, an outlet's backflow."""
    d = dataclasses.asdict(bc)
    if bc.type == "outlet":
        return {"type": bc.type, "backflow": bc.backflow}
    if bc.type != "inlet":
        return {"type": bc.type}
    d.pop("backflow")
    return d


def _set_override(raw: dict, text: str, problems: list) -> None:
    """Apply ``section.key=value`` (value in TOML syntax, or a bare word) to ``raw``."""
    key, eq, value = text.partition("=")
    key = key.strip()
    parts = key.split(".")
    if not eq or len(parts) < 2 or not all(parts):
        problems.append(
            Problem(
                f"--set {text}",
                "expected section.key=value, e.g. --set time.t_end=0.5 or "
                "--set boundary.inlet.velocity=0.1",
            )
        )
        return
    try:
        v = tomllib.loads(f"v = {value.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        if value.strip() and all(c.isalnum() or c in "-_./" for c in value.strip()):
            v = value.strip()  # a bare word: a string
        else:
            problems.append(
                Problem(
                    f"--set {text}",
                    f"{value.strip()!r} is not a TOML value; write numbers as 1e-3, strings "
                    'as "text", lists as [1, 2], booleans as true/false',
                )
            )
            return
    if parts[0] not in SECTIONS:
        problems.append(_unknown(parts[0], list(SECTIONS), "section (in --set)"))
        return
    d = raw
    for i, p in enumerate(parts[:-1]):
        if isinstance(d, list):
            if not (p.isdigit() and int(p) < len(d)):
                problems.append(Problem(f"--set {key}", f"no entry {p} in {'.'.join(parts[:i])}"))
                return
            d = d[int(p)]
            continue
        d = d.setdefault(p, {})
        if not isinstance(d, dict | list):
            problems.append(Problem(f"--set {key}", f"{'.'.join(parts[: i + 1])} is not a table"))
            return
    if isinstance(d, list):
        problems.append(Problem(f"--set {key}", "give the entry's key after its index"))
        return
    d[parts[-1]] = v


def load(path, overrides=()) -> tuple[Case | None, list[Problem]]:
    """Read a case file (and ``section.key=value`` overrides). Returns the case (None if
    the file cannot be read at all, or sets no key) and the problems of its keys and
    values; the cross-section checks are ``check(case)``. A UTF-8 byte-order mark at its
    start is skipped."""
    path = Path(path)
    fix = "give the path of a .toml case file (`fem-dem defaults > case.toml` writes one)"
    if path.is_dir():
        tomls = sorted(q.name for q in path.glob("*.toml"))[:3]
        if tomls:
            fix = f"give one of its case files ({', '.join(tomls)}, ...)"
    err = _file_problem(path, "case file", fix)
    if err is not None:
        return None, [Problem(str(path), err)]
    try:
        text = path.read_text(encoding="utf-8-sig")  # -sig: without a byte-order mark
    except (OSError, UnicodeDecodeError) as e:
        return None, [Problem(str(path), f"cannot read the case file ({e})")]
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        return None, [
            Problem(
                str(path),
                f"not valid TOML: {e}; fix the syntax there (key = value, strings in quotes, "
                "[section] headers)",
            )
        ]
    if not _count_keys(raw):
        what = "is empty" if not raw else "sets no key (only empty [section] headers)"
        return None, [
            Problem(
                str(path),
                f"the case file {what}: refused, as every key would take its default, the "
                "whole filter-clogging case of docs/method.md 7 (hours). Write your case's "
                "keys into it: start from `fem-dem defaults > case.toml` (every key "
                "explained) or a shipped case such as demos/cases/filter_small.toml",
            )
        ]
    return from_dict(raw, path, overrides)


def _count_keys(raw) -> int:
    """The keys (leaf values) of a parsed TOML table, in its tables and arrays of tables."""
    if isinstance(raw, dict):
        return sum(_count_keys(v) if isinstance(v, dict | list) else 1 for v in raw.values())
    if isinstance(raw, list) and raw and all(isinstance(v, dict) for v in raw):
        return sum(_count_keys(v) for v in raw)
    return 1


def _outside_checkout(path: Path) -> str:
    """A hint for a path that does not exist here: under tools/run's Debian 13 root, a
    path outside the host's folders shared with it may exist on the host only. ""
    elsewhere."""
    if not environment.not_on_host(path):
        return ""
    shared = " and ".join(map(str, environment.host_folders()))
    return (
        f"; under tools/run only {shared} of the host are visible (it runs in a Debian 13 "
        "root), so copy the file into the checkout and give that path (or add its folder to "
        "FEM_DEM_MOUNTS, mounted read-only)"
    )


def _file_problem(path: Path, what: str, fix: str) -> str | None:
    """None if ``path`` is a readable file; else what is wrong with it and ``fix``."""
    if path.is_dir():
        return f"{str(path)!r} is a directory, not a {what}: {fix}"
    if not path.exists():
        return f"no such {what} {str(path)!r}: {fix}{_outside_checkout(path)}"
    try:
        with open(path, "rb"):
            pass
    except OSError as e:
        return (
            f"cannot read the {what} {str(path)!r} ({e.strerror or e}): make it readable "
            f"(its permissions) or {fix}"
        )
    return None


def from_dict(raw: dict, path=None, overrides=()) -> tuple[Case, list[Problem]]:
    """A case from parsed TOML (``load`` without the file)."""
    problems: list[Problem] = []
    raw = json.loads(json.dumps(raw, default=str))  # a deep copy (overrides write into it)
    if "boundary" not in raw:
        raw["boundary"] = {t: _bc_dict(bc) for t, bc in _default_boundary().items()}
    for text in overrides:
        _set_override(raw, text, problems)
    given: set = set()
    case = Case(path=Path(path) if path is not None else None, given=given)
    for name, value in raw.items():
        if name not in SECTIONS:
            problems.append(_unknown(name, list(SECTIONS), "section"))
            continue
        if name == "boundary":
            case.boundary = _load_boundary(value, problems, given)
        elif name == "contacts":
            sec = _fill(ContactsSection, value, name, problems, given, skip=("material",))
            mats = value.get("material", None) if isinstance(value, dict) else None
            if mats is not None:
                if isinstance(mats, dict):
                    mats = [mats]
                if not (isinstance(mats, list) and mats and all(isinstance(m, dict) for m in mats)):
                    problems.append(
                        Problem("contacts.material", "must be [[contacts.material]] tables")
                    )
                else:
                    sec.material = [
                        _fill(MaterialSection, m, f"contacts.material.{i}", problems, given)
                        for i, m in enumerate(mats)
                    ]
            case.contacts = sec
        else:
            setattr(case, name, _fill(SECTIONS[name], value, name, problems, given))
    _resolve_method(case, given, problems)
    # a filter or an injection only where the case has its section
    for name in ("filter", "injection"):
        if name not in raw:
            getattr(case, name).enabled = False
    for p in problems:  # refused values: their defaults stand in, check() skips them
        case.refused.add(p.key.removeprefix("--set ").partition("=")[0].strip())
        if p.refers:
            case.refused.add(p.refers)
    # keys given that do not apply to the chosen kind (not judged by a refused kind)
    for name in ("mesh", "particles"):
        sec = getattr(case, name)
        if any(p.key == f"{name}.kind" for p in problems):
            continue
        for f in dataclasses.fields(sec):
            if f"{name}.{f.name}" in given and not _applies(sec, f.name):
                problems.append(
                    Problem(
                        f"{name}.{f.name}",
                        f"does not apply to {name}.kind = {sec.kind!r} (it is for "
                        f"{', '.join(f.metadata['applies'])}): remove it",
                    )
                )
    return case, problems


def _resolve_method(case: Case, given: set, problems: list) -> None:
    """``coupling.method`` and ``coupling.unresolved_sink`` agree: "vans" sets the sink
    (a sink "vans" alone sets the method); a contradiction is a problem."""
    c = case.coupling
    if c.vans_model != "A" and c.method != "vans" and c.unresolved_sink != "vans":
        problems.append(
            Problem(
                "coupling.vans_model",
                f"is {c.vans_model!r} but the case is not VANS (coupling.method = "
                f"{c.method!r}): set coupling.method = 'vans' or remove the key",
            )
        )
    if c.method == "vans":
        if "coupling.unresolved_sink" in given and c.unresolved_sink != "vans":
            problems.append(
                Problem(
                    "coupling.unresolved_sink",
                    f"is {c.unresolved_sink!r} but coupling.method = 'vans' treats every "
                    "particle as unresolved in the volume-averaged fluid: remove the key "
                    "(or set it to 'vans')",
                )
            )
        c.unresolved_sink = "vans"
    elif c.unresolved_sink == "vans":
        if "coupling.method" in given:
            problems.append(
                Problem(
                    "coupling.method",
                    "is 'brinkman' but coupling.unresolved_sink = 'vans' needs the "
                    "volume-averaged fluid: set coupling.method = 'vans'",
                )
            )
        c.method = "vans"


def _load_boundary(value, problems, given) -> dict:
    if not isinstance(value, dict) or not value:
        problems.append(
            Problem("boundary", 'must be a table of tag = { type = "wall" | "inlet" | ... }')
        )
        return _default_boundary()
    out = {}
    for tag, bc in value.items():
        key = f"boundary.{tag}"
        if isinstance(bc, str):  # wall = "wall"
            bc = {"type": bc}
        if not isinstance(bc, dict):
            problems.append(Problem(key, f'must be {{ type = "wall" }} or similar, got {bc!r}'))
            continue
        if "type" not in bc:
            problems.append(Problem(key, f"needs a type: one of {list(BC_TYPES)}"))
            continue
        cond = _fill(BoundaryCondition, bc, key, problems, given)
        if cond.type != "inlet":
            for k in bc:
                if k in _INLET_ONLY:
                    problems.append(
                        Problem(f"{key}.{k}", f"only an inlet takes {k}; this is a {cond.type}")
                    )
        elif "velocity" not in bc:
            problems.append(Problem(f"{key}.velocity", "an inlet needs its velocity (m/s)"))
        if cond.type != "outlet" and "backflow" in bc:
            problems.append(
                Problem(f"{key}.backflow", f"only an outlet takes backflow; this is a {cond.type}")
            )
        out[tag] = cond
    return out


# ------------------------------------------------------------------------ geometry
@dataclass
class MeshInfo:
    """What the checks need to know about the mesh without building it."""

    dim: int
    lo: np.ndarray  # bounding box
    hi: np.ndarray
    tags: list  # boundary tag names
    h_min: float  # smallest cell size (CFL)
    h_coarse: float  # cell size (longest edge) away from the filter
    h_fine: float  # cell size near the filter
    cells: int  # number of cells (estimate for the filter channel)
    error: str | None = None
    tag_ids: dict = field(default_factory=dict)  # gmsh: boundary name -> physical tag

    def h_at(self, case: Case, lo, hi) -> float:
        """Cell size in the box [lo, hi] (the fine size where it is near the filter)."""
        if case.mesh.kind == "filter_channel":
            f = case.filter
            w, wd = case.mesh.fine_width, fine_down(case.mesh)
            if hi[0] > f.x - w and lo[0] < f.x + f.thickness + wd:
                return self.h_fine
        return self.h_coarse


def behind(f: FilterSection) -> float:
    """The downstream pressure section's distance behind the band."""
    return f.probe_behind or f.probe_distance


def fine_down(m: MeshSection) -> float:
    """The fine zone's width downstream of the band."""
    return m.fine_width_down or m.fine_width


_MESH_INFO_CACHE: dict = {}


def mesh_info(case: Case) -> MeshInfo:
    m = case.mesh
    if m.kind in BOX:
        dim = 2 if m.kind == "rectangle" else 3
        lo = np.array(m.lo + [0.0] * 3)[:dim] if len(m.lo) >= dim else np.zeros(dim)
        hi = np.array(m.hi + [1.0] * 3)[:dim] if len(m.hi) >= dim else np.ones(dim)
        n = np.array((list(m.cells) + [1] * 3)[:dim], dtype=float)
        dx = np.abs(hi - lo) / np.maximum(n, 1)
        h = float(np.sqrt((dx**2).sum()))
        cells = int(np.prod(n)) * (2 if dim == 2 else 6)
        tags = ["inlet", "outlet", "wall"]
        return MeshInfo(dim, lo, hi, tags, float(dx.min()), h, h, cells)
    if m.kind == "filter_channel":
        lo, hi = np.zeros(2), np.array([m.length, m.height])
        fine = min(m.fine_width + fine_down(m) + case.filter.thickness, m.length)
        area_fine, area = fine * m.height, m.length * m.height
        cells = area_fine / (0.3 * m.h_filter**2) + (area - area_fine) / (0.3 * m.h_coarse**2)
        h_min = min(m.h_filter, m.h_band) if m.h_band > 0 else m.h_filter
        if h_min < m.h_filter:  # the band's own cells, and the layers around it
            ring = 4 * m.h_filter * m.height / (0.3 * (0.5 * (h_min + m.h_filter)) ** 2)
            cells += case.filter.thickness * m.height / (0.3 * h_min**2) + ring
        return MeshInfo(
            2, lo, hi, ["inlet", "outlet", "wall"], h_min, m.h_coarse, m.h_filter, int(cells)
        )
    # gmsh file
    path = case.resolve(m.file) if m.file else None
    key = (str(path), path.stat().st_mtime if path and path.exists() else None)
    if key in _MESH_INFO_CACHE:
        return _MESH_INFO_CACHE[key]
    info = _gmsh_info(path)
    _MESH_INFO_CACHE[key] = info
    return info


def _gmsh_info(path: Path | None) -> MeshInfo:
    bad = MeshInfo(2, np.zeros(2), np.ones(2), [], 1.0, 1.0, 1.0, 0)
    if path is None:
        bad.error = "mesh.kind = 'gmsh' needs mesh.file = \"path/to/mesh.msh\""
        return bad
    err = _file_problem(path, "mesh file", "fix mesh.file (a .msh file, relative to the case file)")
    if err is not None:
        bad.error = err
        return bad
    import gmsh

    own = not gmsh.isInitialized()
    if own:
        gmsh.initialize(interruptible=False)
    gmsh.option.setNumber("General.Terminal", 0)
    try:
        gmsh.open(str(path))
        groups = gmsh.model.getPhysicalGroups()
        if not groups:
            bad.error = f"{path} has no physical groups: name the boundaries and the domain"
            return bad
        dim = max(d for d, _ in groups)
        ids = {gmsh.model.getPhysicalName(d, t) or str(t): t for d, t in groups if d == dim - 1}
        tags = list(ids)
        box = gmsh.model.getBoundingBox(-1, -1)
        lo, hi = np.array(box[:3])[:dim], np.array(box[3:])[:dim]
        etypes, etags, _ = gmsh.model.mesh.getElements(dim)
        et = np.concatenate([np.asarray(t) for t in etags]) if len(etags) else np.zeros(0)
        if not len(et):
            bad.error = f"{path} has no {dim}D elements: mesh it (gmsh -{dim})"
            return bad
        emin = np.asarray(gmsh.model.mesh.getElementQualities(et, "minEdge"))
        emax = np.asarray(gmsh.model.mesh.getElementQualities(et, "maxEdge"))
        return MeshInfo(
            dim,
            lo,
            hi,
            tags,
            float(emin.min()),
            float(np.median(emax)),
            float(emax.min()),
            len(et),
            tag_ids=ids,
        )
    except Exception as e:  # gmsh raises plain Exceptions
        bad.error = f"cannot read {path} with gmsh ({e})"
        return bad
    finally:
        gmsh.clear()
        if own:
            gmsh.finalize()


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
    # fluid parameters (FluidParameters.validate has the last word)
    # filter
    f = case.filter
    band = not _refused(case, "filter.enabled", "filter.x", "filter.thickness")
    # the filter's particle wall: its face, normal upstream (runner.build_dem)
    face = f.enabled and f.face_wall and band and not _refused(case, "filter.face_wall")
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
        if inj.t_start >= case.time.t_end and not _refused(case, "injection.t_start", "time.t_end"):
            problems.append(
                Problem(
                    "injection.t_start",
                    f"({inj.t_start:g} s) is not before time.t_end "
                    f"({case.time.t_end:g} s): nothing would be injected",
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
                    f"({t_end:g} s) is not a whole number of steps of time.dt = {dt:g} s "
                    f"({t_end / dt:.6g} steps): the run would go on to {hi_t} s. Use "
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
    tol = float(_DEM_DEFAULTS["overlap_tolerance"])  # what the DEM accepts at the start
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
                    f"Use tol >= {tol_min:.2g} (the default {_DEM_DEFAULTS['tol']:g} is ample)",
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
                    f"updates, about {_fmt_time(5e-8 * sweeps)} at ~50 ns each, where the "
                    f"solver does not converge; the bound is {MAX_SWEEPS:.0e} (about a "
                    f"minute per step). Use max_iterations <= {cap} (the default "
                    f"{_DEM_DEFAULTS['max_iterations']} is what the shipped cases use; the "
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
                    f"{work:.2g} particle-steps, about {_fmt_time(3e-7 * work)} per fluid step "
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

    values = _coupling_values(cs)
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
PARTICLE_COLUMNS = {
    "x": "x",
    "y": "y",
    "z": "z",
    "diameter": "d",
    "d": "d",
    "radius": "r",
    "r": "r",
}
_PARTICLE_FILE_CACHE: dict = {}


def particle_header(dim: int) -> str:
    """The header line a particle file of a ``dim``-D case starts with."""
    return "x,y,diameter" if dim == 2 else "x,y,z,diameter"


def read_particle_file(case: Case) -> tuple[np.ndarray, str | None]:
    """Rows (x, y[, z], diameter) of ``particles.file``; an error message or None.

    The file is a CSV whose first line (after blank lines and # comments) is a header
    naming the columns, in any order: x, y (and z in 3D), and diameter (or d) or radius
    (or r). Other or missing columns, a file without a header, and non-finite values
    or sizes <= 0 are refused with the line to fix."""
    rows, _, err = particle_file_rows(case)
    return rows, err


def particle_file_rows(case: Case) -> tuple[np.ndarray, np.ndarray, str | None]:
    """``read_particle_file`` and each row's line number in the file (from 1)."""
    dim = case.dim
    none = np.zeros((0, dim + 1)), np.zeros(0, int)
    p = case.particles
    if not p.file:
        return (
            *none,
            f"particles.kind = 'file' needs particles.file = \"particles.csv\", a CSV "
            f"with the header {particle_header(dim)}",
        )
    path = case.resolve(p.file)
    err = _file_problem(path, "particle file", "fix particles.file (relative to the case file)")
    if err is not None:
        return *none, err
    st = path.stat()
    key = (str(path.resolve()), st.st_mtime_ns, st.st_size, dim)
    if key not in _PARTICLE_FILE_CACHE:
        _PARTICLE_FILE_CACHE.clear()  # one file at a time (a case has one)
        _PARTICLE_FILE_CACHE[key] = _parse_particle_file(path, dim)
    rows, lines, err = _PARTICLE_FILE_CACHE[key]
    return rows.copy(), lines, err


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _parse_particle_file(path: Path, dim: int) -> tuple[np.ndarray, np.ndarray, str | None]:
    none = np.zeros((0, dim + 1)), np.zeros(0, int)
    header = particle_header(dim)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as e:
        return *none, f"cannot read {str(path)!r} as a text (CSV) file ({e})"
    lines = [
        (i + 1, ln)
        for i, ln in enumerate(text.splitlines())
        if ln.strip() and not ln.lstrip().startswith("#")
    ]
    if not lines:
        return *none, (
            f"{str(path)!r} is empty: give the header line {header} and then one particle "
            "per line"
        )
    hno, htext = lines[0]
    names = [c.strip().strip("\"'").strip().lower() for c in htext.split(",")]
    if all(_is_number(c) for c in names):
        return *none, (
            f"{str(path)!r} has no header line (line {hno} is numbers: "
            f"{htext.strip()[:60]!r}): add the line {header} (the columns' names, in "
            "their order; radius instead of diameter if they are radii) as its first line"
        )
    unknown = [c for c in names if c not in PARTICLE_COLUMNS]
    if unknown:
        return *none, (
            f"{str(path)!r}, line {hno} (the header): unknown column(s) "
            f"{', '.join(repr(c) for c in unknown)}; the columns are x, y"
            f"{', z' if dim == 3 else ''} and diameter (or d) or radius (or r): rename "
            f"them (e.g. {header}) or remove those columns"
        )
    canon = [PARTICLE_COLUMNS[c] for c in names]
    twice = sorted({c for c in canon if canon.count(c) > 1})
    size = [c for c in ("d", "r") if c in canon]
    need = ["x", "y", "z"][:dim]
    missing = [c for c in need if c not in canon]
    fix = f"the header must name x, y{', z' if dim == 3 else ''} and diameter (e.g. {header})"
    bad = None
    if twice:
        bad = f"column(s) {', '.join(twice)} given more than once"
    elif dim == 2 and "z" in canon:
        bad = "has a z column but the mesh is 2D"
    elif missing:
        bad = f"has no {', '.join(missing)} column (the mesh is {dim}D)"
    elif len(size) != 1:
        bad = "gives both a diameter and a radius" if size else "has no diameter column"
    if bad:
        return *none, f"{str(path)!r}, line {hno} (the header {htext.strip()!r}): {bad}; {fix}"
    body = lines[1:]
    if not body:
        return *none, (
            f"{str(path)!r} has the header but no particles: add one line per particle "
            f"({header}), or set particles.kind = 'none'"
        )
    nos = np.array([no for no, _ in body], dtype=int)
    try:
        a = np.loadtxt([ln for _, ln in body], delimiter=",", ndmin=2, dtype=float)
        if a.shape[1] != len(names):
            raise ValueError
    except ValueError:  # find the line
        for no, ln in body:
            parts = ln.split(",")
            if len(parts) != len(names):
                return *none, (
                    f"{str(path)!r}, line {no}: {len(parts)} values but the header "
                    f"names {len(names)} columns ({htext.strip()}): fix the line"
                )
            if not all(_is_number(v) for v in parts):
                return *none, (
                    f"{str(path)!r}, line {no}: not a number in {ln.strip()[:60]!r}: "
                    "write plain numbers (e.g. 0.0125 or 1.25e-2), separated by commas"
                )
        return *none, f"cannot read {str(path)!r} as a CSV of numbers"
    col = {c: a[:, canon.index(c)] for c in canon}
    dd = col["d"] if "d" in col else 2.0 * col["r"]
    rows = np.column_stack([col[c] for c in need] + [dd])
    finite = np.isfinite(rows).all(axis=1)
    if not finite.all():
        k = int(np.flatnonzero(~finite)[0])
        return *none, (
            f"{str(path)!r}, line {nos[k]}: a value is not finite "
            f"({rows[k].tolist()}): give finite numbers"
        )
    if np.any(dd <= 0):
        k = int(np.flatnonzero(dd <= 0)[0])
        what = "diameter" if "d" in col else "radius"
        return *none, (
            f"{str(path)!r}, line {nos[k]}: the {what} is {a[k, canon.index(what[0])]:g}; "
            "sizes must be > 0 (m)"
        )
    return rows, nos, None


def fluid_parameters(case: Case) -> FluidParameters:
    fl = case.fluid
    return FluidParameters(
        rho=fl.density,
        mu=fl.viscosity,
        K=fl.permeability,
        eta=fl.penalty_exponent,
        K_f=case.filter.permeability,
        stabilization=fl.stabilization,
        scheme=fl.scheme,
    )


def injection_parameters(inj: InjectionSection) -> InjectionParameters:
    """The ``InjectionParameters`` of an [injection] section."""
    names = {f.name for f in dataclasses.fields(InjectionParameters)}
    kw = {k: v for k, v in dataclasses.asdict(inj).items() if k in names}
    kw["lo"], kw["hi"] = tuple(inj.lo), tuple(inj.hi)
    if not isinstance(inj.velocity, str):
        kw["velocity"] = tuple(inj.velocity)
    return InjectionParameters(**kw)


def _coupling_values(cs: CouplingSection) -> dict:
    """The CouplingParameters keys of the section (``method`` is the case's own)."""
    values = dataclasses.asdict(cs)
    values.pop("method")
    values.pop("vans_model")
    return values


def coupling_parameters(case: Case) -> CouplingParameters:
    return CouplingParameters(**_coupling_values(case.coupling))


def materials(case: Case) -> list[Material]:
    return [Material(**dataclasses.asdict(m)) for m in case.contacts.material]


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
            f"~{_fmt_time(wall)} on {ranks} rank(s) ({steps} steps, ~{dofs} " "dofs; rough, +-2x)",
        )
    )
    return out


def _fmt_time(s: float) -> str:
    if s < 120:
        return f"{s:.0f} s"
    if s < 7200:
        return f"{s / 60:.0f} min"
    return f"{s / 3600:.1f} h"


# ------------------------------------------------------------------------ writing
_SECTION_DOCS = {
    "boundary": "Boundary conditions, one per boundary tag of the mesh (built-in meshes: "
    "inlet at x = min, outlet at x = max, wall elsewhere; a gmsh file: its physical "
    "group names). Types: inlet (velocity m/s along +x, profile uniform|parabolic, "
    "ramp_time s, exact_flow_rate), wall (no slip; also a wall for the particles on "
    "built-in meshes), outlet (traction free; particles leave through it), symmetry "
    "(free slip, axis-aligned).",
}


def case_to_toml(case: Case, comments: bool = False) -> str:
    """The case as TOML text. ``comments``: every key's meaning and unit above it, and the
    keys that do not apply to the chosen kinds as comments (``fem-dem defaults``)."""
    lines = []
    if comments:
        lines += [
            "# fem-dem case file: every key with its default and meaning.",
            "# Check it with `fem-dem check CASE`, run it with `fem-dem run CASE`.",
            "# Units SI. Keys marked (for ...) apply only to that kind.",
            "",
        ]
    for name, cls in SECTIONS.items():
        sec = getattr(case, name)
        if comments:
            doc = _SECTION_DOCS.get(name) or (cls.__doc__ or "").strip()
            lines += _wrap(doc)
        lines.append(f"[{name}]")
        if name == "boundary":
            for tag, bc in sec.items():
                lines.append(f"{tag} = {toml_repr(_bc_dict(bc))}")
            lines.append("")
            continue
        for f in dataclasses.fields(sec):
            if name == "contacts" and f.name == "material":
                continue
            value = getattr(sec, f.name)
            if name == "particles" and f.name == "gravity":
                value = [float(x) for x in case.gravity[: case.dim]]
            applies = _applies(sec, f.name)
            if not applies and not comments:
                continue
            if comments:
                unit = f" ({f.metadata['unit']})" if f.metadata.get("unit") else ""
                only = ""
                if not applies:
                    only = f" (for {', '.join(f.metadata['applies'])})"
                lines += _wrap(f"{f.metadata['doc']}{unit}{only}")
            lines.append(("" if applies else "# ") + f"{f.name} = {toml_repr(value)}")
        if name == "contacts":
            for mat in sec.material:
                lines.append("")
                if comments:
                    lines += _wrap((MaterialSection.__doc__ or "").strip())
                lines.append("[[contacts.material]]")
                for f in dataclasses.fields(mat):
                    if comments:
                        unit = f" ({f.metadata['unit']})" if f.metadata.get("unit") else ""
                        lines += _wrap(f"{f.metadata['doc']}{unit}")
                    lines.append(f"{f.name} = {toml_repr(getattr(mat, f.name))}")
        lines.append("")
    return "\n".join(lines)


def _wrap(text: str, width: int = 88) -> list[str]:
    import textwrap

    return ["# " + ln for ln in textwrap.wrap(text, width - 2)]


# ------------------------------------------------------------------------ fingerprint
_NOT_STATE = {"time.t_end", "time.speed_limit", "time.cfl_max"}
# keys added after runs had been fingerprinted, each at the value that gives the
# behaviour before it existed: left out of the fingerprint at that value, so that a
# run of an earlier version stays finished and resumable
_LATER_KEYS = {"coupling.vans_model": "A", "coupling.void_fraction_kernel": "ball"}


def fingerprint_items(case: Case) -> dict:
    """The keys that define a run's state (everything but the end time, the running
    checks and the outputs), flattened to ``section.key: value``."""
    flat = {}

    def walk(prefix, v):
        if isinstance(v, dict):
            for k, x in v.items():
                walk(f"{prefix}.{k}" if prefix else k, x)
        elif isinstance(v, list) and v and isinstance(v[0], dict):
            for i, x in enumerate(v):
                walk(f"{prefix}.{i}", x)
        else:
            flat[prefix] = v

    d = case.to_dict()
    d.pop("output")
    walk("", d)
    for k in _NOT_STATE:
        flat.pop(k, None)
    for k, v in _LATER_KEYS.items():
        if flat.get(k) == v:
            del flat[k]
    if case.mesh.kind == "gmsh":  # the file's content, not only its name
        path = case.resolve(case.mesh.file)
        if path.is_file():
            flat["mesh.file_sha256"] = hashlib.sha256(path.read_bytes()).hexdigest()
    if case.particles.kind == "file":
        path = case.resolve(case.particles.file)
        if path.is_file():
            flat["particles.file_sha256"] = hashlib.sha256(path.read_bytes()).hexdigest()
    return flat


def fingerprint(case: Case) -> str:
    items = fingerprint_items(case)
    return hashlib.sha256(json.dumps(items, sort_keys=True).encode()).hexdigest()[:16]


def load_checked(path, overrides=(), prog: str = "run") -> tuple[Case | None, list[Problem]]:
    """Load and check a case; print its problems on stderr (once, on the launch's first
    rank). Returns (case, problems)."""
    import sys

    case, problems = load(path, overrides)
    if case is not None:
        seen = {p.key for p in problems}
        problems += [p for p in check(case) if p.key not in seen]
    if problems and environment.launched_rank() == 0:
        n = len(problems)
        print(f"fem-dem {prog}: {path}: {n} problem{'s' if n > 1 else ''}:", file=sys.stderr)
        for p in problems:
            print(f"  {p}", file=sys.stderr)
    return case, problems
