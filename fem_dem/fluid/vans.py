"""The volume-averaged Navier-Stokes solver (VANS, model A or B): the FluidSolver with a void
fraction (docs/method.md section 3).

``VANSSolver`` is a ``FluidSolver`` whose forms are ``forms.vans`` with the void
fraction ``alpha`` as a P1 field (continuous, so that ``div(alpha v)`` is the exact
weak pressure term). Everything else is the FluidSolver's: Taylor-Hood P2/P1, BDF2,
the Brinkman and Darcy terms (filter zone), SUPG and grad-div, boundary conditions,
linear solvers, the exchange fields of the coupling, checkpoints. The velocity is the
interstitial one: the flux through a section is ``int alpha u . n``.

``alpha`` is set before a step (``set_void_fraction``); its history for the
``d(alpha)/dt`` term (``alpha_rate=True``) moves on with every step. Collective.
"""

from __future__ import annotations

import numpy as np
import ufl
from dolfinx import fem
from mpi4py import MPI

from fem_dem import kernels
from fem_dem.fluid.solver import FluidSolver
from forms.vans import vans_residual

__all__ = ["VANSSolver"]


class VANSSolver(FluidSolver):
    """FluidSolver of the volume-averaged equations (model A or B).

    Args (besides FluidSolver's):
        model: ``"A"`` (default: ``-alpha grad p`` and ``div(alpha tau)`` in the fluid,
            the particles get the pressure-gradient force besides the drag) or ``"B"``
            (``-grad p`` and ``div(tau)`` in the fluid alone, the particles get the drag
            divided by the void fraction: ``forms.vans``; Zhou et al. 2010).
        superficial_inlet: the inlets' velocity is the superficial one (the flow rate of
            the Navier-Stokes case): the interstitial velocity there is ``U / alpha``
            (a bed resting on the distributor gets the flow rate asked for). False: the
            given velocity is the interstitial one (manufactured solutions).
        alpha_rate: keep the ``d(alpha)/dt`` term of the continuity equation (BDF of
            the void fraction's history, the velocity's scheme); False drops it.
        mass_source: a mass source ``g`` (1/s) in ``d(alpha)/dt + div(alpha u) = g``:
            a UFL scalar or a callable ``g(x, t)`` (manufactured solutions), or None.
    """

    def __init__(
        self,
        tmesh,
        conditions,
        params=None,
        *,
        alpha_rate=True,
        mass_source=None,
        superficial_inlet=True,
        model="A",
        **kw,
    ):
        if model not in ("A", "B"):
            raise ValueError(f"VANSSolver model must be 'A' or 'B', got {model!r}")
        self.model = model
        super().__init__(tmesh, conditions, params, **kw)
        self.superficial_inlet = bool(superficial_inlet)
        P1 = fem.functionspace(self.mesh, ("Lagrange", 1))
        self.alpha = fem.Function(P1, name="void_fraction")
        self.alpha_n = fem.Function(P1, name="void_fraction_n")
        self.alpha_nm1 = fem.Function(P1, name="void_fraction_nm1")
        for f in (self.alpha, self.alpha_n, self.alpha_nm1):
            f.x.array[:] = 1.0
        self.alpha_rate = bool(alpha_rate)
        self._history_set = False
        # alpha in every component of the velocity space (the inlet's scaling)
        self._alpha_V = fem.Function(self.V)
        gdim = self.mesh.geometry.dim
        self._alpha_expr = kernels.expression(
            ufl.as_vector([self.alpha] * gdim), self.V.element.interpolation_points()
        )
        self.mass_source = mass_source
        # The filter's Darcy law holds on the superficial flux q = alpha u, whatever void
        # fraction the particles' kernel leaves at the filter's face: grad p = -mu/K_f q.
        # Against model A's -alpha grad p that is the force alpha^2 mu/K_f u per unit
        # volume (model B, -grad p: alpha mu/K_f u); alpha = 1 gives forms.navier_stokes's.
        w = self.alpha**2 if model == "A" else self.alpha
        self.sigma = self.sigma_penalty + w * self.sigma_filter
        self.resistance = self.sigma + self.exchange_resistance

    def set_void_fraction(self, alpha) -> None:
        """The void fraction of the next step: P1 dof values (local, with ghosts), a
        callable ``x -> values`` (as for ``interpolate``), or a Function to interpolate.
        The first one given before the first step is also the history (the void fraction
        at t = 0: a bed at rest, unless another one is set for the first step). Values
        must lie in (0, 1]. Collective."""
        if callable(alpha) or isinstance(alpha, fem.Function):
            self.alpha.interpolate(alpha)
        else:
            a = np.asarray(alpha, dtype=float)
            if a.shape != self.alpha.x.array.shape:
                raise ValueError(
                    f"void fraction values have shape {a.shape}, the P1 field "
                    f"{self.alpha.x.array.shape} (local dofs with ghosts)"
                )
            self.alpha.x.array[:] = a
        self.alpha.x.scatter_forward()
        bad = ~((self.alpha.x.array > 0) & (self.alpha.x.array <= 1))
        if self.comm.allreduce(int(bad.sum())):
            raise ValueError("the void fraction must lie in (0, 1] (NaN or a value outside)")
        if self.n_steps == 0 and not self._history_set:
            self.alpha_n.x.array[:] = self.alpha.x.array
            self.alpha_nm1.x.array[:] = self.alpha.x.array
            self._history_set = True

    def add_to_void_fraction_history(self, delta, lower: float) -> None:
        """Add ``delta`` (P1 dof values, local with ghosts) to the void fraction of the
        last two steps, kept within [lower, 1]: particles that join the liquid (injected)
        are then in the history as if they had always been there, and their sudden
        appearance is no ``d(alpha)/dt`` mass source (it would be one particle volume
        within one step: a pressure pulse). Before the first step the history is the
        first void fraction set, which has them already: nothing to add. Collective."""
        if self.n_steps == 0:
            return
        for f in (self.alpha_n, self.alpha_nm1):
            f.x.array[:] = np.clip(f.x.array + np.asarray(delta, dtype=float), lower, 1.0)
            f.x.scatter_forward()

    def _backflow_density(self):
        return self.rho * self.alpha

    def update_boundary_data(self, t: float, steady: bool = False) -> None:
        """The inflow at time t; with ``superficial_inlet`` divided by the void fraction at
        the inlet (the same flow rate whatever the particles there)."""
        if not self.superficial_inlet:
            return super().update_boundary_data(t, steady)
        for inlet in self._inlets:
            inlet.invalidate()  # the values are rescaled below: recompute them
        super().update_boundary_data(t, steady)
        if self._inlets:
            self._alpha_V.interpolate(self._alpha_expr)  # alpha in every velocity component
            for inlet in self._inlets:
                inlet.u.x.array[:] /= self._alpha_V.x.array

    def _g(self):
        g = self.mass_source
        if callable(g):
            return g(ufl.SpatialCoordinate(self.mesh), self.t_const)
        return g

    def _rate(self):
        """``d(alpha)/dt``: the BDF of the void fraction's history (None if dropped)."""
        if not self.alpha_rate:
            return None
        return self.bdf.time_derivative(self.alpha, self.alpha_n, self.alpha_nm1)

    def vans_coefficients(self) -> dict:
        """The void fraction, the model, ``d(alpha)/dt`` and the mass source, for the
        pressure-correction step's VANS forms (``forms.pressure_correction``)."""
        return dict(
            alpha=self.alpha, model=self.model, alpha_rate=self._rate(), mass_source=self._g()
        )

    def residual(self, u, p, v, q, b=None, dudt=None, dt=None):
        """The weak VANS residual with this solver's coefficients (no outlet tractions)."""
        rate = self._rate() if dudt is not None else None
        return vans_residual(
            u,
            p,
            v,
            q,
            alpha=self.alpha,
            b=b,
            dudt=dudt,
            dt=dt,
            alpha_rate=rate,
            g=self._g(),
            model=self.model,
            **self.residual_coefficients(),
        )

    def step(self, dt: float):
        info = super().step(dt)
        self.alpha_nm1.x.array[:] = self.alpha_n.x.array
        self.alpha_n.x.array[:] = self.alpha.x.array
        return info

    _ALPHA = (("", "alpha"), ("_n", "alpha_n"), ("_nm1", "alpha_nm1"))

    def state_dict(self) -> dict:
        """FluidSolver's, and the void fraction's history cell by cell
        (``fluid_calpha*``: its values at each owned cell's P1 dofs, in the rows of
        ``fluid_cells``), so that a resumed run has the same ``d(alpha)/dt``."""
        d = super().state_dict()
        n_own = self.mesh.topology.index_map(self.mesh.topology.dim).size_local
        dofs = self.alpha.function_space.dofmap.list[:n_own]
        for suffix, name in self._ALPHA:
            d[f"fluid_calpha{suffix}"] = getattr(self, name).x.array[dofs]
        return d

    def load_state_dict(self, d: dict) -> None:
        super().load_state_dict(d)
        if "fluid_calpha" not in d or "fluid_cells" not in d:
            raise ValueError(
                "the checkpoint has no void fraction: it was not written by a VANSSolver"
            )
        msh = self.mesh
        imap = msh.topology.index_map(msh.topology.dim)
        row = np.full(imap.size_global, -1, dtype=np.int64)
        row[np.asarray(d["fluid_cells"], dtype=np.int64)] = np.arange(len(d["fluid_cells"]))
        rows = row[np.asarray(msh.topology.original_cell_index, dtype=np.int64)]
        local = np.flatnonzero(rows >= 0)
        dofs = self.alpha.function_space.dofmap.list[local]
        for suffix, name in self._ALPHA:
            f = getattr(self, name)
            f.x.array[dofs] = np.asarray(d[f"fluid_calpha{suffix}"])[rows[local]]
            f.x.scatter_forward()
        self._history_set = True

    def fluid_mass_balance(self, tag_in: int, tag_out: int) -> dict:
        """Flux of ``alpha u`` through two tagged boundaries and the volume integral of
        ``d(alpha)/dt`` (the last step's BDF): their imbalance is the mass error of the
        discrete solution (a diagnostic). Collective."""
        ds = ufl.Measure("ds", domain=self.mesh, subdomain_data=self.tmesh.facet_tags)
        n = ufl.FacetNormal(self.mesh)
        u = ufl.split(self.solution)[0]

        def integral(expr):
            return self.comm.allreduce(fem.assemble_scalar(kernels.form(expr)), op=MPI.SUM)

        q_in = -integral(self.alpha * ufl.dot(u, n) * ds(tag_in))
        q_out = integral(self.alpha * ufl.dot(u, n) * ds(tag_out))
        return dict(inflow=q_in, outflow=q_out, imbalance=q_in - q_out)
