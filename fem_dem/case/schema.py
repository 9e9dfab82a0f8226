"""The case schema: one dataclass per section, whose fields are the keys with their
defaults, units, meaning and checks (``K``); the whole ``Case``; a ``Problem``."""

from __future__ import annotations

import dataclasses
import inspect
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fem_dem.cases.filter_geometry import (
    INLET_VELOCITY,
    PROBE_DISTANCE,
    RAMP_TIME,
    FilterGeometry,
)
from fem_dem.constants import G
from fem_dem.coupling import sinks
from fem_dem.coupling.parameters import (
    FORCES,
    KERNELS,
    SINKS,
    CouplingParameters,
    InjectionParameters,
)
from fem_dem.dem.engine import DEM, LAWS_2D
from fem_dem.dem.state import Material
from fem_dem.fluid.parameters import LINEAR_SOLVERS, SCHEMES, FluidParameters

DEM_DEFAULTS = {k: p.default for k, p in inspect.signature(DEM.__init__).parameters.items()}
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
        "rectangle (2D, triangles), box (3D, tetrahedra), filter_channel (graded gmsh "
        "mesh fitted to the [filter] band: 2D, or 3D with a depth) or gmsh (a .msh file)",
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
    depth: float = K(
        0.0,
        "channel depth (z): 0 is the 2D channel, > 0 the 3D one (tetrahedra, walls at "
        "y and z; the rig's depth is 0.0314)",
        "m",
        ge=0,
        applies=("filter_channel",),
    )
    half_depth: bool = K(
        False,
        "3D only: mesh z in [0, depth / 2], the mid-depth plane a boundary tag "
        "'symmetry' (give it a symmetry condition): half the cells for a flow and a "
        "deposit symmetric about mid-depth",
        applies=("filter_channel",),
    )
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
    temperature: float = K(
        0.0,
        "with [heat]: this boundary's fixed temperature (0: none; an inlet without it "
        "takes heat.temperature, other boundaries are adiabatic unless heat_flux)",
        "K",
        ge=0,
    )
    heat_flux: float = K(
        0.0, "with [heat]: heat flux into the liquid (not at an inlet; 0: adiabatic)", "W/m^2"
    )


INLET_ONLY = ("velocity", "profile", "ramp_time", "exact_flow_rate")
HEAT_KEYS = ("temperature", "heat_flux")


