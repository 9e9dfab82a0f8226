"""PETSc linear solvers for the Taylor-Hood saddle-point systems.

Three kinds, each overridable through PETSc options (keys without prefix):

* ``direct``: MUMPS LU. Robust, for small and medium problems (2D up to ~1e6 dofs).
  Reproducible: on several ranks the matrix is gathered onto one rank (PCTELESCOPE)
  and factorized there, so a case on the same number of ranks gives the same answer
  to the last bit, run after run. MUMPS's own distributed factorization is not
  reproducible: its dynamic scheduling assembles the children's contributions into a
  front in the order their messages arrive, and the rounding of the sum follows it
  (measured: two different solutions, differing at 1e-16, for one matrix solved 36
  times on 2 loaded ranks; the non-smooth DEM amplifies that to millimetres in a
  few steps). Options of the factorization (``mat_mumps_*``, ``pc_factor_*``) apply
  to the inner solver.
* ``direct-distributed``: MUMPS across the ranks: faster on several ranks (filter
  channel, 76k dofs: 0.42 s per solve on 2 ranks against 0.66 s gathered and 0.56 s
  serially), not bitwise reproducible. Serially it is ``direct``.
* ``iterative``: FGMRES with a block upper-triangular Schur-complement fieldsplit.
  The velocity block gets one BoomerAMG V-cycle (hypre; GAMG if PETSc has no hypre),
  the Schur complement (option ``schur``) one of:

  - ``"cc"`` (default): Cahouet-Chabard extended to the grad-div term and to the
    Brinkman/Darcy resistance::

        S^-1 ~ -( M_w^-1 + L_k^-1 ),  M_w = (p q / (mu + tau_C)),  L_k = (k grad p, grad q)
        k = 1 / (rho a0/dt + sigma + mu/L^2)

    ``M_w`` is the pressure mass matrix weighted by the inverse of the viscosity the
    pressure sees, mu plus the grad-div coefficient tau_C (which dominates at high
    cell Reynolds number); ``L_k`` the pressure Laplacian weighted by the inverse of
    the velocity block's zeroth-order coefficient, zero on traction-free boundaries.
    ``M_w``: 5 Jacobi-CG iterations; ``L_k``: one AMG V-cycle.
  - ``"pcd"``: pressure convection-diffusion (Elman, Silvester & Wathen),
    ``S^-1 ~ -M_p^-1 F_p A_p^-1`` with ``F_p`` the momentum operator on the pressure
    space.

  Measured on the filter channel at U = 0.885 m/s (steps 2-5): "cc" 21, 29, 38
  iterations on 5k, 20k, 76k dofs (~110 on 294k); "pcd" 37, 57, 99. The count still
  grows under refinement; on these 2D problems MUMPS is faster.
"""

from __future__ import annotations

import numpy as np
import ufl
from dolfinx import fem
from dolfinx.fem import petsc as fpetsc
from mpi4py import MPI
from petsc4py import PETSc

from fem_dem import kernels
from fem_dem.fluid.parameters import LINEAR_SOLVERS as KINDS

__all__ = ["KINDS", "configure_ksp", "has_hypre"]

_INNER = ("mat_mumps_", "pc_factor_")  # options of the factorization itself


def has_hypre() -> bool:
    """Whether this PETSc was built with hypre (BoomerAMG)."""
    return bool(PETSc.Sys.hasExternalPackage("hypre"))


def _set_options(prefix: str, options: dict) -> None:
    opts = PETSc.Options()
    for k, v in options.items():
        opts[f"{prefix}{k}"] = v


def _owned_global(W, local_indices: np.ndarray) -> np.ndarray:
    """Global indices in W of the owned entries of a sub-space map (in its local order)."""
    imap = W.dofmap.index_map
    owned = local_indices[local_indices < imap.size_local * W.dofmap.index_map_bs]
    return imap.local_to_global(owned.astype(np.int32)).astype(PETSc.IntType)


