"""Steady states of a FluidSolver: Newton's method on the steady equations
(``solve_steady``) and time stepping with the transient scheme until the step changes
nothing (``march_to_steady``). ``FluidSolver.solve_steady`` and
``FluidSolver.march_to_steady`` call them. Collective.
"""

from __future__ import annotations

import numpy as np
import ufl
from dolfinx.fem import petsc as fpetsc
from mpi4py import MPI
from petsc4py import PETSc

from fem_dem import kernels
from fem_dem.fluid.schemes import ksp_prefix
from forms.navier_stokes import exchange_residual

__all__ = ["march_to_steady", "solve_steady"]


def solve_steady(solver, convection: bool = True, rtol: float = 1e-10, max_it: int = 25) -> int:
    """``FluidSolver.solve_steady`` (its docstring says what it does)."""
    if (
        convection
        and solver.comm.allreduce(np.abs(solver.solution.x.array).max(initial=0.0), op=MPI.MAX) == 0
    ):
        solve_steady(solver, convection=False)
    solver.update_boundary_data(solver.t, steady=True)
    u, p = ufl.split(solver.solution)
    v, q = ufl.TestFunctions(solver.W)
    F = solver.residual(u, p, v, q, b=u if convection else None) + solver.traction_terms(v)
    if solver.exchange is not None:
        md = {"quadrature_degree": solver.exchange.degree}
        dxe = ufl.Measure("dx", solver.mesh, metadata=md)
        F += exchange_residual(u, v, solver.exchange, dxe, p)
    J = ufl.derivative(F, solver.solution, ufl.TrialFunction(solver.W))
    Fc, Jc = kernels.form(F), kernels.form(J)
    A = fpetsc.create_matrix(Jc)
    r = fpetsc.create_vector(Fc)
    dx = A.createVecRight()
    ksp = None
    x = solver.solution.x.petsc_vec
    r0 = None
    for it in range(1, max_it + 1):
        with r.localForm() as loc:
            loc.set(0.0)
        fpetsc.assemble_vector(r, Fc)
        fpetsc.apply_lifting(r, [Jc], bcs=[solver.bcs], x0=[x], alpha=-1.0)
        r.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        fpetsc.set_bc(r, solver.bcs, x, -1.0)
        A.zeroEntries()
        fpetsc.assemble_matrix(A, Jc, bcs=solver.bcs)
        A.assemble()
        ns = solver.pressure_nullspace(A)
        if ns is not None:
            ns.remove(r)
        if ksp is None:
            ksp = solver.make_ksp(A, ksp_prefix("fluid_steady"))
        r.scale(-1.0)
        ksp.solve(r, dx)
        if ksp.getConvergedReason() < 0:
            raise RuntimeError(f"linear solve failed in Newton iteration {it}")
        x.axpy(1.0, dx)
        solver.solution.x.scatter_forward()
        nrm = dx.norm()
        xn = x.norm()
        if r0 is None:
            r0 = max(nrm, 1e-300)
        if nrm <= rtol * max(xn, 1e-300) or nrm < 1e-14:
            break
        if not convection:  # Stokes: linear, one solve is exact
            break
    else:
        raise RuntimeError(f"Newton did not converge in {max_it} iterations (|dx| = {nrm:.3e})")
    if ns is not None:
        solver.normalize_pressure()
    solver.solution_n.x.array[:] = solver.solution.x.array
    solver.solution_nm1.x.array[:] = solver.solution.x.array
    ksp.destroy()
    A.destroy()
    return it


def march_to_steady(solver, dt: float, rtol: float = 1e-9, max_steps: int = 2000) -> int:
    """``FluidSolver.march_to_steady`` (its docstring says what it does)."""
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"march_to_steady: dt must be positive and finite, got {dt!r}")
    if not (np.isfinite(rtol) and rtol > 0):
        raise ValueError(f"march_to_steady: rtol must be positive, got {rtol!r}")
    if int(max_steps) != max_steps or max_steps < 1:
        raise ValueError(
            f"march_to_steady: max_steps must be a positive integer, got {max_steps!r}"
        )
    owned = solver.W.dofmap.index_map.size_local * solver.W.dofmap.index_map_bs
    fields = [d[d < owned] for d in (solver.velocity_dofs, solver.pressure_dofs)]
    x = solver.solution.x.array
    change = np.inf
    for n in range(1, int(max_steps) + 1):
        old = x.copy()
        solver.step(dt)
        rel = []
        for d in fields:
            sums = np.array([np.sum((x[d] - old[d]) ** 2), np.sum(x[d] ** 2)])
            dd, xx = np.sqrt(solver.comm.allreduce(sums, op=MPI.SUM))
            rel.append(dd / dt / max(xx, 1e-300))
        change = max(rel)
        if change <= rtol:
            return n
    raise RuntimeError(
        f"march_to_steady: no steady state in {max_steps} steps of {dt:g} s (last "
        f"relative change {change:.3e} per s against rtol {rtol:g}): lower dt or raise "
        "max_steps"
    )
