"""Case files: a TOML description of one coupled run, its schema, loader and checks.

A case has the sections ``[mesh]``, ``[boundary]``, ``[fluid]``, ``[particles]``,
``[injection]``, ``[contacts]`` (with ``[[contacts.material]]``), ``[coupling]``,
``[filter]``, ``[time]`` and ``[output]``. Each is a dataclass of ``schema`` whose fields
are the keys, with their defaults, units and meaning in one place; where the Python API
has a default (``FluidParameters``, ``CouplingParameters``, ``Material``, ``DEM``,
``FilterGeometry``) the case reads it from there. ``fem-dem defaults`` prints them all as
a case file (``case_to_toml(default_case(), comments=True)``).

    case, problems = load("demos/cases/settling_box.toml", overrides=["time.t_end=0.1"])
    problems += check(case)          # cross-section checks (geometry, time step, ...)
    numbers = derived(case)          # particle count, Reynolds numbers, d/h, CFL, ...

``load`` and ``check`` never raise on a bad case: they return every problem found, each
naming the key and what to do (``Problem``). Nothing here imports dolfinx, PETSc or MPI
(the defaults come from the light parameter modules), so checking a case is instant; a
gmsh file is read with gmsh's API.

The parts: ``schema`` (sections, ``Case``, ``Problem``), ``loading`` (TOML, overrides,
conversion), ``files`` (paths), ``geometry`` (the mesh without building it), ``checks``
(with ``particle_checks``, of the particles and the injection, and ``check_context``,
what they share), ``particle_file`` (the particle CSV), ``adapters`` (to the Python
API's parameters), ``estimates`` (``derived``), ``writing`` (TOML out), ``fingerprint``
(what a resume must match).
"""

from __future__ import annotations

import sys

from fem_dem import environment
from fem_dem.case.adapters import (
    coupling_parameters,
    fluid_parameters,
    injection_parameters,
    materials,
)
from fem_dem.case.checks import check, lattice_capacity, steps_of
from fem_dem.case.estimates import (
    derived,
    estimate_memory,
    estimate_wall_time,
    injected_count,
    particle_count,
    rayleigh,
    rising_velocity,
    settling_velocity,
    substeps,
    terminal_speed,
    velocity_scale,
)
from fem_dem.case.fingerprint import fingerprint, fingerprint_items
from fem_dem.case.geometry import MeshInfo, behind, fine_down, mesh_info
from fem_dem.case.loading import from_dict, load, toml_repr
from fem_dem.case.particle_file import (
    PARTICLE_COLUMNS,
    particle_file_rows,
    particle_header,
    read_particle_file,
)
from fem_dem.case.schema import (
    BC_TYPES,
    CONTACT_MODELS,
    MESH_KINDS,
    METHODS,
    PARTICLE_KINDS,
    SECTIONS,
    BoundaryCondition,
    Case,
    ContactsSection,
    CouplingSection,
    FilterSection,
    FluidSection,
    InjectionSection,
    MaterialSection,
    MeshSection,
    OutputSection,
    ParticlesSection,
    Problem,
    TimeSection,
    default_case,
)
from fem_dem.case.writing import case_to_toml

__all__ = [
    "BC_TYPES",
    "CONTACT_MODELS",
    "MESH_KINDS",
    "METHODS",
    "PARTICLE_COLUMNS",
    "PARTICLE_KINDS",
    "SECTIONS",
    "BoundaryCondition",
    "Case",
    "ContactsSection",
    "CouplingSection",
    "FilterSection",
    "FluidSection",
    "InjectionSection",
    "MaterialSection",
    "MeshInfo",
    "MeshSection",
    "OutputSection",
    "ParticlesSection",
    "Problem",
    "TimeSection",
    "behind",
    "case_to_toml",
    "check",
    "coupling_parameters",
    "default_case",
    "derived",
    "estimate_memory",
    "estimate_wall_time",
    "fine_down",
    "fingerprint",
    "fingerprint_items",
    "fluid_parameters",
    "from_dict",
    "injected_count",
    "injection_parameters",
    "lattice_capacity",
    "load",
    "load_checked",
    "materials",
    "mesh_info",
    "particle_count",
    "particle_file_rows",
    "particle_header",
    "rayleigh",
    "read_particle_file",
    "rising_velocity",
    "settling_velocity",
    "steps_of",
    "substeps",
    "terminal_speed",
    "toml_repr",
    "velocity_scale",
]


def load_checked(path, overrides=(), prog: str = "run") -> tuple[Case | None, list[Problem]]:
    """Load and check a case; print its problems on stderr (once, on the launch's first
    rank). Returns (case, problems)."""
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
