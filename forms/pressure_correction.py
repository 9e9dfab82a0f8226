"""UFL forms of the incremental pressure-correction (projection) step.

One BDF step of the Navier-Stokes-Brinkman-Darcy equations (``forms.navier_stokes``) is
split into three linear problems (Guermond, Minev & Shen 2006, "An overview of
projection methods for incompressible flows", CMAME 195, the rotational incremental
form), with the resistance kept in the correction so that a penalized zone stays
penalized:

1. velocity: each component ``u*_k`` (P2, scalar) from the momentum equation with the
   previous pressure ``p^n``, convection by the extrapolated ``b`` and the resistance
   implicit, SUPG-stabilized::

       rho (a0 u* - a1 u^n - a2 u^{n-1}) / dt + rho (b.grad) u* - mu lap u*
           + sigma (u* - u_s) + (beta u* - m) = -grad p^n + f

   The components decouple (no grad-div term: the correction makes the velocity
   solenoidal), so all of them share one scalar matrix. On an outlet the natural
   condition is ``mu grad(u*) n = g + p_est n``, with ``p_est`` the pressure the
   traction implies for the extrapolated velocity (``outlet_pressure``).
2. pressure increment ``phi`` (P1)::

       -div(k grad phi) = -div u*,    k = 1 / (rho a0/dt + sigma + beta),

   from ``(rho a0/dt + sigma + beta)(u - u*) + grad phi = 0`` and ``div u = 0``; in a
   zone of large resistance ``k`` is small, and the correction moves little liquid
   through it, as the full equations do. On outlets ``phi = p_out - p^n``, ``p_out``
   from the traction condition (``outlet_pressure`` of the end-of-step velocity).
   Then ``p^{n+1} = p^n + phi - mu div u*`` (the rotational form).
3. correction: ``u^{n+1} = u* - k grad phi``, L2-projected onto P2 (a mass-matrix
   solve per component, with the velocity's Dirichlet values).

At a steady state (``u^{n+1} = u^n``, ``p^{n+1} = p^n``) ``phi`` is the rotational
term ``mu div u*`` (L2-projected), small with the discrete divergence: the fixed point
is a consistent discretization of the steady equations (SUPG, no grad-div; on outlets
the traction condition in its tangential form instead of the coupled scheme's natural
one), with Taylor-Hood's rates. Measured: second order in time in the velocity and the
pressure (L2), with Dirichlet boundaries and with a time-dependent outlet traction
(``tests/fluid/test_pressure_correction.py``).

With a void fraction ``alpha`` (VANS, ``forms.vans``; ``alpha=None`` is the above) the
three problems are those of the volume-averaged equations: the velocity step carries
``rho alpha`` in the inertia and, in model A, ``alpha mu grad u`` and ``alpha grad p^n``
(model B: ``mu grad u``, ``grad p^n``); the correction is ``u = u* - w k grad phi``,
``k = 1 / (rho alpha a0/dt + sigma + beta)``, ``w = alpha`` in model A and 1 in B; the
pressure increment solves ``-div(alpha w k grad phi) = -R(u*)`` with the continuity
residual ``R(u) = div(alpha u) + d(alpha)/dt - g``; and the rotational term is
``-mu R(u*) / alpha``, the divergence of u* beyond the one continuity asks of u (with
``alpha = 1`` it is ``-mu div u*``). The outlet pressure keeps the tangential form,
which assumes ``alpha = 1`` at the outlet. Measured: second order in time in u and p,
Taylor-Hood's rates at the steady state (``tests/fluid/test_vans_projection.py``).

Pure functions: they build UFL forms and never assemble.
"""

from __future__ import annotations

import ufl

from forms.navier_stokes import stabilization_parameters

__all__ = [
    "graddiv_forms",
    "graddiv_parameter",
    "correction_coefficient",
    "vans_weights",
    "outlet_pressure",
    "correction_forms",
    "pressure_forms",
    "supg_parameter",
    "velocity_forms",
]


