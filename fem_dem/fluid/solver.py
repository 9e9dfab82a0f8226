"""Taylor-Hood (P2/P1) Navier-Stokes-Brinkman-Darcy solver on dolfinx.

Owns the function spaces, the coefficient fields the coupling writes (``chi`` and
``u_s`` on DG0), the exchange fields of the unresolved sinks, the BDF1/BDF2 time
stepping with extrapolated convection through a transient scheme
(``fem_dem.fluid.schemes``: the coupled step of ``fem_dem.fluid.coupled`` or the
pressure correction of ``fem_dem.fluid.pressure_correction``), the steady solves
(``fem_dem.fluid.steady``), the linear solvers, and the state for checkpoints.

All methods are collective: every rank of the mesh's communicator must call them.
"""

from __future__ import annotations

import basix.ufl
import dolfinx.la
import numpy as np
import ufl
from dolfinx import default_scalar_type, fem
from mpi4py import MPI
from petsc4py import PETSc

from fem_dem import kernels
from fem_dem.fluid import steady
from fem_dem.fluid.boundary import Outlet, build_dirichlet
from fem_dem.fluid.cell_forms import CellForms, cell_measure
from fem_dem.fluid.coupled import CoupledStep
from fem_dem.fluid.linear_solvers import configure_ksp
from fem_dem.fluid.parameters import LINEAR_SOLVERS as KINDS
from fem_dem.fluid.parameters import FluidParameters
from fem_dem.fluid.pressure_correction import ProjectionStep
from fem_dem.fluid.schemes import StepInfo, TransientScheme, ksp_prefix
from forms.navier_stokes import (
    BDFCoefficients,
    Exchange,
    brinkman_resistance,
    darcy_resistance,
    exchange_residual,
    navier_stokes_residual,
)

__all__ = ["FluidParameters", "FluidSolver", "StepInfo"]


