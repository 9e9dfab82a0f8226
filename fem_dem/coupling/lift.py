"""Lift forces on unresolved particles (docs/method.md section 4, "Lift forces"): one
unit per force, each a function of the particles' slip, the fluid's vorticity at their centres and
their spin, named in ``LIFT_FORCES`` (the case key ``coupling.forces``).

With ``w = u - v`` the slip (fluid minus particle velocity), ``omega_f = curl u`` the
fluid's vorticity at the particle, ``omega_p`` its angular velocity, ``d`` its diameter:

* ``"saffman_mei"``, the shear lift: Saffman (1965, 1968) with Mei's (1992) correction
  for finite Reynolds numbers, in the form OpenFOAM and Crowe et al. (2012) give::

      F = 1.615 d^2 sqrt(rho mu / |omega_f|) f(Re_p, Re_s) (w x omega_f)

      f = (1 - 0.3314 b^1/2) exp(-Re_p / 10) + 0.3314 b^1/2     Re_p <= 40
      f = 0.0524 (b Re_p)^1/2                                  Re_p > 40

  with ``Re_p = rho d |w| / mu``, ``Re_s = rho d^2 |omega_f| / mu`` and ``b = Re_s /
  (2 Re_p)``. At ``Re_p -> 0``, ``f = 1``: Saffman's ``1.615 mu d |w| Re_s^1/2``, his
  asymptotic result for ``Re_p << Re_s^1/2 << 1``; Mei fitted ``f`` to the numerical
  results of Dandy & Dwyer (1990) for ``0.1 <= Re_p <= 100``.
* ``"magnus"``, the rotational lift: Oesterle & Dinh (1998), valid for ``Re_p < 140``::

      F = (pi / 8) d^2 rho C_LR |w| (Omega x w) / |Omega|,    Omega = omega_f / 2 - omega_p

      C_LR = 0.45 + (Re_r / Re_p - 0.45) exp(-0.05684 Re_r^0.4 Re_p^0.3)

  with ``Re_r = rho d^2 |Omega| / mu``. At small Reynolds numbers ``C_LR -> Re_r /
  Re_p`` and ``F -> pi r^3 rho Omega x w``: Rubinow & Keller's (1961) force on a sphere
  spinning at ``-Omega`` relative to the fluid's rotation.

In 2D (disks standing for beads spread over the depth, ``fem_dem.coupling.drag``) the
force per unit depth is the sphere's times ``3 / (4 r)`` (its beads per unit depth), so
the force per unit particle volume is the sphere's, as for the drag; the vorticity and
the spin are along z.

Each unit takes arrays: ``slip`` (N, 3), ``vorticity`` (N, 3), ``spin`` (N, 3), ``d``
(N,), and the fluid's ``rho`` and ``mu``; it returns the force on each sphere (N, 3).
Zero slip or zero vorticity (relative rotation) gives zero force, not NaN."""

from __future__ import annotations

import numpy as np

from fem_dem.coupling.drag import spheres_per_unit_depth

__all__ = ["LIFT_FORCES", "lift_force", "magnus", "mei_correction", "saffman_mei"]


def mei_correction(re_p, re_s):
    """Mei's (1992) factor ``f(Re_p, Re_s)`` on Saffman's lift (module docstring)."""
    re_p, re_s = np.asarray(re_p, float), np.asarray(re_s, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        b = np.where(re_p > 0, 0.5 * re_s / re_p, 0.0)
    a = 0.3314 * np.sqrt(b)
    low = (1.0 - a) * np.exp(-0.1 * re_p) + a
    return np.where(re_p <= 40.0, low, 0.0524 * np.sqrt(b * re_p))


def saffman_mei(slip, vorticity, spin, d, rho: float, mu: float):
    """The shear lift on each sphere (N, 3) (module docstring). ``spin`` is not used."""
    slip, vort, d = np.asarray(slip, float), np.asarray(vorticity, float), np.asarray(d, float)
    w = np.linalg.norm(slip, axis=1)
    om = np.linalg.norm(vort, axis=1)
    re_p, re_s = rho * d * w / mu, rho * d**2 * om / mu
    with np.errstate(divide="ignore", invalid="ignore"):
        c = np.where(om > 0, 1.615 * d**2 * np.sqrt(rho * mu / om), 0.0)
    return (c * mei_correction(re_p, re_s))[:, None] * np.cross(slip, vort)


def rotational_lift_coefficient(re_p, re_r):
    """Oesterle & Dinh's (1998) ``C_LR(Re_p, Re_r)`` (module docstring); 0 where a
    Reynolds number is 0."""
    re_p, re_r = np.asarray(re_p, float), np.asarray(re_r, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        c = 0.45 + (re_r / re_p - 0.45) * np.exp(-0.05684 * re_r**0.4 * re_p**0.3)
    return np.where((re_p > 0) & (re_r > 0), c, 0.0)


def magnus(slip, vorticity, spin, d, rho: float, mu: float):
    """The rotational lift on each sphere (N, 3) (module docstring)."""
    slip, d = np.asarray(slip, float), np.asarray(d, float)
    rel = 0.5 * np.asarray(vorticity, float) - np.asarray(spin, float)
    w = np.linalg.norm(slip, axis=1)
    om = np.linalg.norm(rel, axis=1)
    re_p, re_r = rho * d * w / mu, rho * d**2 * om / mu
    c = rotational_lift_coefficient(re_p, re_r)
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = np.where(om > 0, np.pi / 8 * d**2 * rho * c * w / om, 0.0)
    return scale[:, None] * np.cross(rel, slip)


LIFT_FORCES = {"saffman_mei": saffman_mei, "magnus": magnus}


def lift_force(names, slip, vorticity, spin, r, rho: float, mu: float, dim: int):
    """The sum of the lift forces ``names`` (keys of ``LIFT_FORCES``) on each particle
    (N, 3): on a sphere of radius r in 3D, per unit depth on a disk in 2D (the sphere's
    times ``3 / (4 r)``). In 2D the slip is in the plane and the vorticity and the spin
    along z (their other components are ignored)."""
    slip, vort, spin = (np.array(a, float) for a in (slip, vorticity, spin))
    r = np.asarray(r, float)
    if dim == 2:
        slip[:, 2] = 0.0
        vort[:, :2] = 0.0
        spin[:, :2] = 0.0
    F = np.zeros_like(slip)
    for name in names:
        F += LIFT_FORCES[name](slip, vort, spin, 2.0 * r, rho, mu)
    if dim == 2:
        F *= spheres_per_unit_depth(r)[:, None]
        F[:, 2] = 0.0
    return F
