"""Drag laws and dense-suspension closures (METHOD.md section 4), vectorized numpy.

Single-particle drag coefficients ``C_D(Re)``, ``Re = rho_f |v_r| d / mu``:

* Schiller-Naumann: ``24/Re (1 + 0.15 Re^0.687)`` for Re < 1000, 0.44 above;
* Dallavalle: ``(0.63 + 4.8 / sqrt(Re))^2``.

Dense closures as the force on one particle, slip ``w = u - v``:

* Di Felice: ``f = 1/2 C_D rho_f A |w| w alpha^(2 - xi)``, Dallavalle ``C_D`` at
  ``Re = alpha rho_f |w| d / mu``, ``xi = 3.7 - 0.65 exp(-(1.5 - log10 Re)^2 / 2)``;
* Gidaspow: Ergun below alpha = 0.8, Wen-Yu above, ``f = beta V / (1 - alpha) w``.

``drag_force`` gives the single-particle drag ``F_d = -1/2 rho_f A C_D |v_r| v_r`` with
``A = pi r^2`` for spheres. For 2D disks (unit depth) standing for beads spread
evenly over the depth (METHOD.md "2D equivalence"), the drag per unit depth is that
of the beads the disk's area holds: ``A = (pi r^2) / (4/3 pi r^3) * pi r^2 = 3 pi r / 4``,
so a disk and the sphere it stands for settle at the same speed.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "cd_dallavalle",
    "cd_schiller_naumann",
    "di_felice_force",
    "drag_coefficient",
    "drag_force",
    "gidaspow_beta",
    "reference_area",
]


def cd_schiller_naumann(Re):
    Re = np.asarray(Re, dtype=float)
    safe = np.maximum(Re, 1e-300)
    return np.where(Re < 1000.0, 24.0 / safe * (1.0 + 0.15 * safe**0.687), 0.44)


def cd_dallavalle(Re):
    Re = np.maximum(np.asarray(Re, dtype=float), 1e-300)
    return (0.63 + 4.8 / np.sqrt(Re)) ** 2


_LAWS = {"schiller-naumann": cd_schiller_naumann, "dallavalle": cd_dallavalle}

# C_D Re, finite at Re = 0 (so the drag coefficient beta is too)
_CD_RE = {
    "schiller-naumann": lambda Re: np.where(
        Re < 1000.0, 24.0 * (1.0 + 0.15 * Re**0.687), 0.44 * Re
    ),
    "dallavalle": lambda Re: (0.63 * np.sqrt(Re) + 4.8) ** 2,
}


def reference_area(r, dim: int):
    """Drag reference area (m^2; per unit depth in 2D, see the module docstring)."""
    r = np.asarray(r, dtype=float)
    return np.pi * r**2 if dim == 3 else 0.75 * np.pi * r


def check_law(law: str) -> None:
    if law not in _LAWS:
        raise ValueError(f"unknown drag law {law!r}: choose one of {sorted(_LAWS)}")


def drag_coefficient(speed, r, rho_f: float, mu: float, dim: int, law: str = "schiller-naumann"):
    """``beta = 1/2 rho_f A C_D(Re) |v_r|`` (kg/s; per unit depth in 2D), so that
    ``F_d = -beta v_r``; finite at zero slip (the Stokes value)."""
    check_law(law)
    r = np.asarray(r, dtype=float)
    Re = rho_f * np.asarray(speed, dtype=float) * 2.0 * r / mu
    # 1/2 rho A C_D |v| = A mu / (2 d) * (C_D Re)
    return reference_area(r, dim) * mu / (4.0 * r) * _CD_RE[law](Re)


def drag_force(v_rel, r, rho_f: float, mu: float, dim: int, law: str = "schiller-naumann"):
    """``F_d = -1/2 rho_f A C_D(Re) |v_r| v_r`` for slip velocities ``v_rel = v - u`` (N, k)."""
    v_rel = np.asarray(v_rel, dtype=float)
    speed = np.linalg.norm(v_rel, axis=1)
    return -drag_coefficient(speed, r, rho_f, mu, dim, law)[:, None] * v_rel


def di_felice_force(w, alpha, r, rho_f: float, mu: float):
    """Di Felice drag on spheres (N, 3) for slip ``w = u - v``, void fraction alpha (N,)."""
    w = np.asarray(w, dtype=float)
    alpha = np.asarray(alpha, dtype=float)
    sp = np.linalg.norm(w, axis=1)
    Re = np.maximum(alpha * rho_f * sp * 2 * np.asarray(r) / mu, 1e-300)
    xi = 3.7 - 0.65 * np.exp(-((1.5 - np.log10(Re)) ** 2) / 2)
    return (0.5 * cd_dallavalle(Re) * rho_f * np.pi * np.asarray(r) ** 2 * sp * alpha ** (2 - xi))[
        :, None
    ] * w


def gidaspow_beta(alpha, w_speed, d, rho_f: float, mu: float):
    """Gidaspow momentum-exchange coefficient per unit volume (kg/m^3/s)."""
    alpha = np.asarray(alpha, dtype=float)
    w_speed = np.asarray(w_speed, dtype=float)
    ergun = 150 * (1 - alpha) ** 2 * mu / (alpha * d**2) + 1.75 * (1 - alpha) * rho_f * w_speed / d
    Re_s = np.maximum(rho_f * w_speed * d / mu, 1e-300)
    cd = 24 / (alpha * Re_s) * (1 + 0.15 * (alpha * Re_s) ** 0.687)
    wen_yu = 0.75 * cd * alpha * (1 - alpha) * rho_f * w_speed / d * alpha**-2.65
    return np.where(alpha < 0.8, ergun, wen_yu)
