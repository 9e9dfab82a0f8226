"""Drag laws against independent scalar evaluations of the published formulas (written
out here, not taken from the module), their zero-slip limits, the sign convention
``F = beta (u - v)`` and the bad inputs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fem_dem.coupling.drag import (
    LAWS,
    Beetstra,
    Dallavalle,
    DiFelice,
    Gidaspow,
    KochHill,
    Rong,
    SchillerNaumann,
    check_law,
    drag_coefficient,
    drag_force,
    get_law,
    void_fraction_3d,
)

MU, RHO, D = 1e-3, 998.0, 2e-3
R = D / 2


# -- the published formulas, scalar, independent of the module ---------------------


def area(dim):
    """Sphere: pi r^2; 2D disk of unit depth (beads over the depth): 3 pi r / 4."""
    return math.pi * R**2 if dim == 3 else 0.75 * math.pi * R


def volume(dim):
    """Sphere: 4/3 pi r^3; 2D disk of unit depth: its area."""
    return 4 / 3 * math.pi * R**3 if dim == 3 else math.pi * R**2


def speed_of(Re):
    return Re * MU / (RHO * D)


def reynolds(speed):
    return RHO * speed * D / MU


def cd_schiller_naumann(Re):
    return 24 / Re * (1 + 0.15 * Re**0.687) if Re < 1000 else 0.44


def cd_dallavalle(Re):
    return (0.63 + 4.8 / math.sqrt(Re)) ** 2


def di_felice_force(speed, alpha, dim):
    Re = alpha * RHO * speed * D / MU
    xi = 3.7 - 0.65 * math.exp(-((1.5 - math.log10(Re)) ** 2) / 2)
    return 0.5 * cd_dallavalle(Re) * RHO * area(dim) * speed * speed * alpha ** (2 - xi)


def gidaspow_beta_volume(speed, alpha):
    """Per unit volume of suspension (kg/m^3/s)."""
    if alpha < 0.8:  # Ergun
        return 150 * (1 - alpha) ** 2 * MU / (alpha * D * D) + 1.75 * (1 - alpha) * RHO * speed / D
    Re_s = RHO * speed * D / MU  # Wen-Yu
    aRe = alpha * Re_s
    cd = 24 / aRe * (1 + 0.15 * aRe**0.687) if aRe < 1000 else 0.44
    return 0.75 * cd * alpha * (1 - alpha) * RHO * speed / D * alpha**-2.65


def koch_hill_beta(speed, alpha, dim):
    """Koch & Hill as CFDEMcoupling's KochHillDrag has it, per unit volume
    18 mu alpha^2 phi / d^2 (F0 + 1/2 F3 Re) with the diameter-based superficial Re,
    times V_p / phi for one particle."""
    phi = 1 - alpha
    Re = alpha * RHO * speed * D / MU
    if phi < 0.4:
        F0 = (1 + 3 * math.sqrt(phi / 2) + 135 / 64 * phi * math.log(phi) + 16.14 * phi) / (
            1 + 0.681 * phi - 8.48 * phi**2 + 8.16 * phi**3
        )
    else:
        F0 = 10 * phi / alpha**3
    F3 = 0.0673 + 0.212 * phi + 0.0232 / alpha**5
    return 18 * MU * alpha**2 * phi / D**2 * (F0 + 0.5 * F3 * Re) * volume(dim) / phi


def beetstra_F(Re, alpha):
    """Beetstra, van der Hoef & Kuipers (2007), as printed (Re > 0)."""
    phi = 1 - alpha
    F0 = 10 * phi / alpha**2 + alpha**2 * (1 + 1.5 * math.sqrt(phi))
    F1 = (
        0.413
        * Re
        / (24 * alpha**2)
        * (1 / alpha + 3 * phi * alpha + 8.4 * Re**-0.343)
        / (1 + 10 ** (3 * phi) * Re ** (-(1 + 4 * phi) / 2))
    )
    return F0 + F1


def beetstra_beta(speed, alpha, dim):
    """f = 3 pi mu d alpha F w on a sphere (Stokes drag at the superficial slip times
    F); a disk of unit depth exchanges the same per unit volume."""
    Re = alpha * RHO * speed * D / MU
    return 3 * math.pi * MU * D * alpha * beetstra_F(Re, alpha) * volume(dim) / volume(3)


def rong_force(speed, alpha, dim):
    Re = alpha * RHO * speed * D / MU
    chi = 2.65 * (alpha + 1) - (5.3 - 3.5 * alpha) * alpha**2 * math.exp(
        -((1.5 - math.log10(Re)) ** 2) / 2
    )
    return 0.5 * cd_dallavalle(Re) * RHO * area(dim) * speed * speed * alpha ** (2 - chi)


def bed_pressure_gradient(name, alpha, U, dim=3):
    """-dp/dx of a fixed bed at superficial velocity U: the particles (n = phi / V_p per
    unit volume) at rest, slip w = U / alpha. beta is the drag without the
    pressure-gradient force -V_p grad p, which the particles get besides, so the bed's
    force balance n (beta w - V_p grad p) = -grad p gives -grad p = n beta w / alpha."""
    w = U / alpha
    beta = float(get_law(name).beta(w, R, RHO, MU, dim, alpha))
    return (1 - alpha) / volume(dim) * beta * w / alpha


def no_fp_errors():
    return np.errstate(divide="raise", invalid="raise", over="raise")


# -- single-particle laws ---------------------------------------------------------


@pytest.mark.parametrize("Re", [1e-3, 0.1, 10.0, 500.0, 999.0, 1000.0, 1001.0, 2000.0, 1e5])
def test_single_particle_cd(Re):
    assert float(SchillerNaumann().cd(Re)) == pytest.approx(cd_schiller_naumann(Re), rel=1e-14)
    assert float(Dallavalle().cd(Re)) == pytest.approx(cd_dallavalle(Re), rel=1e-14)


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("Re", [1e-3, 0.1, 10.0, 500.0, 999.999, 1000.001, 2000.0, 1e5])
@pytest.mark.parametrize("name", ["schiller-naumann", "dallavalle", "stokes"])
def test_single_particle_beta(name, Re, dim):
    sp = speed_of(Re)
    Re = reynolds(sp)  # the Re the module sees
    cd = {"schiller-naumann": cd_schiller_naumann, "dallavalle": cd_dallavalle}.get(
        name, lambda re: 24.0 / re
    )(Re)
    ref = 0.5 * RHO * area(dim) * cd * sp
    assert float(get_law(name).beta(sp, R, RHO, MU, dim)) == pytest.approx(ref, rel=1e-13)
    assert float(drag_coefficient(sp, R, RHO, MU, dim, law=name)) == pytest.approx(ref, rel=1e-13)
    F = drag_force(np.array([[sp, 0.0, 0.0]]), np.array([R]), RHO, MU, dim, law=name)
    assert F[0, 0] == pytest.approx(ref * sp, rel=1e-13)


def test_schiller_naumann_switch_at_re_1000():
    """Re < 1000: the Schiller-Naumann correction; Re >= 1000: C_D = 0.44. Powers of two
    so that the module's Re is exactly 1000."""
    rho, mu, d = 1024.0, 2.0**-10, 2.0**-9  # Re = 2048 |w|
    sn = SchillerNaumann()
    for Re in (1000.0 * (1 - 1e-12), 1000.0, 1000.0 * (1 + 1e-12)):
        sp = Re / 2048.0
        cd = 24 / Re * (1 + 0.15 * Re**0.687) if Re < 1000 else 0.44
        ref = 0.5 * rho * math.pi * (d / 2) ** 2 * cd * sp
        assert float(sn.beta(sp, d / 2, rho, mu, 3)) == pytest.approx(ref, rel=1e-13)
    assert float(sn.cd(1000.0)) == 0.44
    assert float(sn.cd(np.nextafter(1000.0, 0.0))) != 0.44


