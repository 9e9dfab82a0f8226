"""DFG 2D-1 benchmark (Schaefer & Turek 1996): steady flow past a cylinder at Re = 20.

Channel 2.2 m x 0.41 m, cylinder of diameter D = 0.1 m centred at (0.2, 0.2),
parabolic inflow with U_max = 0.3 m/s (mean 0.2 m/s), rho = 1 kg/m^3,
nu = 1e-3 m^2/s. Reference values (Nabh 1998 / FEATFLOW, highly resolved):
``c_D = 5.57953523384``, ``c_L = 0.010618948146``, ``dp = 0.11752016697`` Pa.

Drag and lift are computed as the reaction of the discrete residual to a test
function equal to e_x (e_y) on the cylinder and zero on the rest of the boundary
(the volume or "Babuska-Miller" form): it converges faster than a surface integral
of the stress and, with the stabilization on, includes its terms consistently.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import ufl
from dolfinx import default_scalar_type, fem
from mpi4py import MPI

from fem_dem import kernels
from fem_dem.fluid import FluidParameters, FluidSolver, Inlet, Outlet, Wall
from fem_dem.fluid.probes import evaluate
from fem_dem.mesh import Tags, dfg_channel

__all__ = ["REFERENCE", "DFGResult", "reaction_forces", "run_dfg"]

REFERENCE = {"c_D": 5.57953523384, "c_L": 0.010618948146, "dp": 0.11752016697}
U_MEAN, DIAMETER, RHO, MU = 0.2, 0.1, 1.0, 1.0e-3


@dataclass
class DFGResult:
    c_D: float
    c_L: float
    dp: float
    dofs: int
    cells: int
    seconds_mesh: float
    seconds_solve: float
    newton_iterations: int
    solver: object = None  # the FluidSolver, for output

    def errors(self) -> dict:
        """Relative errors against REFERENCE."""
        return {k: abs(getattr(self, k) - v) / abs(v) for k, v in REFERENCE.items()}


def reaction_forces(solver, tag: int) -> np.ndarray:
    """Force (N per unit depth) of the fluid on the boundary ``tag``, from the residual.

    ``F_k = -R(u, p; w_k, 0)`` with ``w_k = e_k`` on the boundary's dofs, 0 elsewhere.
    Collective.
    """
    msh = solver.mesh
    gdim = msh.geometry.dim
    fdim = msh.topology.dim - 1
    facets = solver.tmesh.facet_tags.find(tag)
    u, p = ufl.split(solver.solution)
    zero = fem.Constant(msh, default_scalar_type(0.0))
    out = np.zeros(gdim)
    for k in range(gdim):
        w = fem.Function(solver.V)
        Vk, Vk_to_V = solver.V.sub(k).collapse()
        dofs = fem.locate_dofs_topological((solver.V.sub(k), Vk), fdim, facets)[0]
        w.x.array[dofs] = 1.0
        w.x.scatter_forward()
        R = solver.residual(u, p, w, zero, b=u)
        out[k] = -msh.comm.allreduce(fem.assemble_scalar(kernels.form(R)), op=MPI.SUM)
    return out


def run_dfg(
    h_cylinder: float = 0.005,
    h_max: float = 0.04,
    order: int = 2,
    stabilization: bool = False,
    comm: MPI.Comm = MPI.COMM_WORLD,
    scheme: str | None = None,
    dt: float = 0.05,
) -> DFGResult:
    """Mesh and solve DFG 2D-1 (steady Newton), return c_D, c_L, dp and costs.

    Re = 20 needs no stabilization (cell Reynolds numbers < 2 near the cylinder);
    ``stabilization=True`` shows that the consistent terms do not change the answer.
    ``scheme`` "coupled" or "projection": the steady state by time stepping from rest
    with that transient scheme (``FluidSolver.march_to_steady``, steps of ``dt``; the
    result's ``newton_iterations`` is then the number of steps) instead of Newton.
    """
    t0 = time.perf_counter()
    tm = dfg_channel(comm, h_cylinder=h_cylinder, h_max=h_max, order=order)
    t1 = time.perf_counter()
    bcs = {
        Tags.INLET: Inlet(U=U_MEAN, profile="parabolic"),
        Tags.WALL: Wall(),
        Tags.CYLINDER: Wall(),
        Tags.OUTLET: Outlet(),
    }
    params = FluidParameters(rho=RHO, mu=MU, stabilization=stabilization)
    if scheme is not None:
        params.scheme = scheme
    s = FluidSolver(tm, bcs, params)
    its = s.solve_steady() if scheme is None else s.march_to_steady(dt)
    F = reaction_forces(s, Tags.CYLINDER)
    scale = 2.0 / (RHO * U_MEAN**2 * DIAMETER)
    pvals = evaluate(s.solution.sub(1).collapse(), np.array([[0.15, 0.2], [0.25, 0.2]]))[:, 0]
    t2 = time.perf_counter()
    ndofs = s.W.dofmap.index_map.size_global * s.W.dofmap.index_map_bs
    ncells = tm.mesh.topology.index_map(2).size_global
    return DFGResult(
        scale * F[0], scale * F[1], pvals[0] - pvals[1], ndofs, ncells, t1 - t0, t2 - t1, its, s
    )
