"""LAMMPS as the DEM engine, behind the numba ``DEM``'s face (``LammpsDEM``).

    dem = LammpsDEM(state, [Material(E=1e7, nu=0.25, restitution=0.5, friction=0.3)],
                    gravity=(0, 0, -9.81), dt=1e-5)
    dem.add_box((0, 0, 0), (0.1, 0.1, 0.1), open_top=True)
    dem.step(100)

LAMMPS (Debian 13's ``python3-lammps``, its GRANULAR package) integrates the particles
and computes their contacts, decomposed over the MPI ranks of ``comm`` (its
sub-domains). After each ``step`` the particles are gathered into ``self.state`` on
every rank, as the numba engine holds them, so the coupling reads the same arrays.

The contact law is the numba engine's soft Hertz-Mindlin (``fem_dem.dem.contacts``),
mapped pair by pair of types onto ``pair_style granular`` and, for the plane walls,
``fix wall/gran/region`` (one per wall and particle type):

    hertz k_n = 4/3 E*_ab, e_ab  damping coeff_restitution
    tangential mindlin k_t = 8 G*_ab, x_gamma_t = 2 sqrt(G*_ab / E*_ab), mu_f_ab
    rolling sds k_r, 0, mu_r_ab             (only where mu_r_ab > 0)

with E*, G*, the restitution e and the friction of ``PairTable`` (their mixing and
overrides as in the numba engine). This is exact for the normal force (LAMMPS'
``coeff_restitution`` damping is LIGGGHTS' ``-2 sqrt(5/6) beta sqrt(S_n m*)``), the
tangential stiffness, damping, Coulomb limit and history (rotated into the tangent
plane, truncated on sliding), and the torque lever arms (``r - delta/2`` for pairs,
``r`` at walls: ``contact_point=True``). What differs:

- the spin part of the contact points' relative velocity (LAMMPS weighs the spins by
  the radii, the numba engine by the lever arms ``r - delta/2``): O(delta/d);
- each ``step`` call starts with a force computation from the state at its start
  (LAMMPS' run set-up): with the histories held, only the damping terms see the
  full-step instead of the half-step velocities, once per call;
- rolling: LAMMPS' spring-dashpot-slider instead of the constant directional torque;
  the two give the same torque ``mu_r R* |F_n|`` once the rolling spring slides (after
  a rotation of about ``mu_r |F_n| / k_r``), ``k_r`` = ``ROLLING_STIFFNESS`` times the
  Hertz secant stiffness at an overlap of 1e-3 R*, with R* that of two spheres of the
  particles' mean radius when first known (of one at a wall), kept through restarts.

Not carried: non-smooth contacts, 2D disks (the numba engine's bead-row law), the added
mass of ``set_external`` and ``rotation=False`` with rolling resistance; each is refused
with the reason. Never imports dolfinx.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import time

import numpy as np

from fem_dem.dem.engine import DEM
from fem_dem.dem.neighbors import build_pairs

__all__ = ["LAMMPS_PACKAGE", "LammpsDEM", "LammpsUnavailable", "lammps_available"]

LAMMPS_PACKAGE = "python3-lammps"
# the rolling spring's stiffness as a fraction of the normal contact's secant stiffness
# at an overlap of 1e-3 R* (sds rolling; the torque's limit is what matches the numba law)
ROLLING_STIFFNESS = 1.0


class LammpsUnavailable(ImportError):
    """LAMMPS (its Python module with the GRANULAR package) is not installed."""


def _lammps_module():
    try:
        import lammps
    except ImportError as e:
        raise LammpsUnavailable(
            f"the LAMMPS DEM engine needs LAMMPS's Python module, which is not installed: "
            f"install the Debian 13 package {LAMMPS_PACKAGE} (tools/run has it in "
            f"tools/packages.txt), or use the numba engine (contacts.engine = 'numba')"
        ) from e
    return lammps


def lammps_available() -> bool:
    """Whether LAMMPS's Python module can be imported (without starting LAMMPS)."""
    try:
        _lammps_module()
    except LammpsUnavailable:
        return False
    return True