def test_stokes_limit_and_2d_equivalence():
    mu, rho_f, d, v = 1e-3, 998.0, 2e-3, 1e-6  # Re = 2e-6
    F = drag_force(np.array([[v, 0.0, 0.0]]), np.array([d / 2]), rho_f, mu, 3, "schiller-naumann")
    assert F[0, 0] == pytest.approx(3 * math.pi * mu * d * v, rel=1e-4)
    # a disk of unit depth holds (pi r^2)/(4/3 pi r^3) beads: its drag per unit volume
    # equals the sphere's, so both settle alike
    F2 = drag_force(np.array([[v, 0.0, 0.0]]), np.array([d / 2]), rho_f, mu, 2, "schiller-naumann")
    vol2, vol3 = math.pi * (d / 2) ** 2, 4 / 3 * math.pi * (d / 2) ** 3
    assert F2[0, 0] / vol2 == pytest.approx(F[0, 0] / vol3, rel=1e-12)


@pytest.mark.parametrize("name", sorted(LAWS))
def test_2d_equivalence_every_law(name):
    """Per unit particle volume a disk (unit depth) and a sphere exchange the same."""
    law = get_law(name)
    alpha = 0.6 if law.dense else None
    for Re in (0.0, 0.1, 10.0, 3000.0):
        sp = speed_of(Re)
        b2 = float(law.beta(sp, R, RHO, MU, 2, alpha))
        b3 = float(law.beta(sp, R, RHO, MU, 3, alpha))
        assert b2 / volume(2) == pytest.approx(b3 / volume(3), rel=1e-13)


