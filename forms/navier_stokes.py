"""UFL forms of the incompressible Navier-Stokes-Brinkman-Darcy equations.

Pure functions: they build UFL expressions and forms, and never assemble or solve.
Everything is dimension-agnostic (triangles and tetrahedra).

The strong form, with the resistance ``sigma = chi^eta mu/K + 1_filter mu/K_f``::

    div u = 0
    rho (du/dt + (b . grad) u) = -grad p + mu lap u - sigma (u - u_s) - (beta u - m) + f

(``beta u - m``: the implicit drag reaction of unresolved particles, optional), where
``b`` is the convective velocity: ``u`` itself for a steady Newton solve,
the extrapolation ``(1 + w) u^n - w u^{n-1}`` (``w = dt_n/dt_{n-1}``) for the
linearised BDF2 step, ``u^n`` for BDF1, and ``None`` for Stokes.

The weak form (Laplace form of the viscous term, so the natural boundary condition
is the "do-nothing" traction ``mu grad(u) n - p n = 0``) is::

    F = (rho (dudt + (b.grad)u), v) + (mu grad u, grad v) - (p, div v) - (q, div u)
        + (sigma (u - u_s) + beta u - m, v) - (f, v)
        + SUPG:     sum_K (tau_M (b.grad) v, R(u, p))_K
        + grad-div: (tau_C div u, div v)

with the strong momentum residual ``R``. Both stabilization terms vanish for the
exact solution (consistency), and ``tau_M ~ h^2/mu``, ``tau_C ~ rho |b| h`` vanish
under refinement, so the Taylor-Hood rates are kept.
"""

from __future__ import annotations

from dataclasses import dataclass

import ufl

__all__ = [
    "BDFCoefficients",
    "Exchange",
    "exchange_residual",
    "brinkman_resistance",
    "darcy_resistance",
    "momentum_residual",
    "navier_stokes_residual",
    "sink",
    "stabilization_parameters",
]


def brinkman_resistance(chi, eta, mu, K):
    """Brinkman penalty coefficient ``chi^eta mu / K`` (Pa s / m^2).

    Args:
        chi: solid volume fraction (DG0 Function, in [0, 1]).
        eta: exponent (default in the solver: 2).
        mu: dynamic viscosity (Pa s).
        K: intrinsic permeability of the particle material (m^2).
    """
    return chi**eta * mu / K


def darcy_resistance(indicator, mu, K_f):
    """Darcy coefficient ``mu/K_f`` of the filter zone (``indicator`` is 1 there, 0 elsewhere)."""
    return indicator * mu / K_f


@dataclass
class BDFCoefficients:
    """Coefficients of a (variable-step) BDF time derivative and extrapolation.

    ``dudt = (a0 u - a1 u_n - a2 u_nm1) / dt`` and ``b = e1 u_n + e2 u_nm1``;
    each entry is a ``fem.Constant`` (or number) so that switching BDF1 -> BDF2
    or changing dt never recompiles the form.
    """

    dt: object
    a0: object
    a1: object
    a2: object
    e1: object
    e2: object

    def time_derivative(self, u, u_n, u_nm1):
        return (self.a0 * u - self.a1 * u_n - self.a2 * u_nm1) / self.dt

    def extrapolation(self, u_n, u_nm1):
        return self.e1 * u_n + self.e2 * u_nm1


def _norm(b):
    # |b| with a smooth floor: its derivative stays finite at b = 0 (Newton from rest).
    return ufl.sqrt(ufl.dot(b, b) + 1.0e-30)


def stabilization_parameters(b, h, rho, mu, sigma, dt=None, c_inv=36.0):
    """SUPG and grad-div parameters.

    ``tau_M = [(2 rho/dt)^2 + (2 rho |b|/h)^2 + (c_inv mu/h^2)^2 + sigma^2]^(-1/2)``
    (units s m^3/kg: ``tau_M * R`` is a velocity), ``tau_C = rho |b| h / 2``
    (Pa s). ``c_inv`` is the inverse-estimate constant for quadratic velocity.

    Args:
        b: convective velocity (UFL vector) or None (Stokes: only viscous scale).
        h: cell size (DG0 Function or UFL expression), m.
        rho, mu, sigma: density, viscosity, resistance (UFL scalars).
        dt: time step (Constant) or None for steady problems.
    """
    s = (c_inv * mu / h**2) ** 2 + sigma**2
    if dt is not None:
        s = s + (2.0 * rho / dt) ** 2
    if b is not None:
        s = s + (2.0 * rho * _norm(b) / h) ** 2
    tau_m = 1.0 / ufl.sqrt(s)
    tau_c = 0.5 * rho * _norm(b) * h if b is not None else None
    return tau_m, tau_c


