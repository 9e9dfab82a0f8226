"""The liquid's temperature: an advection-diffusion equation on the fluid mesh
(``forms.heat``; docs/method.md section 2, "Heat").

``TemperatureSolver`` advances ``T`` (continuous Lagrange, degree 1 or 2) with BDF1 on
the first step and BDF2 after it (constant steps), the convective velocity given as a
UFL vector (the fluid's velocity at the new time level: the fluid steps first), SUPG
on by default, the conditions by facet tag: ``FixedTemperature`` (Dirichlet),
``HeatFlux`` (W/m^2 into the liquid) and ``Adiabatic`` (zero flux, also what every
untagged facet has). ``source`` (a DG field of the temperature's degree, W/m^3) takes
heat sources, point sources too (``set_point_sources``: the particles' heat).

Energy: with a divergence-free velocity tangential to the walls, no source and
adiabatic or flux boundaries, ``int rho c_p T dx`` changes by the boundary heat flow
only, to round-off (the Galerkin terms with ``s = 1``; SUPG vanishes there); the
tests check it (tests/fluid/test_heat.py).

The coupled run carries it with the particles' exchange
(``fem_dem.coupling.coupled_heat``, a case's ``[heat]``; docs/method.md section 6)."""

from __future__ import annotations

import inspect
from dataclasses import dataclass

import numpy as np
import ufl
from dolfinx import default_scalar_type, fem
from dolfinx.fem import petsc as fpetsc
from mpi4py import MPI
from petsc4py import PETSc

from fem_dem import kernels
from forms.heat import heat_forms, heat_supg_parameter

__all__ = ["Adiabatic", "FixedTemperature", "HeatFlux", "HeatParameters", "TemperatureSolver"]


@dataclass(frozen=True)
class HeatParameters:
    """The liquid's thermal properties and the discretization.

    Attributes:
        rho_cp: volumetric heat capacity ``rho c_p`` (J/(m^3 K)), > 0.
        k: thermal conductivity (W/(m K)), > 0.
        degree: of the temperature's Lagrange space, 1 or 2.
        stabilization: SUPG on the advection.
    """

    rho_cp: float
    k: float
    degree: int = 1
    stabilization: bool = True

    def __post_init__(self):
        for name in ("rho_cp", "k"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"HeatParameters.{name} must be a positive number, got {v!r}")
        if self.degree not in (1, 2):
            raise ValueError(f"HeatParameters.degree must be 1 or 2, got {self.degree!r}")


@dataclass(frozen=True)
class FixedTemperature:
    """``T = value`` on the facets (K): a number, a function ``x -> T`` (x (3, n)), or
    ``(x, t) -> T`` (at t = 0 to start with, at ``set_fixed_temperatures(t)`` later)."""

    value: object


@dataclass(frozen=True)
class HeatFlux:
    """A heat flux ``flux`` (W/m^2) into the liquid through the facets."""

    flux: float


@dataclass(frozen=True)
class Adiabatic:
    """No heat flux (what untagged facets have too)."""