# -- zero slip ----------------------------------------------------------------------


@pytest.mark.parametrize("dim", [2, 3])
def test_zero_slip_limits(dim):
    """Finite at |w| = 0 (no division by zero anywhere), the creeping-flow values, and
    continuous there."""
    stokes = 3 * math.pi * MU * D if dim == 3 else 4.5 * math.pi * MU  # A mu / (4 r) 24
    alpha = 0.6
    phi = 1 - alpha  # 0.4: Koch-Hill's Carman-Kozeny branch
    ref = {
        "stokes": stokes,
        "schiller-naumann": stokes,
        "dallavalle": stokes * 23.04 / 24,
        "di-felice": stokes * 23.04 / 24 * alpha**-2.7,
        "gidaspow": volume(dim) * 150 * (1 - alpha) * MU / (alpha * D**2),  # Ergun
        "koch-hill": stokes * alpha**2 * 10 * phi / alpha**3,
        "beetstra": stokes * alpha * (10 * phi / alpha**2 + alpha**2 * (1 + 1.5 * math.sqrt(phi))),
        "rong": stokes * 23.04 / 24 * alpha ** (1 - 2.65 * (alpha + 1)),
    }
    for name, law in LAWS.items():
        a = alpha if law.dense else None
        with no_fp_errors():
            b0 = float(law.beta(0.0, R, RHO, MU, dim, a))
            F = law.force(np.zeros((2, 3)), np.full(2, R), RHO, MU, dim, a)
        assert np.isfinite(b0) and b0 > 0
        assert b0 == pytest.approx(ref[name], rel=1e-14)
        assert np.all(F == 0)
        small = float(law.beta(speed_of(1e-12), R, RHO, MU, dim, a))
        assert small == pytest.approx(b0, rel=1e-5)
    # Wen-Yu (alpha >= 0.8): 18 mu V_p / d^2 alpha^-2.65
    with no_fp_errors():
        b0 = float(Gidaspow().beta(0.0, R, RHO, MU, dim, 0.9))
    assert b0 == pytest.approx(18 * MU * volume(dim) / D**2 * 0.9**-2.65, rel=1e-14)
    if dim == 3:
        assert float(drag_coefficient(0.0, R, RHO, MU, 3, "schiller-naumann")) == pytest.approx(
            3 * math.pi * MU * D, rel=1e-15
        )


# -- dense closures -----------------------------------------------------------------


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("alpha", [0.2, 0.45, 0.79, 0.9, 0.999])
@pytest.mark.parametrize("Re", [0.01, 1.0, 10**1.5, 500.0, 5000.0])
def test_di_felice_independent_points(Re, alpha, dim):
    sp = speed_of(Re)  # Re = rho |w| d / mu; the law's Re is alpha times that
    f = di_felice_force(sp, alpha, dim)
    law = DiFelice()
    assert float(law.beta(sp, R, RHO, MU, dim, alpha)) * sp == pytest.approx(f, rel=1e-13)
    F = drag_force(
        np.array([[sp, 0.0, 0.0]]), np.array([R]), RHO, MU, dim, "di-felice", np.array([alpha])
    )
    assert F[0, 0] == pytest.approx(f, rel=1e-13)


