"""Build and run a case file (``fem-dem run``): mesh, fluid, particles, injection, the
coupled loop, outputs written as the run goes, checkpoints, resume, running checks.

Outputs, in the output folder (``--out``, default ``output/<case name>``):

- ``timeseries.csv``: one row per step (t, pressure drops, particle counts, kinetic
  energy, max particle and liquid speeds, contact-solver iterations, fluid assembly and
  solve times, step wall time), flushed at every row;
- ``fields.xdmf``: u, p, chi_s and solid_fraction over time (ParaView: open this file);
  each output step is its own ``fields/fields_NNNNNNNN.xdmf`` + ``.h5`` pair, closed once
  written, and ``fields.xdmf`` (rewritten atomically) collects them;
- ``particles.pvd``: the particles over time (ParaView: open this file), one
  ``particles/particles_NNNNNNNN.vtp`` per output step (positions, radius, diameter,
  velocity, angular velocity, id, type), each written atomically;
- ``snapshot_NNNNNNNN.png`` (``[output] snapshots``: liquid speed, pressure, solid
  fraction and particles; ``snapshot_every`` output steps) and
  ``timeseries.png`` (``[output] plots``, at the end);
- ``run.log`` (every line printed, warnings, and the traceback of an unexpected error),
  ``case.toml`` (the case as run, overrides applied, every key), ``summary.json``
  (status, final metrics, wall time, step counts, versions; at the end or the stop);
- ``checkpoint/``: ``Simulation.checkpoint`` every ``[output] checkpoint_every`` steps,
  at the end, at a stop and on SIGINT/SIGTERM; ``checkpoint/case.json`` holds the case's
  fingerprint, so that a resume into another case is refused.

Every file is complete on disk after each step or output step, so a run killed at any
moment (even with SIGKILL) leaves readable outputs; ``--resume`` continues from the
newest checkpoint that loads (the older one if the newest is damaged) and cuts the
outputs back to its time.

Exit codes: 0 finished, 2 a bad case or a refused resume (nothing run), 3 stopped by a
running check (a particle leaving the fluid other than through the outlet, a NaN, a
speed far above the case's scale), 130 / 143 interrupted by SIGINT / SIGTERM, 1 an
unexpected error. Collective: under ``mpirun`` every rank runs this; rank 0 writes.

The parts: ``errors`` (exit codes, CaseError, Stop), ``build`` (a case's objects),
``diagnostics`` (the filter case's pressure drops, deposit and Darcy bound), ``outputs``
(writers, the summary), ``folder`` (the output folder and its checkpoints), ``signals``,
``lifecycle`` (``Run``), ``report`` (the end-of-run report), ``command``
(``run_command``).
"""

from __future__ import annotations

from fem_dem.run.build import (
    boundary_conditions,
    build_dem,
    build_injectors,
    build_mesh,
    initial_particles,
    lattice,
)
from fem_dem.run.command import run_command
from fem_dem.run.diagnostics import (
    DEPOSIT_COLUMNS,
    FilterDiagnostics,
    darcy_column_bound,
    deposit_metrics,
    deposit_region,
    deposited,
)
from fem_dem.run.errors import (
    EXIT_CASE,
    EXIT_ERROR,
    EXIT_OK,
    EXIT_SIGNAL,
    EXIT_STOPPED,
    CaseError,
    Stop,
)
from fem_dem.run.folder import (
    RUN_OUTPUTS,
    NothingToDo,
    earlier_outputs,
    fresh_folder_problem,
    kept_checkpoint,
    outside_checkout,
    restore_newest_valid,
)
from fem_dem.run.lifecycle import Run
from fem_dem.run.outputs import (
    memory_mb,
    plot_timeseries,
    read_pvd,
    series_summary,
    snapshot,
    versions,
    write_fields_collection,
    write_pvd,
    write_vtp,
)
from fem_dem.run.report import summary_lines

__all__ = [
    "DEPOSIT_COLUMNS",
    "EXIT_CASE",
    "EXIT_ERROR",
    "EXIT_OK",
    "EXIT_SIGNAL",
    "EXIT_STOPPED",
    "FilterDiagnostics",
    "RUN_OUTPUTS",
    "CaseError",
    "NothingToDo",
    "Run",
    "Stop",
    "boundary_conditions",
    "build_dem",
    "build_injectors",
    "build_mesh",
    "kept_checkpoint",
    "darcy_column_bound",
    "deposit_metrics",
    "deposit_region",
    "deposited",
    "earlier_outputs",
    "fresh_folder_problem",
    "initial_particles",
    "lattice",
    "memory_mb",
    "outside_checkout",
    "plot_timeseries",
    "read_pvd",
    "restore_newest_valid",
    "run_command",
    "series_summary",
    "snapshot",
    "summary_lines",
    "versions",
    "write_fields_collection",
    "write_pvd",
    "write_vtp",
]
