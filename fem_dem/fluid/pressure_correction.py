"""The incremental pressure-correction step of a FluidSolver (``scheme="projection"``).

Three linear problems per step instead of the coupled saddle point (forms and their
derivation in ``forms/pressure_correction.py``):

1. the velocity components from the momentum equation with the last pressure: one
   scalar P2 matrix (convection, SUPG and resistance: re-assembled every step) shared
   by the components, BiCGStab + block-Jacobi ILU(0) (hypre's Euclid on several
   ranks), started from u^n; the preconditioner is kept over steps while it works;
2. the pressure increment from a P1 Poisson problem weighted by
   ``k = 1/(rho a0/dt + sigma)``: CG + BoomerAMG (GAMG without hypre); its matrix and
   preconditioner are rebuilt only when ``k`` changed (the time step, the solid
   fraction, the exchange);
3. the correction ``u* - k grad phi`` projected onto P2: CG + ICC(0) on the (constant)
   mass matrix.

The solution, the history and the checkpoints are the FluidSolver's own (``solution``,
``solution_n``, ``solution_nm1`` on the mixed space), so everything that reads the fluid
works unchanged. What a step depends on beyond them, the kept velocity preconditioner,
goes into the checkpoints as what its matrix was assembled from (``ProjectionStep.kept``,
``FluidSolver.state_dict``): a restored solver rebuilds it, so a run's steps do not
depend on when it was checkpointed or resumed. A diverged or non-finite linear solve
raises FloatingPointError on every rank, as a non-finite solution does. The solver
options are PETSc's, under the prefixes ``<prefix>u_``, ``<prefix>p_`` and ``<prefix>m_``
(``petsc_options`` keys ``u_*``, ``p_*``, ``m_*``).
"""

from __future__ import annotations

import time

import numpy as np
import ufl
from dolfinx import fem
from dolfinx.fem import petsc as fpetsc
from mpi4py import MPI
from petsc4py import PETSc

from fem_dem import kernels
from fem_dem.fluid.assembly import (
    assemble_matrix,
    assemble_rhs,
    assemble_unconstrained,
    constrain,
    lift,
)
from fem_dem.fluid.cell_forms import CellForms, cell_measure
from fem_dem.fluid.linear_solvers import has_hypre
from fem_dem.fluid.schemes import StepInfo
from forms.pressure_correction import (
    correction_coefficient,
    correction_forms,
    graddiv_forms,
    graddiv_parameter,
    outlet_pressure,
    pressure_forms,
    supg_parameter,
    vans_weights,
    velocity_forms,
)
from forms.vans import vans_continuity_residual

__all__ = ["ProjectionStep"]

REUSE_SLACK = 4  # iterations: the velocity preconditioner's reuse rule (ProjectionStep)

DEFAULT_OPTIONS = {
    "u_ksp_type": "bcgs",
    "u_ksp_rtol": 1e-8,
    "u_ksp_atol": 1e-14,
    "u_ksp_max_it": 200,
    "u_pc_type": "bjacobi",
    "u_sub_pc_type": "ilu",
    "p_ksp_type": "cg",
    "p_ksp_rtol": 1e-10,
    "p_ksp_atol": 1e-14,
    "p_ksp_max_it": 500,
    "m_ksp_type": "cg",
    "m_ksp_rtol": 1e-9,
    "m_ksp_atol": 1e-16,
    "m_ksp_max_it": 500,
    "m_pc_type": "jacobi",
}
# the velocity step's preconditioner on several ranks, by dimension. In 2D block-Jacobi
# ILU(0) loses the coupling across the partition, which the convective operator of the
# fine filter mesh needs (2 ranks, 294k dofs: > 500 iterations, ASM(1) + ILU(0) > 200);
# hypre's parallel ILU (Euclid) keeps the serial count (25 for 2 components). In 3D
# Euclid's set-up is the cost (2 ranks, 276k dofs: 4.7 s, then 4 iterations in 0.09 s
# per component), where overlapping Schwarz with ILU(0) on each rank's part converges
# in 7 iterations (0.04 s) after a 0.05 s set-up
PARALLEL_VELOCITY = {
    2: {"u_pc_type": "hypre", "u_pc_hypre_type": "euclid"},
    3: {"u_pc_type": "asm", "u_pc_asm_overlap": 1, "u_sub_pc_type": "ilu"},
}
# block Gauss-Seidel sweeps over the velocity components for the grad-div coupling
# (``ProjectionStep._velocity_graddiv``)
GRADDIV_SWEEPS = 3
# the velocity correction's P2 mass matrices: ICC(0) per rank takes a quarter of
# Jacobi's iterations (3D duct, 276k dofs: 10 against 40 from zero, half the time);
# the P1 and facet systems under ``m_`` keep Jacobi
MASS_OPTIONS = {"m_pc_type": "bjacobi", "m_sub_pc_type": "icc"}


def _ksp(comm, A, prefix: str, options: dict, sub: str):
    """A KSP on A under ``prefix``, with the ``options`` whose key starts with ``sub``
    (``"u_"``, ``"p_"``, ``"m_"``; stripped)."""
    opts = PETSc.Options()
    for k, v in options.items():
        if k.startswith(sub):
            opts[f"{prefix}{k[len(sub):]}"] = v
    ksp = PETSc.KSP().create(comm)
    ksp.setOptionsPrefix(prefix)
    ksp.setOperators(A)
    ksp.setFromOptions()
    return ksp