def _restitution(beta: float) -> float:
    """The restitution coefficient of the pair table's ``beta = ln e / sqrt(ln^2 e + pi^2)``."""
    if beta == 0.0:
        return 1.0
    return float(np.exp(np.pi * beta / np.sqrt(1.0 - beta * beta)))


class LammpsDEM(DEM):
    """The DEM of ``DEM`` (same arguments, walls, ``step``, ``set_external``, ``add``,
    ``remove``, ``state_dict``) computed by LAMMPS on the ranks of ``comm``.

    Args (beyond ``DEM``'s):
        comm: the mpi4py communicator LAMMPS runs on (default: COMM_WORLD); every rank
            of it makes the same calls.
        box: ``(lo, hi)`` (m), the region the particles move in; LAMMPS's box is
            shrink-wrapped around the particles but never smaller than it, and its
            sub-domains split it. Default: the particles' and the walls' extent.

    The module docstring says what maps exactly onto LAMMPS's laws and what does not.
    """

    engine = "lammps"

    def __init__(self, state, materials, wall_material=None, *, comm=None, box=None, **kw):
        lammps = _lammps_module()
        if kw.get("contact", "soft") != "soft":
            raise ValueError(
                "non-smooth contacts (contacts.model = 'nonsmooth') are the numba engine's "
                "only: use the numba engine, or soft contacts (hertz, linear) with LAMMPS"
            )
        if state.dim != 3:
            raise ValueError(
                "the LAMMPS engine runs 3D spheres only: 2D disks use the numba engine's "
                "bead-row contact law, which LAMMPS does not have (use the numba engine)"
            )
        if not kw.get("contact_point", True):
            raise ValueError(
                "the LAMMPS engine's torque lever arms are r - delta/2 (contact_point=True); "
                "contact_point=False is the numba engine's only"
            )
        super().__init__(state, materials, wall_material, **kw)
        if not self.rotation and np.any(self.table.mu_r > 0):
            raise ValueError(
                "rotation=False with rolling resistance: the LAMMPS engine's rolling spring "
                "needs the spins; set rolling_friction = 0 or use the numba engine"
            )
        if comm is None:
            from mpi4py import MPI

            comm = MPI.COMM_WORLD
        self.comm = comm
        self._box = box
        self._lammps = lammps
        self._tmp = None
        # the rolling spring's radius: the particles' mean radius when first known, kept
        # (through restarts too) so that the law does not move with the particles present
        self._rolling_R = float(state.r.mean()) if state.n else None
        self._start(None)

    # ------------------------------------------------------------- LAMMPS set-up
    def _start(self, restart: str | None) -> None:
        """A LAMMPS instance with this DEM's particles, laws, walls and fixes; from the
        restart file ``restart`` (``state_dict``) if given."""
        self.lmp = self._lammps.lammps(
            comm=self.comm, cmdargs=["-log", "none", "-screen", "none", "-nocite"]
        )
        L = self.lmp
        ntypes = len(self.materials)
        L.commands_list(
            ["units si", "atom_style sphere", "atom_modify map array", "dimension 3", "newton off"]
        )
        if restart is None:
            lo, hi = self._box_extent()
            L.commands_list(
                [
                    "boundary m m m",
                    "region box block "
                    + " ".join(f"{a:.17g} {b:.17g}" for a, b in zip(lo, hi, strict=True)),
                    f"create_box {ntypes} box",
                    *self._type_groups(),
                    "fix props all property/atom d2_fext 3 d2_text 3 ghost no",
                ]
            )
        else:
            L.commands_list(
                [
                    f"read_restart {restart}",
                    "fix props all property/atom d2_fext 3 d2_text 3 ghost no",
                ]
            )
        if not L.has_package("GRANULAR"):
            L.close()
            raise LammpsUnavailable(
                "this LAMMPS has no GRANULAR package (pair_style granular): install Debian "
                f"13's {LAMMPS_PACKAGE}, or use the numba engine"
            )
        L.commands_list(
            [
                "comm_modify vel yes",
                self._neighbor(),
                "neigh_modify delay 0 every 1 check yes",
                "pair_style granular",
                *self._pair_coeffs(),
                "fix ext all external pf/callback 1 1",
                f"fix integ all {'nve/sphere' if self.rotation else 'nve'}",
                f"timestep {self.dt:.17g}",
                "thermo_modify lost error",
            ]
        )
        L.set_fix_external_callback("ext", self._external_callback)
        g = float(np.linalg.norm(self.gravity))
        if g > 0:
            e = self.gravity / g
            L.command(f"fix grav all gravity {g:.17g} vector {e[0]:.17g} {e[1]:.17g} {e[2]:.17g}")
        self._walls_defined = 0
        self._define_walls()
        if restart is None and self.state.n:
            self._create(self.state, self.state.id)
        self._setup = True  # the next run sets up (forces from the state)

    def _neighbor(self) -> str:
        """LAMMPS's ``neighbor`` command: this DEM's skin (the default: 0.2 of the
        smallest diameter; until the first particle, 1 um)."""
        return f"neighbor {self.skin if self.skin > 0 else 1e-6:.17g} bin"

    def _box_extent(self):
        s = self.state
        if self._box is not None:
            lo, hi = (np.asarray(b, dtype=float).reshape(3) for b in self._box)
        else:
            pts = [s.x - s.r[:, None], s.x + s.r[:, None], self.wall_p] if s.n else [self.wall_p]
            pts = np.concatenate([np.zeros((0, 3)), *pts])
            if len(pts) == 0:
                pts = np.array([[-1.0, -1.0, -1.0], [1.0, 1.0, 1.0]])
            lo, hi = pts.min(axis=0), pts.max(axis=0)
        pad = np.maximum(1e-3 * (hi - lo).max(initial=0.0), 1e-9)
        pad = max(pad, 2.0 * float(s.r.max(initial=0.0)))
        return lo - pad, hi + pad

    def _law(self, a: int, b: int) -> str:
        """The ``pair_coeff``/``wall/gran`` arguments of the pair of table entries a, b."""
        t = self.table
        E, G = t.E_star[a, b], t.G_star[a, b]
        e = _restitution(t.beta[a, b])
        if self.model == 0:  # Hertz-Mindlin
            normal = f"hertz {4.0 / 3.0 * E:.17g} {e:.17g} damping coeff_restitution"
            tang = (
                f"tangential mindlin {8.0 * G:.17g} {2.0 * np.sqrt(G / E):.17g} {t.mu_f[a, b]:.17g}"
            )
        else:  # linear spring-dashpot, k_t = 2/7 k_n
            kn = float(self.kn_lin[a, b])
            normal = f"hooke {kn:.17g} {e:.17g} damping coeff_restitution"
            tang = (
                f"tangential linear_history {2.0 / 7.0 * kn:.17g} {np.sqrt(2.0 / 7.0):.17g} "
                f"{t.mu_f[a, b]:.17g}"
            )
        out = f"{normal} {tang}"
        if t.mu_r[a, b] > 0 and self._rolling_R is not None:
            # R* of two spheres of the mean radius (of one at a wall)
            Rs = self._rolling_R * (1.0 if b == len(self.materials) else 0.5)
            kr = ROLLING_STIFFNESS * 4.0 / 3.0 * E * np.sqrt(Rs * 1e-3 * Rs)
            out += f" rolling sds {kr:.17g} 0 {t.mu_r[a, b]:.17g}"
        return out

    def _type_groups(self) -> list[str]:
        """A group per particle type (the walls' fixes act on one type each)."""
        return [f"group type{a} type {a + 1}" for a in range(len(self.materials))]

    def _pair_coeffs(self) -> list[str]:
        n = len(self.materials)
        return [
            f"pair_coeff {a + 1} {b + 1} {self._law(a, b)}" for a in range(n) for b in range(a, n)
        ]

    def _define_walls(self) -> None:
        """``fix wall/gran/region`` for the walls not yet in LAMMPS: one per wall and type."""
        nw = len(self.materials)
        for q in range(self._walls_defined, len(self.wall_p)):
            p, nv = self.wall_p[q], self.wall_n[q]
            self.lmp.command(
                f"region wall{q} plane {p[0]:.17g} {p[1]:.17g} {p[2]:.17g} "
                f"{nv[0]:.17g} {nv[1]:.17g} {nv[2]:.17g} side in"
            )
            for a in range(nw):
                self.lmp.commands_list(
                    [
                        f"fix wall{q}_{a} type{a} wall/gran/region granular "
                        f"{self._law(a, nw)} region wall{q}",
                    ]
                )
        self._walls_defined = len(self.wall_p)
        self._setup = True

    def _append_wall(self, p, nvec) -> None:
        super()._append_wall(p, nvec)
        if hasattr(self, "lmp"):
            self._define_walls()

    # ------------------------------------------------------------- particles
    def _create(self, new, ids) -> None:
        """Create the particles of ``new`` (a ParticleState) with fem-dem ids ``ids`` in
        LAMMPS (ids + 1) on the rank whose sub-domain holds each."""
        L = self.lmp
        n = new.n
        L.create_atoms(
            n,
            (np.asarray(ids) + 1).tolist(),
            (np.asarray(new.type) + 1).tolist(),
            np.asarray(new.x, dtype=float).ravel().tolist(),
            v=np.asarray(new.v, dtype=float).ravel().tolist(),
            shrinkexceed=True,
        )
        L.commands_list(self._type_groups())  # groups are static: the new ones join
        self._index()
        lid = self._local_ids()
        rows = self._pos_of_id[lid]
        s = self.state
        L.numpy.extract_atom("radius")[: len(lid)] = s.r[rows]
        L.numpy.extract_atom("rmass")[: len(lid)] = s.mass[rows]
        L.numpy.extract_atom("omega")[: len(lid)] = s.w[rows]
        self._write_external()
        self._setup = True

    def _index(self) -> None:
        """``_pos_of_id``: the state's row of each fem-dem id (-1 where none)."""
        s = self.state
        top = max(int(s.id.max(initial=-1)) + 1, self._next_id)
        self._pos_of_id = np.full(top, -1, dtype=np.int64)
        self._pos_of_id[s.id] = np.arange(s.n)

    def _local_ids(self) -> np.ndarray:
        """The fem-dem ids of the particles this rank's LAMMPS owns."""
        nlocal = self.lmp.extract_global("nlocal")
        if nlocal == 0:
            return np.zeros(0, dtype=np.int64)
        return np.asarray(self.lmp.numpy.extract_atom("id")[:nlocal], dtype=np.int64) - 1

    def _write_external(self) -> None:
        """The held external force (with the buoyancy ``-rho_f V g``) and torque into the
        per-particle properties of the particles this rank owns (they move with them)."""
        lid = self._local_ids()
        if not len(lid):
            return
        s = self.state
        rows = self._pos_of_id[lid]
        f = s.f_ext[rows] - (self.fluid_density * s.volume[rows])[:, None] * self.gravity
        self.lmp.numpy.extract_atom("d2_fext")[: len(lid)] = f
        self.lmp.numpy.extract_atom("d2_text")[: len(lid)] = s.t_ext[rows] if self.rotation else 0.0

    def _external_callback(self, caller, ntimestep, nlocal, tag, x, fext) -> None:
        """LAMMPS's ``fix external``: each step's external force and torque."""
        if nlocal == 0:
            return
        L = self.lmp
        fext[:nlocal] = L.numpy.extract_atom("d2_fext")[:nlocal]
        L.numpy.extract_atom("torque")[:nlocal] += L.numpy.extract_atom("d2_text")[:nlocal]

    def _gather(self) -> None:
        """Every particle's position, velocity and spin from its owner into ``self.state``
        on every rank."""
        L = self.lmp
        lid = self._local_ids()
        nl = len(lid)
        if nl:
            x = L.numpy.extract_atom("x")[:nl]
            v = L.numpy.extract_atom("v")[:nl]
            w = L.numpy.extract_atom("omega")[:nl]
            local = np.hstack([lid[:, None].astype(float), x, v, w])
        else:
            local = np.zeros((0, 10))
        if self.comm.size > 1:
            parts = self.comm.allgather(local)
            local = np.concatenate(parts)
        s = self.state
        if len(local) != s.n:
            raise RuntimeError(
                f"LAMMPS holds {len(local)} particles, fem-dem {s.n}: a particle was lost "
                "(it left LAMMPS's box)"
            )
        rows = self._pos_of_id[local[:, 0].astype(np.int64)]
        s.x[rows] = local[:, 1:4]
        s.v[rows] = local[:, 4:7]
        s.w[rows] = local[:, 7:10]

    # the numba engine's diagnostics (touching contacts, largest overlap, the pairs of
    # neighbour_pairs), computed from the gathered state when first asked for after a
    # change (0.24 s at 1e5 particles: not on every call)
    @property
    def n_contacts(self) -> int:
        self._diagnose()
        return self._n_contacts

    @n_contacts.setter
    def n_contacts(self, value) -> None:
        self._n_contacts = value

    @property
    def max_overlap(self) -> float:
        self._diagnose()
        return self._max_overlap

    @max_overlap.setter
    def max_overlap(self, value) -> None:
        self._max_overlap = value

    def neighbour_pairs(self):
        self._diagnose()
        return super().neighbour_pairs()

    def coordination_number(self) -> float:
        self._diagnose()
        return super().coordination_number()

    def _diagnose(self) -> None:
        if getattr(self, "_stale", False):
            self._stale = False
            self._contact_diagnostics()

    def _contact_diagnostics(self) -> None:
        """Touching contacts and the largest overlap / diameter, from the gathered state
        (the numba engine's ``n_contacts``, ``max_overlap``); the pairs for
        ``neighbour_pairs``."""
        s = self.state
        t0 = time.perf_counter()
        self.pi, self.pj, self.keys = build_pairs(s.x, s.r, self.skin, s.dim)
        self.hist = np.zeros((len(self.pi), 3))
        self.f_pair = np.zeros((len(self.pi), 1))
        gap = np.linalg.norm(s.x[self.pj] - s.x[self.pi], axis=1) - s.r[self.pi] - s.r[self.pj]
        d = 2.0 * np.minimum(s.r[self.pi], s.r[self.pj])
        touch = gap < 0
        ov = float(np.max(-gap[touch] / d[touch], initial=0.0))
        nt = int(np.count_nonzero(touch))
        if len(self.wall_p):
            dist = np.einsum("iqk,qk->iq", s.x[:, None, :] - self.wall_p[None], self.wall_n)
            wov = s.r[:, None] - dist
            hit = wov > 0
            nt += int(np.count_nonzero(hit))
            if hit.any():
                ov = max(ov, float(np.max((wov / (2.0 * s.r[:, None]))[hit])))
        self._n_contacts, self._max_overlap = nt, ov
        self.x_ref = s.x.copy()
        self.timings.neighbors += time.perf_counter() - t0

    # ------------------------------------------------------------- stepping
    def step(self, n: int = 1) -> None:
        """Advance n time steps with the current external forces held fixed (LAMMPS
        ``run n``); the state is then gathered on every rank."""
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 0:
            raise ValueError(f"step takes a number of steps n >= 0 (an integer), got {n!r}")
        if n == 0:
            return
        t0 = time.perf_counter()
        if self.state.n == 0:
            self.t += n * self.dt
            self.timings.steps += n
            return
        self.lmp.command(f"run {int(n)} pre yes post no")
        self._setup = False
        self._gather()
        self.t += n * self.dt
        self.timings.steps += n
        self.timings.contacts += time.perf_counter() - t0
        self._stale = True  # the diagnostics when asked for

    def set_external(self, force, torque, added_mass=None) -> None:
        """As ``DEM.set_external``; ``added_mass`` is refused (the numba engine's only)."""
        if added_mass is not None and np.any(np.asarray(added_mass) != 0):
            raise ValueError(
                "the LAMMPS engine does not carry added mass (coupling.forces "
                "'virtual_mass' or 'basset'): use the numba engine for them"
            )
        s = self.state
        s.f_ext[:], s.t_ext[:] = self._external_arrays(force, torque)
        self._write_external()

    def set_fluid_density(self, rho_f: float) -> None:
        super().set_fluid_density(rho_f)
        self._write_external()

    def add(self, new):
        skin, first = self.skin, self._rolling_R is None
        ids = super().add(new)
        if len(ids):
            if first and np.any(self.table.mu_r > 0):
                # the rolling law waited for a radius: the walls' fixes take it from now on
                self._rolling_R = float(self.state.r.mean())
                self.lmp.commands_list(self._pair_coeffs())
                self._redefine_walls()
            elif first:
                self._rolling_R = float(self.state.r.mean())
            if self.skin != skin:  # the default skin follows the smallest diameter
                self.lmp.command(self._neighbor())
            self._create(new, ids)
            self._stale = True
        return ids

    def _redefine_walls(self) -> None:
        """The walls' fixes again with the current laws (their histories are empty: no
        particle touched a wall before the first was added)."""
        for q in range(self._walls_defined):
            for a in range(len(self.materials)):
                self.lmp.command(f"unfix wall{q}_{a}")
            self.lmp.command(f"region wall{q} delete")
        self._walls_defined = 0
        self._define_walls()

    def remove(self, mask) -> None:
        mask = np.asarray(mask, dtype=bool)
        if not mask.any():
            return
        gone = self.state.id[mask] + 1
        super().remove(mask)
        L = self.lmp
        for k in range(0, len(gone), 500):
            chunk = " ".join(str(int(i)) for i in gone[k : k + 500])
            L.command(f"group gone id {chunk}")
        L.commands_list(["delete_atoms group gone compress no", "group gone delete"])
        self._index()
        self._setup = True
        self._stale = True

    # ------------------------------------------------------------- restarts
    def state_dict(self) -> dict:
        """``DEM.state_dict``'s arrays and LAMMPS's restart file (the contact histories,
        pairs and walls) as bytes. Collective (every rank of ``comm``)."""
        out = super().state_dict()
        path = self._tmp_file()
        self.lmp.command(f"write_restart {path}")
        blob = None
        if self.comm.rank == 0:
            with open(path, "rb") as f:
                blob = np.frombuffer(f.read(), dtype=np.uint8)
        out["dem_lammps_restart"] = self.comm.bcast(blob, root=0)
        out["dem_engine"] = "lammps"
        out["dem_lammps_rolling_R"] = np.nan if self._rolling_R is None else self._rolling_R
        return out

    def load_state_dict(self, d: dict) -> None:
        """Continue from ``state_dict()`` of a run set up the same way, on any number of
        ranks. Collective."""
        if "dem_lammps_restart" not in d:
            raise ValueError(
                "the checkpoint was written by the numba DEM engine: resume it with the "
                "numba engine (contacts.engine = 'numba'), the contact histories differ"
            )
        super().load_state_dict(d)
        path = self._tmp_file()
        if self.comm.rank == 0:
            with open(path, "wb") as f:
                f.write(np.asarray(d["dem_lammps_restart"], dtype=np.uint8).tobytes())
        self.comm.barrier()
        self.lmp.close()
        R = float(d.get("dem_lammps_rolling_R", np.nan))
        self._rolling_R = None if np.isnan(R) else R
        self._index()
        self._start(path)  # with the skin of the checkpoint (DEM.load_state_dict)
        self._write_external()
        self._stale = True

    def _tmp_file(self) -> str:
        if self._tmp is None:
            d = tempfile.mkdtemp(prefix="fem-dem-lammps-") if self.comm.rank == 0 else None
            self._tmp = self.comm.bcast(d, root=0)
        return os.path.join(self._tmp, "dem.restart")

    def close(self) -> None:
        """Stop LAMMPS and remove its scratch files."""
        if getattr(self, "lmp", None) is not None:
            self.lmp.close()
            self.lmp = None
        if self._tmp and self.comm.rank == 0:
            shutil.rmtree(self._tmp, ignore_errors=True)
        self._tmp = None

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass
