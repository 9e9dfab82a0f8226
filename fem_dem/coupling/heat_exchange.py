"""Heat exchange between particles and the liquid (docs/method.md section 4, "Heat
exchange"): Nusselt closures, the particles' lumped temperatures, and the heat that
goes into the liquid's energy equation (``fem_dem.fluid.heat``).

Each particle has one temperature ``T_p`` (lumped: valid while its Biot number
``Bi = h r / (3 k_p)`` stays below about 0.1; ``ParticleHeat.biot``), and exchanges
with the liquid at its centre::

    m c_p,p dT_p/dt = Q,      Q = h A (T_f(x_p) - T_p),      h = Nu k_f / d,  A = pi d^2

with the Nusselt number of a closure (``NUSSELT``), ``Re = rho_f |u - v| d / mu`` (VANS:
the superficial ``alpha Re``, as the drag closures) and ``Pr = c_p,f mu / k_f``:

* ``"ranz_marshall"`` (Ranz & Marshall 1952), a single sphere:
  ``Nu = 2 + 0.6 Re^1/2 Pr^1/3``;
* ``"gunn"`` (Gunn 1978), fixed and fluidized beds, void fraction ``alpha`` in 0.35-1:
  ``Nu = (7 - 10 alpha + 5 alpha^2)(1 + 0.7 Re^0.2 Pr^1/3)
  + (1.33 - 2.4 alpha + 1.2 alpha^2) Re^0.7 Pr^1/3``.

Over a step with ``T_f`` held, the lumped equation is integrated exactly,
``T_p' = T_f + (T_p - T_f) exp(-dt / tau_T)`` (``tau_T = m c_p,p / (h A)``): stable at
any step; the heat the particle took, ``m c_p,p (T_p' - T_p)``, is what the liquid
loses in the same step, as a point sink at the particle (``TemperatureSolver
.set_point_sources``, exactly the adjoint of the point value), so the energy of
particles and liquid together is kept to round-off.

In 2D the disks stand for beads over the depth (``fem_dem.coupling.drag``): mass, area
and heat per unit depth are the spheres' times ``3 / (4 r)``, so ``tau_T`` and the
particle's temperature are the sphere's."""

from __future__ import annotations

import numpy as np

from fem_dem.coupling.drag import spheres_per_unit_depth

__all__ = ["BIOT_LIMIT", "NUSSELT", "ParticleHeat", "biot_number", "gunn", "ranz_marshall"]


def ranz_marshall(re, pr, alpha=None):
    """``Nu = 2 + 0.6 Re^1/2 Pr^1/3`` (``alpha`` unused)."""
    return 2.0 + 0.6 * np.sqrt(np.asarray(re, float)) * np.cbrt(pr)


def gunn(re, pr, alpha):
    """Gunn's (1978) ``Nu(Re, Pr, alpha)`` (module docstring); ``alpha`` in (0, 1]."""
    re, a = np.asarray(re, float), np.asarray(alpha, float)
    if np.any(~((a > 0) & (a <= 1))):
        raise ValueError("the Gunn closure needs the void fraction alpha in (0, 1]")
    p3 = np.cbrt(pr)
    return (7 - 10 * a + 5 * a**2) * (1 + 0.7 * re**0.2 * p3) + (
        1.33 - 2.4 * a + 1.2 * a**2
    ) * re**0.7 * p3


NUSSELT = {"ranz_marshall": ranz_marshall, "gunn": gunn}
# the lumped particle temperature holds below this Biot number (``biot_number``)
BIOT_LIMIT = 0.1


def biot_number(h, r, k_p):
    """``Bi = h r / (3 k_p)``: the transfer coefficient ``h`` against the conduction of
    a sphere of radius ``r`` and conductivity ``k_p`` (its volume over its area, r / 3)."""
    return np.asarray(h, float) * r / (3.0 * k_p)