class TemperatureSolver:
    """The liquid's temperature on a tagged mesh (``fem_dem.mesh.TaggedMesh``).

    Args:
        tmesh: the mesh and its facet tags.
        conditions: ``{facet_tag: FixedTemperature | HeatFlux | Adiabatic}``.
        params: HeatParameters.
        velocity: the convective velocity, a UFL vector on the mesh (e.g. the fluid's
            ``ufl.split(solver.solution)[0]``; its values as they stand when a step is
            taken), or None (pure conduction).
        alpha: the void fraction (VANS), a UFL scalar or None.
        T0: the initial temperature (K), a number or a function ``x -> T``.
        source: a UFL heat source (W/m^3) in place of the DG0 field ``self.source``
            (a manufactured one, say), or None.
    """

    def __init__(
        self,
        tmesh,
        conditions,
        params: HeatParameters,
        velocity=None,
        alpha=None,
        T0=0.0,
        source=None,
    ):
        if not isinstance(params, HeatParameters):
            raise TypeError(f"params must be HeatParameters, got {type(params).__name__}")
        msh = tmesh.mesh
        self.mesh, self.tmesh, self.params = msh, tmesh, params
        self.comm = msh.comm
        self.V = fem.functionspace(msh, ("Lagrange", params.degree))
        self.T = fem.Function(self.V, name="T")
        self.T_n = fem.Function(self.V)
        self.T_nm1 = fem.Function(self.V)
        for f in (self.T, self.T_n, self.T_nm1):
            _set(f, T0)
        DG0 = fem.functionspace(msh, ("DG", 0))
        # W/m^3, in DG of the temperature's degree: point sources exactly (set_point_sources)
        self.source = fem.Function(
            fem.functionspace(msh, ("DG", params.degree)), name="heat_source"
        )
        self._point_basis = None
        tdim = msh.topology.dim
        n = msh.topology.index_map(tdim).size_local + msh.topology.index_map(tdim).num_ghosts
        self.h = fem.Function(DG0)
        self.h.x.array[:] = msh.h(tdim, np.arange(n, dtype=np.int32))
        gdim = msh.geometry.dim
        b = ufl.as_vector([0.0] * gdim) if velocity is None else velocity
        c = lambda v: fem.Constant(msh, default_scalar_type(v))  # noqa: E731
        self.dt = c(1.0)
        self.a0, self.a1, self.a2 = c(1.0), c(-1.0), c(0.0)  # dT/dt = (a0 T + a1 T^n + a2 T^n-1)/dt
        self.n_steps = 0
        T, s = ufl.TrialFunction(self.V), ufl.TestFunction(self.V)
        ds = ufl.Measure("ds", domain=msh, subdomain_data=tmesh.facet_tags)
        fdim = tdim - 1
        self.bcs = []
        fluxes = []
        self._fixed = []
        for tag, cond in conditions.items():
            if isinstance(cond, FixedTemperature):
                facets = tmesh.facet_tags.find(tag)
                dofs = fem.locate_dofs_topological(self.V, fdim, facets)
                g = fem.Function(self.V)
                _set(g, cond.value)
                self._fixed.append((g, cond.value))
                self.bcs.append(fem.dirichletbc(g, dofs))
            elif isinstance(cond, HeatFlux):
                fluxes.append((c(cond.flux), ds(tag)))
            elif not isinstance(cond, Adiabatic):
                raise TypeError(
                    f"condition of tag {tag}: FixedTemperature, HeatFlux or Adiabatic, got "
                    f"{type(cond).__name__}"
                )
        dTdt = (self.a0 * T + self.a1 * self.T_n + self.a2 * self.T_nm1) / self.dt
        q = self.source if source is None else source
        kw = dict(b=b, rho_cp=params.rho_cp, k=params.k, q=q, fluxes=fluxes)
        dx = ufl.Measure("dx", domain=msh, metadata={"quadrature_degree": 2 * params.degree + 2})
        tau = heat_supg_parameter(b, self.h, params.rho_cp, params.k, self.dt)
        a, L = heat_forms(
            T, s, dTdt=dTdt, dx=dx, tau=tau if params.stabilization else None, alpha=alpha, **kw
        )
        self._a, self._L = kernels.form(a), kernels.form(L)
        tau_s = heat_supg_parameter(b, self.h, params.rho_cp, params.k)
        a_s, L_s = heat_forms(
            T, s, dTdt=None, dx=dx, tau=tau_s if params.stabilization else None, alpha=alpha, **kw
        )
        self._a_steady, self._L_steady = kernels.form(a_s), kernels.form(L_s)
        self.A = fpetsc.create_matrix(self._a)
        self.b = fpetsc.create_vector(self._L)
        self.ksp = PETSc.KSP().create(self.comm)
        self.ksp.setType("preonly")
        pc = self.ksp.getPC()
        pc.setType("lu")
        pc.setFactorSolverType("mumps")
        self._energy = kernels.form(params.rho_cp * self.T * ufl.dx(domain=msh))

    # ------------------------------------------------------------------ solves
    def _solve(self, a, L) -> None:
        self.A.zeroEntries()
        fpetsc.assemble_matrix(self.A, a, bcs=self.bcs)
        self.A.assemble()
        with self.b.localForm() as loc:
            loc.set(0.0)
        fpetsc.assemble_vector(self.b, L)
        fpetsc.apply_lifting(self.b, [a], bcs=[self.bcs])
        self.b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        fpetsc.set_bc(self.b, self.bcs)
        self.ksp.setOperators(self.A)
        self.ksp.solve(self.b, self.T.x.petsc_vec)
        if self.ksp.getConvergedReason() < 0:
            raise FloatingPointError(
                f"the temperature solve failed (PETSc reason {self.ksp.getConvergedReason()})"
            )
        self.T.x.scatter_forward()

    def step(self, dt: float) -> None:
        """One step of ``dt`` (BDF1 on the first, BDF2 after; constant steps) with the
        velocity and source as they stand. Collective."""
        if not dt > 0:
            raise ValueError(f"dt must be > 0, got {dt!r}")
        if self.n_steps > 0 and not np.isclose(dt, float(self.dt.value), rtol=1e-12):
            raise ValueError(
                f"TemperatureSolver takes constant steps: {dt!r} after {float(self.dt.value)!r}"
            )
        self.dt.value = dt
        if self.n_steps == 0:
            self.a0.value, self.a1.value, self.a2.value = 1.0, -1.0, 0.0
        else:
            self.a0.value, self.a1.value, self.a2.value = 1.5, -2.0, 0.5
        self._solve(self._a, self._L)
        self.T_nm1.x.array[:] = self.T_n.x.array
        self.T_n.x.array[:] = self.T.x.array
        self.n_steps += 1

    def solve_steady(self) -> None:
        """The steady temperature for the velocity and source as they stand. Collective."""
        self._solve(self._a_steady, self._L_steady)
        self.T_n.x.array[:] = self.T.x.array
        self.T_nm1.x.array[:] = self.T.x.array

    def set_fixed_temperatures(self, t: float | None = None) -> None:
        """Re-evaluate the fixed temperatures given as functions ``x -> T`` or ``(x, t)
        -> T`` (the latter at time ``t``)."""
        for g, value in self._fixed:
            _set(g, value, t)

    def cell_means(self) -> np.ndarray:
        """The temperature's mean over each owned cell (its L2 projection onto DG0;
        exact for any degree). Collective (none: local cells only)."""
        if getattr(self, "_mean_form", None) is None:
            v0 = ufl.TestFunction(fem.functionspace(self.mesh, ("DG", 0)))
            self._mean_form = kernels.form(self.T * v0 * ufl.dx)
            self._volumes = fem.assemble_vector(kernels.form(v0 * ufl.dx)).array.copy()
        n_own = self.mesh.topology.index_map(self.mesh.topology.dim).size_local
        m = fem.assemble_vector(self._mean_form).array
        return m[:n_own] / self._volumes[:n_own]

    def set_point_sources(self, x, cells, Q, cell_heat=None) -> None:
        """Point heat sources ``Q_i`` (W; per unit depth in 2D) at the points ``x``
        (N, 3) in this rank's owned local cells ``cells`` (each point on one rank; -1:
        none): ``source`` becomes the field of the temperature's degree, per cell, whose
        moments are the points' values, ``int_c source s dx = sum_i Q_i s(x_i)`` for
        every ``s`` of the cell's polynomials (the adjoint of the point value; so
        ``int source dx = sum_i Q_i`` to round-off). ``cell_heat`` (owned cells,) W:
        more heat spread uniformly over each cell (the adjoint of ``cell_means``).
        Replaces the source. Collective (the ghost update)."""
        import basix

        from fem_dem.locate import CellLocator

        f = self.source
        f.x.array[:] = 0.0
        cells = np.asarray(cells, np.int64)
        sel = cells >= 0
        if self._point_basis is None:
            msh = self.mesh
            cell = basix.CellType.triangle if msh.topology.dim == 2 else basix.CellType.tetrahedron
            el = basix.create_element(
                basix.ElementFamily.P,
                cell,
                self.params.degree,
                basix.LagrangeVariant.gll_warped,
                discontinuous=True,
            )
            pts = f.function_space.element.interpolation_points()
            if not np.allclose(pts, el.points):
                raise RuntimeError("unexpected DG dof layout: cannot place point sources")
            qp, qw = basix.make_quadrature(cell, 2 * self.params.degree)
            tab = el.tabulate(0, qp)[0, :, :, 0]
            minv = np.linalg.inv(tab.T @ (qw[:, None] * tab))
            self._point_basis = (el, minv, CellLocator.of(msh))
        el, minv, loc = self._point_basis
        if sel.any():
            c = cells[sel]
            g = self.mesh.geometry.dim
            X = np.einsum("nij,nj->ni", loc.invJ[c], np.asarray(x)[sel, :g] - loc.x0[c])
            det = 1.0 / np.abs(np.linalg.det(loc.invJ[c]))
            psi = el.tabulate(0, X)[0, :, :, 0]
            coef = (psi @ minv.T) / det[:, None] * np.asarray(Q, float)[sel, None]
            dofs = f.function_space.dofmap.list[c].ravel()
            f.x.array[:] += np.bincount(dofs, weights=coef.ravel(), minlength=len(f.x.array))
        if cell_heat is not None:
            self.cell_means()  # the cell volumes
            n_own = len(cell_heat)
            dofs = f.function_space.dofmap.list[:n_own]
            f.x.array[dofs] += (np.asarray(cell_heat, float) / self._volumes[:n_own])[:, None]
        f.x.scatter_forward()

    def energy(self) -> float:
        """``int rho c_p T dx`` (J; per unit depth in 2D). Collective."""
        return self.comm.allreduce(fem.assemble_scalar(self._energy), op=MPI.SUM)


def _set(f, value, t=None) -> None:
    """A Function set to a number or interpolated from ``x -> T``, or from ``(x, t) ->
    T`` at time ``t`` (0 if not given)."""
    if callable(value):
        if len(inspect.signature(value).parameters) >= 2:
            tt = 0.0 if t is None else t
            f.interpolate(lambda x: value(x, tt))
        else:
            f.interpolate(value)
    else:
        f.x.array[:] = float(value)
