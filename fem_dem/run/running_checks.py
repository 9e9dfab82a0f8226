"""The running checks of a run (``RunningChecks``, a part of ``Run``): a particle
leaving the fluid other than through the outlet or the filter, speeds far above the
case's scale, the contact solver at its cap. Each stop names what, where and when."""

from __future__ import annotations

import numpy as np
from mpi4py import MPI

from fem_dem.run.errors import (
    CAP_STEPS,
    SPEED_FACTOR,
    Stop,
)
from fem_dem.run.report import fmt_x


class RunningChecks:
    """``Run``'s running checks (they read the run's case, simulation and limits)."""

    def _check_contact_cap(self, t) -> None:
        """Warn (once, in the log) when the non-smooth contact solver has ended at its
        iteration cap for CAP_STEPS steps in a row: its contacts are then not resolved
        (overlaps, energy). The same on every rank (the DEM is replicated)."""
        dem = self.sim.dem
        if dem.contact != "nonsmooth":
            return
        it, res = dem.last_nonsmooth
        capped = it >= dem.max_iterations and res > 0
        self._capped = self._capped + 1 if capped else 0
        if self._capped == CAP_STEPS:
            self.log(
                f"warning: the non-smooth contact solver ended at its cap of "
                f"{dem.max_iterations} iterations in each of the last {CAP_STEPS} steps (t = "
                f"{t:.6g} s): raise contacts.max_iterations or omega, or reduce time.dt",
                err=True,
            )

    def check_state(self) -> None:
        """Raise Stop if a particle left the fluid other than through the outlet, a value
        is not finite, or a speed exceeds the limit. Collective (same verdict everywhere)."""
        s, t = self.sim.dem.state, self.sim.t
        if s.n:
            bad = ~(np.isfinite(s.x).all(axis=1) & np.isfinite(s.v).all(axis=1))
            if bad.any():
                k = int(np.flatnonzero(bad)[0])
                raise Stop(
                    f"particle {int(s.id[k])} has a non-finite position or velocity at "
                    f"t = {t:.6g} s (x = {s.x[k].tolist()}, v = {s.v[k].tolist()})"
                )
            self._check_left(s, t)  # a particle in a hole of the mesh: Simulation.step
            sp = np.linalg.norm(s.v, axis=1)
            k = int(np.argmax(sp))
            if sp[k] > self.speed_limit:
                raise Stop(
                    f"particle {int(s.id[k])} moves at {sp[k]:.3g} m/s at t = {t:.6g} s, at "
                    f"{fmt_x(s.x[k], s.dim)}: above the speed limit {self.speed_limit:.3g} m/s "
                    f"({self._limit_text()}); reduce time.dt, check the contacts and forces, or "
                    "raise time.speed_limit"
                )
        self._check_contact_cap(t)
        u = self.sim.fluid.velocity_values()
        sp = np.sqrt((u**2).sum(axis=1)) if len(u) else np.zeros(1)
        sp = np.where(np.isfinite(sp), sp, np.inf)
        k = int(np.argmax(sp))
        vmax = self.comm.allreduce(float(sp[k]), op=MPI.MAX)
        if vmax > self.speed_limit:
            x = self.sim.fluid.V.tabulate_dof_coordinates()[k] if len(u) else np.zeros(3)
            who = self.comm.allreduce(
                self.comm.rank if sp[k] == vmax else self.comm.size, op=MPI.MIN
            )
            x = self.comm.bcast(x, root=min(who, self.comm.size - 1))
            what = "is not finite" if not np.isfinite(vmax) else f"reaches {vmax:.3g} m/s"
            raise Stop(
                f"the liquid's velocity {what} at t = {t:.6g} s, at "
                f"{fmt_x(x, self.case.dim)}: above the speed limit "
                f"{self.speed_limit:.3g} m/s ({self._limit_text()}); reduce time.dt "
                "(CFL) or check the boundary conditions"
            )

    def _limit_text(self) -> str:
        if self.case.time.speed_limit:
            return "time.speed_limit"
        return f"{SPEED_FACTOR:g} x the case's velocity scale {self.scale:.3g} m/s"

    def _check_left(self, s, t) -> None:
        info = self.info
        d = s.dim
        x = s.x[:, :d]
        below, above = x < info.lo, x > info.hi
        if self.outlet_x is not None:
            above[:, 0] = False  # those leave through the outlet (removed)
        f = self.case.filter
        through = np.zeros(s.n, bool)
        if f.enabled and f.face_wall:
            through = x[:, 0] > f.x + f.thickness
        out = below.any(axis=1) | above.any(axis=1) | through
        if not out.any():
            return
        k = int(np.flatnonzero(out)[0])
        if through[k] and not (below[k].any() or above[k].any()):
            where = (
                f"through the filter (x = {x[k, 0]:.4g} m past its back {f.x + f.thickness:g} m)"
            )
        else:
            ax = int(np.flatnonzero(below[k] | above[k])[0])
            side = "lo" if below[k, ax] else "hi"
            name = "xyz"[ax]
            bound = info.lo[ax] if side == "lo" else info.hi[ax]
            face = ""
            if self.case.mesh.kind != "gmsh":
                tag = "wall" if ax else ("inlet" if side == "lo" else "outlet")
                face = f" the {tag} boundary ({self.case.boundary[tag].type}) at"
            where = f"through{face} {name} = {bound:g} m ({name} = {x[k, ax]:.4g} m)"
        raise Stop(
            f"particle {int(s.id[k])} left the fluid {where} at t = {t:.6g} s, at "
            f"{fmt_x(s.x[k], d)}, velocity {fmt_x(s.v[k], d, 'm/s')}; only the outlet lets "
            "particles out: check the walls, the time step (a particle may jump a wall in one "
            "step) and the forces"
        )