class ParticleHeat:
    """The particles' lumped temperatures, by particle id, and their exchange.

    Args:
        cp: the particles' specific heat (J/(kg K)).
        k: the particles' conductivity (W/(m K); for the Biot number).
        rho_f, mu, cp_f, k_f: the liquid's density, viscosity, specific heat and
            conductivity.
        closure: a key of ``NUSSELT``.
        T0: the temperature of a particle first seen (K).
    """

    def __init__(self, cp, k, rho_f, mu, cp_f, k_f, closure="ranz_marshall", T0=293.15):
        if closure not in NUSSELT:
            raise ValueError(f"unknown Nusselt closure {closure!r}: one of {sorted(NUSSELT)}")
        for name, v in (("cp", cp), ("k", k), ("rho_f", rho_f), ("mu", mu)):
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"ParticleHeat.{name} must be a positive number, got {v!r}")
        for name, v in (("cp_f", cp_f), ("k_f", k_f)):
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"ParticleHeat.{name} must be a positive number, got {v!r}")
        self.cp, self.k = float(cp), float(k)
        self.rho_f, self.mu, self.cp_f, self.k_f = float(rho_f), float(mu), float(cp_f), float(k_f)
        self.closure, self.T0 = closure, float(T0)
        self.ids = np.zeros(0, np.int64)
        self.T_by_id = np.zeros(0)

    # ------------------------------------------------------------------ temperatures
    def temperatures(self, state) -> np.ndarray:
        """Each particle's temperature (N,) (``T0`` for one not seen before)."""
        out = np.full(state.n, self.T0)
        if len(self.ids):
            pos = np.minimum(np.searchsorted(self.ids, state.id), len(self.ids) - 1)
            known = self.ids[pos] == state.id
            out[known] = self.T_by_id[pos[known]]
        return out

    def set_temperatures(self, state, T) -> None:
        """Set the particles' temperatures (N,) (the others are forgotten)."""
        order = np.argsort(state.id, kind="stable")
        self.ids = np.asarray(state.id, np.int64)[order]
        self.T_by_id = np.asarray(T, float)[order].copy()

    # ------------------------------------------------------------------ exchange
    def transfer_coefficient(self, state, slip_speed, alpha=None) -> np.ndarray:
        """``h = Nu k_f / d`` (W/(m^2 K)) of each particle: the closure at ``Re`` (times
        ``alpha`` if given) and the liquid's ``Pr``."""
        d = 2.0 * state.r
        re = self.rho_f * np.asarray(slip_speed, float) * d / self.mu
        if alpha is not None:
            re = re * alpha
        pr = self.cp_f * self.mu / self.k_f
        return NUSSELT[self.closure](re, pr, 1.0 if alpha is None else alpha) * self.k_f / d

    def coefficient(self, state, slip_speed, alpha=None) -> np.ndarray:
        """``h A`` (W/K) of each particle (per unit depth in 2D)."""
        hA = self.transfer_coefficient(state, slip_speed, alpha) * np.pi * (2.0 * state.r) ** 2
        return hA * spheres_per_unit_depth(state.r) if state.dim == 2 else hA

    def heat_capacity(self, state) -> np.ndarray:
        """``m c_p`` (J/K) of each particle (per unit depth in 2D: the disk's mass)."""
        return state.mass * self.cp

    def step(self, state, T_f, slip_speed, dt, alpha=None) -> np.ndarray:
        """Advance the temperatures over ``dt`` with the liquid's ``T_f`` (N,) at the
        particles held (exactly: the exponential); NaN ``T_f`` (outside the mesh): no
        exchange. Returns the heat each particle took (J/s over the step: ``m c_p
        (T_p' - T_p) / dt``), whose negative the liquid gets."""
        Tp = self.temperatures(state)
        inside = np.isfinite(T_f)
        hA = self.coefficient(state, slip_speed, alpha)
        C = self.heat_capacity(state)
        new = Tp.copy()
        decay = np.exp(-dt * hA[inside] / C[inside])
        new[inside] = T_f[inside] + (Tp[inside] - T_f[inside]) * decay
        self.set_temperatures(state, new)
        return C * (new - Tp) / dt

    def biot(self, state, slip_speed, alpha=None) -> np.ndarray:
        """``Bi = h r / (3 k_p)`` (the lumped model holds for Bi below about 0.1)."""
        return biot_number(self.transfer_coefficient(state, slip_speed, alpha), state.r, self.k)

    def state_dict(self) -> dict:
        return {"heat_ids": self.ids, "heat_T": self.T_by_id}

    def load_state_dict(self, d: dict) -> None:
        self.ids = np.asarray(d["heat_ids"], np.int64)
        self.T_by_id = np.asarray(d["heat_T"], float)
