"""Particle state (structure of arrays) and materials. Never imports dolfinx.

Positions and velocities are always stored with 3 components: in 2D the particles
are disks of unit depth in the plane z = 0 (z components stay zero, the angular
velocity has only a z component). All quantities in SI units.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Material", "PairTable", "ParticleState", "particle_volume", "rayleigh_time"]


def particle_volume(r, dim: int) -> np.ndarray:
    """Particle volume (m^3) of radius ``r`` (any shape): a sphere in 3D; in 2D a disk of
    unit depth, its area (m^2 x 1 m)."""
    if dim not in (2, 3):
        raise ValueError(f"dim must be 2 or 3, got {dim!r}")
    r = np.asarray(r, dtype=float)
    return 4.0 / 3.0 * np.pi * r**3 if dim == 3 else np.pi * r**2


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

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Raise ValueError/TypeError naming the first bad attribute and its range."""
        for name in ("E", "nu", "restitution", "friction", "rolling_friction"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float | np.integer | np.floating):
                raise TypeError(f"Material.{name} must be a number, got {v!r}")
            if not np.isfinite(v):
                raise ValueError(f"Material.{name} must be a finite number, got {v!r}")
        if not self.E > 0:
            raise ValueError(f"Material.E must be > 0 (Pa), got {self.E}")
        if not 0 <= self.nu < 0.5:
            raise ValueError(f"Material.nu must be in [0, 0.5), got {self.nu}")
        if not 0 < self.restitution <= 1:
            raise ValueError(f"Material.restitution must be in (0, 1], got {self.restitution}")
        for name in ("friction", "rolling_friction"):
            if getattr(self, name) < 0:
                raise ValueError(f"Material.{name} must be >= 0, got {getattr(self, name)}")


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
        for k, m in enumerate(mats):
            if not isinstance(m, Material):
                what = "wall_material" if k == len(mats) - 1 else f"materials[{k}]"
                raise TypeError(f"{what} must be a Material, got {type(m).__name__}: {m!r}")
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
                        raise ValueError(
                            f"pair override {(a, b)}: restitution must be in (0, 1], got {e!r}"
                        )
                    beta[i, j] = np.log(e) / np.sqrt(np.log(e) ** 2 + np.pi**2)
                for key, arr in (("friction", mu_f), ("rolling_friction", mu_r)):
                    if key in vals:
                        v = vals[key]
                        if not (np.isfinite(v) and v >= 0):
                            raise ValueError(
                                f"pair override {(a, b)}: {key} must be a finite number >= 0, "
                                f"got {v!r}"
                            )
                        arr[i, j] = v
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
        if isinstance(self.dim, bool) or self.dim not in (2, 3):
            raise ValueError(
                f"ParticleState.dim must be 2 (disks) or 3 (spheres), got {self.dim!r}"
            )
        self.dim = int(self.dim)
        r = _numbers(self.r, "r")
        if r.ndim != 1:
            raise ValueError(
                f"ParticleState.r (radii) must be a 1-D array (N,), got shape {r.shape}"
            )
        n = len(r)
        self.r = np.ascontiguousarray(r)
        _finite_positive(self.r, "r", "radius", "m")
        self.x = _as3(self.x, n, "x", self.dim)
        self.v = _as3(self.v, n, "v", self.dim)
        self.w = _as3(self.w, n, "w", self.dim)
        for name, what in (("x", "position"), ("v", "velocity"), ("w", "angular velocity")):
            a = getattr(self, name)
            bad = np.flatnonzero(~np.isfinite(a).all(axis=1))
            if len(bad):
                k = int(bad[0])
                raise ValueError(
                    f"ParticleState.{name}: particle {k} has a non-finite {what} "
                    f"{a[k].tolist()} ({len(bad)} particle(s) in all): give finite values"
                )
        self.rho = _per_particle(self.rho, n, "rho", np.float64)
        _finite_positive(self.rho, "rho", "density", "kg/m^3")
        t = _per_particle(self.type, n, "type", None)
        if t.size and (
            not np.issubdtype(t.dtype, np.number) or np.any(t != np.round(t)) or t.dtype == bool
        ):
            raise ValueError(
                f"ParticleState.type must hold integer material indices, got {t.tolist()[:5]}"
            )
        self.type = np.ascontiguousarray(t, dtype=np.int32)
        if np.any(self.type < 0):
            k = int(np.flatnonzero(self.type < 0)[0])
            raise ValueError(
                f"ParticleState.type: particle {k} has type {int(self.type[k])}; types are "
                "indices into the DEM's materials, from 0"
            )
        if self.dim == 2 and (np.any(self.x[:, 2] != 0) or np.any(self.v[:, 2] != 0)):
            raise ValueError("2D particles must have z = 0 and v_z = 0")
        if self.id is None:
            self.id = np.arange(n, dtype=np.int64)
        else:
            ids = np.asarray(self.id)
            if ids.shape != (n,) or (n and not np.issubdtype(ids.dtype, np.integer)):
                raise ValueError(
                    f"ParticleState.id must be N = {n} integers, got shape {ids.shape}, "
                    f"dtype {ids.dtype}"
                )
            if len(np.unique(ids)) != n:
                raise ValueError("ParticleState.id must be unique (one id per particle)")
            self.id = np.ascontiguousarray(ids, dtype=np.int64)
        for name in ("f_ext", "t_ext"):
            a = getattr(self, name)
            if a is None:
                setattr(self, name, np.zeros((n, 3)))
            else:
                a = np.asarray(a, dtype=np.float64)
                if a.shape != (n, 3):
                    raise ValueError(
                        f"ParticleState.{name} must have shape (N, 3) = ({n}, 3), got {a.shape}"
                    )
                setattr(self, name, np.ascontiguousarray(a))

    @property
    def n(self) -> int:
        return len(self.r)

    @property
    def volume(self) -> np.ndarray:
        """Particle volumes (m^3; m^2 x unit depth in 2D), shape (N,)."""
        return particle_volume(self.r, self.dim)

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