def test_dense_closures_independent_points():
    """Spot checks in 3D at alpha = 0.45 and 0.9: Di Felice's force and Gidaspow's beta
    against this file's own formulas (di_felice_force, gidaspow_beta_volume)."""
    for alpha, w in ((0.45, 0.05), (0.9, 0.2)):
        got = drag_force(
            np.array([[w, 0, 0]]), np.array([R]), RHO, MU, 3, "di-felice", np.array([alpha])
        )
        assert got[0, 0] == pytest.approx(di_felice_force(w, alpha, 3), rel=1e-13)
        beta = float(Gidaspow().beta(w, R, RHO, MU, 3, alpha))
        ref = gidaspow_beta_volume(w, alpha) * volume(3) / (1 - alpha)
        assert beta == pytest.approx(ref, rel=1e-13)


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("alpha", [0.3, 0.6, 0.8 - 1e-9, 0.8, 0.8 + 1e-9, 0.95])
@pytest.mark.parametrize("Re_s", [0.01, 1.0, 100.0, 1200.0, 1e4])
def test_gidaspow_independent_points(Re_s, alpha, dim):
    """Ergun below alpha = 0.8, Wen-Yu from 0.8 on (C_D = 0.44 once alpha Re_s >= 1000);
    the force on a particle is beta_V V_p / (1 - alpha) w."""
    sp = speed_of(Re_s)
    ref = gidaspow_beta_volume(sp, alpha) * volume(dim) / (1 - alpha)
    assert float(Gidaspow().beta(sp, R, RHO, MU, dim, alpha)) == pytest.approx(ref, rel=1e-13)
    w = np.zeros((1, dim))
    w[0, 1] = -sp
    F = drag_force(w, np.array([R]), RHO, MU, dim, "gidaspow", alpha)
    assert F[0, 1] == pytest.approx(-ref * sp, rel=1e-13)


def test_gidaspow_switches_at_alpha_0_8():
    """Just below 0.8 Ergun, just above Wen-Yu: the closure is discontinuous there (by
    4 % at Re_s = 10), so the branch taken shows."""
    sp = speed_of(10.0)
    below = float(Gidaspow().beta(sp, R, RHO, MU, 3, 0.8 - 1e-12))
    above = float(Gidaspow().beta(sp, R, RHO, MU, 3, 0.8 + 1e-12))
    a = 0.8
    ergun = (150 * (1 - a) * MU / (a * D**2) + 1.75 * RHO * sp / D) * volume(3)
    aRe = a * reynolds(sp)
    wen_yu = 0.75 * MU / D**2 * 24 * (1 + 0.15 * aRe**0.687) * a**-2.65 * volume(3)
    assert below == pytest.approx(ergun, rel=1e-9)
    assert above == pytest.approx(wen_yu, rel=1e-9)
    assert abs(above / below - 1) > 0.01


