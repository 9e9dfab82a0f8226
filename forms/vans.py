"""UFL forms of the volume-averaged Navier-Stokes equations (VANS), models A and B.

Pure functions, as ``forms.navier_stokes``. With the void fraction ``alpha`` (a
continuous field, P1 in the solver), the interstitial velocity ``u`` and the resistance
``sigma`` of the Brinkman and Darcy terms, the strong form is::

    d(alpha)/dt + div(alpha u) = g
    rho alpha (du/dt + (b . grad) u) = -alpha grad p + div(alpha mu grad u)
                                       - sigma (u - u_s) - (beta u - m) + f

(Anderson & Jackson 1967; "model A", or "set II", as CFDEMcoupling and Lethe write it:
the fluid carries ``-alpha grad p`` and the particles get the pressure-gradient force
``-V_i grad p`` besides the drag ``beta (u - v)``). ``g`` is a mass source (zero but for
manufactured solutions); the ``d(alpha)/dt`` term can be switched off (``alpha_rate =
None``). With ``alpha = 1`` both equations are those of ``forms.navier_stokes``.

Model B (``model="B"``; "set I") keeps the pressure gradient and the viscous stress in
the fluid phase alone::

    rho alpha (du/dt + (b . grad) u) = -grad p + div(mu grad u) - sigma (u - u_s)
                                       - (beta u - m) + f

and the particles get the whole fluid-particle force in the exchange (Zhou et al.
2010: the drag divided by the void fraction), no separate pressure-gradient force.

The weak form integrates the viscous and pressure terms by parts with ``alpha`` inside::

    F = (rho alpha (dudt + (b.grad)u), v) + (alpha mu grad u, grad v) - (p, div(alpha v))
        - (q, div(alpha u) + dalpha/dt - g) + (sigma (u - u_s), v) - (f, v)
        + SUPG:     sum_K (tau_M (b.grad) v, R(u, p))_K
        + grad-div: (tau_C (div(alpha u) + dalpha/dt - g), div(alpha v))

so the natural boundary condition is ``alpha (mu grad(u) n - p n) = 0`` (model B: the
same terms without ``alpha``, and ``mu grad(u) n - p n = 0``). ``R`` is the
strong momentum residual ``rho alpha (dudt + (b.grad)u) - div(alpha mu grad u) + alpha
grad p + sigma (u - u_s) - f``, evaluated cell-wise. Both stabilization terms vanish for
the exact solution.
"""

from __future__ import annotations

import ufl

from forms.navier_stokes import sink, stabilization_parameters

__all__ = ["vans_continuity_residual", "vans_momentum_residual", "vans_residual"]


def vans_continuity_residual(u, alpha, alpha_rate=None, g=None):
    """Strong continuity residual ``div(alpha u) + dalpha/dt - g``."""
    r = ufl.div(alpha * u)
    if alpha_rate is not None:
        r = r + alpha_rate
    if g is not None:
        r = r - g
    return r


def vans_momentum_residual(u, p, *, alpha, b, rho, mu, sigma, u_s, f, dudt=None, model="A"):
    """Strong VANS momentum residual (model A or B), cell-wise."""
    a = alpha if _model(model) == "A" else 1.0  # what carries grad p and the stress
    r = -ufl.div(a * mu * ufl.grad(u)) + a * ufl.grad(p) + sink(u, sigma, u_s) - f
    if dudt is not None:
        r = r + rho * alpha * dudt
    if b is not None:
        r = r + rho * alpha * ufl.dot(ufl.grad(u), b)
    return r


def _model(model: str) -> str:
    if model not in ("A", "B"):
        raise ValueError(f"the VANS model is 'A' or 'B', got {model!r}")
    return model


def vans_residual(
    u,
    p,
    v,
    q,
    *,
    alpha,
    rho,
    mu,
    sigma,
    u_s,
    f,
    h,
    b=None,
    dudt=None,
    dt=None,
    alpha_rate=None,
    g=None,
    stabilization=True,
    dx=None,
    tau_resistance=None,
    model="A",
):
    """Weak VANS residual ``F(u, p; v, q)`` (model A or B); the arguments are those of
    ``forms.navier_stokes.navier_stokes_residual`` and:

    Args:
        alpha: void fraction, a continuous field in (0, 1].
        alpha_rate: its time derivative (the BDF of its history), or None (dropped).
        g: a mass source (1/s), or None.
        model: ``"A"`` (the pressure gradient and the stress on both phases) or ``"B"``
            (on the fluid alone).
    """
    dx = dx or ufl.Measure("dx", domain=ufl.domain.extract_unique_domain(v))
    cont = vans_continuity_residual(u, alpha, alpha_rate, g)
    a = alpha if _model(model) == "A" else 1.0
    F = (
        a * mu * ufl.inner(ufl.grad(u), ufl.grad(v)) * dx
        - p * ufl.div(a * v) * dx
        - q * cont * dx
        + ufl.inner(sink(u, sigma, u_s), v) * dx
        - ufl.inner(f, v) * dx
    )
    if dudt is not None:
        F += rho * alpha * ufl.inner(dudt, v) * dx
    if b is not None:
        F += rho * alpha * ufl.inner(ufl.dot(ufl.grad(u), b), v) * dx
    if stabilization:
        resistance = sigma if tau_resistance is None else sigma + tau_resistance
        tau_m, tau_c = stabilization_parameters(b, h, rho * alpha, mu * a, resistance, dt)
        if b is not None:
            R = vans_momentum_residual(
                u,
                p,
                alpha=alpha,
                b=b,
                rho=rho,
                mu=mu,
                sigma=sigma,
                u_s=u_s,
                f=f,
                dudt=dudt,
                model=model,
            )
            F += tau_m * ufl.inner(ufl.dot(ufl.grad(v), b), R) * dx
            F += tau_c * cont * ufl.div(alpha * v) * dx
    return F
