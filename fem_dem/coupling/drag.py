"""Drag laws and dense-suspension closures (docs/method.md section 4), vectorized numpy.

Sign convention, the same for every law: the slip is ``w = u - v``, the fluid velocity
at the particle minus the particle's velocity, and a law gives the momentum-exchange
coefficient ``beta`` (kg/s per particle; per unit depth in 2D) such that the drag
force on the particle is ``F = beta w``. So a particle slower than the fluid is pushed
along the flow, and the fluid feels ``-beta w``.

Each law is one class with a ``name`` and a method
``beta(slip_speed, r, rho_f, mu, dim, alpha=None)``; its docstring holds its formula
and its reference. ``Re = rho_f |w| d / mu`` with ``d = 2 r``.

* ``SchillerNaumann`` ("schiller-naumann") and ``Dallavalle`` ("dallavalle"):
  single-particle laws, ``beta = 1/2 rho_f A C_D(Re) |w|``. They are written through
  ``C_D Re`` (``cd_re``), finite at Re = 0, so beta is finite at zero slip (the
  creeping-flow limit) with no division by zero; ``cd(Re)`` derives from it. They
  ignore the void fraction alpha.
* ``DiFelice`` ("di-felice"), ``Gidaspow`` ("gidaspow"), ``KochHill`` ("koch-hill"),
  ``Beetstra`` ("beetstra") and ``Rong`` ("rong"): dense closures, beta of one particle
  in a suspension of void fraction ``alpha`` in (0, 1) (a ValueError otherwise). Each
  says which Reynolds number it uses: all but Gidaspow's Wen-Yu branch take the
  superficial one, ``alpha rho_f |w| d / mu``. Their beta is the drag without the
  pressure-gradient force ``-V_p grad p``, which the coupling gives the particles
  separately (the "model A" convention of CFDEMcoupling, MFiX and Lethe): in a fixed bed
  of ``n`` particles per unit volume the pressure gradient is ``n beta w / alpha``.
* ``void_fraction_3d``: the 3D void fraction a closure written for spheres should see
  for a 2D (disk) void fraction, after Hoomans et al. (1996).

``LAWS`` maps the names to the laws, ``get_law(name)`` looks one up;
``drag_coefficient`` and ``drag_force`` are conveniences by name (the coupling holds
the law object itself).

Reference area ``A`` and particle volume ``V_p``: ``A = pi r^2`` and
``V_p = 4/3 pi r^3`` for spheres. A 2D disk of unit depth stands for beads of the same
diameter spread evenly over the depth at the same solid fraction: the disk's
area holds ``(pi r^2) / (4/3 pi r^3)`` beads per unit depth, so its drag per unit
depth is theirs, ``A = (pi r^2) / (4/3 pi r^3) * pi r^2 = 3 pi r / 4``, and its volume
per unit depth, the beads' volume, is its area, ``V_p = pi r^2``. Drag per unit
particle volume is then the same for a disk and the sphere it stands for (they settle
at the same speed), whichever law.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from fem_dem.constants import G
from fem_dem.coupling.parameters import CouplingParameters
from fem_dem.dem.state import particle_volume

__all__ = [
    "LAWS",
    "Beetstra",
    "Dallavalle",
    "DiFelice",
    "DragLaw",
    "Gidaspow",
    "KochHill",
    "Rong",
    "SchillerNaumann",
    "SingleParticleLaw",
    "check_law",
    "drag_coefficient",
    "drag_force",
    "ergun_coefficients",
    "get_law",
    "particle_volume",
    "drag_law_ode",
    "reference_area",
    "terminal_velocity",
    "void_fraction_3d",
]


def _check_dim(dim: int) -> None:
    if dim not in (2, 3):
        raise ValueError(f"dim must be 2 or 3, got {dim!r}")


def spheres_per_unit_depth(r):
    """``3 / (4 r)``: the spheres of radius r a 2D disk of unit depth stands for (its
    area over a sphere's volume, module docstring). A sphere's force, mass or heat times
    this is the disk's per unit depth."""
    return 0.75 / np.asarray(r, dtype=float)


def reference_area(r, dim: int):
    """Drag reference area (m^2; per unit depth in 2D, see the module docstring)."""
    _check_dim(dim)
    r = np.asarray(r, dtype=float)
    return np.pi * r**2 if dim == 3 else 0.75 * np.pi * r  # pi r^2 spheres_per_unit_depth


def _reynolds(slip_speed, r, rho_f: float, mu: float):
    """``Re = rho_f |w| d / mu`` and the radius, as float arrays."""
    r = np.asarray(r, dtype=float)
    return rho_f * np.asarray(slip_speed, dtype=float) * 2.0 * r / mu, r


class DragLaw(abc.ABC):
    """A drag law: ``beta(slip_speed, r, rho_f, mu, dim, alpha=None)`` is the
    momentum-exchange coefficient per particle (kg/s; per unit depth in 2D), the drag
    on the particle being ``F = beta w`` with ``w = u - v``.

    ``dense`` laws need the void fraction ``alpha`` in (0, 1); the others ignore it."""

    name: ClassVar[str]
    dense: ClassVar[bool] = False

    @abc.abstractmethod
    def beta(self, slip_speed, r, rho_f: float, mu: float, dim: int, alpha=None):
        """The momentum-exchange coefficient per particle (kg/s) at the slip speeds."""

    def force(self, w, r, rho_f: float, mu: float, dim: int, alpha=None):
        """``F = beta(|w|) w`` for the slips ``w = u - v`` (N, k)."""
        w = np.asarray(w, dtype=float)
        speed = np.linalg.norm(w, axis=-1)
        return np.asarray(self.beta(speed, r, rho_f, mu, dim, alpha))[..., None] * w

    def _dense_reynolds(self, alpha, slip_speed, r, rho_f, mu):
        """The checked void fraction, the superficial-slip ``Re = alpha rho |w| d / mu``
        and the radius, as arrays (the dense closures' common start)."""
        a = self._alpha(alpha)
        Re0, r = _reynolds(slip_speed, r, rho_f, mu)
        return a, a * Re0, r

    def _alpha(self, alpha):
        """The void fraction as an array, checked to lie in (0, 1)."""
        if alpha is None:
            raise ValueError(
                f"drag law {self.name!r} needs the void fraction alpha in (0, 1), got None"
            )
        a = np.asarray(alpha, dtype=float)
        bad = ~((a > 0.0) & (a < 1.0))  # NaN is bad too
        if bad.any():
            raise ValueError(
                f"drag law {self.name!r} needs the void fraction alpha in (0, 1), got "
                f"{float(a[bad].flat[0])!r} ({int(bad.sum())} of {a.size} values outside)"
            )
        return a


class SingleParticleLaw(DragLaw):
    """A single-particle law given by ``C_D Re`` (``cd_re``, the one place its formula
    lives): ``beta = 1/2 rho_f A C_D |w| = A mu / (4 r) * (C_D Re)``. Ignores alpha."""

    @abc.abstractmethod
    def cd_re(self, Re):
        """``C_D Re`` as a function of Re (finite at Re = 0)."""

    def cd(self, Re):
        """The drag coefficient ``C_D(Re)`` (infinite at Re = 0)."""
        Re = np.asarray(Re, dtype=float)
        with np.errstate(divide="ignore"):
            return self.cd_re(Re) / Re

    def beta(self, slip_speed, r, rho_f: float, mu: float, dim: int, alpha=None):
        Re, r = _reynolds(slip_speed, r, rho_f, mu)
        # 1/2 rho A C_D |w| = A mu / (2 d) * (C_D Re)
        return reference_area(r, dim) * mu / (4.0 * r) * self.cd_re(Re)


@dataclass(frozen=True)
class Stokes(SingleParticleLaw):
    """Stokes (1851): ``C_D = 24/Re``, ``beta = 3 pi mu d`` for a sphere at any slip: the
    creeping-flow limit (Re << 1), and the drag of the analytic solutions with added
    mass and history force (docs/method.md section 4)."""

    name: ClassVar[str] = "stokes"

    def cd_re(self, Re):
        return np.full_like(np.asarray(Re, dtype=float), 24.0)


@dataclass(frozen=True)
class SchillerNaumann(SingleParticleLaw):
    """Schiller-Naumann: ``C_D = 24/Re (1 + 0.15 Re^0.687)`` for Re < 1000, 0.44 above
    (Newton's regime). Zero-slip limit: Stokes, ``beta = 3 pi mu d`` for a sphere.

    L. Schiller, A. Naumann, "Über die grundlegenden Berechnungen bei der
    Schwerkraftaufbereitung", Z. Ver. Dtsch. Ing. 77 (1933) 318-320."""

    name: ClassVar[str] = "schiller-naumann"

    def cd_re(self, Re):
        Re = np.asarray(Re, dtype=float)
        return np.where(Re < 1000.0, 24.0 * (1.0 + 0.15 * Re**0.687), 0.44 * Re)


@dataclass(frozen=True)
class Dallavalle(SingleParticleLaw):
    """Dallavalle: ``C_D = (0.63 + 4.8 / sqrt(Re))^2``, all Re. Zero-slip limit:
    ``C_D Re -> 4.8^2 = 23.04`` (4 % below Stokes' 24).

    J. M. Dallavalle, "Micromeritics: the technology of fine particles", 2nd ed.,
    Pitman, New York (1948)."""

    name: ClassVar[str] = "dallavalle"

    def cd_re(self, Re):
        Re = np.asarray(Re, dtype=float)
        return (0.63 * np.sqrt(Re) + 4.8) ** 2


@dataclass(frozen=True)
class DiFelice(DragLaw):
    """Di Felice: the force on one particle in a suspension of void fraction alpha,
    ``f = 1/2 C_D rho_f A |w| w alpha^(2 - xi)``, the Dallavalle ``C_D`` at
    ``Re = alpha rho_f |w| d / mu``, ``xi = 3.7 - 0.65 exp(-(1.5 - log10 Re)^2 / 2)``.
    So ``beta = A mu / (4 r) (C_D Re) alpha^(1 - xi)``; at zero slip ``xi -> 3.7`` and
    ``beta -> A mu / (4 r) 23.04 alpha^-2.7``. ``A`` as for the single-particle laws
    (``reference_area``).

    R. Di Felice, "The voidage function for fluid-particle interaction systems",
    Int. J. Multiphase Flow 20 (1994) 153-159."""

    name: ClassVar[str] = "di-felice"
    dense: ClassVar[bool] = True

    def exponent(self, a, lg):
        """``xi`` of the voidage function ``alpha^-xi`` at void fraction ``a`` and
        ``lg = log10 Re``."""
        return 3.7 - 0.65 * np.exp(-((1.5 - lg) ** 2) / 2)

    def beta(self, slip_speed, r, rho_f: float, mu: float, dim: int, alpha=None):
        a, Re, r = self._dense_reynolds(alpha, slip_speed, r, rho_f, mu)
        # log10 of 0 is -inf; at 1e-300 the exponential is already 0
        lg = np.log10(np.maximum(Re, 1e-300))
        xi = self.exponent(a, lg)
        # 1/2 rho A C_D |w| = A mu / (2 d alpha) * (C_D Re)
        return reference_area(r, dim) * mu / (4.0 * r) * Dallavalle().cd_re(Re) * a ** (1.0 - xi)


@dataclass(frozen=True)
class Gidaspow(DragLaw):
    """Gidaspow: Ergun below alpha = 0.8, Wen-Yu at and above, as the momentum
    exchange per unit volume of suspension (kg/m^3/s)

    * Ergun: ``beta_V = 150 (1 - alpha)^2 mu / (alpha d^2) + 1.75 (1 - alpha) rho_f |w| / d``;
    * Wen-Yu: ``beta_V = 3/4 C_D alpha (1 - alpha) rho_f |w| / d alpha^-2.65`` with
      ``C_D = 24 / (alpha Re_s) (1 + 0.15 (alpha Re_s)^0.687)`` for ``alpha Re_s < 1000``,
      0.44 above (the Schiller-Naumann law at ``alpha Re_s``), ``Re_s = rho_f |w| d / mu``.

    The force on one particle is ``f = beta_V V_p / (1 - alpha) w``, so per particle
    ``beta = beta_V V_p / (1 - alpha)`` (``V_p``: ``particle_volume``). Finite at zero
    slip: ``V_p 150 (1 - alpha) mu / (alpha d^2)`` (Ergun), ``18 mu V_p / d^2 alpha^-2.65``
    (Wen-Yu).

    D. Gidaspow, "Multiphase Flow and Fluidization: Continuum and Kinetic Theory
    Descriptions", Academic Press, Boston (1994)."""

    name: ClassVar[str] = "gidaspow"
    dense: ClassVar[bool] = True

    def beta(self, slip_speed, r, rho_f: float, mu: float, dim: int, alpha=None):
        a = self._alpha(alpha)
        Re_s, r = _reynolds(slip_speed, r, rho_f, mu)
        d = 2.0 * r
        vp = particle_volume(r, dim)
        speed = np.asarray(slip_speed, dtype=float)
        # beta_V / (1 - alpha), written so that neither divides by |w| or Re
        ergun = 150.0 * (1.0 - a) * mu / (a * d**2) + 1.75 * rho_f * speed / d
        wen_yu = 0.75 * mu / d**2 * SchillerNaumann().cd_re(a * Re_s) * a**-2.65
        return vp * np.where(a < 0.8, ergun, wen_yu)


@dataclass(frozen=True)
class KochHill(DragLaw):
    """Koch-Hill, in the form of CFDEMcoupling's ``KochHillDrag`` (its model A) and of
    Lethe's ``kochhill``: with ``phi = 1 - alpha`` and ``Re = alpha rho_f |w| d / mu`` (the
    superficial slip, the diameter),

    * per unit volume ``beta_V = 18 mu alpha^2 phi / d^2 (F_0 + 1/2 F_3 Re)``, per particle
      ``beta = beta_V V_p / phi = 18 mu alpha^2 V_p / d^2 (F_0 + 1/2 F_3 Re)``, that is
      ``3 pi mu d alpha^2 (F_0 + 1/2 F_3 Re)`` for a sphere (``V_p``: ``particle_volume``);
    * ``F_0 = (1 + 3 sqrt(phi/2) + 135/64 phi ln(phi) + 16.14 phi)
      / (1 + 0.681 phi - 8.48 phi^2 + 8.16 phi^3)`` for ``phi < 0.4``,
      ``F_0 = 10 phi / alpha^3`` (Carman-Kozeny) for ``phi >= 0.4``; the two do not meet:
      ``F_0`` jumps by +1.04 % (18.328 to 18.519) at ``phi = 0.4``, as in CFDEMcoupling and Lethe;
    * ``F_3 = 0.0673 + 0.212 phi + 0.0232 / alpha^5``.

    Reynolds number: Koch & Hill's ``F_0 + F_3 Re_KH`` uses the radius,
    ``Re_KH = alpha rho_f |w| (d/2) / mu = Re / 2``, whence the 1/2 (CFDEMcoupling's note,
    after van Buijtenen et al. 2011; Lethe the same).

    Limits: zero slip ``beta = 18 mu alpha^2 V_p F_0 / d^2``, and for ``phi >= 0.4`` a fixed
    bed's pressure gradient ``n beta w / alpha`` is then Carman-Kozeny's
    ``180 mu phi^2 U / (alpha^3 d^2)`` (``U = alpha w``), 1.2 times Ergun's viscous term.
    ``alpha -> 1``: ``F_0 -> 1``, Stokes drag at zero slip, but ``F_3 -> 0.0905``, so
    ``beta -> 3 pi mu d (1 + 0.045 Re)``, not an isolated sphere's drag at finite Re.

    Range: fitted to lattice-Boltzmann drag in random arrays of spheres (Hill, Koch & Ladd
    2001), solid fractions up to about 0.6; ``F_0 + F_3 Re_KH`` is their moderate-Re form
    (Re_KH of order 1 to 100), applied at every Re here as in CFDEMcoupling and Lethe.

    Where the references disagree (followed: CFDEMcoupling, whose code Lethe's matches):
    MFiX's ``DRAG_KOCH_HILL`` (Benyahia et al. 2006) is the full Hill-Koch-Ladd law,
    ``F_0 + F_1 Re_KH^2`` below a transition Re and ``F_2 + F_3 Re_KH`` above, blends the
    two ``F_0`` branches below ``phi = 0.4`` (no jump), has 17.14 in place of 16.14 in
    ``F_0`` and ``F_3 = 0.9351 phi + 0.03667`` for ``phi < 0.0953``. Lethe's documentation
    table prints 8.14 for 8.16 and drops ``d`` from Re; its code has 8.16 and ``d``.
    CFDEMcoupling's model B divides beta by alpha (the total force).

    D. L. Koch, R. J. Hill, "Inertial effects in suspension and porous-media flows",
    Annu. Rev. Fluid Mech. 33 (2001) 619-647. R. J. Hill, D. L. Koch, A. J. C. Ladd,
    "Moderate-Reynolds-number flows in ordered and random arrays of spheres", J. Fluid
    Mech. 448 (2001) 243-278. S. Benyahia, M. Syamlal, T. J. O'Brien, "Extension of
    Hill-Koch-Ladd drag correlation over all ranges of Reynolds number and solids volume
    fraction", Powder Technol. 162 (2006) 166-174. M. S. van Buijtenen et al., Chem. Eng.
    Sci. 66 (2011) 2368-2376."""

    name: ClassVar[str] = "koch-hill"
    dense: ClassVar[bool] = True

    def beta(self, slip_speed, r, rho_f: float, mu: float, dim: int, alpha=None):
        a, Re, r = self._dense_reynolds(alpha, slip_speed, r, rho_f, mu)
        phi = 1.0 - a
        num = 1.0 + 3.0 * np.sqrt(phi / 2) + 135.0 / 64.0 * phi * np.log(phi) + 16.14 * phi
        f0_dilute = num / (1.0 + 0.681 * phi - 8.48 * phi**2 + 8.16 * phi**3)
        f0 = np.where(phi < 0.4, f0_dilute, 10.0 * phi / a**3)
        f3 = 0.0673 + 0.212 * phi + 0.0232 / a**5
        d = 2.0 * r
        return 18.0 * mu * a**2 * particle_volume(r, dim) / d**2 * (f0 + 0.5 * f3 * Re)


@dataclass(frozen=True)
class Beetstra(DragLaw):
    """Beetstra, van der Hoef & Kuipers: with ``phi = 1 - alpha`` and
    ``Re = alpha rho_f |w| d / mu`` (superficial slip, diameter), the force on one particle,
    pressure-gradient force excluded, is ``f = 18 mu alpha V_p / d^2 F(phi, Re) w``, that is
    ``3 pi mu d alpha F w`` for a sphere (the Stokes drag at the superficial slip
    ``alpha w`` times ``F``), so ``beta = 18 mu alpha V_p F / d^2``, with

    * ``F = F_0 + F_1``, ``F_0 = 10 phi / alpha^2 + alpha^2 (1 + 1.5 sqrt(phi))``,
    * ``F_1 = 0.413 Re / (24 alpha^2) (1/alpha + 3 phi alpha + 8.4 Re^-0.343)
      / (1 + 10^(3 phi) Re^(-(1 + 4 phi)/2))``,

    ``F_1`` evaluated with numerator and denominator multiplied by ``Re^(1/2 + 2 phi)``
    so that no power of Re is negative (``F_1 -> 0`` at zero slip, no division by zero).

    Limits: zero slip ``beta = 18 mu alpha V_p F_0 / d^2``, the Stokes-flow permeability of
    van der Hoef et al. (2005): a fixed bed's pressure gradient ``n beta w / alpha`` is
    ``18 mu phi U F_0 / (alpha d^2)`` (``U = alpha w``), Carman-Kozeny
    (``10 phi / alpha^2``) plus ``alpha^2 (1 + 1.5 sqrt(phi))``. ``phi -> 0``: ``F -> 1 +
    0.413 Re / 24 (1 + 8.4 Re^-0.343) / (1 + Re^-1/2)``, the paper's isolated sphere, which
    is Stokes' drag at zero slip.

    Range: fitted to lattice-Boltzmann simulations of random monodisperse arrays,
    ``0.1 <= phi <= 0.6`` and ``Re <= 1000``, within about 10 % of the data.

    Normalization: CFDEMcoupling(-PFM)'s ``BeetstraDrag`` (``3 pi mu d alpha F``, model A),
    MFiX's ``DRAG_BVK`` (``beta_V = 18 mu alpha phi F / d^2``, "a factor alpha" apart from
    its Koch-Hill ``18 mu alpha^2 phi / d^2``) and OpenFOAM's ``Beetstra``
    (``C_D Re = 24 alpha F``, Re times alpha) agree on it, on ``Re`` and on ``F``, and so
    does Lethe's code; this is what is followed. They disagree with PhasicFlowPlus, whose
    ``Beetstra`` has ``Re^(-0.5 + 2 phi)`` for ``Re^(-(1 + 4 phi)/2)`` in ``F_1`` (not
    followed), and with Lethe's documentation table (1.15 for 1.5, a bracket moved).

    R. Beetstra, M. A. van der Hoef, J. A. M. Kuipers, "Drag force of intermediate
    Reynolds number flow past mono- and bidisperse arrays of spheres", AIChE J. 53 (2007)
    489-501. M. A. van der Hoef, R. Beetstra, J. A. M. Kuipers, J. Fluid Mech. 528 (2005)
    233-254."""

    name: ClassVar[str] = "beetstra"
    dense: ClassVar[bool] = True

    def beta(self, slip_speed, r, rho_f: float, mu: float, dim: int, alpha=None):
        a, Re, r = self._dense_reynolds(alpha, slip_speed, r, rho_f, mu)
        phi = 1.0 - a
        f0 = 10.0 * phi / a**2 + a**2 * (1.0 + 1.5 * np.sqrt(phi))
        # F_1 times Re^(1/2 + 2 phi) over and under: every power of Re positive
        q = 0.5 + 2.0 * phi
        f1 = (
            0.413
            / (24.0 * a**2)
            * (Re ** (1.0 + q) * (1.0 / a + 3.0 * phi * a) + 8.4 * Re ** (0.657 + q))
            / (Re**q + 10.0 ** (3.0 * phi))
        )
        d = 2.0 * r
        return 18.0 * mu * a * particle_volume(r, dim) / d**2 * (f0 + f1)


@dataclass(frozen=True)
class Rong(DiFelice):
    """Rong, Dong & Yu: Di Felice's form with a porosity-dependent exponent, the force on
    one particle ``f = 1/2 C_D rho_f A |w| w alpha^(2 - chi)``, the Dallavalle ``C_D`` at
    ``Re = alpha rho_f |w| d / mu`` (superficial slip, diameter, as Di Felice), and

        ``chi = 2.65 (alpha + 1) - (5.3 - 3.5 alpha) alpha^2 exp(-(1.5 - log10 Re)^2 / 2)``

    (the paper's beta). So ``beta = A mu / (4 r) (C_D Re) alpha^(1 - chi)`` (``A``:
    ``reference_area``); at zero slip ``chi -> 2.65 (alpha + 1)`` and
    ``beta -> A mu / (4 r) 23.04 alpha^(1 - 2.65 (alpha + 1))``; ``alpha -> 1``: the
    Dallavalle law.

    Range: fitted to lattice-Boltzmann simulations of flow through DEM-generated packed
    beds of uniform spheres over a wide porosity range (about 0.4 to 0.9) and Re up to
    about 1000; the paper itself was not at hand, this range is as the correlation is
    usually quoted.

    Checked against Lethe's ``rong`` (code and documentation: the same chi, Dallavalle
    ``C_D``, Re with the void fraction) and PhasicFlowPlus's ``Rong`` (the same chi and
    ``C_D``): no disagreement found.

    L. W. Rong, K. J. Dong, A. B. Yu, "Lattice-Boltzmann simulation of fluid flow through
    packed beds of uniform spheres: Effect of porosity", Chem. Eng. Sci. 99 (2013) 44-58."""

    name: ClassVar[str] = "rong"

    def exponent(self, a, lg):
        """Rong's ``chi`` in place of Di Felice's ``xi``."""
        return 2.65 * (a + 1.0) - (5.3 - 3.5 * a) * a**2 * np.exp(-((1.5 - lg) ** 2) / 2)


LAWS: dict[str, DragLaw] = {
    law.name: law
    for law in (
        Stokes(),
        SchillerNaumann(),
        Dallavalle(),
        DiFelice(),
        Gidaspow(),
        KochHill(),
        Beetstra(),
        Rong(),
    )
}


def ergun_coefficients(eps, d, mu, rho) -> tuple[float, float]:
    """Ergun's (1952) fixed-bed pressure gradient ``dp/L = a U + b U^2`` at the
    superficial velocity U, for spheres of diameter ``d`` at porosity ``eps``:
    ``a = 150 mu (1 - eps)^2 / (eps^3 d^2)`` (viscous), ``b = 1.75 rho (1 - eps) /
    (eps^3 d)`` (inertial). Returns (a, b)."""
    return (
        150 * mu * (1 - eps) ** 2 / (eps**3 * d**2),
        1.75 * rho * (1 - eps) / (eps**3 * d),
    )


def void_fraction_3d(alpha_2d):
    """The 3D void fraction for a 2D one (disks), after Hoomans et al. (1996):

        ``eps_3D = 1 - (2 / sqrt(pi sqrt(3))) (1 - eps_2D)^(3/2)``

    It maps the densest packings onto each other: hexagonal disks (solid area fraction
    ``pi / (2 sqrt 3) = 0.9069``, void 0.0931) onto the densest sphere packing (solid
    ``pi / (3 sqrt 2) = 0.7405``, void 0.2595), and a random disk packing (solid 0.82)
    onto a random sphere packing (solid 0.637). Closures written for spheres (the dense
    laws here) should see this, not the 2D void fraction, in 2D. Vectorized; a
    ValueError for values outside [0, 1] (or NaN). ``eps_2D = 0`` gives 0.143, not 0:
    the map is meant for packings, not for fully covered area.

    B. P. B. Hoomans, J. A. M. Kuipers, W. J. Briels, W. P. M. van Swaaij, "Discrete
    particle simulation of bubble and slug formation in a two-dimensional gas-fluidised
    bed: a hard-sphere approach", Chem. Eng. Sci. 51 (1996) 99-118."""
    e = np.asarray(alpha_2d, dtype=float)
    bad = ~((e >= 0.0) & (e <= 1.0))  # NaN is bad too
    if bad.any():
        raise ValueError(
            f"a 2D void fraction must lie in [0, 1], got {float(e[bad].flat[0])!r} "
            f"({int(bad.sum())} of {e.size} values outside)"
        )
    return 1.0 - 2.0 / np.sqrt(np.pi * np.sqrt(3.0)) * (1.0 - e) ** 1.5


def get_law(name: str) -> DragLaw:
    """The drag law called ``name`` (a key of ``LAWS``)."""
    try:
        return LAWS[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown drag law {name!r}: choose one of {sorted(LAWS)}") from None


def check_law(name: str, allow_dense: bool = True) -> None:
    """Raise a ValueError if ``name`` is not a drag law, or, with ``allow_dense=False``
    (a caller that has no void fraction to give), if it is a dense closure."""
    law = get_law(name)
    if law.dense and not allow_dense:
        single = sorted(k for k, v in LAWS.items() if not v.dense)
        raise ValueError(
            f"drag law {name!r} is a dense closure and needs the void fraction alpha, "
            f"which is not available here: choose one of {single}"
        )


def drag_coefficient(speed, r, rho_f: float, mu: float, dim: int, law: str, alpha=None):
    """``beta`` (kg/s; per unit depth in 2D) at the slip speeds ``|w|``, so that the
    drag on the particles is ``F = beta w``, ``w = u - v``; finite at zero slip."""
    return get_law(law).beta(speed, r, rho_f, mu, dim, alpha)


def drag_force(w, r, rho_f: float, mu: float, dim: int, law: str, alpha=None):
    """The drag ``F = beta(|w|) w`` on particles with slips ``w = u - v`` (N, k)."""
    return get_law(law).force(w, r, rho_f, mu, dim, alpha)


# ------------------------------------------------------------ a single particle
def _mass_volume(d, rho_p, dim):
    vol = float(particle_volume(d / 2, dim))
    return rho_p * vol, vol


def terminal_velocity(d, rho_p, rho_f, mu, dim, law=CouplingParameters.drag_law) -> float:
    """Root of ``(m - rho_f V) g = beta(v) v`` (bisection), m/s."""
    m, vol = _mass_volume(d, rho_p, dim)
    w = (m - rho_f * vol) * G
    if w <= 0:
        raise ValueError("the particle must be heavier than the liquid it displaces")
    lo, hi = 0.0, 1.0
    while drag_coefficient(hi, d / 2, rho_f, mu, dim, law) * hi < w:
        hi *= 2
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if drag_coefficient(mid, d / 2, rho_f, mu, dim, law) * mid < w:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def drag_law_ode(t, d, rho_p, rho_f, mu, dim, law=CouplingParameters.drag_law, substeps=200):
    """Settling speed v(t) (positive downwards) of the ODE at the times ``t`` (from rest)."""
    m, vol = _mass_volume(d, rho_p, dim)
    w = (m - rho_f * vol) * G

    def acc(v):
        return (w - drag_coefficient(abs(v), d / 2, rho_f, mu, dim, law) * v) / m

    out = np.zeros(len(t))
    v, t0 = 0.0, 0.0
    for k, t1 in enumerate(t):
        h = (t1 - t0) / substeps
        for _ in range(substeps if t1 > t0 else 0):
            k1 = acc(v)
            k2 = acc(v + 0.5 * h * k1)
            k3 = acc(v + 0.5 * h * k2)
            k4 = acc(v + h * k3)
            v += h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out[k], t0 = v, t1
    return out