@pytest.mark.parametrize("dim", [2, 3])
def test_dilute_limits(dim):
    """alpha -> 1: Di Felice and Rong -> Dallavalle; Gidaspow (Wen-Yu) -> Schiller-Naumann;
    Beetstra -> its isolated sphere 1 + 0.413 Re/24 (1 + 8.4 Re^-0.343)/(1 + Re^-1/2);
    Koch-Hill -> 1 + 1/2 (0.0673 + 0.0232) Re (F_0 -> 1). Times the Stokes drag
    A mu / (4 r) 24 (the 2D particle volume and reference area are consistent). The
    sqrt(phi) terms make Beetstra and Koch-Hill converge like 1e-6 at phi = 1e-12."""
    a = 1 - 1e-12
    stokes = 3 * math.pi * MU * D if dim == 3 else 4.5 * math.pi * MU
    for Re in (0.1, 10.0, 500.0, 2000.0):
        sp = speed_of(Re)
        dv = float(Dallavalle().beta(sp, R, RHO, MU, dim))
        sn = float(SchillerNaumann().beta(sp, R, RHO, MU, dim))
        assert float(DiFelice().beta(sp, R, RHO, MU, dim, a)) == pytest.approx(dv, rel=1e-9)
        assert float(Rong().beta(sp, R, RHO, MU, dim, a)) == pytest.approx(dv, rel=1e-9)
        assert float(Gidaspow().beta(sp, R, RHO, MU, dim, a)) == pytest.approx(sn, rel=1e-9)
        bv = stokes * (1 + 0.413 * Re / 24 * (1 + 8.4 * Re**-0.343) / (1 + Re**-0.5))
        assert float(Beetstra().beta(sp, R, RHO, MU, dim, a)) == pytest.approx(bv, rel=1e-5)
        kh = stokes * (1 + 0.5 * (0.0673 + 0.0232) * Re)
        assert float(KochHill().beta(sp, R, RHO, MU, dim, a)) == pytest.approx(kh, rel=1e-5)
    # and at zero slip both are the isolated sphere's Stokes drag
    for law in (Beetstra(), KochHill()):
        assert float(law.beta(0.0, R, RHO, MU, dim, a)) == pytest.approx(stokes, rel=1e-5)


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("alpha", [0.35, 0.45, 0.6, 0.61, 0.8, 0.95, 0.999])
@pytest.mark.parametrize("Re", [1e-3, 0.1, 5.0, 100.0, 1000.0])
def test_koch_hill_independent_points(Re, alpha, dim):
    """Re = alpha rho |w| d / mu, the closure's own (superficial) Re."""
    sp = speed_of(Re / alpha)
    ref = koch_hill_beta(sp, alpha, dim)
    assert float(KochHill().beta(sp, R, RHO, MU, dim, alpha)) == pytest.approx(ref, rel=1e-13)
    F = drag_force(
        np.array([[0.0, -sp, 0.0]]), np.array([R]), RHO, MU, dim, "koch-hill", np.array([alpha])
    )
    assert F[0, 1] == pytest.approx(-ref * sp, rel=1e-13)


def test_koch_hill_switches_at_phi_0_4():
    """phi < 0.4: the dilute fit for F_0; phi >= 0.4 (alpha <= 0.6): Carman-Kozeny,
    10 phi / alpha^3. They do not meet: F_0 jumps by +1.04 % at phi = 0.4 (18.3275 to
    18.5185), so beta jumps by that at zero slip and by less where F_3 Re adds to both.
    (1 - 0.6 is exactly the double 0.4.)"""
    assert 1 - 0.6 == 0.4
    kh = KochHill()
    phi = 0.4
    f0_dilute = (1 + 3 * math.sqrt(phi / 2) + 135 / 64 * phi * math.log(phi) + 16.14 * phi) / (
        1 + 0.681 * phi - 8.48 * phi**2 + 8.16 * phi**3
    )
    f0_dense = 10 * phi / 0.6**3
    assert f0_dense / f0_dilute - 1 == pytest.approx(0.01042, abs=1e-5)
    stokes = 3 * math.pi * MU * D
    at = float(kh.beta(0.0, R, RHO, MU, 3, 0.6))
    above = float(kh.beta(0.0, R, RHO, MU, 3, np.nextafter(0.6, 1.0)))  # phi just below 0.4
    assert at == pytest.approx(stokes * 0.36 * f0_dense, rel=1e-14)
    assert above == pytest.approx(stokes * 0.36 * f0_dilute, rel=1e-12)
    assert at / above - 1 == pytest.approx(0.01042, abs=1e-5)
    for Re in (1.0, 50.0):
        sp = speed_of(Re / 0.6)
        for a in (0.6 - 1e-9, 0.6, 0.6 + 1e-9):
            got = float(kh.beta(sp, R, RHO, MU, 3, a))
            assert got == pytest.approx(koch_hill_beta(sp, a, 3), rel=1e-12)


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("alpha", [0.4, 0.5, 0.7, 0.9, 0.999])
@pytest.mark.parametrize("Re", [1e-3, 0.1, 1.0, 10.0, 300.0, 1000.0])
def test_beetstra_independent_points(Re, alpha, dim):
    """Re = alpha rho |w| d / mu; the module rewrites F_1 without negative powers of
    Re, the test evaluates it as printed."""
    sp = speed_of(Re / alpha)
    ref = beetstra_beta(sp, alpha, dim)
    assert float(Beetstra().beta(sp, R, RHO, MU, dim, alpha)) == pytest.approx(ref, rel=1e-13)
    F = drag_force(
        np.array([[sp, 0.0, 0.0]]), np.array([R]), RHO, MU, dim, "beetstra", np.array([alpha])
    )
    assert F[0, 0] == pytest.approx(ref * sp, rel=1e-13)


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("alpha", [0.36, 0.4, 0.6, 0.9, 0.999])
@pytest.mark.parametrize("Re", [0.01, 1.0, 10**1.5, 500.0, 5000.0])
def test_rong_independent_points(Re, alpha, dim):
    """Re = alpha rho |w| d / mu (10^1.5: where the exponential is 1)."""
    sp = speed_of(Re / alpha)
    f = rong_force(sp, alpha, dim)
    assert float(Rong().beta(sp, R, RHO, MU, dim, alpha)) * sp == pytest.approx(f, rel=1e-13)
    F = drag_force(np.array([[sp, 0.0, 0.0]]), np.array([R]), RHO, MU, dim, "rong", alpha)
    assert F[0, 0] == pytest.approx(f, rel=1e-13)


