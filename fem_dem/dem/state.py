"""Particle state (structure of arrays) and materials. Never imports dolfinx.

Positions and velocities are always stored with 3 components: in 2D the particles
are disks of unit depth in the plane z = 0 (z components stay zero, the angular
velocity has only a z component). All quantities in SI units.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Material", "ParticleState", "PairTable", "rayleigh_time"]


@dataclass
class Material:
    """Contact material of a particle type (or of a wall).

    Attributes:
        E: Young's modulus (Pa).
        nu: Poisson's ratio.
        restitution: coefficient of normal restitution, in (0, 1].
        friction: Coulomb friction coefficient mu_f.
        rolling_friction: rolling-resistance coefficient mu_r (0 = off).
    """

    E: float = 1e7
    nu: float = 0.25
    restitution: float = 0.5
    friction: float = 0.3
    rolling_friction: float = 0.0

    def validate(self) -> None:
        if not self.E > 0:
            raise ValueError(f"Material.E must be > 0 (Pa), got {self.E}")
        if not 0 <= self.nu < 0.5:
            raise ValueError(f"Material.nu must be in [0, 0.5), got {self.nu}")
        if not 0 < self.restitution <= 1:
            raise ValueError(f"Material.restitution must be in (0, 1], got {self.restitution}")
        if self.friction < 0 or self.rolling_friction < 0:
            raise ValueError("Material friction coefficients must be >= 0")


@dataclass
class PairTable:
    """Per-pair contact parameters, (T+1) x (T+1) arrays; index T is the walls.

    ``E_star``, ``G_star`` (Pa), ``beta`` (from the restitution), ``mu_f``, ``mu_r``.
    Mixed pairs take the mean restitution and friction of the two materials (as
    LIGGGHTS does when a pair table is not given).
    """

    E_star: np.ndarray
    G_star: np.ndarray
    beta: np.ndarray
    mu_f: np.ndarray
    mu_r: np.ndarray

    @classmethod
    def build(cls, materials: list[Material], wall: Material, overrides: dict | None = None):
        """Pair table of the particle types and the walls (last index).

        Args:
            overrides: ``{(a, b): {"restitution": e, "friction": mu_f,
                "rolling_friction": mu_r}}`` for particle types a, b (b = "wall" for the
                walls): per-pair values that replace the means.
        """
        mats = [*materials, wall]
        n = len(mats)
        E_star, G_star, beta, mu_f, mu_r = (np.zeros((n, n)) for _ in range(5))
        for a, ma in enumerate(mats):
            ma.validate()
            for b, mb in enumerate(mats):
                E_star[a, b] = 1.0 / ((1 - ma.nu**2) / ma.E + (1 - mb.nu**2) / mb.E)
                G_star[a, b] = 1.0 / (
                    2 * (2 - ma.nu) * (1 + ma.nu) / ma.E + 2 * (2 - mb.nu) * (1 + mb.nu) / mb.E
                )
                e = 0.5 * (ma.restitution + mb.restitution)
                le = np.log(e)
                beta[a, b] = le / np.sqrt(le**2 + np.pi**2)
                mu_f[a, b] = 0.5 * (ma.friction + mb.friction)
                mu_r[a, b] = 0.5 * (ma.rolling_friction + mb.rolling_friction)
        for (a, b), vals in (overrides or {}).items():
            b = n - 1 if b == "wall" else b
            if not (0 <= a < n - 1 and 0 <= b < n):
                raise ValueError(f"pair override {(a, b)} names a type that does not exist")
            unknown = set(vals) - {"restitution", "friction", "rolling_friction"}
            if unknown:
                raise ValueError(f"pair override {(a, b)}: unknown keys {sorted(unknown)}")
            for i, j in ((a, b), (b, a)):
                if "restitution" in vals:
                    e = vals["restitution"]
                    if not 0 < e <= 1:
                        raise ValueError(f"pair override {(a, b)}: restitution must be in (0, 1]")
                    beta[i, j] = np.log(e) / np.sqrt(np.log(e) ** 2 + np.pi**2)
                if "friction" in vals:
                    mu_f[i, j] = vals["friction"]
                if "rolling_friction" in vals:
                    mu_r[i, j] = vals["rolling_friction"]
        return cls(E_star, G_star, beta, mu_f, mu_r)


@dataclass
class ParticleState:
    """Particles as arrays (N particles).

    Attributes:
        x: positions, shape (N, 3) (m); z = 0 in 2D.
        v: velocities, shape (N, 3) (m/s).
        w: angular velocities, shape (N, 3) (rad/s).
        r: radii, shape (N,) (m).
        rho: densities, shape (N,) (kg/m^3).
        type: material type index, shape (N,), int32.
        dim: 2 (disks of unit depth) or 3 (spheres).
        id: a stable particle id, shape (N,), int64 (kept when particles are removed).
        f_ext, t_ext: external force and torque held over sub-steps (N, 3): the fluid's.
    """

    x: np.ndarray
    v: np.ndarray
    w: np.ndarray
    r: np.ndarray
    rho: np.ndarray
    type: np.ndarray
    dim: int = 3
    id: np.ndarray = field(default=None)
    f_ext: np.ndarray = field(default=None)
    t_ext: np.ndarray = field(default=None)

    def __post_init__(self):
        if self.dim not in (2, 3):
            raise ValueError(f"dim must be 2 or 3, got {self.dim}")
        n = len(self.r)
        self.x = _as3(self.x, n, "x")
        self.v = _as3(self.v, n, "v")
        self.w = _as3(self.w, n, "w")
        self.r = np.ascontiguousarray(self.r, dtype=np.float64)
        self.rho = np.ascontiguousarray(np.broadcast_to(self.rho, (n,)), dtype=np.float64)
        self.type = np.ascontiguousarray(np.broadcast_to(self.type, (n,)), dtype=np.int32)
        if np.any(self.r <= 0):
            raise ValueError("particle radii must be > 0")
        if np.any(self.rho <= 0):
            raise ValueError("particle densities must be > 0")
        if self.dim == 2 and (np.any(self.x[:, 2] != 0) or np.any(self.v[:, 2] != 0)):
            raise ValueError("2D particles must have z = 0 and v_z = 0")
        if self.id is None:
            self.id = np.arange(n, dtype=np.int64)
        if self.f_ext is None:
            self.f_ext = np.zeros((n, 3))
        if self.t_ext is None:
            self.t_ext = np.zeros((n, 3))

    @property
    def n(self) -> int:
        return len(self.r)

    @property
    def volume(self) -> np.ndarray:
        """Particle volumes (m^3; m^2 x unit depth in 2D), shape (N,)."""
        return np.pi * self.r**2 if self.dim == 2 else 4.0 / 3.0 * np.pi * self.r**3

    @property
    def mass(self) -> np.ndarray:
        return self.rho * self.volume

    @property
    def inertia(self) -> np.ndarray:
        """Moments of inertia: m r^2 / 2 (disk), 2 m r^2 / 5 (sphere)."""
        return (0.5 if self.dim == 2 else 0.4) * self.mass * self.r**2

    def kinetic_energy(self) -> float:
        """Translational + rotational kinetic energy (J)."""
        return float(
            0.5 * np.sum(self.mass * np.sum(self.v**2, axis=1))
            + 0.5 * np.sum(self.inertia * np.sum(self.w**2, axis=1))
        )

    def momentum(self) -> np.ndarray:
        return np.sum(self.mass[:, None] * self.v, axis=0)


def _as3(a, n, name):
    a = np.asarray(a, dtype=np.float64)
    if a.ndim != 2 or a.shape[0] != n or a.shape[1] not in (2, 3):
        raise ValueError(f"{name} must have shape (N, 2) or (N, 3) with N = {n}, got {a.shape}")
    out = np.zeros((n, 3))
    out[:, : a.shape[1]] = a
    return out


def rayleigh_time(r: float, rho: float, material: Material) -> float:
    """Rayleigh time ``pi r sqrt(rho/G) / (0.1631 nu + 0.8766)`` (s), G = E / (2 (1 + nu))."""
    G = material.E / (2 * (1 + material.nu))
    return np.pi * r * np.sqrt(rho / G) / (0.1631 * material.nu + 0.8766)
