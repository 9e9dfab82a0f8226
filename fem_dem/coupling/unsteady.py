"""The unsteady forces on unresolved particles (docs/method.md section 4, "Added mass
and history force"): the virtual (added) mass and the Basset history force, the case
key ``coupling.forces`` naming them ``"virtual_mass"`` and ``"basset"``.

With ``w = u - v`` the slip along the particle's path, ``V`` its volume, ``d`` its
diameter (Maxey & Riley 1983; Auton, Hunt & Prud'homme 1988 for the added mass's
``Du/Dt``)::

    F_VM = C_VM rho_f V (Du/Dt - dv/dt),          Du/Dt = du/dt + (u . grad) u
    F_B  = (3/2) d^2 sqrt(pi rho_f mu) int_{t_0}^{t} (dw/dtau) / sqrt(t - tau) dtau

``C_VM = 1/2`` for a sphere (``CouplingParameters.added_mass_coefficient``). Both have a
part in the particle's own acceleration, which this module gives the DEM as inertia
(``DEM.set_external(..., added_mass=...)``: implicit, stable for light particles too):

* the added mass: ``m_VM = C_VM rho_f V`` on top of the particle's mass, with the
  explicit force ``m_VM Du/Dt``, ``Du/Dt`` at the particle's centre from the fluid's
  ``u^n``, ``u^{n+1}`` and ``grad u^{n+1}`` there;
* the history force, with the slip piecewise linear over the fluid steps and the kernel
  integrated exactly over each step (the first-order scheme of Daitche 2013)::

      F_B(t_{n+1}) = K_B sum_{j=1}^{n+1} c_j (w_{n+2-j} - w_{n+1-j}),
      c_j = 2 (sqrt(j) - sqrt(j - 1)) / sqrt(dt),   K_B = (3/2) d^2 sqrt(pi rho_f mu)

  whose newest term ``j = 1`` holds the particle's velocity change over the step: its
  part ``-K_B c_1 (v_{n+1} - v_n)`` is the inertia ``m_B = 2 K_B sqrt(dt)``, the rest
  (the liquid's change at the particle and the older slip increments) is explicit. The
  sum runs over a window of the last ``history_window`` seconds (``N_w`` steps); the
  older history is dropped (module docstring of the tests: the error it makes on the
  sphere accelerated from rest). A particle's history starts when it first is
  unresolved inside the mesh; the term of an initial slip ``w(t_0) / sqrt(t - t_0)`` is
  not carried (injected with the liquid's velocity, the slip starts at zero).

In 2D, disks of unit depth stand for beads over the depth (``fem_dem.coupling.drag``):
the masses and ``K_B`` are the spheres' times their count per unit depth ``3 / (4 r)``
(the added mass ``C_VM rho_f pi r^2``, the disk's area).

The reaction on the fluid is the force the particle received over the step, ``F_expl -
m_x (v_{n+1} - v_n) / dt`` (``m_x = m_VM + m_B``): it needs the particle's new velocity,
so the fluid gets it in the next step, with the lift's reaction: the momentum the
particles and the liquid exchange balances to round-off, one step apart, but for the
last step of a particle that leaves the unresolved regime in it (removed at the outlet,
resolved from then on, or out of the mesh), whose reaction is dropped.

The history is the run's state: ``state_dict`` / ``load_state_dict`` carry it (keyed by
particle id) through checkpoints, so a resumed run continues it exactly."""

from __future__ import annotations

import numpy as np

from fem_dem.coupling.drag import spheres_per_unit_depth

__all__ = ["UNSTEADY_FORCES", "UnsteadyForces", "basset_weights"]

UNSTEADY_FORCES = ("virtual_mass", "basset")


def basset_weights(n: int, dt: float) -> np.ndarray:
    """``c_j = 2 (sqrt(j) - sqrt(j - 1)) / sqrt(dt)``, j = 1..n: the exact integral of
    the kernel ``1 / sqrt(t - tau)`` over each of the last n steps, per unit slope."""
    j = np.arange(1, n + 1, dtype=float)
    return 2.0 * (np.sqrt(j) - np.sqrt(j - 1.0)) / np.sqrt(dt)