def _numbers(a, name):
    try:
        return np.asarray(a, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"ParticleState.{name} must be numbers, got {a!r}") from None


def _as3(a, n, name, dim=3):
    a = _numbers(a, name)
    cols = (2, 3) if dim == 2 else (3,)
    if a.ndim != 2 or a.shape[0] != n or a.shape[1] not in cols:
        want = "(N, 2) or (N, 3)" if dim == 2 else "(N, 3)"
        hint = (
            ": 2 components are for dim=2 (disks); pass dim=2, or give x, y and z"
            if dim == 3 and a.ndim == 2 and a.shape == (n, 2)
            else ""
        )
        raise ValueError(
            f"ParticleState.{name} must have shape {want} with N = {n} (the length of r), "
            f"got {a.shape}{hint}"
        )
    out = np.zeros((n, 3))
    out[:, : a.shape[1]] = a
    return out


def _per_particle(a, n, name, dtype):
    """A scalar (the same for all) or one value per particle, as a contiguous (n,) array."""
    arr = _numbers(a, name) if dtype is not None else np.asarray(a)
    if arr.ndim == 0 or arr.shape == (1,):
        arr = np.full(n, arr.reshape(-1)[0], dtype=arr.dtype)
    if arr.shape != (n,):
        raise ValueError(
            f"ParticleState.{name} must be a scalar or have shape (N,) = ({n},) (the length "
            f"of r), got shape {arr.shape}"
        )
    return np.ascontiguousarray(arr, dtype=dtype)


def _finite_positive(a, name, what, unit):
    bad = np.flatnonzero(~(np.isfinite(a) & (a > 0)))
    if len(bad):
        k = int(bad[0])
        raise ValueError(
            f"ParticleState.{name}: particle {k} has {what} {float(a[k])!r} {unit}; every "
            f"{what} must be a finite number > 0 ({len(bad)} bad value(s))"
        )


def rayleigh_time(r: float, rho: float, material: Material) -> float:
    """Rayleigh time ``pi r sqrt(rho/G) / (0.1631 nu + 0.8766)`` (s), G = E / (2 (1 + nu))."""
    G = material.E / (2 * (1 + material.nu))
    return np.pi * r * np.sqrt(rho / G) / (0.1631 * material.nu + 0.8766)
