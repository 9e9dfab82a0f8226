"""UFL forms of the liquid's energy equation (docs/method.md section 2, "Heat").

Pure functions: they build UFL expressions and forms, and never assemble or solve.

The strong form, in the temperature ``T`` of a liquid of volumetric heat capacity
``rho c_p`` and conductivity ``k`` moving with the velocity ``b`` (VANS: times the void
fraction ``alpha``, the liquid's share of the volume; 1 elsewhere)::

    alpha rho c_p (dT/dt + b . grad T) = div(alpha k grad T) + q

(the advective form; with ``d(alpha)/dt + div(alpha b) = 0`` it is the conservative
one). ``q`` (W/m^3) is a source: the particles' heat, or a manufactured one. The weak
form, tested with ``s``, with the boundary flux ``g`` (W/m^2, into the liquid) on the
flux boundaries and the SUPG term::

    F = (alpha rho c_p (dTdt + b.grad T), s) + (alpha k grad T, grad s) - (q, s)
        - sum (g, s)_ds + sum_K (tau b.grad s, R(T))_K

``R`` the strong residual and ``tau = ((2/dt)^2 + (2|b|/h)^2 + (c_inv kappa/h^2)^2)^-1/2``
(``kappa = k / (rho c_p)``, ``c_inv = 36`` as the fluid's; Shakib, Hughes & Johan
1991's form), so that the term vanishes for the exact solution and the rates are kept
(with P1 the residual's diffusion term is zero on each cell, as usual: a perturbation
that vanishes with the mesh; with ``c_inv = 4`` it cost P1 and P2 their rates on the
manufactured solution's coarse meshes, with 36 it does not show: tests/fluid/test_heat.py)."""

from __future__ import annotations

import ufl

__all__ = ["heat_forms", "heat_residual", "heat_supg_parameter"]


def heat_residual(T, dTdt, b, rho_cp, k, q, alpha=None):
    """The strong residual ``alpha rho c_p (dTdt + b.grad T) - div(alpha k grad T) - q``
    (``dTdt`` None: steady)."""
    a = 1.0 if alpha is None else alpha
    adv = ufl.dot(b, ufl.grad(T))
    r = a * rho_cp * (adv if dTdt is None else dTdt + adv)
    return r - ufl.div(a * k * ufl.grad(T)) - q


def heat_supg_parameter(b, h, rho_cp, k, dt=None, c_inv=36.0):
    """``tau`` of the SUPG term (module docstring, with the fluid's inverse-estimate
    constant ``c_inv`` in place of 4: ``forms.navier_stokes.stabilization_parameters``);
    ``dt`` None: steady."""
    kappa = k / rho_cp
    bb = ufl.sqrt(ufl.dot(b, b) + 1e-30)
    t = (2.0 * bb / h) ** 2 + (c_inv * kappa / h**2) ** 2
    if dt is not None:
        t = t + (2.0 / dt) ** 2
    return 1.0 / ufl.sqrt(t)


def heat_forms(T, s, *, dTdt, b, rho_cp, k, q, dx, tau=None, alpha=None, fluxes=()):
    """The weak form ``F(T; s)`` (module docstring) as (bilinear, linear) parts when
    ``T`` is a TrialFunction and ``dTdt`` is linear in it: ``fluxes`` is a list of
    ``(g, ds)``; ``tau`` None: no SUPG."""
    a = 1.0 if alpha is None else alpha
    adv = ufl.dot(b, ufl.grad(T))
    F = a * rho_cp * ((adv if dTdt is None else dTdt + adv) * s) * dx
    F += a * k * ufl.inner(ufl.grad(T), ufl.grad(s)) * dx - q * s * dx
    for g, ds in fluxes:
        F -= g * s * ds
    if tau is not None:
        F += tau * ufl.dot(b, ufl.grad(s)) * heat_residual(T, dTdt, b, rho_cp, k, q, alpha) * dx
    return ufl.system(F)
