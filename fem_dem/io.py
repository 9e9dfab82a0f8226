"""Output: XDMF time series of the fluid fields (ParaView), and CSV time series.

``FieldWriter`` writes ``u`` and ``p`` interpolated onto Lagrange functions of the
mesh geometry's degree (XDMF stores vertex/node data of the mesh layout) and the
DG0 solid fraction ``chi_s`` as cell data, in one ``.xdmf`` + ``.h5`` pair.
Collective: every rank calls every method.
"""

from __future__ import annotations

import csv
from pathlib import Path

import basix.ufl
from dolfinx import fem
from dolfinx.io import XDMFFile

__all__ = ["FieldWriter", "TimeSeries", "write_table"]


class FieldWriter:
    """XDMF writer of a FluidSolver's velocity, pressure and solid fraction.

    Args:
        solver: a FluidSolver.
        path: the ``.xdmf`` file (its ``.h5`` sits beside it); folders are created.
        append: open an existing file to continue a series (restart), else start anew.
        extra: more scalar Functions on the mesh (the temperature ``T``), written by
            their names.
    """

    def __init__(self, solver, path: str | Path, append: bool = False, extra=()):
        self.solver = solver
        self.path = Path(path)
        if solver.comm.rank == 0:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        solver.comm.barrier()
        msh = solver.mesh
        deg = msh.geometry.cmap.degree
        gdim = msh.geometry.dim
        cell = msh.basix_cell()
        Vo = fem.functionspace(msh, basix.ufl.element("Lagrange", cell, deg, shape=(gdim,)))
        Qo = fem.functionspace(msh, basix.ufl.element("Lagrange", cell, deg))
        self.u_out = fem.Function(Vo, name="u")
        self.p_out = fem.Function(Qo, name="p")
        vans = solver.alpha is not None
        self.alpha_out = fem.Function(Qo, name="void_fraction") if vans else None
        # more scalar fields (the temperature), written at the mesh's degree by name
        self.extra = [(f, fem.Function(Qo, name=f.name)) for f in extra]
        self.file = XDMFFile(solver.comm, str(self.path), "a" if append else "w")
        if not append:
            self.file.write_mesh(msh)

    def write(self, t: float) -> None:
        """Append u, p, chi_s (penalized solid fraction) and solid_fraction (all
        particles) at time t, and for a VANSSolver its void_fraction."""
        s = self.solver
        self.u_out.interpolate(s.solution.sub(0))
        self.p_out.interpolate(s.solution.sub(1))
        self.file.write_function(self.u_out, t)
        self.file.write_function(self.p_out, t)
        self.file.write_function(s.chi, t)
        self.file.write_function(s.solid_fraction, t)
        if self.alpha_out is not None:  # VANS: the fluid's void fraction
            self.alpha_out.interpolate(s.alpha)
            self.file.write_function(self.alpha_out, t)
        for f, out in self.extra:
            out.interpolate(f)
            self.file.write_function(out, t)

    def close(self) -> None:
        self.file.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class TimeSeries:
    """A CSV time series written by rank 0, flushed at every row (survives a crash).

    Args:
        path: the ``.csv`` file.
        columns: column names.
        comm: communicator (only its rank 0 writes).
        append: continue an existing file (restart) instead of starting anew.
    """

    def __init__(self, path, columns, comm, append: bool = False):
        self.comm, self.columns = comm, list(columns)
        self._f = None
        if comm.rank == 0:
            path = Path(path)
            path.parent.mkdir(parents=True, exist_ok=True)
            fresh = not (append and path.exists())
            self._f = open(path, "w" if fresh else "a", newline="")
            self._w = csv.writer(self._f)
            if fresh:
                self._w.writerow(self.columns)
                self._f.flush()

    def write(self, **values) -> None:
        if self._f is not None:
            self._w.writerow([values[c] for c in self.columns])
            self._f.flush()

    def close(self) -> None:
        if self._f is not None:
            self._f.close()


def write_table(path, rows: list[dict]) -> Path:
    """Write ``rows`` (dicts with the same keys) as a CSV table with a header row, the
    folders created. Not collective: call it on one rank. Returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    return path
