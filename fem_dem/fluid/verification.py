"""Manufactured solutions, error norms and convergence rates for the fluid solver.

Used by the MMS tests and the convergence demos. An ``MMSCase`` gives the exact
velocity and pressure twice: as UFL expressions of the spatial coordinate (for the
source term and the error integrals) and as numpy callables (for Dirichlet data).
The source is derived in UFL from the strong form with the *discrete* DG0 solid
fraction, so the manufactured solution is exact for the coefficient the solver uses.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import ufl
from dolfinx import fem
from mpi4py import MPI

from fem_dem import kernels
from fem_dem.fluid.boundary import Inlet, Outlet
from fem_dem.mesh import Tags

__all__ = ["MMSCase", "convergence_rates", "errors", "mms_steady", "mms_transient", "mms_vans"]

pi = np.pi


@dataclass
class MMSCase:
    """A manufactured solution ``u(x, t), p(x, t)`` written for numpy or UFL (``m``)."""

    dim: int
    u: Callable  # (x, t, m) -> sequence of gdim components
    p: Callable  # (x, t, m) -> scalar
    dudt: Callable | None = None  # (x, t, m) -> components of du/dt
    chi: Callable | None = None  # (x) numpy -> solid fraction in [0, 1]
    u_s: Callable | None = None  # (x) numpy -> solid velocity (gdim, n)
    alpha: Callable | None = None  # (x) numpy -> void fraction in (0, 1] (VANS)

    def u_ufl(self, x, t=0.0):
        return ufl.as_vector(self.u(x, t, ufl))

    def p_ufl(self, x, t=0.0):
        return self.p(x, t, ufl)

    def u_numpy(self, t: float):
        return lambda x: np.vstack([np.broadcast_to(c, x.shape[1]) for c in self.u(x, t, np)])

    def source(self, solver, convection: bool):
        """Body force f(x, t) (callable for FluidSolver's ``source``) making (u, p) exact.
        For a VANSSolver the volume-averaged momentum equation (its model, A or B) with
        the solver's own (discrete, P1) void fraction."""
        a = 1.0 if solver.alpha is None else solver.alpha
        s = a if solver.model != "B" else 1.0  # model B: stress, grad p

        def f(x, t):
            u, p = self.u_ufl(x, t), self.p_ufl(x, t)
            r = -ufl.div(s * solver.mu * ufl.grad(u)) + s * ufl.grad(p)
            r = r + solver.sigma * (u - solver.u_s)
            if convection:
                r = r + solver.rho * a * ufl.dot(ufl.grad(u), u)
            if self.dudt is not None:
                r = r + solver.rho * a * ufl.as_vector(self.dudt(x, t, ufl))
            return r

        return f

    def mass_source(self, solver):
        """VANS: the mass source ``g = div(alpha_h u)`` (steady void fraction) that makes
        ``u`` satisfy the volume-averaged continuity equation with the solver's alpha."""
        return lambda x, t: ufl.div(solver.alpha * self.u_ufl(x, t))

    def dirichlet_conditions(self) -> dict:
        """The exact velocity on every boundary (the pressure then has zero mean, as the
        manufactured ones do)."""
        exact = Inlet(profile=lambda x, t: self.u_numpy(t)(x))
        return {Tags.INLET: exact, Tags.WALL: exact, Tags.OUTLET: exact}

    def conditions(self, mu: float) -> dict:
        """Exact velocity (Dirichlet) on inlet and walls, exact traction on the outlet."""

        def traction(x, t):
            n = ufl.FacetNormal(ufl.domain.extract_unique_domain(x))
            return mu * ufl.dot(ufl.grad(self.u_ufl(x, t)), n) - self.p_ufl(x, t) * n

        exact = Inlet(profile=lambda x, t: self.u_numpy(t)(x))
        return {Tags.INLET: exact, Tags.WALL: exact, Tags.OUTLET: Outlet(traction=traction)}


def mms_steady(dim: int) -> MMSCase:
    """Steady divergence-free trigonometric solution with varying chi and u_s."""
    if dim == 2:

        def u(x, t, m):
            return (
                pi * m.sin(pi * x[0]) * m.cos(pi * x[1]),
                -pi * m.cos(pi * x[0]) * m.sin(pi * x[1]),
            )

        def p(x, t, m):
            return m.sin(pi * x[0]) * m.cos(pi * x[1])

        def chi(x):
            return 0.5 + 0.4 * np.sin(2 * pi * x[0]) * np.cos(pi * x[1])

        def u_s(x):
            return np.vstack([0.3 * x[1], -0.2 * x[0]])

    elif dim == 3:

        def u(x, t, m):
            return (
                2 * m.sin(pi * x[0]) * m.cos(pi * x[1]) * m.cos(pi * x[2]),
                -m.cos(pi * x[0]) * m.sin(pi * x[1]) * m.cos(pi * x[2]),
                -m.cos(pi * x[0]) * m.cos(pi * x[1]) * m.sin(pi * x[2]),
            )

        def p(x, t, m):
            return m.cos(pi * x[0]) * m.sin(pi * x[1]) * m.sin(pi * x[2])

        def chi(x):
            return 0.5 + 0.4 * np.sin(2 * pi * x[0]) * np.cos(pi * x[1]) * np.cos(pi * x[2])

        def u_s(x):
            return np.vstack([0.3 * x[1], -0.2 * x[2], 0.1 * x[0]])

    else:
        raise ValueError(f"dim must be 2 or 3, got {dim}")
    return MMSCase(dim, u, p, chi=chi, u_s=u_s)


def mms_vans(dim: int) -> MMSCase:
    """``mms_steady(dim)`` with a void fraction between 0.3 and 0.9 (VANS): its velocity
    is not volume-averaged divergence free, so the case needs ``mass_source``."""
    case = mms_steady(dim)
    if dim == 2:

        def alpha(x):
            return 0.6 + 0.3 * np.sin(pi * x[0]) * np.cos(pi * x[1])

    else:

        def alpha(x):
            return 0.6 + 0.3 * np.sin(pi * x[0]) * np.cos(pi * x[1]) * np.cos(pi * x[2])

    case.alpha = alpha
    return case


def mms_transient() -> MMSCase:
    """``u = g(t) (x^2, -2xy)``, ``p = g(t)(x + y)``, ``g = 1 + sin(2t)`` (2D)."""

    def g(t, m):
        return 1.0 + m.sin(2.0 * t)

    def dg(t, m):
        return 2.0 * m.cos(2.0 * t)

    def u(x, t, m):
        return (g(t, m) * x[0] ** 2, -2.0 * g(t, m) * x[0] * x[1])

    def dudt(x, t, m):
        return (dg(t, m) * x[0] ** 2, -2.0 * dg(t, m) * x[0] * x[1])

    def p(x, t, m):
        return g(t, m) * (x[0] + x[1])

    def chi(x):
        return 0.5 + 0.4 * np.sin(2 * pi * x[0]) * np.cos(pi * x[1])

    return MMSCase(2, u, p, dudt=dudt, chi=chi, u_s=None)


def errors(solver, u_exact, p_exact, degree: int = 8) -> tuple[float, float, float]:
    """(||u - u_ex||_L2, |u - u_ex|_H1, ||p - p_ex||_L2), integrated at a raised degree.

    ``u_exact``, ``p_exact``: UFL expressions. Collective.
    """
    u_h, p_h = ufl.split(solver.solution)
    dx = ufl.Measure("dx", domain=solver.mesh, metadata={"quadrature_degree": degree})
    e_u, e_p = u_h - u_exact, p_h - p_exact

    def integral(expr):
        return solver.comm.allreduce(fem.assemble_scalar(kernels.form(expr * dx)), op=MPI.SUM)

    return (
        np.sqrt(integral(ufl.inner(e_u, e_u))),
        np.sqrt(integral(ufl.inner(ufl.grad(e_u), ufl.grad(e_u)))),
        np.sqrt(integral(e_p * e_p)),
    )


def convergence_rates(E, h) -> np.ndarray:
    """Observed rates ``log(E[1:]/E[:-1]) / log(h[1:]/h[:-1])``."""
    E, h = np.asarray(E, float), np.asarray(h, float)
    return np.log(E[1:] / E[:-1]) / np.log(h[1:] / h[:-1])