class SchurApproximation:
    """PETSc python PC applying ``-(mu M_p^-1 + L_k^-1)`` on the pressure space."""

    def __init__(self, solver, order: np.ndarray, pcd: bool = False):
        from forms.navier_stokes import stabilization_parameters

        # PETSc's split holds the pressure dofs in increasing W-numbering; entry j of
        # it is the owned Q dof order[j].
        self.solver, self.order = solver, order
        Q = solver.Q
        p, q = ufl.TrialFunction(Q), ufl.TestFunction(Q)
        msh = Q.mesh
        bdf = solver.bdf
        # viscosity seen by the pressure: mu + the grad-div coefficient tau_C
        nu_eff = solver.mu
        if pcd and bdf is not None:
            nu_eff = 1.0  # PCD uses the plain pressure mass matrix
        elif solver.params.stabilization and bdf is not None:
            b = bdf.extrapolation(
                ufl.split(solver.solution_n)[0], ufl.split(solver.solution_nm1)[0]
            )
            nu_eff = (
                solver.mu
                + stabilization_parameters(
                    b, solver.h, solver.rho, solver.mu, solver.resistance, bdf.dt
                )[1]
            )
        self._M_form = kernels.form(p * q / nu_eff * ufl.dx)
        self.M = fpetsc.assemble_matrix(self._M_form)
        self.M.assemble()
        self.ksp_M = PETSc.KSP().create(msh.comm)
        self.ksp_M.setOperators(self.M)
        self.ksp_M.setType("cg")
        self.ksp_M.getPC().setType("jacobi")
        self.ksp_M.setTolerances(rtol=1e-2, max_it=5)
        self.ksp_M.setNormType(PETSc.KSP.NormType.NONE)
        # Pressure Laplacian weighted by 1/(rho a0/dt + sigma + mu/L^2).
        ext = msh.comm.allreduce(np.ptp(msh.geometry.x, axis=0).max(), op=MPI.MAX)
        inertia = solver.rho * bdf.a0 / bdf.dt if bdf is not None else 0.0
        k = 1.0 / (inertia + solver.resistance + solver.mu / ext**2)
        self._L_form = kernels.form(k * ufl.inner(ufl.grad(p), ufl.grad(q)) * ufl.dx)
        fdim = msh.topology.dim - 1
        natural = solver.natural_facets
        self._bcs = []
        if msh.comm.allreduce(len(natural)) > 0:  # collective: every rank must call it
            dofs = fem.locate_dofs_topological(Q, fdim, natural)
            self._bcs = [fem.dirichletbc(0.0, dofs, Q)]
        self.L = fpetsc.create_matrix(self._L_form)
        self.ksp_L = PETSc.KSP().create(msh.comm)
        self.ksp_L.setOperators(self.L)
        self.ksp_L.setType("preonly")
        pc = self.ksp_L.getPC()
        if has_hypre():
            pc.setType("hypre")
            pc.setHYPREType("boomeramg")
        else:
            pc.setType("gamg")
        self.tmp = None
        # PCD (pressure convection-diffusion, Elman et al.) for transient steps:
        # S^-1 ~ -M_p^-1 F_p A_p^-1, F_p the momentum operator on the pressure space.
        self.pcd = bool(pcd) and bdf is not None
        if self.pcd:
            u_n, u_nm1 = ufl.split(solver.solution_n)[0], ufl.split(solver.solution_nm1)[0]
            b = bdf.extrapolation(u_n, u_nm1)
            self._F_form = kernels.form(
                (solver.rho * bdf.a0 / bdf.dt + solver.resistance) * p * q * ufl.dx
                + solver.rho * ufl.dot(b, ufl.grad(p)) * q * ufl.dx
                + solver.mu * ufl.inner(ufl.grad(p), ufl.grad(q)) * ufl.dx
            )
            self.F = fpetsc.create_matrix(self._F_form)
            self._L_form = kernels.form(ufl.inner(ufl.grad(p), ufl.grad(q)) * ufl.dx)
            self._F_bcs = self._bcs
            self.L = fpetsc.create_matrix(self._L_form)
            self.ksp_L.setOperators(self.L)
            self._A_ready = False

    def setUp(self, pc):
        if self.pcd:
            self.F.zeroEntries()
            fpetsc.assemble_matrix(self.F, self._F_form, bcs=self._F_bcs)
            self.F.assemble()
            if self._A_ready:
                return
            self._A_ready = True
        if not self.pcd:
            self.M.zeroEntries()
            fpetsc.assemble_matrix(self.M, self._M_form)
            self.M.assemble()
            self.ksp_M.setOperators(self.M)
        self.L.zeroEntries()
        fpetsc.assemble_matrix(self.L, self._L_form, bcs=self._bcs)
        self.L.assemble()
        if not self._bcs:  # enclosed domain: keep L definite with a mass shift
            self.L.axpy(1e-8 * self.L.norm(PETSc.NormType.INFINITY), self.M)
        self.ksp_L.setOperators(self.L)
        self.ksp_L.setUp()

    def apply(self, pc, x, y):
        if self.tmp is None:
            self.xq, self.yq, self.tmp = self.M.createVecs()[0], self.M.createVecs()[0], None
            self.tmp = self.xq.duplicate()
        self.xq.array[self.order] = x.array_r
        if self.pcd:
            self.ksp_L.solve(self.xq, self.tmp)
            self.F.mult(self.tmp, self.xq)
            self.ksp_M.solve(self.xq, self.yq)
            self.yq.scale(-1.0)
            y.array[:] = self.yq.array_r[self.order]
            return
        self.ksp_M.solve(self.xq, self.yq)
        self.yq.scale(-1.0)
        self.ksp_L.solve(self.xq, self.tmp)
        self.yq.axpy(-1.0, self.tmp)
        y.array[:] = self.yq.array_r[self.order]