@pytest.mark.parametrize("alpha", [0.4, 0.5, 0.6])
def test_stokes_permeability_limits(alpha):
    """Zero slip, fixed bed, pressure gradient per unit superficial velocity:
    Koch-Hill (phi >= 0.4) is Carman-Kozeny, 180 mu phi^2 / (alpha^3 d^2); Beetstra is
    van der Hoef et al.'s 18 mu phi F_0 / (alpha d^2), F_0 = 10 phi / alpha^2 +
    alpha^2 (1 + 1.5 sqrt(phi)), above Carman-Kozeny by alpha^4 (1 + 1.5 sqrt(phi)) /
    (10 phi): 0.9 %, 2.6 %, 6.3 % at alpha = 0.4, 0.5, 0.6; Gidaspow is Ergun,
    150 mu phi^2 / (alpha^3 d^2). Both finite at zero slip, and the limit of small
    slips."""
    phi = 1 - alpha
    carman = 180 * MU * phi**2 / (alpha**3 * D**2)
    F0 = 10 * phi / alpha**2 + alpha**2 * (1 + 1.5 * math.sqrt(phi))
    U = 1e-30  # w = U / alpha: Re of order 1e-24, the zero-slip beta
    with no_fp_errors():
        kh = bed_pressure_gradient("koch-hill", alpha, U) / U
        bv = bed_pressure_gradient("beetstra", alpha, U) / U
        gi = bed_pressure_gradient("gidaspow", alpha, U) / U
    assert kh == pytest.approx(carman, rel=1e-13)
    assert bv == pytest.approx(18 * MU * phi * F0 / (alpha * D**2), rel=1e-13)
    assert bv / carman - 1 == pytest.approx(alpha**4 * (1 + 1.5 * math.sqrt(phi)) / (10 * phi))
    assert 1 < bv / carman < 1.07
    assert gi == pytest.approx(150 * MU * phi**2 / (alpha**3 * D**2), rel=1e-13)
    for law in (KochHill(), Beetstra()):
        with no_fp_errors():
            b0 = float(law.beta(0.0, R, RHO, MU, 3, alpha))
        assert b0 == pytest.approx(float(law.beta(speed_of(1e-9), R, RHO, MU, 3, alpha)), rel=1e-6)