@dataclass
class Exchange:
    """An implicit momentum sink ``beta u - m`` (N/m^3) with a resistance field ``beta``
    (kg/m^3/s) and a momentum field ``m`` (N/m^3): the reaction of the drag on
    unresolved particles, ``sum_i beta_i (u(x_i) - v_i) delta(x - x_i)``, held as
    cell-wise polynomials whose weak form reproduces the point forces exactly
    (``fem_dem.coupling.point_sink``).

    With a ``pressure_fraction`` ``phi_u`` the sink is ``beta u - m - phi_u grad p``:
    the last term is the reaction of the pressure-gradient force ``-V_i grad p`` on
    particles whose volume is spread over cells (``unresolved_sink = "averaged"``), so
    that the liquid feels ``-(1 - phi_u) grad p`` as in volume-averaged Navier-Stokes
    (model A).

    Attributes:
        resistance: the scalar field beta (e.g. DG 2k), tested exactly by ``dx``.
        momentum: the vector field m (DG k).
        resistance_mean: a non-negative cell-wise resistance (DG0), for the stabilization.
        degree: quadrature degree exact for ``beta u . v`` (4k; 2k for cell constants).
        pressure_fraction: a DG0 or P1 solid fraction phi_u, or None (no such term).
    """

    resistance: object
    momentum: object
    resistance_mean: object
    degree: int
    pressure_fraction: object = None


def exchange_residual(u, v, exchange: Exchange, dx, p=None):
    """Weak form ``(beta u - m, v)`` of an ``Exchange`` on the measure ``dx`` (which
    should carry ``exchange.degree``), minus ``(phi_u grad p, v)`` when the exchange has
    a ``pressure_fraction`` and the pressure ``p`` is given. It is not part of the SUPG
    residual: it stands for particles' forces, not for a term of the strong equations."""
    F = ufl.inner(exchange.resistance * u - exchange.momentum, v) * dx
    if p is not None and exchange.pressure_fraction is not None:
        F -= exchange.pressure_fraction * ufl.inner(ufl.grad(p), v) * dx
    return F


def sink(u, sigma, u_s):
    """The momentum sink ``sigma (u - u_s)`` (N/m^3), without the exchange term."""
    return sigma * (u - u_s)


def momentum_residual(u, p, *, b, rho, mu, sigma, u_s, f, dudt=None):
    """Strong momentum residual.

    ``R = rho (dudt + (b.grad)u) - mu lap u + grad p + sigma (u - u_s) - f``;

    ``div(grad(u))`` is evaluated cell-wise (exact for P2 on affine cells).
    """
    r = -mu * ufl.div(ufl.grad(u)) + ufl.grad(p) + sink(u, sigma, u_s) - f
    if dudt is not None:
        r = r + rho * dudt
    if b is not None:
        r = r + rho * ufl.dot(ufl.grad(u), b)
    return r


def navier_stokes_residual(
    u,
    p,
    v,
    q,
    *,
    rho,
    mu,
    sigma,
    u_s,
    f,
    h,
    b=None,
    dudt=None,
    dt=None,
    stabilization=True,
    dx=None,
    tau_resistance=None,
):
    """Weak residual ``F(u, p; v, q)`` of the Navier-Stokes-Brinkman-Darcy equations.

    With ``u, p`` trial functions the form is affine in them and ``ufl.lhs``/``ufl.rhs``
    split it into ``a`` and ``L``; with ``u, p`` parts of a Function it is the
    nonlinear residual for Newton (``ufl.derivative`` gives the Jacobian).

    Args:
        u, p: velocity (vector) and pressure, trial functions or ``ufl.split(w)``.
        v, q: test functions.
        rho, mu: density (kg/m^3) and dynamic viscosity (Pa s), Constants.
        sigma: resistance (Pa s/m^2), e.g. Brinkman + Darcy (UFL scalar).
        u_s: solid velocity (DG0 vector Function or constant vector), m/s.
        f: body force per unit volume (N/m^3), UFL vector.
        h: cell size (DG0 Function), m.
        b: convective velocity (None: Stokes).
        dudt: discrete time derivative (None: steady).
        dt: time step Constant (used by the stabilization scale), or None.
        stabilization: add the SUPG and grad-div terms.
        dx: integration measure (default: dx on the test function's mesh).
        tau_resistance: a further resistance the SUPG scale should see (the cell mean
            of an ``Exchange``), or None. The exchange's own term is
            ``exchange_residual``.
    """
    dx = dx or ufl.Measure("dx", domain=ufl.domain.extract_unique_domain(v))
    F = (
        mu * ufl.inner(ufl.grad(u), ufl.grad(v)) * dx
        - p * ufl.div(v) * dx
        - q * ufl.div(u) * dx
        + ufl.inner(sink(u, sigma, u_s), v) * dx
        - ufl.inner(f, v) * dx
    )
    if dudt is not None:
        F += rho * ufl.inner(dudt, v) * dx
    if b is not None:
        F += rho * ufl.inner(ufl.dot(ufl.grad(u), b), v) * dx
    if stabilization:
        resistance = sigma if tau_resistance is None else sigma + tau_resistance
        tau_m, tau_c = stabilization_parameters(b, h, rho, mu, resistance, dt)
        if b is not None:
            R = momentum_residual(u, p, b=b, rho=rho, mu=mu, sigma=sigma, u_s=u_s, f=f, dudt=dudt)
            F += tau_m * ufl.inner(ufl.dot(ufl.grad(v), b), R) * dx
            F += tau_c * ufl.div(u) * ufl.div(v) * dx
    return F