def velocity_forms(
    w,
    z,
    *,
    u_n,
    u_nm1,
    p_n,
    b,
    bdf,
    rho,
    mu,
    sigma,
    u_s,
    f,
    h,
    dx,
    stabilization=True,
    tau_resistance=None,
    tractions=(),
    tau_m=None,
    backflow=(),
    alpha=None,
    model="A",
):
    """The velocity step: the bilinear form shared by all components and the linear form
    of each one.

    Args:
        w, z: scalar trial and test functions (a component's P2 space).
        u_n, u_nm1, p_n: the velocity at t^n and t^{n-1} and the pressure at t^n.
        b: convective velocity (the BDF extrapolation of u^n, u^{n-1}).
        bdf: ``BDFCoefficients`` (a0, a1, a2, dt).
        rho, mu, sigma, u_s, f, h: as in ``forms.navier_stokes.navier_stokes_residual``.
        dx: the measure of the solver's terms.
        stabilization: SUPG on the momentum residual (no grad-div term).
        tau_resistance: a further resistance the SUPG scale sees (the exchange's mean).
        tractions: ``[(g, ds)]`` prescribed outlet tractions (vectors) and their measures.
        backflow: ``[(c, ds)]``: the outlets' backflow stabilization ``c (w, z)_ds``
            (``FluidSolver.backflow_coefficients``), the same for every component.
        tau_m: the SUPG parameter (e.g. its cell-wise values, a DG0 Function), or None
            for ``stabilization_parameters``' expression at every quadrature point.
        alpha: the void fraction (VANS, ``forms.vans``), or None (Navier-Stokes): the
            inertia carries ``rho alpha``; in model ``"A"`` also the stress
            ``alpha mu grad u`` and the pressure gradient ``alpha grad p^n`` (the
            latter as ``(p^n, d_k(alpha z))``), in model ``"B"`` neither.

    Returns:
        (a, [L_0, ..., L_{gdim-1}]) as UFL forms.
    """
    gdim = len(u_n)
    a0, a1, a2, dt = bdf.a0, bdf.a1, bdf.a2, bdf.dt
    rho, pa = vans_weights(rho, alpha, model)
    mua = mu if pa is None else pa * mu  # the stress's viscosity
    conv = ufl.dot(b, ufl.grad(w))
    a = (
        rho * a0 / dt * w * z * dx
        + rho * conv * z * dx
        + mua * ufl.inner(ufl.grad(w), ufl.grad(z)) * dx
        + sigma * w * z * dx
    )
    for c, ds in backflow:
        a += c * w * z * ds
    if stabilization:
        if tau_m is None:
            tau_m = supg_parameter(b, h, rho, mua, sigma, dt, tau_resistance)
        supg = tau_m * ufl.dot(b, ufl.grad(z))
        visc = mu * ufl.div(ufl.grad(w)) if pa is None else ufl.div(mua * ufl.grad(w))
        a += supg * (rho * a0 / dt * w + rho * conv - visc + sigma * w) * dx
    Ls = []
    for k in range(gdim):
        hist = rho * (a1 * u_n[k] + a2 * u_nm1[k]) / dt
        src = f[k] + sigma * u_s[k]
        if pa is None:
            L = (hist + src) * z * dx + p_n * z.dx(k) * dx
        else:
            L = (hist + src) * z * dx + p_n * (pa * z).dx(k) * dx
        for g, ds in tractions:
            L += g[k] * z * ds
        if stabilization:
            gradp = p_n.dx(k) if pa is None else pa * p_n.dx(k)
            L += supg * (hist + src - gradp) * dx
        Ls.append(L)
    return a, Ls


def vans_weights(rho, alpha=None, model="A"):
    """``(the inertia's density, the pressure gradient's and stress's weight)``: ``(rho,
    None)`` without a void fraction; with one ``(rho alpha, alpha)`` in model A,
    ``(rho alpha, None)`` in model B (``forms.vans``)."""
    if alpha is None:
        return rho, None
    if model not in ("A", "B"):
        raise ValueError(f"the VANS model is 'A' or 'B', got {model!r}")
    return rho * alpha, (alpha if model == "A" else None)


def supg_parameter(b, h, rho, mu, sigma, dt, tau_resistance=None):
    """``tau_M`` of ``forms.navier_stokes.stabilization_parameters`` (the resistance
    plus ``tau_resistance``, the exchange's mean, if given)."""
    resistance = sigma if tau_resistance is None else sigma + tau_resistance
    return stabilization_parameters(b, h, rho, mu, resistance, dt)[0]


def graddiv_parameter(b, h, rho):
    """``tau_C = rho |b| h / 2`` of ``forms.navier_stokes.stabilization_parameters``
    (VANS: ``rho alpha``, as the coupled VANS form takes it)."""
    return stabilization_parameters(b, h, rho, 1.0, 0.0, None)[1]