@pytest.mark.parametrize("Re_sup", [0.0, 1e-2, 0.1])
def test_fixed_bed_against_ergun(Re_sup):
    """A fixed bed at alpha = 0.4 and low superficial Re = rho U d / mu: the pressure
    gradient n beta w / alpha (see bed_pressure_gradient; with n beta w alone Gidaspow,
    Ergun by construction, would give 0.4 of Ergun) against Ergun's viscous term
    150 mu phi^2 U / (alpha^3 d^2). Measured ratios (Re_sup = 0, 0.01, 0.1):

        gidaspow 1.000 1.000 1.002    koch-hill 1.200 1.200 1.202
        beetstra 1.211 1.211 1.211    rong      0.920 0.943 0.973
        di-felice 0.912 0.934 0.963

    The band: the Kozeny constant of random sphere beds lies between Ergun's 150 and
    Carman's 180 (Macdonald et al. 1979; the lattice-Boltzmann permeabilities of van der
    Hoef et al. 2005 are Carman-Kozeny), i.e. 1.0 to 1.2 times Ergun, and a closure
    fitted to such data is good to about 10 % (Beetstra et al. 2007 state 10 %): so
    [0.9, 1.32]. Ergun's inertial term is under 0.2 % of the viscous one here."""
    alpha, phi = 0.4, 0.6
    U = Re_sup * MU / (RHO * D) if Re_sup > 0 else 1e-30
    ergun = 150 * MU * phi**2 * U / (alpha**3 * D**2)
    dense = ("gidaspow", "koch-hill", "beetstra", "rong", "di-felice")
    ratios = {name: bed_pressure_gradient(name, alpha, U) / ergun for name in dense}
    assert ratios["gidaspow"] == pytest.approx(1, abs=0.003)
    for name in ("koch-hill", "beetstra", "rong", "di-felice"):
        assert 0.9 <= ratios[name] <= 1.32, (name, ratios[name])
    assert ratios["koch-hill"] == pytest.approx(1.2, abs=0.003)  # Carman-Kozeny


def test_vectorized_equals_scalar():
    rng = np.random.default_rng(3)
    n = 40
    sp = speed_of(10.0 ** rng.uniform(-3, 4, n))
    sp[:3] = 0.0
    r = R * rng.uniform(0.5, 2.0, n)
    alpha = rng.uniform(0.3, 0.99, n)
    for law in LAWS.values():
        a = alpha if law.dense else None
        got = law.beta(sp, r, RHO, MU, 3, a)
        assert got.shape == (n,)
        one = [
            float(law.beta(sp[i], r[i], RHO, MU, 3, None if a is None else a[i])) for i in range(n)
        ]
        np.testing.assert_allclose(got, one, rtol=1e-15)


# -- sign convention --------------------------------------------------------------


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("name", sorted(LAWS))
def test_sign_convention(name, dim):
    """w = u - v: a particle slower than the fluid is pushed along the flow, a faster
    one held back; F = beta w, parallel to w."""
    alpha = 0.6 if get_law(name).dense else None
    u = np.array([[0.02, -0.01, 0.005][:dim]] * 2)
    v = np.array([[0.0] * dim, [0.05, -0.03, 0.01][:dim]])  # at rest; faster than u
    w = u - v
    F = drag_force(w, np.full(2, R), RHO, MU, dim, name, alpha)
    assert np.all(np.sum(F * w, axis=1) > 0)
    assert F[0] @ u[0] > 0  # pushed along the flow
    assert F[1] @ (v[1] - u[1]) < 0  # slowed down
    beta = drag_coefficient(np.linalg.norm(w, axis=1), np.full(2, R), RHO, MU, dim, name, alpha)
    np.testing.assert_array_equal(F, beta[:, None] * w)
    np.testing.assert_array_equal(F, get_law(name).force(w, np.full(2, R), RHO, MU, dim, alpha))


# -- registry and bad inputs --------------------------------------------------------


def test_registry():
    assert sorted(LAWS) == [
        "beetstra",
        "dallavalle",
        "di-felice",
        "gidaspow",
        "koch-hill",
        "rong",
        "schiller-naumann",
        "stokes",
    ]
    for name, law in LAWS.items():
        assert law.name == name and get_law(name) is law
        check_law(name)
    assert isinstance(get_law("gidaspow"), Gidaspow)
    assert isinstance(get_law("koch-hill"), KochHill)
    assert isinstance(get_law("beetstra"), Beetstra)
    assert isinstance(get_law("rong"), Rong)
    assert not SchillerNaumann.dense and not Dallavalle.dense
    assert DiFelice.dense and Gidaspow.dense
    assert KochHill.dense and Beetstra.dense and Rong.dense