class FluidSolver:
    """Incompressible Navier-Stokes + Brinkman penalty + Darcy filter, Taylor-Hood P2/P1.

    Args:
        tmesh: ``fem_dem.mesh.TaggedMesh`` (mesh, facet tags, optional cell tags).
        conditions: ``{facet_tag: Inlet|Wall|Outlet|Symmetry}``.
        params: ``FluidParameters``.
        filter_tag: cell tag of the filter zone (Darcy term), or None.
        linear_solver: "direct" (MUMPS; on several ranks gathered onto one, so that
            runs are bitwise reproducible), "direct-distributed" (MUMPS across the
            ranks: faster, not reproducible to the bit) or "iterative" (Schur
            fieldsplit + AMG); ``petsc_options`` override or extend each
            (``fem_dem.fluid.linear_solvers``).
        source: extra body force per unit volume, a UFL vector or a callable
            ``source(x, t)`` of the spatial coordinate and the time Constant (MMS).
        degree: velocity degree k (pressure k - 1); 2 is Taylor-Hood P2/P1.
    """

    # what only the volume-averaged fluid (VANSSolver) has: its P1 void fraction and its
    # model ("A" or "B"); None here, the Brinkman fluid
    alpha = None
    model = None
    pressure_fraction = None  # the averaged sink's P1 pressure fraction (enable_exchange)
    bdf = None  # the transient step's BDF coefficients, once it has stepped

    def __init__(
        self,
        tmesh,
        conditions: dict,
        params: FluidParameters | None = None,
        *,
        filter_tag: int | None = None,
        linear_solver: str = "direct",
        petsc_options: dict | None = None,
        source=None,
        degree: int = 2,
    ):
        self.params = _checked_parameters(params, tmesh, linear_solver, degree)
        self.mesh, self.tmesh = tmesh.mesh, tmesh
        self.comm = tmesh.mesh.comm
        self.degree = degree
        self._spaces()
        self._fields(filter_tag)
        self._coefficients(source)
        self._conditions = dict(conditions)
        self.bcs, self._inlets, self.natural_facets, self._tractions = build_dirichlet(
            self.W, self.V, tmesh.facet_tags, conditions, self.comm
        )
        self._pressure_free = self.comm.allreduce(len(self.natural_facets)) == 0

        self.solution = fem.Function(self.W, name="solution")  # newest (u, p)
        self.solution_n = fem.Function(self.W)  # t^n
        self.solution_nm1 = fem.Function(self.W)  # t^{n-1}
        self.t = 0.0
        self.n_steps = 0
        self._dt_prev = None
        self._linear_solver = linear_solver
        self._petsc_options = petsc_options or {}
        self._scheme = None  # the transient scheme (params.scheme), built at the first step
        self._kept_restored = None  # its kept preconditioner's ingredients, restored
        self._exchange_cells = np.zeros(0, dtype=np.int32)  # set_exchange_cells
        self._exchange_forms = None  # (degree, CellForms) of exchange_forms
        self._nullspace = None

    def _spaces(self) -> None:
        """The Taylor-Hood space W = (P_k)^d x P_(k-1), its collapsed V and Q, and where
        their dofs sit in W."""
        msh, degree = self.mesh, self.degree
        gdim = msh.geometry.dim
        cell = msh.basix_cell()
        P2 = basix.ufl.element("Lagrange", cell, degree, shape=(gdim,))
        P1 = basix.ufl.element("Lagrange", cell, degree - 1)
        self.W = fem.functionspace(msh, basix.ufl.mixed_element([P2, P1]))
        self.V, V_to_W = self.W.sub(0).collapse()
        self.Q, Q_to_W = self.W.sub(1).collapse()
        self._V_to_W = np.asarray(V_to_W, dtype=np.int32)
        self._Q_to_W = np.asarray(Q_to_W, dtype=np.int32)

    def _fields(self, filter_tag) -> None:
        """The DG0 fields: what the coupling writes, the filter's indicator, the cell size."""
        msh, tmesh = self.mesh, self.tmesh
        gdim = msh.geometry.dim
        DG0 = fem.functionspace(msh, ("DG", 0))
        DG0v = fem.functionspace(msh, ("DG", 0, (gdim,)))

        # Fields the coupling writes: solid fraction and solid velocity (DG0).
        self.chi = fem.Function(DG0, name="chi_s")
        self.u_s = fem.Function(DG0v, name="u_s")
        # Drag reaction of unresolved particles as the implicit sink beta_h u - m_p
        # (point forces held as cell-wise polynomials, fem_dem.coupling.point_sink;
        # created by enable_exchange, so that the fluid alone pays nothing for them);
        # exchange_resistance: its cell mean (stabilization). solid_fraction: the solid
        # fraction of all particles (output; equals chi_s when every particle is
        # penalized).
        self.exchange = None
        self.exchange_resistance = fem.Function(DG0, name="exchange_resistance")
        self.solid_fraction = fem.Function(DG0, name="solid_fraction")
        self.filter_indicator = fem.Function(DG0, name="filter")
        if filter_tag is not None:
            if tmesh.cell_tags is None:
                raise ValueError("filter_tag given but the mesh has no cell tags")
            cells = tmesh.cell_tags.find(filter_tag)
            if self.comm.allreduce(len(cells)) == 0:
                raise ValueError(f"no cell carries the filter tag {filter_tag}")
            self.filter_indicator.x.array[cells] = 1.0
            self.filter_indicator.x.scatter_forward()
        self.h = fem.Function(DG0, name="h")
        ncells = msh.topology.index_map(msh.topology.dim).size_local
        nghost = msh.topology.index_map(msh.topology.dim).num_ghosts
        self.h.x.array[:] = msh.h(msh.topology.dim, np.arange(ncells + nghost, dtype=np.int32))

    def _coefficients(self, source) -> None:
        """The constants, the resistances, the source and the quadrature of the forms."""
        msh, degree = self.mesh, self.degree
        p = self.params
        c = lambda v: fem.Constant(msh, default_scalar_type(v))  # noqa: E731
        self.rho, self.mu, self.K, self.eta, self.K_f = (
            c(p.rho),
            c(p.mu),
            c(p.K),
            c(p.eta),
            c(p.K_f),
        )
        # the particles' penalty and the filter's Darcy term (VANSSolver weights the latter)
        self.sigma_penalty = brinkman_resistance(self.chi, self.eta, self.mu, self.K)
        self.sigma_filter = darcy_resistance(self.filter_indicator, self.mu, self.K_f)
        self.sigma = self.sigma_penalty + self.sigma_filter
        # what the u-block sees (preconditioners)
        self.resistance = self.sigma + self.exchange_resistance
        self.t_const = c(0.0)
        self.source = source
        # Quadrature: exact for the Galerkin terms on affine cells (3k), enough for the
        # stabilization's rational terms, whose default UFL estimate is needlessly high.
        self.dx = ufl.Measure("dx", domain=msh, metadata={"quadrature_degree": 3 * degree})

    # ------------------------------------------------------------------ fields
    @property
    def u(self):
        """Velocity (collapsed copy of the newest solution, in V)."""
        return self.solution.sub(0).collapse()

    @property
    def p(self):
        """Pressure (collapsed copy of the newest solution, in Q)."""
        return self.solution.sub(1).collapse()

    @property
    def velocity_dofs(self) -> np.ndarray:
        """Positions of V's dofs (local, with ghosts; blocked: node i, component a at
        ``velocity_dofs[i * gdim + a]``) in the mixed solution vector ``solution.x.array``."""
        return self._V_to_W

    @property
    def pressure_dofs(self) -> np.ndarray:
        """Positions of Q's dofs (local, with ghosts) in ``solution.x.array``."""
        return self._Q_to_W

    @property
    def num_dofs(self) -> int:
        """Number of unknowns (velocity + pressure) over all ranks."""
        imap = self.W.dofmap.index_map
        return imap.size_global * self.W.dofmap.index_map_bs

    def velocity_values(self) -> np.ndarray:
        """The newest velocity at this rank's V nodes (owned + ghosts), (n, gdim)."""
        return self.solution.x.array[self._V_to_W].reshape(-1, self.mesh.geometry.dim)

    @property
    def ksp(self):
        """The PETSc KSP of the coupled scheme's step (None before the first step, and
        with the projection scheme, whose KSPs are its ``pressure_correction``'s)."""
        return self._scheme.ksp if isinstance(self._scheme, CoupledStep) else None

    @property
    def scheme(self) -> TransientScheme | None:
        """The transient scheme's step (``CoupledStep`` or ``ProjectionStep``), built at
        the first step; None before."""
        return self._scheme

    def enable_exchange(
        self, pressure_fraction: str = "DG0", cell_constant: bool = False
    ) -> Exchange:
        """Add the drag-reaction sink ``beta_h u - m_p - phi_u grad p`` to the momentum
        equation (the fields start at zero, on no cell; ``phi_u`` is
        ``pressure_fraction``, cell-wise constant (``"DG0"``) or continuous piecewise
        linear (``"P1"``, whose support reaches the cells around its nodes: give those to
        ``set_exchange_cells`` too)). ``cell_constant``: the resistance and momentum
        will be constant in each cell (the averaged sinks), so that quadrature of degree
        2k is exact (4k for the point sink's polynomials). May be called at any time,
        also after steps of the fluid alone: the sink has forms of its own. Returns the
        ``Exchange``."""
        spaces = {"DG0": ("DG", 0), "P1": ("Lagrange", 1)}
        degree = (2 if cell_constant else 4) * self.degree  # exact for the fields' kind
        if pressure_fraction not in spaces:
            raise ValueError(f"pressure_fraction must be 'DG0' or 'P1', got {pressure_fraction!r}")
        if self.exchange is not None:
            have = self.pressure_fraction.function_space.ufl_element().basix_element
            if (have.degree == 1) != (pressure_fraction == "P1"):
                raise ValueError(
                    f"the exchange is already enabled with another pressure_fraction "
                    f"space than {pressure_fraction!r}: one solver carries one kind"
                )
            # the quadrature must stay exact for every user (the point sink needs 4k)
            self.exchange.degree = max(self.exchange.degree, degree)
        if self.exchange is None:
            msh, k = self.mesh, self.degree
            self.beta_h = fem.Function(fem.functionspace(msh, ("DG", 2 * k)), name="beta_h")
            self.m_p = fem.Function(
                fem.functionspace(msh, ("DG", k, (msh.geometry.dim,))), name="m_p"
            )
            # phi_u: the spread solid fraction of averaged unresolved particles
            self.pressure_fraction = fem.Function(
                fem.functionspace(msh, spaces[pressure_fraction]), name="pressure_fraction"
            )
            self.exchange = Exchange(
                self.beta_h,
                self.m_p,
                self.exchange_resistance,
                degree,
                self.pressure_fraction,
            )
        return self.exchange

    @property
    def exchange_cells(self) -> np.ndarray:
        """The owned cells on which the exchange is integrated (empty: none)."""
        return self._exchange_cells

    def set_exchange_cells(self, cells: np.ndarray) -> None:
        """Integrate the exchange on these owned cells only (the cells that hold point
        forces; the fields must vanish elsewhere). Local: each rank gives its own."""
        if self.exchange is None:
            raise RuntimeError("set_exchange_cells needs enable_exchange() first")
        cells = np.unique(np.asarray(cells, dtype=np.int32))
        n = self.mesh.topology.index_map(self.mesh.topology.dim).size_local
        if len(cells) and (cells[0] < 0 or cells[-1] >= n):
            raise ValueError(f"exchange cells must be owned cells (0 <= c < {n})")
        self._exchange_cells = cells

    def exchange_measure(self):
        """The measure of the exchange terms: the cells that hold point forces
        (``exchange_cells``, owned) at the exchange's quadrature degree."""
        return cell_measure(self.mesh, self.exchange.degree, self._exchange_cells)

    def exchange_forms(self):
        """Bilinear and linear forms of the exchange on ``exchange_cells`` (compiled once
        per quadrature degree, ``fem_dem.fluid.cell_forms``)."""
        ex = self.exchange
        if self._exchange_forms is None or self._exchange_forms[0] != ex.degree:
            (u, p), (v, _) = ufl.TrialFunctions(self.W), ufl.TestFunctions(self.W)
            F = exchange_residual(u, v, ex, cell_measure(self.mesh, ex.degree), p)
            self._exchange_forms = (ex.degree, CellForms([ufl.lhs(F), ufl.rhs(F)]))
        return tuple(self._exchange_forms[1].on(self._exchange_cells))

    def set_solid(self, chi: np.ndarray | None = None, u_s: np.ndarray | None = None) -> None:
        """Set the solid fraction and solid velocity on the local cells (owned + ghosts).

        Args:
            chi: shape (num_cells_local_with_ghosts,), values in [0, 1].
            u_s: shape (num_cells_local_with_ghosts, gdim), m/s.
        """
        if chi is not None:
            if np.any(chi < 0) or np.any(chi > 1):
                raise ValueError("solid fraction chi must lie in [0, 1] (clip it before set_solid)")
            self.chi.x.array[:] = chi
        if u_s is not None:
            self.u_s.x.array[:] = np.asarray(u_s).reshape(-1)

    def set_solution(self, u=None, p=None) -> None:
        """Set the newest solution and the time history (a state at rest in time): each
        of ``u``, ``p`` a dolfinx Function of V (Q), a callable ``x -> values`` (as for
        ``interpolate``), an array of V (Q) dof values (``velocity_values`` layout), or
        None (unchanged). Collective."""
        for k, v in ((0, u), (1, p)):
            if v is None:
                continue
            dofs = self._V_to_W if k == 0 else self._Q_to_W
            if isinstance(v, fem.Function):
                vals = v.x.array
            elif callable(v):
                tmp = self.solution.sub(k).collapse()
                tmp.interpolate(v)
                vals = tmp.x.array
            else:
                vals = np.asarray(v, dtype=float).reshape(-1)
            if vals.shape != dofs.shape:
                name = "velocity" if k == 0 else "pressure"
                raise ValueError(
                    f"{name} values have {vals.size} entries, this rank's space has "
                    f"{dofs.size}: give a Function of the solver's space or its dof array"
                )
            self.solution.x.array[dofs] = vals
        self.solution.x.scatter_forward()
        self.solution_n.x.array[:] = self.solution.x.array
        self.solution_nm1.x.array[:] = self.solution.x.array

    def set_initial(self, u0=None, p0=None) -> None:
        """Initial condition (``set_solution``; None = unchanged, rest at first)."""
        self.set_solution(u0, p0)

    # ------------------------------------------------------------------ restarts
    def state_dict(self) -> dict:
        """This rank's part of the time-stepping state: a solver restored from it
        continues exactly as this one does (the same steps to the last bit, on the same
        number of ranks), whenever it was taken.

        The fields (newest, t^n, t^{n-1}) are there twice:

        * cell by cell, independent of the partition: ``fluid_cells`` is the original
          (input) index of each cell this rank owns, ``fluid_cw``, ``fluid_cw_n``,
          ``fluid_cw_nm1`` the fields' values at that cell's dofs (rows of W's cell
          dofmap, so a dof shared by cells is there once per cell) and
          ``fluid_cell_x`` its geometry nodes. The input index and the cell's dof
          layout depend only on how the mesh was built (``create_rectangle``,
          ``create_box``, a gmsh model read on rank 0), not on the number of ranks, so
          these arrays of all ranks concatenated (in any order) restore on any number of
          ranks;
        * ``fluid_w``, ``fluid_w_n``, ``fluid_w_nm1``: this rank's dof arrays (owned and
          ghosts) as they stand, valid on this partition only.

        The rest are scalars (time, step count, previous step size, global dof count).

        With the projection scheme, whose velocity preconditioner is kept over steps,
        also what that preconditioner's matrix was assembled from (``fluid_pc_*``: the
        velocity history, the solid fraction and the exchange's fields at that step,
        cell by cell as above, and its BDF coefficients), so that the restored solver
        rebuilds the same preconditioner at its first step.
        """
        msh = self.mesh
        n_own = msh.topology.index_map(msh.topology.dim).size_local
        cell_dofs = self.W.dofmap.list[:n_own]
        d = dict(
            fluid_cells=np.asarray(msh.topology.original_cell_index[:n_own], dtype=np.int64),
            fluid_cell_x=msh.geometry.x[msh.geometry.dofmap[:n_own]],
        )
        for name, f in (("", self.solution), ("_n", self.solution_n), ("_nm1", self.solution_nm1)):
            d[f"fluid_w{name}"] = f.x.array.copy()
            d[f"fluid_cw{name}"] = f.x.array[cell_dofs]
        d.update(
            fluid_t=self.t,
            fluid_n_steps=self.n_steps,
            fluid_dt_prev=np.nan if self._dt_prev is None else self._dt_prev,
            fluid_ndofs=self.W.dofmap.index_map.size_global,
        )
        kept = self._kept_restored if self._scheme is None else self._scheme.kept
        if kept is not None:
            d.update(self._kept_cells(kept, n_own))
        return d

    _PC_SCALARS = ("dt", "a0", "a1", "a2", "e1", "e2")

    def _kept_cells(self, kept: dict, n_own: int) -> dict:
        """``state_dict``'s ``fluid_pc_*`` entries: the projection scheme's kept velocity
        preconditioner's ingredients (``ProjectionStep.kept``, this rank's
        arrays) at the owned cells' dofs, and its scalars."""
        W_dofs = self.W.dofmap.list[:n_own]
        dg0 = self.chi.function_space.dofmap.list[:n_own, 0]
        d = dict(
            fluid_pc_cw_n=kept["w_n"][W_dofs],
            fluid_pc_cw_nm1=kept["w_nm1"][W_dofs],
            fluid_pc_chi=kept["chi"][dg0],
            fluid_pc_exchange_resistance=kept["exchange_resistance"][dg0],
            fluid_pc_t=kept["t"],
            fluid_pc_fresh_its=kept["fresh_its"],
        )
        d.update({f"fluid_pc_{k}": v for k, v in zip(self._PC_SCALARS, kept["bdf"], strict=True)})
        if "alpha" in kept:  # VANS
            d["fluid_pc_alpha"] = kept["alpha"][self.alpha.function_space.dofmap.list[:n_own]]
        if "beta_h" in kept:
            d["fluid_pc_beta_h"] = kept["beta_h"][self.beta_h.function_space.dofmap.list[:n_own]]
            cells = np.zeros(n_own, dtype=np.int8)
            cells[kept["exchange_cells"]] = 1
            d["fluid_pc_exchange_cells"] = cells
        return d

    def _kept_from_cells(self, d: dict, rows: np.ndarray, local: np.ndarray) -> dict | None:
        """The kept preconditioner's ingredients (this rank's arrays) from
        ``state_dict``'s ``fluid_pc_*`` entries (None without them): ``local`` the local
        cells found in the checkpoint (owned first), ``rows`` their rows in it."""
        if "fluid_pc_fresh_its" not in d:
            return None
        r = rows[local]

        def field(key, f, per_cell=True):
            a = np.zeros_like(f.x.array)
            dofs = f.function_space.dofmap.list[local]
            a[dofs if per_cell else dofs[:, 0]] = np.asarray(d[key])[r]
            return a

        kept = dict(
            w_n=field("fluid_pc_cw_n", self.solution),
            w_nm1=field("fluid_pc_cw_nm1", self.solution),
            chi=field("fluid_pc_chi", self.chi, per_cell=False),
            exchange_resistance=field(
                "fluid_pc_exchange_resistance", self.exchange_resistance, per_cell=False
            ),
            bdf=[float(d[f"fluid_pc_{k}"]) for k in self._PC_SCALARS],
            t=float(d["fluid_pc_t"]),
            fresh_its=int(d["fluid_pc_fresh_its"]),
        )
        if ("fluid_pc_alpha" in d) != (self.alpha is not None):
            return None  # written by another kind of fluid: build one afresh
        if self.alpha is not None:
            kept["alpha"] = field("fluid_pc_alpha", self.alpha)
        if "fluid_pc_beta_h" in d and self.exchange is not None:
            kept["beta_h"] = field("fluid_pc_beta_h", self.beta_h)
            n_own = self.mesh.topology.index_map(self.mesh.topology.dim).size_local
            owned = local[local < n_own]
            mask = np.asarray(d["fluid_pc_exchange_cells"])[rows[owned]] != 0
            kept["exchange_cells"] = np.sort(owned[mask]).astype(np.int32)
        elif "fluid_pc_beta_h" in d or self.exchange is not None:
            return None  # set up otherwise than the solver written: build one afresh
        return kept

    def restart_solvers(self, kept: dict | None = None) -> None:
        """Forget what the linear solvers keep from step to step (the projection scheme's
        velocity preconditioner and the pressure's AMG set-up; the coupled scheme keeps
        nothing: its factorization is of each step's matrix, its analysis of the
        matrix's pattern only): the next step builds them afresh, or, given ``kept``
        (``load_state_dict``), the velocity preconditioner from those ingredients.
        A run does not need it at a checkpoint: what it keeps is in ``state_dict``.
        No communication."""
        self._kept_restored = kept
        if self._scheme is not None:
            self._scheme.restart(kept)

    def load_state_dict(self, d: dict) -> None:
        """Continue from ``state_dict()`` of the same case: its cell-wise fields (those of
        all ranks gathered: any number of ranks; this rank's own: the same partition), or
        without them its ``fluid_w*`` arrays (the same number of ranks only). Refuses
        another mesh. Collective when the cell-wise fields are given."""
        n = self.W.dofmap.index_map.size_global
        fields = (("", self.solution), ("_n", self.solution_n), ("_nm1", self.solution_nm1))
        if "fluid_cells" in d:
            msh, comm = self.mesh, self.comm
            imap = msh.topology.index_map(msh.topology.dim)
            cells = np.asarray(d["fluid_cells"], dtype=np.int64)
            saved_x = np.asarray(d["fluid_cell_x"])
            problem = ""
            outside = cells.size > 0 and (cells.min() < 0 or cells.max() >= imap.size_global)
            if int(d["fluid_ndofs"]) != n or outside:
                problem = (
                    f"its fluid has {int(d['fluid_ndofs'])} dofs, this one {n} "
                    f"({imap.size_global} cells)"
                )
            else:
                rows, local = checkpoint_rows(msh, cells)
                cell_dofs = self.W.dofmap.list[local]
                x = msh.geometry.x[msh.geometry.dofmap[local]]
                tol = 1e-10 * max(float(np.abs(saved_x).max(initial=0.0)), 1e-300)
                if (rows[: imap.size_local] < 0).any():
                    problem = "it lacks cells of this rank (give the parts of all ranks)"
                elif saved_x[rows[local]].shape != x.shape or not np.allclose(
                    saved_x[rows[local]], x, rtol=0.0, atol=tol
                ):
                    problem = "its mesh has other cells (another geometry or cell order)"
                elif any(np.shape(d[f"fluid_cw{k}"])[1:] != cell_dofs.shape[1:] for k, _ in fields):
                    problem = "its cells have another number of dofs (another element)"
            problems = [p for p in comm.allgather(problem) if p]
            if problems:
                raise ValueError(
                    f"the checkpoint does not fit this fluid: {problems[0]}; restore it into "
                    "the case set up as it was written (the same mesh and degree)"
                )
            for k, f in fields:
                f.x.array[cell_dofs] = np.asarray(d[f"fluid_cw{k}"])[rows[local]]
                f.x.scatter_forward()
            kept = self._kept_from_cells(d, rows, local)
        else:
            kept = None  # this partition's arrays only: the preconditioners afresh
            if int(d["fluid_ndofs"]) != n or len(d["fluid_w"]) != len(self.solution.x.array):
                raise ValueError(
                    f"the checkpoint's fluid has {int(d['fluid_ndofs'])} dofs "
                    f"({len(d['fluid_w'])} on this rank), this one {n} "
                    f"({len(self.solution.x.array)}): restore on the same mesh and the same "
                    "number of ranks"
                )
            for k, f in fields:
                f.x.array[:] = d[f"fluid_w{k}"]
        self.t = float(d["fluid_t"])
        self.t_const.value = self.t
        self.n_steps = int(d["fluid_n_steps"])
        dtp = float(d["fluid_dt_prev"])
        self._dt_prev = None if np.isnan(dtp) else dtp
        # a solver that has stepped before forgets its own; the projection scheme's
        # velocity preconditioner rebuilt from what the written solver's was built from
        self.restart_solvers(kept)

    # ------------------------------------------------------------- assembling
    def pressure_nullspace(self, A):
        """Constant-pressure nullspace, for boundaries that are all Dirichlet."""
        if not self._pressure_free:
            return None
        if self._nullspace is None:
            imap = self.W.dofmap.index_map
            ns = dolfinx.la.create_petsc_vector(imap, self.W.dofmap.index_map_bs)
            ns.set(0.0)
            with ns.localForm() as loc:
                loc.array[self._Q_to_W] = 1.0
            ns.normalize()
            self._nullspace = PETSc.NullSpace().create(vectors=[ns], comm=self.comm)
        A.setNullSpace(self._nullspace)
        return self._nullspace

    def make_ksp(self, A, prefix):
        ksp = PETSc.KSP().create(self.comm)
        ksp.setOperators(A)
        configure_ksp(
            ksp,
            self,
            kind=self._linear_solver,
            options=self._petsc_options,
            prefix=prefix,
            pressure_free=self._pressure_free,
        )
        return ksp

    @property
    def f(self):
        """Body force per unit volume: ``params.body_force`` + ``source(x, t)`` (UFL vector).

        ``source`` is evaluated when a form is built (first step or steady solve), so it
        may refer to the solver's coefficients (``sigma``, ``u_s``: the MMS do).
        """
        msh = self.mesh
        f = ufl.as_vector([0.0] * msh.geometry.dim)
        if self.params.body_force is not None:
            f = f + fem.Constant(msh, np.asarray(self.params.body_force, dtype=default_scalar_type))
        if self.source is not None:
            s = self.source
            f = f + (s(ufl.SpatialCoordinate(msh), self.t_const) if callable(s) else s)
        return f

    @property
    def restored_preconditioner(self) -> dict | None:
        """What the kept velocity preconditioner was built from, as a checkpoint restored
        it (``load_state_dict``), for the pressure-correction step to rebuild; None."""
        return self._kept_restored

    @property
    def pressure_correction(self):
        """The pressure-correction scheme's step (``ProjectionStep``) once the solver has
        stepped with ``scheme="projection"``; None otherwise."""
        return self._scheme if isinstance(self._scheme, ProjectionStep) else None

    @property
    def conditions(self) -> dict:
        """The boundary conditions by facet tag, as the solver was given them."""
        return dict(self._conditions)

    @property
    def tractions(self) -> list:
        """The outlets' prescribed tractions: ``[(tag, g)]``, ``g(x, t)`` a UFL vector."""
        return list(self._tractions)

    def vans_coefficients(self) -> dict | None:
        """What the volume-averaged fluid adds to the pressure-correction step's forms
        (``VANSSolver``: alpha, model, alpha_rate, mass_source); None here."""
        return None

    def residual_coefficients(self) -> dict:
        """The coefficients, stabilization switch and quadrature every residual takes."""
        return dict(
            rho=self.rho,
            mu=self.mu,
            sigma=self.sigma,
            u_s=self.u_s,
            f=self.f,
            h=self.h,
            stabilization=self.params.stabilization,
            dx=self.dx,
            tau_resistance=self.exchange_resistance,
        )

    def residual(self, u, p, v, q, b=None, dudt=None, dt=None):
        """The weak residual of ``forms.navier_stokes`` with this solver's coefficients,
        stabilization switch and quadrature (no outlet tractions)."""
        return navier_stokes_residual(
            u, p, v, q, b=b, dudt=dudt, dt=dt, **self.residual_coefficients()
        )

    def _backflow_density(self):
        """The density in front of the convective term (VANS: times alpha)."""
        return self.rho

    def backflow_coefficients(self, b) -> list:
        """``[(c, ds)]`` of the outlets' backflow stabilization (``Outlet.backflow``):
        ``c = -beta rho/2 min(b.n, 0) >= 0``, the term ``c (u, v)_ds``."""
        ds = ufl.Measure("ds", domain=self.mesh, subdomain_data=self.tmesh.facet_tags)
        n = ufl.FacetNormal(self.mesh)
        inflow = ufl.min_value(ufl.dot(b, n), 0.0)
        return [
            (-0.5 * cond.backflow * self._backflow_density() * inflow, ds(tag))
            for tag, cond in self._conditions.items()
            if isinstance(cond, Outlet) and cond.backflow > 0
        ]

    def traction_terms(self, v):
        """``-sum_outlets (g, v)_ds`` for outlets with a prescribed traction g."""
        ds = ufl.Measure("ds", domain=self.mesh, subdomain_data=self.tmesh.facet_tags)
        x = ufl.SpatialCoordinate(self.mesh)
        terms = 0
        for tag, g in self._tractions:
            terms = terms - ufl.inner(g(x, self.t_const), v) * ds(tag)
        return terms

    def _build_scheme(self) -> TransientScheme:
        """The transient scheme of ``params.scheme``, with the BDF coefficients it reads."""
        c = lambda v: fem.Constant(self.mesh, default_scalar_type(v))  # noqa: E731
        self.bdf = BDFCoefficients(dt=c(1.0), a0=c(1.0), a1=c(1.0), a2=c(0.0), e1=c(1.0), e2=c(0.0))
        if self.params.scheme == "projection":
            return ProjectionStep(self, self._petsc_options, ksp_prefix())
        return CoupledStep(self)

    def _set_bdf(self, dt: float) -> None:
        bdf = self.bdf
        bdf.dt.value = dt
        if self.n_steps == 0 or self._dt_prev is None:  # BDF1 start
            bdf.a0.value, bdf.a1.value, bdf.a2.value = 1.0, 1.0, 0.0
            bdf.e1.value, bdf.e2.value = 1.0, 0.0
        else:  # variable-step BDF2, ratio r = dt_n / dt_{n-1}
            r = dt / self._dt_prev
            bdf.a0.value = (1 + 2 * r) / (1 + r)
            bdf.a1.value = 1 + r
            bdf.a2.value = -(r**2) / (1 + r)
            bdf.e1.value, bdf.e2.value = 1 + r, -r

    def update_boundary_data(self, t: float, steady: bool = False) -> None:
        """Inflow data at time t; ``steady``: the full inflow (ramps ignored)."""
        for inlet in self._inlets:
            inlet.update(t, steady)

    # ---------------------------------------------------------------- stepping
    def step(self, dt: float) -> StepInfo:
        """Advance t -> t + dt: BDF2 (BDF1 on the first step), one linear solve.

        Returns a StepInfo with the assembly and solve times and Krylov iterations.
        """
        if not (dt > 0 and np.isfinite(dt)):
            raise ValueError(f"time step must be positive and finite, got {dt!r}")
        if self._scheme is None:
            self._scheme = self._build_scheme()
        self._set_bdf(dt)
        t_new = self.t + dt
        self.t_const.value = t_new
        self.update_boundary_data(t_new)
        info = self._scheme.step()
        if self._pressure_free:
            self.normalize_pressure()
        return self._finish_step(dt, t_new, info)

    def _finish_step(self, dt: float, t_new: float, info: StepInfo) -> StepInfo:
        """Shift the history to t_new and check the new solution. Collective."""
        self.solution_nm1.x.array[:] = self.solution_n.x.array
        self.solution_n.x.array[:] = self.solution.x.array
        self._dt_prev = dt
        self.t = t_new
        self.n_steps += 1
        # every rank raises, or none does (a rank alone would leave the others waiting
        # in the next collective call)
        finite = bool(np.all(np.isfinite(self.solution.x.array)))
        if not self.comm.allreduce(finite, op=MPI.LAND):
            raise FloatingPointError(f"fluid solution is not finite at t = {t_new:g}")
        return info

    def cfl_time_step(self, cfl: float, dt_max: float, growth: float = 1.2) -> float:
        """Time step for a CFL target ``dt = cfl * min_cells(h / |u|)``, at most ``dt_max``
        and at most ``growth`` times the previous step (keeps variable BDF2 stable)."""
        u = self.u
        V0 = fem.functionspace(self.mesh, ("DG", 0))
        speed = fem.Function(V0)
        speed.interpolate(
            kernels.expression(ufl.sqrt(ufl.dot(u, u)), V0.element.interpolation_points())
        )
        n = self.mesh.topology.index_map(self.mesh.topology.dim).size_local
        local = np.min(self.h.x.array[:n] / np.maximum(speed.x.array[:n], 1e-300))
        dt = min(cfl * self.comm.allreduce(local, op=MPI.MIN), dt_max)
        if self._dt_prev is not None:
            dt = min(dt, growth * self._dt_prev)
        return dt

    def normalize_pressure(self) -> None:
        """Zero mean pressure (only when no boundary fixes the pressure level)."""
        p = ufl.split(self.solution)[1]
        vol = self.comm.allreduce(fem.assemble_scalar(kernels.form(1.0 * ufl.dx(self.mesh))))
        mean = self.comm.allreduce(fem.assemble_scalar(kernels.form(p * ufl.dx))) / vol
        self.solution.x.array[self._Q_to_W] -= mean

    # ------------------------------------------------------------ steady solve
    def solve_steady(self, convection: bool = True, rtol: float = 1e-10, max_it: int = 25) -> int:
        """Steady state by Newton's method (Stokes-Brinkman if ``convection`` is False).

        Inflow ramps are ignored (the full inflow). Starts from the current solution,
        or from the Stokes solution if the current one
        is zero (Newton's basin of attraction is then much larger). Returns the number
        of Newton iterations.
        """
        return steady.solve_steady(self, convection=convection, rtol=rtol, max_it=max_it)

    def march_to_steady(self, dt: float, rtol: float = 1e-9, max_steps: int = 2000) -> int:
        """Steady state by time stepping with the transient scheme (``params.scheme``).

        Steps of ``dt`` until the change over one step, per unit time, of the velocity
        and of the pressure are each below ``rtol`` times that field (Euclidean norms of
        their dofs), and returns the number of steps. The state reached is the scheme's
        steady discretization: for the coupled scheme the SUPG and grad-div one, whose
        ``tau_M`` keeps the time step (``solve_steady``'s does not: the two agree without
        stabilization); for the projection scheme the SUPG one without grad-div, with its
        outlet condition. Raises RuntimeError, with the last change, if ``max_steps`` are
        not enough (a smaller ``dt`` converges more surely: the projection scheme's
        steady iteration did not converge at CFL 4 and 8 on a manufactured solution
        where it converges at CFL 1.6). Collective.
        """
        return steady.march_to_steady(self, dt, rtol=rtol, max_steps=max_steps)