class UnsteadyForces:
    """The added-mass and history forces of the unresolved particles, and what they
    carry from step to step.

    Args:
        names: the forces asked for (a subset of ``UNSTEADY_FORCES``).
        rho, mu: the fluid's density and viscosity.
        dt: the fluid (coupling) step.
        dim: 2 or 3.
        added_mass_coefficient: ``C_VM``.
        history_window: the history force's window (s): ``round(window / dt)`` steps, at
            least one.
    """

    def __init__(
        self,
        names,
        rho: float,
        mu: float,
        dt: float,
        dim: int,
        added_mass_coefficient: float = 0.5,
        history_window: float = 0.1,
    ):
        self.virtual_mass = "virtual_mass" in names
        self.basset = "basset" in names
        self.rho, self.mu, self.dt, self.dim = float(rho), float(mu), float(dt), int(dim)
        self.c_vm = float(added_mass_coefficient)
        # (without the history force no history is kept: one step, no older ones)
        self.n_w = max(1, int(round(history_window / dt))) if self.basset else 1
        self.c = basset_weights(self.n_w, dt)
        self._clear()

    def _clear(self):
        z3 = np.zeros((0, 3))
        # per particle, by id (sorted): the last step's values
        self.ids = np.zeros(0, np.int64)
        self.u_last = z3.copy()  # the liquid's velocity at the particle (the last sample)
        self.du_last = z3.copy()  # the liquid's change at the particle over the last step
        self.v_last = z3.copy()  # the particle's velocity at the last step's start
        self.f_last = z3.copy()  # the explicit force of the last step
        self.m_last = np.zeros(0)  # the inertia of the last step
        self.dw = np.zeros((0, self.n_w - 1, 3))  # older slip increments, newest first
        self._pushed = False  # the last step's increments are in dw (after_step)

    @property
    def active(self) -> bool:
        return self.virtual_mass or self.basset

    # ------------------------------------------------------------------ per particle
    def _coefficients(self, r: np.ndarray):
        """The added mass ``C_VM rho V`` and ``K_B`` per particle (2D: per unit depth)."""
        rho, mu = self.rho, self.mu
        m_a = self.c_vm * rho * 4.0 / 3.0 * np.pi * r**3
        k_b = 6.0 * r**2 * np.sqrt(np.pi * rho * mu)
        if self.dim == 2:  # the spheres' values times their count per unit depth
            m_a, k_b = m_a * spheres_per_unit_depth(r), k_b * spheres_per_unit_depth(r)
        return m_a * self.virtual_mass, k_b * self.basset

    def _rows(self, ids: np.ndarray):
        """For each of ``ids``: its row in the kept arrays and whether it has one."""
        if len(self.ids) == 0:
            return np.zeros(len(ids), np.int64), np.zeros(len(ids), bool)
        pos = np.minimum(np.searchsorted(self.ids, ids), len(self.ids) - 1)
        return pos, self.ids[pos] == ids

    def after_step(self, state) -> np.ndarray:
        """At the start of a step (the particles' last step done): the force each particle
        received over it, ``F_expl - m_x (v - v_last) / dt`` (N, 3) (zero for a particle
        that had none), to give the fluid as a reaction; the slip increments of that
        step go into the history (once: a second call before ``forces`` returns the
        same and adds nothing)."""
        n = state.n
        out = np.zeros((n, 3))
        if len(self.ids) == 0 or n == 0:
            return out
        pos, known = self._rows(state.id)
        g = self.dim
        dv = np.zeros((int(known.sum()), 3))
        dv[:, :g] = state.v[known, :g] - self.v_last[pos[known], :g]
        out[known] = self.f_last[pos[known]] - self.m_last[pos[known], None] * dv / self.dt
        if self.basset and self.n_w > 1 and not self._pushed:
            dw = self.du_last[pos[known]] - dv
            hist = self.dw[pos[known]]
            self.dw[pos[known]] = np.concatenate([dw[:, None, :], hist[:, :-1]], axis=1)
        self._pushed = True
        return out

    def forces(self, state, sel, u_start, u_new, grad_new):
        """The explicit forces (N, 3) and the inertia (N,) of this step for the particles
        ``sel`` (a mask: unresolved, inside the mesh), from the liquid's velocity at
        their centres at the step's start ``u_start`` and end ``u_new`` (N, gdim) and its
        gradient at the end ``grad_new`` (N, gdim, gdim); the others get none and lose
        their history. Keeps what the next step needs (``after_step``)."""
        n, g, dt = state.n, self.dim, self.dt
        F = np.zeros((n, 3))
        m_x = np.zeros(n)
        ids = state.id[sel]
        pos, known = self._rows(ids)
        k = len(ids)
        u0 = np.zeros((k, 3))
        u1 = np.zeros((k, 3))
        u0[:, :g], u1[:, :g] = u_start[sel], u_new[sel]
        # the liquid's change at the particle: from its last sample, or for a particle
        # new to the history from the step's start
        prev = u0.copy()
        prev[known] = self.u_last[pos[known]]
        du = u1 - prev
        m_a, k_b = self._coefficients(state.r[sel])
        f = np.zeros((k, 3))
        if self.virtual_mass:
            conv = np.zeros((k, 3))
            conv[:, :g] = np.einsum("nij,nj->ni", grad_new[sel], u_new[sel])
            f += m_a[:, None] * ((u1 - u0) / dt + conv)
        dw = np.zeros((k, self.n_w - 1, 3))
        if self.basset:
            dw[known] = self.dw[pos[known]]
            f += k_b[:, None] * (self.c[0] * du + np.einsum("j,njk->nk", self.c[1:], dw))
        m = m_a + k_b * self.c[0] * dt  # m_B = K_B c_1 dt = 2 K_B sqrt(dt)
        F[sel], m_x[sel] = f, m
        order = np.argsort(ids, kind="stable")
        self.ids = ids[order]
        self.u_last, self.du_last = u1[order], du[order]
        v = np.zeros((k, 3))
        v[:, :g] = state.v[sel, :g]
        self.v_last, self.f_last, self.m_last, self.dw = v[order], f[order], m[order], dw[order]
        self._pushed = False
        return F, m_x

    # ------------------------------------------------------------------ restarts
    def state_dict(self) -> dict:
        """What the next step needs, by particle id (arrays; ``unsteady_`` keys)."""
        return {
            "unsteady_ids": self.ids,
            "unsteady_u_last": self.u_last,
            "unsteady_du_last": self.du_last,
            "unsteady_v_last": self.v_last,
            "unsteady_f_last": self.f_last,
            "unsteady_m_last": self.m_last,
            "unsteady_dw": self.dw,
            "unsteady_pushed": self._pushed,
        }

    def load_state_dict(self, d: dict) -> None:
        """Continue from ``state_dict()``; a checkpoint without it (written with these
        forces off) starts every history afresh. A window of another length is refused."""
        if "unsteady_ids" not in d:
            self._clear()
            return
        dw = np.asarray(d["unsteady_dw"])
        if dw.shape[1:] != (self.n_w - 1, 3):
            raise ValueError(
                f"the checkpoint's history force window has {dw.shape[1] + 1} steps, this "
                f"run's {self.n_w}: restore with the history_window and dt it was written with"
            )
        self.ids = np.asarray(d["unsteady_ids"], np.int64)
        for key in ("u_last", "du_last", "v_last", "f_last", "m_last"):
            setattr(self, key, np.array(d[f"unsteady_{key}"], dtype=float))
        self.dw = dw.astype(float)
        self._pushed = bool(d.get("unsteady_pushed", False))