class ProjectionStep:
    """The projection scheme's step for ``solver`` (a FluidSolver; built at its first
    transient step). Collective.

    Args:
        solver: the FluidSolver.
        options: PETSc options (``u_*``, ``p_*``, ``m_*`` keys) over ``DEFAULT_OPTIONS``.
        prefix: a PETSc options prefix of its own.
    """

    def __init__(self, solver, options: dict, prefix: str):
        self.s = s = solver
        msh = s.mesh
        self.gdim = gdim = msh.geometry.dim
        V = s.V
        self.S, map0 = V.sub(0).collapse()
        self.maps = [np.asarray(map0)]
        for k in range(1, gdim):
            mk = np.asarray(V.sub(k).collapse()[1])
            if not np.array_equal(mk, self.maps[0] + k):
                raise RuntimeError("the velocity components' dof layouts differ")
            self.maps.append(mk)
        # W positions of each component's and of the pressure's dofs
        self.w_u = [s.velocity_dofs[m] for m in self.maps]
        self.w_p = s.pressure_dofs
        unknown = sorted(k for k in options if not k.startswith(("u_", "p_", "m_")))
        if unknown:
            raise ValueError(
                f"petsc_options {unknown} of the projection scheme must start with u_ "
                "(velocity step), p_ (pressure increment) or m_ (velocity correction)"
            )
        opts = {**DEFAULT_OPTIONS, **options}
        if "p_pc_type" not in opts:
            opts["p_pc_type"] = "hypre" if has_hypre() else "gamg"
        if solver.comm.size > 1 and "u_pc_type" not in options:
            opts.pop("u_sub_pc_type", None)
            opts.update(PARALLEL_VELOCITY[gdim] if has_hypre() else PARALLEL_VELOCITY[3])
        self._opts, self._prefix = opts, prefix
        self._scalar_bcs()
        self._build_forms()
        comm = s.comm
        # the velocity matrix and solver shared by the components (grad-div: each its own)
        self.A = None if self.graddiv else fpetsc.create_matrix(self.a_u)
        if self.graddiv:  # the components' shared part, unconstrained, and each one's
            self.A_base = fpetsc.create_matrix(self.a_u)
            self.A_k = [fpetsc.create_matrix(self.a_u) for _ in range(gdim)]
            self.bu_base = [fpetsc.create_vector(L) for L in self.L_u]
            self.b_g = fpetsc.create_vector(self.L_g[0])
            self.ksp_k = [
                _ksp(comm, A, f"{prefix}u{k}_", opts, "u_") for k, A in enumerate(self.A_k)
            ]
            for ksp in self.ksp_k:
                ksp.setInitialGuessNonzero(True)
        self.bu = [fpetsc.create_vector(L) for L in self.L_u]  # one per component
        self.ksp_u = None
        if not self.graddiv:
            self.ksp_u = _ksp(comm, self.A, prefix + "u_", opts, "u_")
            self.ksp_u.setInitialGuessNonzero(True)
        # the velocity preconditioner is kept over steps (the operator changes slowly):
        # a solve with the kept one is cut at twice the iterations a fresh one needed
        # (plus REUSE_SLACK), and then the preconditioner is rebuilt and the solve redone.
        # ``kept``: what its matrix was assembled from (``_ingredients``), so that a
        # restored solver builds the same one (``restart``): the run does not depend on
        # when it was checkpointed or resumed
        self._u_fresh_its = None
        self.kept = None
        self._kept_pending = False
        self._u_max_it = (self.ksp_k[0] if self.graddiv else self.ksp_u).getTolerances()[3]
        self.P = fpetsc.create_matrix(self.a_p)
        self.P0 = fpetsc.create_matrix(self.a_p)
        self.bp = fpetsc.create_vector(self.L_p)
        self.ksp_p = _ksp(comm, self.P, prefix + "p_", opts, "p_")
        self.M0 = fpetsc.assemble_matrix(self.a_m)  # unconstrained: the lifting's
        self.M0.assemble()
        self.M = {}
        opts_m = opts if "m_pc_type" in options else {**opts, **MASS_OPTIONS}
        for key, bcs in self.groups.items():
            M = fpetsc.assemble_matrix(self.a_m, bcs=bcs)
            M.assemble()
            ksp = _ksp(comm, M, f"{prefix}m{len(self.M)}_", opts_m, "m_")
            ksp.setInitialGuessNonzero(True)
            self.M[key] = (M, ksp)
        self.bm = fpetsc.create_vector(self.L_m[0])
        self._k_state = None
        self._exchange = None  # (degree, CellForms) of _exchange_forms
        self.iterations = {"u": 0, "p": 0, "m": 0}
        self.restart(s.restored_preconditioner)

    # ----------------------------------------------------------------- set-up
    def _scalar_bcs(self):
        """Each component's Dirichlet dofs and values, from the solver's own BCs on the
        mixed space (walls, inlets, symmetry planes): components constrained on the
        same dofs share one matrix (``groups``)."""
        s = self.s
        nW = len(s.solution.x.array)
        mask = np.zeros(nW, dtype=bool)
        for bc in s.bcs:
            mask[bc.dof_indices()[0]] = True
        self.bc_values = [fem.Function(self.S) for _ in range(self.gdim)]
        bc_dofs, self.comp_bcs, self.groups, self.group_of = [], [], {}, []
        for k in range(self.gdim):
            dofs = np.flatnonzero(mask[self.w_u[k]]).astype(np.int32)
            bc_dofs.append(dofs)
            self.comp_bcs.append([fem.dirichletbc(self.bc_values[k], dofs)])
            # the same group as an earlier component when their dofs agree on every
            # rank (decided together: each group's matrix and solver are collective)
            for j in range(k):
                same = bool(np.array_equal(dofs, bc_dofs[j]))
                if s.comm.allreduce(same, op=MPI.LAND):
                    self.group_of.append(self.group_of[j])
                    break
            else:
                self.group_of.append(len(self.groups))
                self.groups[len(self.groups)] = [fem.dirichletbc(fem.Function(self.S), dofs)]
        self._wvals = np.zeros(nW)

    def _build_forms(self):
        s = self.s
        S, Q = self.S, s.Q
        w, z = ufl.TrialFunction(S), ufl.TestFunction(S)
        u_n, p_n = ufl.split(s.solution_n)
        u_nm1 = ufl.split(s.solution_nm1)[0]
        bdf = s.bdf
        b = bdf.extrapolation(u_n, u_nm1)
        ds = ufl.Measure("ds", domain=s.mesh, subdomain_data=s.tmesh.facet_tags)
        x = ufl.SpatialCoordinate(s.mesh)
        tractions = [(g(x, s.t_const), ds(tag)) for tag, g in s.tractions]
        # on outlets the step's natural condition takes the pressure its traction implies
        # at t^{n+1}, from the extrapolated velocity, instead of p^n (which is in the
        # volume term): mu grad(u*) n = g + p_est n, with O(dt^2) error
        n = ufl.FacetNormal(s.mesh)
        vans = s.vans_coefficients()  # None: the Navier-Stokes fluid
        alpha, model = (None, "A") if vans is None else (vans["alpha"], vans["model"])
        rho_a, pa = vans_weights(s.rho, alpha, model)
        mu_a = s.mu if pa is None else pa * s.mu
        self._mu_a = mu_a  # the outlet pressure's tangential correction
        for tag, g in self._outlet_tractions(x):
            p_est = outlet_pressure(b, n, s.mu, g)
            jump = (p_est - p_n) * n if pa is None else pa * (p_est - p_n) * n
            tractions.append((jump, ds(tag)))
        # the coupled scheme's coefficients (rho, mu, sigma, u_s, f, h, the switch)
        coeffs = dict(
            s.residual_coefficients(),
            u_n=u_n,
            u_nm1=u_nm1,
            p_n=p_n,
            b=b,
            bdf=bdf,
            tractions=tractions,
            backflow=s.backflow_coefficients(b),
            alpha=alpha,
            model=model,
        )
        # tau_M cell-wise (at the cell midpoints, refreshed each step): the SUPG terms
        # are then polynomials, integrated at 3k - 1 (exact for the Galerkin terms)
        DG0 = fem.functionspace(s.mesh, ("DG", 0))
        self.tau = fem.Function(DG0, name="tau_supg")
        self._tau_expr = kernels.expression(
            supg_parameter(b, s.h, rho_a, mu_a, s.sigma, bdf.dt, s.exchange_resistance),
            DG0.element.interpolation_points(),
        )
        k = s.degree
        coeffs["dx"] = ufl.Measure("dx", domain=s.mesh, metadata={"quadrature_degree": 3 * k - 1})
        coeffs["tau_m"] = self.tau
        a, Ls = velocity_forms(w, z, **coeffs)
        self.a_u = kernels.form(a)
        self.L_u = [kernels.form(L) for L in Ls]
        # with SUPG (in 3D, by default: FluidParameters.projection_graddiv), the coupled
        # scheme's grad-div term split by component (``graddiv_forms``): each component
        # its own matrix, the shared one plus its grad-div part; the components solved in
        # turn, each seeing the latest of the others (``_velocity_graddiv``)
        gd = s.params.projection_graddiv
        self.graddiv = bool(s.params.stabilization) and (self.gdim == 3 if gd is None else gd)
        if self.graddiv:
            self._graddiv_forms(w, z, b, rho_a, alpha, vans, coeffs["dx"], DG0)
        # the star velocity as a vector Function of V
        self.u_star = fem.Function(s.V)
        self.phi = fem.Function(Q)
        self.kcoef = correction_coefficient(bdf, rho_a, s.resistance)
        phi, q = ufl.TrialFunction(Q), ufl.TestFunction(Q)
        dxp = ufl.Measure("dx", domain=s.mesh, metadata={"quadrature_degree": 2 * s.degree})
        continuity = None
        if vans is not None:  # div(alpha u*) + d(alpha)/dt - g
            continuity = vans_continuity_residual(
                self.u_star, alpha, vans["alpha_rate"], vans["mass_source"]
            )
        ap, Lp = pressure_forms(phi, q, self.u_star, self.kcoef, dxp, alpha, model, continuity)
        self.a_p, self.L_p = kernels.form(ap), kernels.form(Lp)
        self._outlet_pressure_forms(ds)
        # the rotational form's -mu div u*, L2-projected onto Q
        self.div_u = fem.Function(Q)
        self.a_d = kernels.form(phi * q * dxp)
        # (VANS: -mu (div(alpha u*) + d(alpha)/dt - g) / alpha, the divergence u* has
        # beyond the one continuity asks of u)
        if vans is None:
            self.L_d = kernels.form(-s.mu * ufl.div(self.u_star) * q * dxp)
        else:
            self.L_d = kernels.form(-s.mu * continuity / alpha * q * dxp)
        self.M_d = fpetsc.assemble_matrix(self.a_d)
        self.M_d.assemble()
        self.b_d = fpetsc.create_vector(self.L_d)
        self.ksp_d = _ksp(s.comm, self.M_d, self._prefix + "d_", self._opts, "m_")
        am, Lm = correction_forms(w, z, self.u_star, self.phi, self.kcoef, dxp, alpha, model)
        self.a_m = kernels.form(am)
        self.L_m = [kernels.form(L) for L in Lm]
        self.comp = [fem.Function(S) for _ in range(self.gdim)]

    def _graddiv_forms(self, w, z, b, rho_a, alpha, vans, dx, DG0):
        """The grad-div term's forms (``graddiv_forms``). With inlets of a given mean
        speed, its scale is constant in time, ``tau_C = rho U h / 2`` with ``U`` the
        fastest inlet's: the components' grad-div matrices are assembled once (``G1``),
        and a VANS solver adds each step only their change on the cells where the void
        fraction is below 1 (``CellForms``); the scale has no ``alpha`` (the coupled
        VANS form's ``rho alpha``: here the term is ``1/alpha`` times stronger in a bed).
        Otherwise (no inlet, or an inlet profile given as a function) the scale is the
        coupled scheme's ``rho alpha |b| h / 2`` at the extrapolated velocity, and the
        matrices are assembled every step."""
        from fem_dem.fluid.boundary import Inlet

        s = self.s
        self.tau_c = fem.Function(DG0, name="tau_graddiv")
        # the inlets' mean speeds (an inlet with a profile function: none, its U unused)
        inlets = [c for c in s.conditions.values() if isinstance(c, Inlet)]
        speeds = [abs(c.U) for c in inlets if isinstance(c.profile, str)]
        self._u_ref = max(speeds) if speeds and len(speeds) == len(inlets) else None
        if self._u_ref is None:
            self._tau_c_expr = kernels.expression(
                graddiv_parameter(b, s.h, rho_a), DG0.element.interpolation_points()
            )
        else:
            self._tau_c_expr = None
            self.tau_c.interpolate(
                kernels.expression(
                    0.5 * s.rho * self._u_ref * s.h, DG0.element.interpolation_points()
                )
            )
        self.u_known = fem.Function(s.V)
        rate = None if vans is None else vans["alpha_rate"]
        source = None if vans is None else vans["mass_source"]
        ag, Lg = graddiv_forms(w, z, self.u_known, self.tau_c, dx, alpha, rate, source)
        self.a_g = [kernels.form(f) for f in ag]
        self.L_g = [kernels.form(f) for f in Lg]
        self.G1 = None  # the constant part's matrices, at the first step
        self._gd_cells = None
        if self._u_ref is not None:
            dx2 = ufl.Measure("dx", domain=s.mesh, metadata={"quadrature_degree": 2})
            a1, _ = graddiv_forms(w, z, self.u_known, self.tau_c, dx2)
            self.a_g1 = [kernels.form(f) for f in a1]
            if alpha is not None:  # the change where alpha < 1, on those cells
                dxc = cell_measure(s.mesh, 4)
                ac, _ = graddiv_forms(w, z, self.u_known, self.tau_c, dxc, alpha)
                a1c, _ = graddiv_forms(w, z, self.u_known, self.tau_c, dxc)
                self._gd_cells = CellForms([f - g for f, g in zip(ac, a1c, strict=True)])

    def _graddiv_matrix(self, k, A):
        """Component ``k``'s grad-div part into ``A`` (zeroed here, not yet assembled):
        the constant part (``G1``, assembled once) and, for VANS, its change on the
        cells where the void fraction is below 1; or, without an inlet, the form
        assembled afresh."""
        A.zeroEntries()
        if self._u_ref is None:
            fpetsc.assemble_matrix(A, self.a_g[k])
            A.assemble()
            return
        if self.G1 is None:
            self.G1 = []
            for f, Ak in zip(self.a_g1, self.A_k, strict=True):
                G = fpetsc.assemble_matrix(f)
                G.assemble()
                self.G1.append(G)
                # a fresh matrix's first assembly keeps only the entries set: set them all
                fpetsc.assemble_matrix(Ak, f)
                Ak.assemble()
            A.zeroEntries()
        if self._gd_cells is not None:  # on every rank (its flush is collective)
            fpetsc.assemble_matrix(A, self._gd_cells.on(self._porous_cells())[k])
        A.assemble()
        A.axpy(1.0, self.G1[k], structure=PETSc.Mat.Structure.SAME_NONZERO_PATTERN)

    def _porous_cells(self) -> np.ndarray:
        """The owned cells with a void fraction below 1 at a vertex (owned only: a form
        integrated on a ghost cell as well would count it on two ranks)."""
        alpha = self.s.alpha
        n_own = self.s.mesh.topology.index_map(self.s.mesh.topology.dim).size_local
        dofs = alpha.function_space.dofmap.list[:n_own]
        low = alpha.x.array < 1.0 - 1e-12
        return np.flatnonzero(low[dofs].any(axis=1)).astype(np.int32)

    def _outlet_pressure_forms(self, ds):
        """The pressure on traction (outlet) boundaries at t^{n+1}, from the traction
        condition ``mu grad(u) n - p n = g`` in its tangential form
        (``forms.pressure_correction.outlet_pressure``) for the end-of-step velocity
        ``u* - k grad phi``, ``phi = p - p^n``, the tangential correction implicit::

            (p, q) + (mu k grad_G p, grad_G q)
                = (-mu div_G(u*) - g.n, q) + (mu k grad_G p^n, grad_G q)

        on the outlets' facets (identity rows elsewhere; exact for flat outlets, a
        curvature term dropped on curved ones); the pressure increment takes ``p - p^n``
        there. The normal form ``mu n.grad(u*) n - g.n`` would only repeat ``p^n``: the
        velocity step's natural condition sets that derivative from it."""
        s = self.s
        Q = s.Q
        fdim = s.mesh.topology.dim - 1
        self.bcs_p, self.p_out = [], None
        if s.comm.allreduce(len(s.natural_facets)) == 0:
            return
        x = ufl.SpatialCoordinate(s.mesh)
        outlets = self._outlet_tractions(x)
        n = ufl.FacetNormal(s.mesh)
        p, q = ufl.TrialFunction(Q), ufl.TestFunction(Q)
        p_n = ufl.split(s.solution_n)[1]
        P = ufl.Identity(self.gdim) - ufl.outer(n, n)

        def grad_t(f):
            return ufl.dot(P, ufl.grad(f))

        # p_out from the end-of-step velocity u* - k grad phi, phi = p_out - p^n on the
        # outlet: the tangential correction's -mu div_G(k grad_G phi) taken implicitly
        # (a tangential diffusion; explicit, it is stable only for mu dt / (rho h^2) < ~0.2)
        mk = self._mu_a * self.kcoef
        a = sum((p * q + mk * ufl.inner(grad_t(p), grad_t(q))) * ds(t) for t, _ in outlets)
        L = 0
        for t, g in outlets:
            L += outlet_pressure(self.u_star, n, s.mu, g) * q * ds(t)
            L += mk * ufl.inner(grad_t(p_n), grad_t(q)) * ds(t)
        self.out_dofs = fem.locate_dofs_topological(Q, fdim, s.natural_facets)
        nloc = Q.dofmap.index_map.size_local + Q.dofmap.index_map.num_ghosts
        inner = np.setdiff1d(np.arange(nloc, dtype=np.int32), self.out_dofs)
        self._inner_bc = [fem.dirichletbc(0.0, inner, Q)]
        self.a_out, self.L_out = kernels.form(a), kernels.form(L)
        self.M_out = fpetsc.assemble_matrix(self.a_out, bcs=self._inner_bc)
        self.M_out.assemble()
        self.b_out = fpetsc.create_vector(self.L_out)
        self.ksp_out = _ksp(s.comm, self.M_out, self._prefix + "o_", self._opts, "m_")
        self.p_out = fem.Function(Q)
        self.phi_out = fem.Function(Q)
        self.bcs_p = [fem.dirichletbc(self.phi_out, self.out_dofs)]

    def _outlet_tractions(self, x):
        """``[(tag, g)]`` of the boundaries with an ``Outlet`` (traction) condition: ``g``
        the prescribed traction at ``x`` (UFL), or None for a traction-free one."""
        from fem_dem.fluid.boundary import Outlet

        s = self.s
        traction = dict(s.tractions)
        tags = [t for t, c in s.conditions.items() if isinstance(c, Outlet)]
        return [(t, traction[t](x, s.t_const) if t in traction else None) for t in tags]

    def _outlet_pressure(self):
        """``phi_out = p_out - p^n`` on the outlet dofs (after the velocity step)."""
        # the interior rows are identity with zero values: no lifting needed
        b = self.b_out
        with b.localForm() as loc:
            loc.set(0.0)
        fpetsc.assemble_vector(b, self.L_out)
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        fpetsc.set_bc(b, self._inner_bc)
        self.ksp_out.solve(b, self.p_out.x.petsc_vec)
        self._check(self.ksp_out, "outlet pressure")
        self.p_out.x.scatter_forward()
        pn = self.s.solution_n.x.array[self.w_p]
        self.phi_out.x.array[:] = self.p_out.x.array - pn

    def _exchange_forms(self):
        """The exchange's scalar forms on its cells (compiled once per quadrature
        degree, ``fem_dem.fluid.cell_forms``)."""
        s = self.s
        ex = s.exchange
        if self._exchange is None or self._exchange[0] != ex.degree:
            dxe = cell_measure(s.mesh, ex.degree)
            w, z = ufl.TrialFunction(self.S), ufl.TestFunction(self.S)
            p_n = ufl.split(s.solution_n)[1]
            forms = [ex.resistance * w * z * dxe]
            for k in range(self.gdim):
                L = ex.momentum[k] * z * dxe
                if ex.pressure_fraction is not None:
                    L += ex.pressure_fraction * p_n.dx(k) * z * dxe
                forms.append(L)
            self._exchange = (ex.degree, CellForms(forms))
        a, *Ls = self._exchange[1].on(s.exchange_cells)
        return a, Ls

    # ------------------------------------------------------------------- step
    def restart(self, kept: dict | None = None) -> None:
        """Forget what the solvers keep from step to step: the pressure matrix's AMG
        set-up (and the outlet pressure's matrix), rebuilt at the next step from the same
        coefficients (the same matrix, the same AMG), and the velocity preconditioner.
        ``kept``: the ingredients of the velocity preconditioner's matrix
        (``_ingredients``, with the fresh iteration count of its reuse rule) of the
        solver being continued (a checkpoint's): the next step rebuilds that
        preconditioner from them, so that the run continues as if it had not stopped;
        None: the next step builds one afresh."""
        self._k_state = None
        self.kept = kept
        self._kept_pending = kept is not None
        self._u_fresh_its = None if kept is None else int(kept["fresh_its"])

    def _ingredients(self) -> dict:
        """Copies of what the velocity matrix is assembled from (this rank's arrays):
        the velocity history (the convection), the solid fraction and the exchange's
        resistance and cells (the resistances and the SUPG scale), the BDF coefficients
        and the time."""
        s = self.s
        d = dict(
            w_n=s.solution_n.x.array.copy(),
            w_nm1=s.solution_nm1.x.array.copy(),
            chi=s.chi.x.array.copy(),
            exchange_resistance=s.exchange_resistance.x.array.copy(),
            bdf=[float(c.value) for c in self._bdf_constants()],
            t=float(s.t_const.value),
        )
        if s.exchange is not None:
            d["beta_h"] = s.beta_h.x.array.copy()
            d["exchange_cells"] = s.exchange_cells.copy()
        if s.alpha is not None:  # VANS: the void fraction weighs every term
            d["alpha"] = s.alpha.x.array.copy()
        return d

    def _bdf_constants(self):
        b = self.s.bdf
        return (b.dt, b.a0, b.a1, b.a2, b.e1, b.e2)

    def _set_ingredients(self, d: dict) -> None:
        """Put the arrays and constants of ``_ingredients`` back into the solver's."""
        s = self.s
        s.solution_n.x.array[:] = d["w_n"]
        s.solution_nm1.x.array[:] = d["w_nm1"]
        s.chi.x.array[:] = d["chi"]
        s.exchange_resistance.x.array[:] = d["exchange_resistance"]
        for c, v in zip(self._bdf_constants(), d["bdf"], strict=True):
            c.value = v
        s.t_const.value = d["t"]
        if s.exchange is not None and "beta_h" in d:
            s.beta_h.x.array[:] = d["beta_h"]
            s.set_exchange_cells(d["exchange_cells"])
        if s.alpha is not None:
            s.alpha.x.array[:] = d["alpha"]

    def _rebuild_kept(self) -> bool:
        """Build the velocity preconditioner from the matrix of ``kept`` (a restored
        solver's first step), as the solver continued built it at that step; the
        solver's own state is put back after. False (nothing built, nothing kept) if
        ``kept`` was written with or without the exchange and this solver is not.
        Collective."""
        s = self.s
        kept = self.kept
        if (s.exchange is not None) != ("beta_h" in kept) or (s.alpha is not None) != (
            "alpha" in kept
        ):
            self.restart()
            return False
        now = self._ingredients()
        self._set_ingredients(kept)
        try:
            if s.params.stabilization:
                self.tau.interpolate(self._tau_expr)
            ex = self._exchange_forms() if s.exchange is not None else None
            assemble_matrix(self.A, self.a_u, self.comp_bcs[0], None if ex is None else ex[0])
            pc = self.ksp_u.getPC()
            pc.setReusePreconditioner(False)
            self.ksp_u.setOperators(self.A)
            self.ksp_u.setUp()
            self.ksp_u.setUpOnBlocks()
        finally:
            self._set_ingredients(now)
        return True

    def _k_changed(self) -> bool:
        """Whether ``k`` (time step, BDF weight, resistance fields, VANS: the void
        fraction) changed since the
        pressure matrix was assembled (compared exactly: an unchanged ``k`` gives the
        same matrix, whose AMG a restored solver then rebuilds identically). Collective."""
        s = self.s
        state = (
            float(s.bdf.dt.value),
            float(s.bdf.a0.value),
            s.chi.x.array.copy(),
            s.exchange_resistance.x.array.copy(),
            s.alpha.x.array.copy() if s.alpha is not None else np.zeros(0),
        )
        old = self._k_state
        changed = old is None or old[:2] != state[:2]
        changed = changed or not all(
            np.array_equal(a, b) for a, b in zip(old[2:], state[2:], strict=True)
        )
        self._k_state = state
        return bool(s.comm.allreduce(changed, op=MPI.LOR))

    def step(self):
        """One step at the solver's current BDF coefficients and boundary data (set by
        ``FluidSolver.step``). Returns its StepInfo (the Krylov iterations: velocity and
        pressure).

        Raises FloatingPointError on every rank if a linear solve of the step (velocity,
        outlet pressure, pressure increment, correction) diverged or met a non-finite
        value: the step blew up (``_check``). A failed step forgets what the solvers
        kept (``restart``), so that a step tried again builds them afresh."""
        try:
            return self._step()
        except Exception:
            self.restart()  # no matrix or preconditioner half-rebuilt left behind
            raise

    def _step(self):
        s = self.s
        t_asm = t_sol = 0.0
        its = {"u": 0, "p": 0, "m": 0}
        # the components' Dirichlet values at t^{n+1}, from the mixed-space BCs
        t0 = time.perf_counter()
        wv = self._wvals
        wv[:] = 0.0
        for bc in s.bcs:
            bc.set(wv)
        for k in range(self.gdim):
            self.bc_values[k].x.array[:] = wv[self.w_u[k]]
        # 1. velocity (the preconditioner reused while it works, one matrix group only)
        single = len(self.groups) == 1 and not self.graddiv  # one matrix for all
        reuse = single and self._u_fresh_its is not None and s.n_steps >= 2
        if reuse and self._kept_pending:  # a restored solver: the continued one's
            reuse = self._rebuild_kept()
        self._kept_pending = False
        if s.params.stabilization:
            self.tau.interpolate(self._tau_expr)
        ex = self._exchange_forms() if s.exchange is not None else None
        A = self.A
        done = None
        if self.ksp_u is not None:
            self.ksp_u.getPC().setReusePreconditioner(reuse)
            # a reused preconditioner gets a short leash: past 2x its fresh count it is
            # rebuilt and the solve restarted
            leash = 2 * self._u_fresh_its + REUSE_SLACK if reuse else self._u_max_it
            self.ksp_u.setTolerances(max_it=leash)
        fresh = []  # iteration counts of the solves with a freshly built preconditioner
        t_asm += time.perf_counter() - t0
        if self.graddiv:
            t_asm, t_sol = self._velocity_graddiv(ex, its, t_asm, t_sol)
            order = ()
        else:
            order = sorted(range(self.gdim), key=lambda j: self.group_of[j])
        # the components group by group: each group's matrix lifts its right-hand sides
        # before its constrained rows and columns become identity (``assembly``)
        for k in order:
            t0 = time.perf_counter()
            if done != self.group_of[k]:
                done = self.group_of[k]
                group = [j for j in range(self.gdim) if self.group_of[j] == done]
                for j in group:
                    assemble_rhs(self.bu[j], self.L_u[j], None if ex is None else ex[1][j])
                lifts = [(self.bu[j], self.comp_bcs[j]) for j in group]
                extra = None if ex is None else ex[0]
                assemble_matrix(A, self.a_u, self.comp_bcs[k], extra, lift_rhs=lifts)
                self.ksp_u.setOperators(A)
            c = self.comp[k]
            c.x.array[:] = s.solution_n.x.array[self.w_u[k]]  # start from u^n
            t1 = time.perf_counter()
            self.ksp_u.solve(self.bu[k], c.x.petsc_vec)
            if reuse and self.ksp_u.getConvergedReason() < 0:  # the old one failed: rebuild
                reuse = False
                self.ksp_u.getPC().setReusePreconditioner(False)
                self.ksp_u.setTolerances(max_it=self._u_max_it)
                its["u"] += self.ksp_u.getIterationNumber()
                c.x.array[:] = s.solution_n.x.array[self.w_u[k]]
                self.ksp_u.solve(self.bu[k], c.x.petsc_vec)
            self._check(self.ksp_u, "velocity")
            its["u"] += self.ksp_u.getIterationNumber()
            if not reuse:
                fresh.append(self.ksp_u.getIterationNumber())
            c.x.scatter_forward()
            t_asm += t1 - t0
            t_sol += time.perf_counter() - t1
        if fresh:
            self._u_fresh_its = max(fresh)
            # the matrix the kept preconditioner is built from (this step's: nothing of
            # it has changed since it was assembled); several groups keep none
            self.kept = dict(self._ingredients(), fresh_its=self._u_fresh_its) if single else None
        t0 = time.perf_counter()
        us = self.u_star.x.array.reshape(-1, self.gdim)
        for k in range(self.gdim):
            us[:, k] = self.comp[k].x.array
        # 2. pressure increment (its outlet values from the traction condition)
        return self._pressure_and_correction(self._k_changed(), its, t_asm, t_sol, t0)

    def _velocity_graddiv(self, ex, its, t_asm, t_sol):
        """The velocity step with the grad-div term (``graddiv_forms``): each component's
        matrix the shared one plus its grad-div part, assembled once; then
        ``GRADDIV_SWEEPS`` block Gauss-Seidel sweeps over the components, each
        component's right-hand side carrying the grad-div coupling to the others at
        their latest values (the extrapolation before the first sweep). The sweeps
        converge to the step with the whole grad-div term implicit, as the coupled
        scheme has it: with one sweep (the coupling explicit) the 3D filter channel's
        clean flow still blew up at 0.1 s, with three it runs as the coupled scheme's.
        Each component keeps its own solver; their preconditioners are rebuilt every
        step. Returns the assembly and solve times, added."""
        s = self.s
        t0 = time.perf_counter()
        if self._tau_c_expr is not None:
            self.tau_c.interpolate(self._tau_c_expr)
        e1, e2 = float(s.bdf.e1.value), float(s.bdf.e2.value)
        known = self.u_known.x.array.reshape(-1, self.gdim)
        wn, wnm1 = s.solution_n.x.array, s.solution_nm1.x.array
        for k in range(self.gdim):
            known[:, k] = e1 * wn[self.w_u[k]] + e2 * wnm1[self.w_u[k]]
        assemble_unconstrained(self.A_base, self.a_u, None if ex is None else ex[0])
        for k in range(self.gdim):
            A, b = self.A_k[k], self.bu_base[k]
            assemble_rhs(b, self.L_u[k], None if ex is None else ex[1][k])
            self._graddiv_matrix(k, A)
            A.axpy(1.0, self.A_base, structure=PETSc.Mat.Structure.SAME_NONZERO_PATTERN)
            constrain(A, self.comp_bcs[k], [(b, self.comp_bcs[k])])
            self.ksp_k[k].setOperators(A)
            self.comp[k].x.array[:] = wn[self.w_u[k]]  # start from u^n
        t_asm += time.perf_counter() - t0
        for _ in range(GRADDIV_SWEEPS):
            for k in range(self.gdim):
                t0 = time.perf_counter()
                b = self.bu[k]
                assemble_rhs(self.b_g, self.L_g[k])  # the coupling (ghosts zeroed, summed)
                b.waxpy(1.0, self.b_g, self.bu_base[k])
                fpetsc.set_bc(b, self.comp_bcs[k])  # the constrained rows keep g
                t1 = time.perf_counter()
                c = self.comp[k]
                self.ksp_k[k].solve(b, c.x.petsc_vec)
                self._check(self.ksp_k[k], "velocity")
                its["u"] += self.ksp_k[k].getIterationNumber()
                c.x.scatter_forward()
                known[:, k] = c.x.array  # the components after this one see it
                t_asm += t1 - t0
                t_sol += time.perf_counter() - t1
        return t_asm, t_sol

    def _pressure_and_correction(self, k_changed, its, t_asm, t_sol, t0):
        """Steps 2 and 3 (``step``): the pressure increment and the correction."""
        s = self.s
        if self.p_out is not None:
            if k_changed:
                self.M_out.zeroEntries()
                fpetsc.assemble_matrix(self.M_out, self.a_out, bcs=self._inner_bc)
                self.M_out.assemble()
                self.ksp_out.setOperators(self.M_out)
            self._outlet_pressure()
        assemble_rhs(self.bp, self.L_p)
        if k_changed:  # P0 unconstrained (the lifting's), P constrained (a cheap P1 form)
            self.P0.zeroEntries()
            fpetsc.assemble_matrix(self.P0, self.a_p)
            self.P0.assemble()
            self.P.zeroEntries()
            fpetsc.assemble_matrix(self.P, self.a_p, bcs=self.bcs_p)
            self.P.assemble()
            self._nullspace()
            self.ksp_p.setOperators(self.P)
        lift(self.bp, self.P0, self.bcs_p)
        if self._ns is not None:
            self._ns.remove(self.bp)
        t1 = time.perf_counter()
        self.phi.x.array[:] = 0.0
        self.ksp_p.solve(self.bp, self.phi.x.petsc_vec)
        self._check(self.ksp_p, "pressure")
        its["p"] = self.ksp_p.getIterationNumber()
        self.phi.x.scatter_forward()
        t_asm += t1 - t0
        t_sol += time.perf_counter() - t1
        # 3. correction, with the velocity's Dirichlet values
        sol = s.solution.x.array
        for k in range(self.gdim):
            t0 = time.perf_counter()
            M, ksp = self.M[self.group_of[k]]
            assemble_rhs(self.bm, self.L_m[k])
            lift(self.bm, self.M0, self.comp_bcs[k])
            t1 = time.perf_counter()
            c = self.comp[k]  # u*_k: the start
            ksp.solve(self.bm, c.x.petsc_vec)
            self._check(ksp, "velocity correction")
            its["m"] += ksp.getIterationNumber()
            c.x.scatter_forward()
            sol[self.w_u[k]] = c.x.array
            t_asm += t1 - t0
            t_sol += time.perf_counter() - t1
        # rotational form: p^{n+1} = p^n + phi - mu div u* (Guermond & Shen 2004), the
        # outlets keeping their traction value
        assemble_rhs(self.b_d, self.L_d)
        self.ksp_d.solve(self.b_d, self.div_u.x.petsc_vec)
        self._check(self.ksp_d, "divergence projection")
        self.div_u.x.scatter_forward()
        if self.p_out is not None:
            self.div_u.x.array[self.out_dofs] = 0.0
        sol[self.w_p] = s.solution_n.x.array[self.w_p] + self.phi.x.array + self.div_u.x.array
        self.iterations = its
        return StepInfo(t_asm, t_sol, its["u"] + its["p"])

    def _nullspace(self):
        """Constant nullspace of the pressure matrix when no boundary fixes the level."""
        self._ns = None
        if not self.bcs_p:
            self._ns = PETSc.NullSpace().create(constant=True, comm=self.s.comm)
            self.P.setNullSpace(self._ns)

    def _check(self, ksp, what):
        """Raise FloatingPointError, on every rank, if the solve of ``ksp`` did not
        converge: a non-finite value met (``DIVERGED_NANORINF``: the step blew up) or
        any other divergence (at this scheme's tolerances, the sign of a step too large
        for it); the caller stops the run as for a non-finite solution
        (``FluidSolver.step``). Collective."""
        reason = self.s.comm.allreduce(int(ksp.getConvergedReason()), op=MPI.MIN)
        if reason >= 0:
            return
        name = _REASONS.get(reason, str(reason))
        t = float(self.s.t_const.value)
        if reason == PETSc.KSP.ConvergedReason.DIVERGED_NANORINF:
            what = f"a non-finite value in the projection scheme's {what} solve"
        else:
            what = f"the projection scheme's {what} solve diverged"
        raise FloatingPointError(
            f"{what} in the step to t = {t:.6g} s (KSP {name} after "
            f"{ksp.getIterationNumber()} iterations)"
        )


_REASONS = {
    v: k for k, v in vars(PETSc.KSP.ConvergedReason).items() if isinstance(v, int) and v < 0
}
