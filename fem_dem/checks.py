"""Checks of a coupled state that the objects cannot make alone: particles outside the
fluid mesh (they would get no fluid force and keep falling, silently).

    from fem_dem.checks import check_particles_in_fluid
    check_particles_in_fluid(fluid.mesh, dem.state)                    # at the start
    check_particles_in_fluid(fluid.mesh, dem.state, t=sim.t, outlet_x=sim.outlet_x)

Both functions are collective (every rank of the mesh's communicator calls them with
the same, replicated particles) and give the same answer on every rank. The location
is the coupling's own (``CellLocator``: a particle whose centre lies in no cell of the
mesh), so a particle in a hole of the mesh (a cylinder) is outside too.
"""

from __future__ import annotations

import numpy as np
from mpi4py import MPI

__all__ = ["ParticleOutsideFluid", "check_particles_in_fluid", "particles_outside_mesh"]


class ParticleOutsideFluid(ValueError):
    """A particle's centre is outside the fluid mesh (at the start, or it left).

    Attributes: ``index`` (in the state), ``id``, ``x``, ``t`` (None: at the start)."""

    def __init__(self, message: str, index: int, pid: int, x, t):
        super().__init__(message)
        self.index, self.id, self.x, self.t = index, pid, np.asarray(x), t


def particles_outside_mesh(msh, x: np.ndarray) -> np.ndarray:
    """Indices of the points ``x`` (N, 3) or (N, gdim) that lie in no cell of ``msh``
    (on any rank). Collective."""
    from fem_dem.locate import CellLocator

    x = np.asarray(x, dtype=float)
    n = len(x)
    found = np.zeros(n, dtype=np.int8)
    if n:
        found[:] = CellLocator.of(msh).locate(x) >= 0
    if msh.comm.size > 1:
        msh.comm.Allreduce(MPI.IN_PLACE, found, op=MPI.MAX)
    return np.flatnonzero(found == 0)


def _fmt(x, dim: int, unit: str = "m") -> str:
    return "(" + ", ".join(f"{v + 0.0:.4g}" for v in np.asarray(x)[:dim]) + f") {unit}"


def check_particles_in_fluid(msh, state, t: float | None = None, outlet_x=None) -> None:
    """Raise ``ParticleOutsideFluid`` (a ValueError) naming the first particle whose
    centre is outside the fluid mesh: with ``t=None`` as a bad start (move it inside),
    else as a particle that left the fluid at time ``t`` (through a side without a DEM
    wall, or a jump through a wall). Particles past ``outlet_x`` (they leave through the
    outlet) are not counted. Collective."""
    s = state
    if s.n == 0:
        return
    out = particles_outside_mesh(msh, s.x)
    if outlet_x is not None and len(out):
        out = out[s.x[out, 0] <= outlet_x]
    if not len(out):
        return
    k = int(out[0])
    d = s.dim
    X = msh.geometry.x[:, :d]
    lo = np.ascontiguousarray(X.min(axis=0, initial=np.inf))
    hi = np.ascontiguousarray(X.max(axis=0, initial=-np.inf))
    if msh.comm.size > 1:
        msh.comm.Allreduce(MPI.IN_PLACE, lo, op=MPI.MIN)
        msh.comm.Allreduce(MPI.IN_PLACE, hi, op=MPI.MAX)
    span = f"the mesh spans {_fmt(lo, d)} to {_fmt(hi, d)}"
    who = f"particle {k} (id {int(s.id[k])})"
    more = f" ({len(out)} particles in all)" if len(out) > 1 else ""
    if t is None:
        msg = (
            f"{who} at {_fmt(s.x[k], d)} is outside the fluid mesh at the start{more}: it "
            f"would get no fluid force ({span}); move it into the fluid"
        )
    else:
        msg = (
            f"{who} left the fluid mesh at t = {t:.6g} s, at {_fmt(s.x[k], d)}, velocity "
            f"{_fmt(s.v[k], d, 'm/s')}{more} ({span}): outside it gets no fluid force. Only "
            "the outlet lets particles out: put a DEM wall where the fluid has a wall "
            "(DEM.add_wall / add_box), check the time step (a particle may jump a wall in one "
            "step) and the forces"
        )
    raise ParticleOutsideFluid(msg, k, int(s.id[k]), s.x[k].copy(), t)