def checkpoint_rows(msh, cells) -> tuple[np.ndarray, np.ndarray]:
    """Where a cell-by-cell checkpoint's rows land on this rank: ``cells`` is the
    checkpoint's original (input) cell index of each row (``fluid_cells``); returns
    ``rows`` (the row of each local cell, -1 where the checkpoint lacks it) and
    ``local``, the local cells it has (owned first, then ghosts)."""
    imap = msh.topology.index_map(msh.topology.dim)
    row = np.full(imap.size_global, -1, dtype=np.int64)
    row[np.asarray(cells, dtype=np.int64)] = np.arange(len(cells))
    rows = row[np.asarray(msh.topology.original_cell_index, dtype=np.int64)]
    return rows, np.flatnonzero(rows >= 0)


def _checked_parameters(params, tmesh, linear_solver: str, degree) -> FluidParameters:
    """``params`` (the defaults for None), validated, after the other arguments'
    types and values."""
    params_ = params or FluidParameters()
    if not isinstance(params_, FluidParameters):
        raise TypeError(f"params must be FluidParameters, got {type(params).__name__}")
    params_.validate()
    if linear_solver not in KINDS:
        raise ValueError(f"linear_solver must be one of {KINDS}, got {linear_solver!r}")
    if not (hasattr(tmesh, "mesh") and hasattr(tmesh, "facet_tags")):
        raise TypeError(f"tmesh must be a fem_dem.mesh.TaggedMesh, got {type(tmesh).__name__}")
    if isinstance(degree, bool) or not isinstance(degree, int) or degree < 2:
        raise ValueError(
            f"degree must be an integer >= 2 (velocity P_k, pressure P_k-1), got {degree!r}"
        )
    body = params_.body_force
    if body is not None and len(body) != tmesh.mesh.geometry.dim:
        raise ValueError(
            f"FluidParameters.body_force has {len(body)} components, the mesh is "
            f"{tmesh.mesh.geometry.dim}D"
        )
    return params_