def default_boundary() -> dict:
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
    projection_graddiv: str = K(
        "auto",
        "the projection scheme's grad-div term, by velocity component: auto (3D only), "
        "on or off (docs/method.md section 2)",
        choices=("auto", "on", "off"),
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
DEM_ENGINES = ("numba", "lammps")


@dataclass
class ContactsSection:
    """Contacts (``DEM``): soft Hertz-Mindlin or linear with sub-steps, or non-smooth."""

    model: str = K(
        DEM_DEFAULTS["model"],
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
        DEM_DEFAULTS["rayleigh_fraction"],
        "soft contacts: largest DEM step / Rayleigh time (at most 0.5: the DEM warns above "
        "0.2; velocity Verlet on a Hertz contact gains energy from about 0.8 and blows up "
        "at 1, and 0.5 keeps a margin below that)",
        gt=0,
        le=0.5,
    )
    k_linear: float = K(0.0, "linear model: spring stiffness", "N/m", ge=0)
    omega: float = K(DEM_DEFAULTS["omega"], "non-smooth solver relaxation", gt=0, lt=2)
    tol: float = K(DEM_DEFAULTS["tol"], "non-smooth gap tolerance, in smallest diameters", gt=0)
    max_iterations: int = K(DEM_DEFAULTS["max_iterations"], "non-smooth iteration cap", ge=1)
    rotation: bool = K(DEM_DEFAULTS["rotation"], "particles rotate")
    law_2d: str = K(
        DEM_DEFAULTS["law_2d"],
        "2D Hertz: bead_row (each disk a row of beads along the depth: the force per unit "
        "depth) or per_disk (the sphere's force on a metre of disk: far too soft)",
        choices=LAWS_2D,
    )
    engine: str = K(
        "numba",
        "the DEM engine: numba (fem-dem's own, every rank holds every particle; 2D and 3D, "
        "soft and non-smooth contacts) or lammps (LAMMPS's GRANULAR package, the "
        "particles decomposed over the ranks; 3D soft contacts; Debian package "
        "python3-lammps)",
        choices=DEM_ENGINES,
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
        "the unresolved particles' method: " + sinks.describe(),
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
    forces: list = K(
        [],
        "unresolved particles' forces beyond the drag and the pressure-gradient force: "
        "saffman_mei (shear lift), magnus (rotational lift), virtual_mass (added mass), "
        "basset (history force); their reaction on the fluid with drag, averaged and vans "
        "(docs/method.md 4, lift, added mass and history force)",
        kind="strs",
        choices=FORCES,
    )
    added_mass_coefficient: float = K(
        _CP.added_mass_coefficient, "virtual_mass: C_VM (1/2 for a sphere)", ge=0
    )
    history_window: float = K(
        _CP.history_window, "basset: the window of the history integral", "s", gt=0
    )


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


NUSSELT_CLOSURES = ("ranz_marshall", "gunn")


@dataclass
class HeatSection:
    """Temperatures (``fem_dem.fluid.heat``, ``fem_dem.coupling.heat_exchange``): the
    liquid's energy equation and the particles' lumped temperatures; the boundaries'
    ``temperature`` and ``heat_flux`` keys set its conditions."""

    enabled: bool = K(
        False,
        "carry temperatures: on in a case with a [heat] section unless it says false, off "
        "without one",
    )
    temperature: float = K(
        293.15,
        "the liquid's initial temperature, and the inflow's (an inlet may give its own)",
        "K",
        gt=0,
    )
    conductivity: float = K(0.6, "the liquid's thermal conductivity", "W/(m K)", gt=0)
    specific_heat: float = K(4182.0, "the liquid's specific heat", "J/(kg K)", gt=0)
    degree: int = K(1, "the temperature's Lagrange degree", ge=1, le=2)
    particle_temperature: float = K(
        293.15, "every particle's temperature at the start and when injected", "K", gt=0
    )
    particle_specific_heat: float = K(840.0, "the particles' specific heat", "J/(kg K)", gt=0)
    particle_conductivity: float = K(
        1.0, "the particles' conductivity (their Biot number)", "W/(m K)", gt=0
    )
    closure: str = K(
        "ranz_marshall",
        "Nusselt closure: ranz_marshall (a lone sphere) or gunn (beds)",
        choices=NUSSELT_CLOSURES,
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
        "scale, the largest of inflow, settling, rising and injection speeds)",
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
    "heat": HeatSection,
    "time": TimeSection,
    "output": OutputSection,
}


@dataclass
class Case:
    """A whole case; ``path``: its file (relative paths in it start from its folder)."""

    mesh: MeshSection = field(default_factory=MeshSection)
    boundary: dict = field(default_factory=default_boundary)
    fluid: FluidSection = field(default_factory=FluidSection)
    particles: ParticlesSection = field(default_factory=ParticlesSection)
    injection: InjectionSection = field(default_factory=InjectionSection)
    contacts: ContactsSection = field(default_factory=ContactsSection)
    coupling: CouplingSection = field(default_factory=CouplingSection)
    filter: FilterSection = field(default_factory=FilterSection)
    heat: HeatSection = field(default_factory=HeatSection)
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
        from fem_dem.case.geometry import mesh_info  # it reads the schema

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
                out[name] = {t: bc_dict(bc) for t, bc in sec.items()}
            else:
                d = dataclasses.asdict(sec)
                out[name] = {k: v for k, v in d.items() if key_applies(sec, k)}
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


def key_applies(sec, name: str) -> bool:
    """Whether a key of a section applies to its kind (mesh kinds, particle kinds)."""
    f = {f.name: f for f in dataclasses.fields(sec)}[name]
    applies = f.metadata.get("applies")
    return applies is None or getattr(sec, "kind", None) in applies


def bc_dict(bc: BoundaryCondition) -> dict:
    """The keys of the condition's type: an inlet's own, an outlet's backflow; the heat
    keys where they are set."""
    d = dataclasses.asdict(bc)
    heat = {k: d[k] for k in HEAT_KEYS if d[k]}
    if bc.type == "outlet":
        return {"type": bc.type, "backflow": bc.backflow, **heat}
    if bc.type != "inlet":
        return {"type": bc.type, **heat}
    d.pop("backflow")
    for k in HEAT_KEYS:
        if not d[k]:
            d.pop(k)
    return d