def test_unknown_law_is_named():
    msg = (
        r"unknown drag law 'newton': choose one of "
        r"\['beetstra', 'dallavalle', 'di-felice', 'gidaspow', 'koch-hill', 'rong', "
        r"'schiller-naumann', 'stokes'\]"
    )
    with pytest.raises(ValueError, match=msg):
        drag_force(np.zeros((1, 3)), np.ones(1), 1.0, 1.0, 3, law="newton")
    with pytest.raises(ValueError, match=msg):
        drag_coefficient(0.0, 1.0, 1.0, 1.0, 3, law="newton")
    with pytest.raises(ValueError, match=msg):
        get_law("newton")
    with pytest.raises(ValueError, match=msg):
        check_law("newton")


def test_dense_law_where_no_void_fraction():
    check_law("gidaspow")
    with pytest.raises(ValueError, match="'gidaspow' is a dense closure.*schiller-naumann"):
        check_law("gidaspow", allow_dense=False)
    for name in ("koch-hill", "beetstra", "rong"):
        with pytest.raises(ValueError, match=f"'{name}' is a dense closure"):
            check_law(name, allow_dense=False)
    check_law("dallavalle", allow_dense=False)


@pytest.mark.parametrize("name", ["di-felice", "gidaspow", "koch-hill", "beetstra", "rong"])
@pytest.mark.parametrize("alpha", [None, 0.0, 1.0, -0.2, 1.5, math.nan, [0.5, 1.0]])
def test_dense_laws_need_alpha_in_0_1(name, alpha):
    with pytest.raises(ValueError, match=f"'{name}' needs the void fraction alpha in \\(0, 1\\)"):
        get_law(name).beta(np.full(2, 0.01), R, RHO, MU, 3, alpha)
    with pytest.raises(ValueError, match="alpha"):
        drag_force(np.full((2, 3), 0.01), np.full(2, R), RHO, MU, 3, name, alpha)


def test_single_particle_laws_ignore_alpha():
    for law in (SchillerNaumann(), Dallavalle()):
        b = float(law.beta(0.01, R, RHO, MU, 3))
        assert float(law.beta(0.01, R, RHO, MU, 3, 1.0)) == b
        assert float(law.beta(0.01, R, RHO, MU, 3, 0.5)) == b


def test_void_fraction_3d_hexagonal_and_random():
    """Hoomans et al. (1996): hexagonal disks (solid pi / (2 sqrt 3)) map onto the
    densest sphere packing (solid pi / (3 sqrt 2) = 0.7405, void 0.2595), a random
    disk packing (solid 0.82) onto 0.637; vectorized, shape kept."""
    hexagonal = 1 - math.pi / (2 * math.sqrt(3))
    assert hexagonal == pytest.approx(0.0931, abs=1e-4)
    e3 = float(void_fraction_3d(hexagonal))
    assert e3 == pytest.approx(1 - math.pi / (3 * math.sqrt(2)), rel=1e-14)
    assert e3 == pytest.approx(0.2595, abs=1e-4)
    assert 1 - float(void_fraction_3d(0.18)) == pytest.approx(0.637, abs=1e-3)
    e2 = np.array([[0.0, hexagonal], [0.5, 1.0]])
    got = void_fraction_3d(e2)
    assert got.shape == (2, 2)
    ref = [[1 - 2 / math.sqrt(math.pi * math.sqrt(3)) * (1 - e) ** 1.5 for e in row] for row in e2]
    np.testing.assert_allclose(got, ref, rtol=1e-15)
    assert got[1, 1] == 1.0
    assert np.all(np.diff(void_fraction_3d(np.linspace(0, 1, 11))) > 0)


@pytest.mark.parametrize("bad", [-1e-9, 1 + 1e-9, -0.5, 2.0, math.nan, [0.5, 1.5]])
def test_void_fraction_3d_range(bad):
    with pytest.raises(ValueError, match=r"2D void fraction must lie in \[0, 1\]"):
        void_fraction_3d(bad)


def test_bad_dimension():
    with pytest.raises(ValueError, match="dim must be 2 or 3"):
        drag_coefficient(0.01, R, RHO, MU, 1, "schiller-naumann")