def configure_ksp(ksp, solver, *, kind: str, options: dict, prefix: str, pressure_free: bool):
    """Set up ``ksp`` for the fluid system of ``solver`` (a FluidSolver).

    The options stay in PETSc's options database under ``prefix`` (the factorizations
    read theirs at the first solve): give every KSP a prefix of its own.

    Args:
        kind: "direct", "direct-distributed" or "iterative" (module docstring).
        options: PETSc options (without prefix) applied on top of the defaults.
        prefix: options prefix unique to this KSP.
        pressure_free: the pressure is determined up to a constant (all-Dirichlet).
    """
    ksp.setOptionsPrefix(prefix)
    if kind not in KINDS:
        raise ValueError(f"linear solver kind must be one of {KINDS}, got {kind!r}")
    if kind.startswith("direct"):
        lu = {
            "pc_type": "lu",
            "pc_factor_mat_solver_type": "mumps",
            "mat_mumps_icntl_14": 200,  # working-space margin (%)
        }
        if pressure_free:
            lu.update({"mat_mumps_icntl_24": 1, "mat_mumps_icntl_25": 0})
        size = solver.comm.size
        if kind == "direct" and size > 1:  # gathered onto one rank: reproducible
            inner = {k: v for k, v in options.items() if k.startswith(_INNER)}
            outer = {k: v for k, v in options.items() if not k.startswith(_INNER)}
            clash = sorted(k for k in outer if k in ("pc_type", "ksp_type"))
            if clash:
                raise ValueError(
                    f"petsc_options {clash} would replace the gathered factorization of "
                    "linear_solver='direct' on several ranks: use "
                    "linear_solver='direct-distributed' or 'iterative' for other solvers"
                )
            defaults = {
                "ksp_type": "preonly",
                "pc_type": "telescope",
                "pc_telescope_reduction_factor": size,
                "telescope_ksp_type": "preonly",
                **{f"telescope_{k}": v for k, v in {**lu, **inner}.items()},
            }
            full = {**defaults, **outer}
        else:
            full = {"ksp_type": "preonly", **lu, **options}
        _set_options(prefix, full)
        ksp.setFromOptions()
        return ksp

    options = dict(options)
    schur = options.pop("schur", "cc")
    if schur not in ("pcd", "cc"):
        raise ValueError(f"petsc option 'schur' must be 'pcd' or 'cc', got {schur!r}")
    amg = "hypre" if has_hypre() else "gamg"
    defaults = {
        "ksp_type": "fgmres",
        "ksp_rtol": 1e-10,
        "ksp_atol": 1e-14,
        "ksp_max_it": 2000,
        "ksp_gmres_restart": 200,
        "pc_type": "fieldsplit",
        "pc_fieldsplit_type": "schur",
        "pc_fieldsplit_schur_fact_type": "upper",
        "pc_fieldsplit_schur_precondition": "selfp",
        "fieldsplit_u_ksp_type": "preonly",
        "fieldsplit_u_pc_type": amg,
        "fieldsplit_p_ksp_type": "preonly",
        "fieldsplit_p_pc_type": "none",
    }
    full = {**defaults, **options}
    _set_options(prefix, full)
    pc = ksp.getPC()
    pc.setType("fieldsplit")
    W = solver.W
    g_u = np.sort(_owned_global(W, np.asarray(solver.velocity_dofs)))
    g_p = _owned_global(W, np.asarray(solver.pressure_dofs))
    order_p = np.argsort(g_p)
    is_u = PETSc.IS().createGeneral(g_u, comm=solver.comm)
    is_p = PETSc.IS().createGeneral(g_p[order_p], comm=solver.comm)
    pc.setFieldSplitIS(("u", is_u), ("p", is_p))
    ksp.setFromOptions()
    ksp.setUp()
    user_schur = PETSc.Options().getString(f"{prefix}fieldsplit_p_pc_type", "none") == "none"
    if user_schur:
        _, ksp_p = pc.getFieldSplitSubKSP()
        pc_p = ksp_p.getPC()
        pc_p.setType(PETSc.PC.Type.PYTHON)
        pc_p.setPythonContext(SchurApproximation(solver, order_p, pcd=schur == "pcd"))
        pc_p.setUp()
    return ksp
