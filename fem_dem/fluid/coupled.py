"""The coupled scheme's step: the velocity-pressure system of BDF1/BDF2 with the
extrapolated convection velocity, one linear solve per step (docs/method.md section 2).

Its matrix is assembled every step (the convection velocity, the penalty and the
exchange change); the linear solver is built once (``fem_dem.fluid.linear_solvers``:
MUMPS keeps the analysis of the pattern, each step factorizes its own matrix), so it
keeps no preconditioner over steps (``kept`` is None). Collective.
"""

from __future__ import annotations

import time

import numpy as np
import ufl
from dolfinx.fem import petsc as fpetsc
from petsc4py import PETSc

from fem_dem import kernels
from fem_dem.fluid.assembly import assemble_matrix, assemble_rhs
from fem_dem.fluid.schemes import StepInfo, ksp_prefix

__all__ = ["CoupledStep"]


class CoupledStep:
    """The coupled transient step of ``solver`` (a FluidSolver; built at its first step).

    Args:
        solver: the FluidSolver, its ``bdf`` coefficients created.
    """

    kept = None  # nothing kept over steps: each step factorizes its own matrix

    def __init__(self, solver):
        self.s = s = solver
        W, bdf = s.W, s.bdf
        (u, p), (v, q) = ufl.TrialFunctions(W), ufl.TestFunctions(W)
        u_n, u_nm1 = ufl.split(s.solution_n)[0], ufl.split(s.solution_nm1)[0]
        b = bdf.extrapolation(u_n, u_nm1)
        dudt = bdf.time_derivative(u, u_n, u_nm1)
        F = s.residual(u, p, v, q, b=b, dudt=dudt, dt=bdf.dt) + s.traction_terms(v)
        for c, ds in s.backflow_coefficients(b):
            F += c * ufl.inner(u, v) * ds
        self.a = kernels.form(ufl.lhs(F))
        self.L = kernels.form(ufl.rhs(F))
        self.A = fpetsc.create_matrix(self.a)
        self.b = fpetsc.create_vector(self.L)
        self.ksp = None

    def restart(self, kept: dict | None = None) -> None:
        """Nothing to forget: the factorization is of each step's matrix, the analysis
        of the matrix's pattern only."""

    def step(self) -> StepInfo:
        s = self.s
        t0 = time.perf_counter()
        A, b, bcs = self.A, self.b, s.bcs
        ex = s.exchange_forms() if s.exchange is not None else None
        assemble_rhs(b, self.L, None if ex is None else ex[1])
        assemble_matrix(A, self.a, bcs, None if ex is None else ex[0], lift_rhs=[(b, bcs)])
        ns = s.pressure_nullspace(A)
        if ns is not None:
            ns.remove(b)
        t1 = time.perf_counter()
        if self.ksp is None:
            self.ksp = s.make_ksp(A, ksp_prefix())
        self.ksp.solve(b, s.solution.x.petsc_vec)
        reason = self.ksp.getConvergedReason()  # the same on every rank
        t_new = float(s.t_const.value)
        if reason < 0 and (
            reason == PETSc.KSP.ConvergedReason.DIVERGED_NANORINF
            or not np.isfinite([A.norm(PETSc.NormType.FROBENIUS), b.norm()]).all()  # collective
        ):  # a blow-up (e.g. a factorization of a non-finite matrix): as a non-finite solution
            raise FloatingPointError(
                f"a non-finite value in the fluid linear solve at t = {t_new:g} (KSP reason "
                f"{reason})"
            )
        if reason < 0:
            raise RuntimeError(
                f"fluid linear solve failed at t = {t_new:g} (KSP reason {reason}); "
                "try linear_solver='direct' or a smaller time step"
            )
        s.solution.x.scatter_forward()
        return StepInfo(t1 - t0, time.perf_counter() - t1, self.ksp.getIterationNumber())