def graddiv_forms(w, z, u_known, tau_c, dx, alpha=None, alpha_rate=None, mass_source=None):
    """The grad-div term ``(tau_C R(u), R_v)`` of the coupled scheme split by component
    ("sparse" grad-div with the off-diagonal part from the velocities already known):
    component ``k`` carries ``(tau_C d_k(alpha w), d_k(alpha z))`` in its matrix and
    ``-(tau_C (R(u_known) - d_k(alpha u_known_k)), d_k(alpha z))`` in its right-hand
    side, ``R(u) = div(alpha u) (+ d(alpha)/dt - g)`` (``alpha = 1``: ``div u``), with
    ``u_known`` the step's components already solved and the extrapolated velocity for
    the rest. At the exact solution ``R = 0`` and the term vanishes (consistency, to the
    extrapolation's O(dt^2) in the not-yet-solved components). It restores what the
    projection's component-wise velocity step otherwise lacks at high cell Reynolds
    numbers: the control of ``div u`` by the velocity step itself.

    Returns ([a_0, ...], [L_0, ...]) as UFL forms, one pair per component."""
    gdim = len(u_known)
    wa = (lambda f: f) if alpha is None else (lambda f: alpha * f)
    r = ufl.div(wa(u_known))
    if alpha_rate is not None:
        r = r + alpha_rate
    if mass_source is not None:
        r = r - mass_source
    a = [tau_c * wa(w).dx(k) * wa(z).dx(k) * dx for k in range(gdim)]
    L = [-tau_c * (r - wa(u_known[k]).dx(k)) * wa(z).dx(k) * dx for k in range(gdim)]
    return a, L


def correction_coefficient(bdf, rho, sigma, beta=None):
    """``k = 1 / (rho a0/dt + sigma + beta)`` (m^3 s/kg): the velocity a unit pressure
    gradient drives in one step, with the resistances kept."""
    r = rho * bdf.a0 / bdf.dt + sigma
    if beta is not None:
        r = r + beta
    return 1.0 / r


def outlet_pressure(u, n, mu, traction=None):
    """The pressure a traction boundary ``mu grad(u) n - p n = g`` implies, from the
    tangential derivatives of ``u`` only::

        p = mu n.grad(u) n - g.n = -mu div_G(u) - g.n,    div_G(u) = tr(grad(u) (I - n n))

    (``n.grad(u) n = div u - div_G(u)``, and ``div u = 0``). The normal derivative itself
    would not do: the velocity step's natural condition sets it from the pressure the
    step was given, and the outlet pressure would only repeat that one. The tangential
    derivatives come from the velocity's trace, which the step computes."""
    gdim = len(n)
    P = ufl.Identity(gdim) - ufl.outer(n, n)
    p = -mu * ufl.tr(ufl.dot(ufl.grad(u), P))
    if traction is not None:
        p = p - ufl.dot(traction, n)
    return p


def pressure_forms(phi, q, u_star, kcoef, dx, alpha=None, model="A", continuity=None):
    """The pressure increment: ``(k grad phi, grad q) = -(div u*, q)``. With a void
    fraction (VANS) the correction is ``u = u* - w k grad phi`` (``w = alpha`` in model
    A, 1 in model B) and continuity ``div(alpha u) + d(alpha)/dt - g = 0``:
    ``(alpha w k grad phi, grad q) = -(R(u*), q)``, ``R`` the ``continuity`` residual
    (``forms.vans.vans_continuity_residual`` of u*)."""
    if alpha is None:
        a = kcoef * ufl.inner(ufl.grad(phi), ufl.grad(q)) * dx
        L = -ufl.div(u_star) * q * dx
        return a, L
    w = alpha * alpha if model == "A" else alpha
    a = w * kcoef * ufl.inner(ufl.grad(phi), ufl.grad(q)) * dx
    L = -continuity * q * dx
    return a, L


def correction_forms(w, z, u_star, phi, kcoef, dx, alpha=None, model="A"):
    """The L2 projection of ``u* - k grad phi`` (VANS model A: ``u* - alpha k grad
    phi``): the mass form and each component's right-hand side."""
    _, pa = vans_weights(1.0, alpha, model)
    kk = kcoef if pa is None else pa * kcoef
    a = w * z * dx
    Ls = [(u_star[k] - kk * phi.dx(k)) * z * dx for k in range(len(u_star))]
    return a, Ls
