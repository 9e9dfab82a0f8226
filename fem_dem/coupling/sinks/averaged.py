"""``unresolved_sink = "averaged"`` and ``"vans"``: each unresolved particle spread over
the cells its kernel covers (``void_fraction_kernel``: a ball of radius
``smoothing_length`` L, the cell of its centre, or its exact overlaps; ``BallKernel``).

* ``Averaged`` (dense regions, with the Brinkman fluid): a particle's void fraction is
  the kernel mean of ``solid_fraction``, its drag sees the interstitial slip
  ``ubar/alpha - v`` (ubar: the kernel mean of u), its pressure-gradient force is the
  kernel mean of ``-V_i grad p``, and the fluid carries both reactions as cell-wise
  constant fields: the resistance and momentum of the exchange and the pressure
  fraction ``phi_u`` of ``-(1 - phi_u) grad p`` (implicit in u and p). The particles'
  whole forces balance the fluid's sink to round-off (docs/method.md section 4). With
  the centre or overlap kernel the void fraction the drag sees is the fluid's P1 one,
  not centred on the particle, and ``phi_u`` is projected alike, the particles'
  pressure-gradient force the adjoint of that projection.
* ``VolumeAveraged`` (with a ``fem_dem.fluid.VANSSolver``): the same spreading, but the
  spread solid fraction becomes the fluid's void fraction (projected onto P1, lumped, or
  Helmholtz-filtered), the drag sees the interstitial ``ubar - v``, and the
  pressure-gradient force's reaction is the fluid's own ``-alpha grad p`` (no pressure
  fraction): model A. The particles' pressure-gradient force is the adjoint of that
  projection (``pressure_gradient_cells``), so the momentum balances to round-off where
  the void fraction is not clipped (docs/method.md section 3). With a model-B solver
  the fluid carries ``-grad p`` and the exchange is the drag over the void fraction
  (the kernel mean of the fluid's alpha), with no separate pressure-gradient force
  (Zhou et al. 2010). Every particle is unresolved.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import ufl
from dolfinx import fem, la
from dolfinx.fem import petsc as fpetsc
from mpi4py import MPI
from petsc4py import PETSc

from fem_dem import kernels
from fem_dem.coupling.drag import void_fraction_3d
from fem_dem.coupling.sinks.base import UnresolvedSink
from fem_dem.coupling.solid_fraction import ParticleSubset, SolidProjector

__all__ = ["Averaged", "BallKernel", "VolumeAveraged"]


@dataclass
class BallKernel:
    """How the averaged particles are spread over the owned cells
    (``CouplingParameters.void_fraction_kernel``): weights ``w_ic`` that sum to 1 over
    all ranks for each particle. ``"ball"``: ``w_ic = |ball_i & c| / |ball_i & domain|``
    for the ball of radius L; ``"centre"``: 1 in the cell that holds the centre;
    ``"overlap"``: ``|P_i & c| / |P_i & domain|``. A field's mean is ``sum_c w_ic X_c``
    (``mean``), and a particle's share of a cell is ``share_i w_ic / |c|`` per unit
    volume.

    Attributes:
        idx: the particles (indices into the state).
        pid: (M,) index into ``idx`` of each (particle, cell) pair.
        cells: (M,) the owned cell of each pair.
        w: (M,) the weights.
        inside: (len(idx),) bool, the particle (or its ball) overlaps the mesh.
        share: (len(idx),) the part of each particle that counts, in [0, 1]: 1, except
            with ``"overlap"`` for a particle cut by the domain's boundary (an inlet, an
            outlet, a cut through a bed), which counts with its part inside.
    """

    idx: np.ndarray
    pid: np.ndarray
    cells: np.ndarray
    w: np.ndarray
    inside: np.ndarray
    share: np.ndarray | None = None

    def __post_init__(self):
        if self.share is None:
            self.share = self.inside.astype(float)

    def mean(self, values: np.ndarray, comm) -> np.ndarray:
        """Ball means (len(idx), k) of cell values (owned cells, k), the same on every
        rank. Collective."""
        vals = values.reshape(len(values), -1)
        loc = np.zeros((len(self.idx), vals.shape[1]))
        for a in range(vals.shape[1]):
            loc[:, a] = np.bincount(
                self.pid, weights=self.w * vals[self.cells, a], minlength=len(self.idx)
            )
        out = np.empty_like(loc)
        comm.Allreduce(loc, out, op=MPI.SUM)
        return out

    def spread(self, per_particle: np.ndarray, n_cells: int) -> np.ndarray:
        """Sum over particles of ``per_particle_i * w_ic`` per owned cell (n_cells, k)."""
        k = per_particle.shape[1] if per_particle.ndim > 1 else 1  # (no particle: 0 rows)
        vals = per_particle.reshape(len(self.idx), k)
        out = np.zeros((n_cells, k))
        for a in range(vals.shape[1]):
            out[:, a] = np.bincount(
                self.cells, weights=self.w * vals[self.pid, a], minlength=n_cells
            )
        return out


class Averaged(UnresolvedSink):
    name = "averaged"
    _vans = False  # the fluid's void fraction is the spread solid fraction (VANS)

    def __init__(self, forces):
        super().__init__(forces)
        solver, params, g = self.solver, self.params, self.gdim
        self.projector, self.probe = forces.projector, forces.probe
        projector = self.projector
        msh = solver.mesh
        self.smoothing_length = float(params.smoothing_length)
        v0 = ufl.TestFunction(fem.functionspace(msh, ("DG", 0, (g,))))
        self._model_b = self._vans and solver.model == "B"
        self._warned_cells = False
        if self._vans and solver.alpha is None:
            raise ValueError(
                "unresolved_sink='vans' needs the volume-averaged fluid: build the fluid as "
                "fem_dem.fluid.VANSSolver (or use 'averaged' with the FluidSolver)"
            )
        # the P1 void fraction (VANS: the fluid's; the averaged sink with the centre or
        # overlap kernel: the one its closures see, and its pressure fraction, made alike)
        self._p1_void = not self._vans and params.void_fraction_kernel != "ball"
        # cell constants: the resistance and momentum per cell
        solver.enable_exchange("P1" if self._p1_void else "DG0", cell_constant=True)
        # the balls' overlaps: exact in 2D, a quadrature of their own order in 3D
        self._ball_projector = (
            projector
            if g == 2 and projector.exact
            else SolidProjector(msh, order=params.ball_order, exact=projector.exact)
        )
        up = ufl.split(solver.solution)
        self._u_form = kernels.form(ufl.inner(up[0], v0) * ufl.dx)  # int_c u dx
        self._gradp_form = kernels.form(ufl.inner(ufl.grad(up[1]), v0) * ufl.dx)
        if self._vans or self._p1_void:
            # the spread solid fraction (DG0) projected onto P1 with a lumped mass
            # (bounds kept)
            P1 = (solver.alpha if self._vans else solver.pressure_fraction).function_space
            v1 = ufl.TestFunction(P1)
            self._phi_cells = fem.Function(fem.functionspace(msh, ("DG", 0)))
            self._phi_form = kernels.form(self._phi_cells * v1 * ufl.dx)
            lumped = fem.assemble_vector(kernels.form(v1 * ufl.dx))
            lumped.scatter_reverse(la.InsertMode.add)
            lumped.scatter_forward()
            self._lumped = lumped.array.copy()
            w0 = ufl.TestFunction(fem.functionspace(msh, ("DG", 0)))
            self._p1 = fem.Function(P1)  # the P1 solve's result (_p1_values)
            # the particles' pressure-gradient force as the adjoint of that projection:
            # G_a = int N_j d_a p dx per P1 node, mapped back onto the cells
            # (_pressure_gradient_cells): it sums to int (1 - alpha) grad p (VANS) or to
            # int phi_u grad p (the averaged sink's P1 pressure fraction)
            self._G_forms = [kernels.form(ufl.grad(up[1])[a] * v1 * ufl.dx) for a in range(g)]
            self._G_cell_form = kernels.form(self._p1 * w0 * ufl.dx)
            self._alpha_p1 = solver.alpha if self._vans else fem.Function(P1)
            self._alpha_cell_form = kernels.form(self._alpha_p1 * w0 * ufl.dx)
            self._filter = None
            Ls = float(params.void_fraction_filter)
            if Ls > 0:  # Helmholtz: (phi_s, v) + Ls^2 (grad phi_s, grad v) = (phi, v)
                w1 = ufl.TrialFunction(P1)
                A = fpetsc.assemble_matrix(
                    kernels.form((w1 * v1 + Ls**2 * ufl.inner(ufl.grad(w1), ufl.grad(v1))) * ufl.dx)
                )
                A.assemble()
                ksp = PETSc.KSP().create(msh.comm)
                ksp.setOperators(A)
                ksp.setType("cg")
                ksp.getPC().setType("jacobi")
                ksp.setTolerances(rtol=1e-12, atol=0.0, max_it=1000)
                self._filter = (ksp, A, fpetsc.create_vector(self._phi_form))

    @staticmethod
    def wants_overlaps(params) -> bool:
        return params.void_fraction_kernel == "overlap"

    def prepare(self, state, idx, alpha, new=None, overlaps=None, extra=None):
        return self._prepare_averaged(state, idx, alpha, new, overlaps, extra)

    def forces(self, state, sink, u, gradp, F, Fx) -> None:
        s, g = self.solver, self.gdim
        # the kernel means of the new u and of grad p: the drag at the interstitial
        # slip and the pressure-gradient force, whose reactions the fluid carried
        # the ball means of the new u and of grad p: the drag at the interstitial
        # slip and the pressure-gradient force, whose reactions the fluid carried
        K = sink.kernel
        ubar = K.mean(self.hf.cell_means(self._u_form), s.comm)
        # VANS: the adjoint of the void fraction's projection, so that the particles'
        # pressure-gradient forces balance the fluid's -alpha grad p
        ii, ok = K.idx[K.inside], K.inside
        a = 1.0 if self._vans else sink.void_fraction[ii, None]
        Fx[ii, :g] = sink.beta[ii, None] * (ubar[ok] / a - state.v[ii, :g])
        if not self._model_b:  # model B: the pressure is in the drag over alpha
            gp = K.mean(
                self._pressure_gradient_cells()
                if self._vans or self._p1_void
                else self.hf.cell_means(self._gradp_form),
                s.comm,
            )
            F[ii, :g] -= (state.volume[ii] * K.share[ok])[:, None] * gp[ok]

    def _spread_kernel(self, state, idx, overlaps=None) -> BallKernel:
        """The weights of ``void_fraction_kernel`` for the particles ``idx`` (the probe
        has located them: ``_classify``). ``overlaps``: the overlap kernel's
        ``projector.overlaps`` of all particles, if computed already. Collective."""
        kind = self.params.void_fraction_kernel
        if kind == "ball":
            return self._ball_kernel(state, idx)
        comm, n_own = self.solver.comm, self.projector.loc.num_owned
        idx = np.asarray(idx)
        if kind == "centre":
            cells = self.probe.cells[idx]
            own = (cells >= 0) & (cells < n_own)  # one owner per centre (ParticleProbe)
            found = np.empty(len(idx))
            comm.Allreduce(own.astype(float), found, op=MPI.SUM)
            pid = np.flatnonzero(own)
            return BallKernel(idx, pid, cells[own], np.ones(len(pid)), found > 0)
        if overlaps is None:
            offs, cells, vols = self.projector.overlaps(state, idx)
            pid = np.repeat(np.arange(len(idx)), np.diff(offs))
        else:  # the rows of idx
            offs, cells, vols = overlaps
            lens = np.diff(offs)[idx]
            rows = np.repeat(offs[idx] - np.cumsum(lens) + lens, lens) + np.arange(lens.sum())
            cells, vols = cells[rows], vols[rows]
            pid = np.repeat(np.arange(len(idx)), lens)
        # (float even with no entries on this rank: bincount of nothing is int64)
        loc = np.bincount(pid, weights=vols, minlength=len(idx)).astype(float)
        tot = np.empty_like(loc)
        comm.Allreduce(loc, tot, op=MPI.SUM)
        inside = tot > 0
        w = vols / np.where(inside, tot, 1.0)[pid]
        share = np.minimum(tot / state.volume[idx], 1.0)
        return BallKernel(idx, pid, cells, w, inside, share)

    def _alpha_cell_means(self) -> np.ndarray:
        """The P1 void fraction (VANS: the fluid's) averaged over each owned cell."""
        n = self.projector.loc.num_owned
        vec = fem.assemble_vector(self._alpha_cell_form)
        return vec.array[:n] / self.projector.cell_volume[:n]

    def _pressure_gradient_cells(self) -> np.ndarray:
        """VANS (and the averaged sink's P1 pressure fraction): per owned cell, the vector
        ``g_c`` (n_own, gdim) whose solid-weighted sum ``sum_c phi_c |c| g_c`` is
        ``int (1 - alpha) grad p dx`` for the void fraction that ``_smoothed`` makes of
        a spread solid fraction ``phi`` (``int phi_u grad p dx``, phi_u its P1 solid):
        the adjoint of the lumped projection (nodal ``G_a / m``) or of the Helmholtz
        filter (``A^-1 G_a``), averaged over the cell. A particle's pressure-gradient
        force ``-V_i sum_c w_ic g_c`` then sums with the others' to minus the fluid's
        ``-alpha grad p`` reaction, to round-off where the void fraction is not clipped.
        Collective."""
        n = self.projector.loc.num_owned
        out = np.empty((n, self.gdim))
        for a, form in enumerate(self._G_forms):
            self._p1_values(form)  # into self._p1, which _G_cell_form integrates
            cell = fem.assemble_vector(self._G_cell_form)
            out[:, a] = cell.array[:n] / self.projector.cell_volume[:n]
        return out

    def _p1_values(self, form) -> np.ndarray:
        """The P1 dof values (local with ghosts, in ``self._p1``) whose right-hand side
        is the P1 vector of ``form`` (``int f N_j dx``): ``A^-1 b`` with the Helmholtz
        filter of ``void_fraction_filter``, else the lumped ``b_j / m_j``. Collective."""
        if self._filter is not None:
            ksp, _, b = self._filter
            with b.localForm() as loc:
                loc.set(0.0)
            fpetsc.assemble_vector(b, form)
            b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
            ksp.solve(b, self._p1.x.petsc_vec)
            if ksp.getConvergedReason() < 0:
                raise RuntimeError("the void fraction's Helmholtz filter did not converge")
            self._p1.x.scatter_forward()
        else:
            vec = fem.assemble_vector(form)
            vec.scatter_reverse(la.InsertMode.add)
            vec.scatter_forward()
            self._p1.x.array[:] = vec.array / self._lumped
        return self._p1.x.array

    def _filter_band(self):
        """The filter zone: whether each owned cell is in it, the slab ``(m0, m1)`` its
        cells' midpoints span along x (the same on every rank), and each owned cell's
        midpoint x; None without a filter. Collective."""
        if not hasattr(self, "_band"):
            s = self.solver
            msh = s.mesh
            tdim = msh.topology.dim
            n = self.projector.loc.num_owned
            ind = s.filter_indicator
            in_band = ind.x.array[ind.function_space.dofmap.list[:n, 0]] > 0.5
            from dolfinx.mesh import compute_midpoints

            mid = compute_midpoints(msh, tdim, np.arange(n, dtype=np.int32))[:, 0]
            m = mid[in_band]
            lo = s.comm.allreduce(float(m.min()) if m.size else np.inf, op=MPI.MIN)
            hi = s.comm.allreduce(float(m.max()) if m.size else -np.inf, op=MPI.MAX)
            self._band = (in_band, (lo, hi), mid) if lo <= hi else None
        return self._band

    def _ball_kernel(self, state, idx) -> BallKernel:
        """The balls of radius L around the particles ``idx`` on the owned cells (exact
        overlaps in 2D, the projector's quadrature in 3D). With a filter, a ball stops at
        it: the cells of the filter zone, and those beyond it seen from the particle's
        centre (midpoints past the zone's far side), are left out (the filter is a solid
        for the particles: spread into it, their volume would be a void fraction below 1
        inside the filter, where its Darcy term acts on the interstitial velocity), as the
        mesh's boundary cuts the ball at a wall. A ball with nothing left (a particle in
        the filter zone) keeps its uncut cells. Collective."""
        balls = ParticleSubset(state, idx)
        balls.r = np.full(len(idx), self.smoothing_length)
        offs, cells, vols = self._ball_projector.overlaps(balls, np.arange(len(idx)))
        pid = np.repeat(np.arange(len(idx)), np.diff(offs))
        band = self._filter_band()
        comm = self.solver.comm
        if band is not None:
            in_band, (m0, m1), mid = band
            xc, xm = state.x[np.asarray(idx)[pid], 0], mid[cells]
            cut = in_band[cells] | ((xc < m0) & (xm > m1)) | ((xc > m1) & (xm < m0))
            mine = np.bincount(pid[~cut], weights=vols[~cut], minlength=len(idx)).astype(float)
            left = np.empty(len(idx))
            comm.Allreduce(mine, left, op=MPI.SUM)
            cut &= (left > 0)[pid]  # (an empty ball keeps its cells)
            pid, cells, vols = pid[~cut], cells[~cut], vols[~cut]
        # (float even with no entries on this rank: bincount of nothing is int64)
        loc = np.bincount(pid, weights=vols, minlength=len(idx)).astype(float)
        tot = np.empty_like(loc)
        comm.Allreduce(loc, tot, op=MPI.SUM)
        inside = tot > 0
        w = vols / np.where(inside, tot, 1.0)[pid]
        return BallKernel(np.asarray(idx), pid, cells, w, inside)

    def _prepare_averaged(
        self, state, idx, alpha, new=None, overlaps=None, extra=None
    ) -> tuple[np.ndarray, BallKernel]:
        """The averaged sink of the unresolved particles ``idx``: each one's void
        fraction (into ``alpha``), its lagged drag coefficient at the interstitial slip
        ``ubar/alpha - v`` (ubar: the kernel mean of u^n, superficial), and the exchange
        fields per cell: resistance ``sum_i beta_i w_ic / (alpha_i |c|)``, momentum
        ``sum_i beta_i w_ic v_i / |c|``, pressure fraction ``sum_i V_i w_ic / |c|``
        (with the centre or overlap kernel projected onto P1 as the closures' void
        fraction is; VANS: the void fraction instead). A particle's beta and volume count with its
        kernel's ``share``. The ``extra`` forces (N, 3) on the particles (their lift):
        their reaction spread with the same weights into the momentum (whole: a
        particle's weights sum to 1 over the cells inside). Returns (beta (N,), kernel).
        Collective."""
        s, g = self.solver, self.gdim
        n_own = self.projector.loc.num_owned
        vol_c = self.projector.cell_volume[:n_own]
        K = self._spread_kernel(state, idx, overlaps)
        vol_i = state.volume[idx] * K.share
        phi = K.spread(vol_i, n_own)[:, 0] / vol_c
        if self._vans:  # the fluid's alpha carries the pressure term (-alpha grad p)
            phi_new = None
            # the same on every rank (the particles are on every rank): collective-safe
            if new is not None and np.any(new[idx]):
                phi_new = K.spread(np.where(new[idx], vol_i, 0.0), n_own)[:, 0] / vol_c
            self._set_fluid_void_fraction(phi, phi_new)
        solid = np.minimum(s.solid_fraction.x.array[:n_own], 1.0)
        if self._p1_void:  # as VANS's: the P1 (lumped) void fraction of all particles
            lower = self.params.min_void_fraction
            self._alpha_p1.x.array[:] = np.clip(1.0 - self._smoothed(solid), lower, 1.0)
        # the closures see the P1 void fraction (VANS: the fluid's), or the ball's
        p1_seen = (self._vans and self.params.void_fraction_kernel != "ball") or self._p1_void
        # its kernel mean: what they see, and model B's divisor
        p1_mean = (
            K.mean(self._alpha_cell_means(), s.comm)[:, 0] if p1_seen or self._model_b else None
        )
        if p1_seen:
            a = p1_mean
        else:  # the kernel mean of the exact solid fraction of all particles
            a = 1.0 - K.mean(solid, s.comm)[:, 0]
        if g == 2 and self.params.void_fraction_3d:
            a = void_fraction_3d(a)
        a = np.clip(a, self.params.min_void_fraction, 1.0 - 1e-12)
        alpha[idx] = np.where(K.inside, a, np.nan)
        ubar = K.mean(self.hf.cell_means(self._u_form), s.comm)
        # the interstitial velocity: VANS solves for it, the Brinkman velocity is superficial
        inter = np.ones_like(a) if self._vans else a
        beta = np.zeros(state.n)
        sel = K.inside
        if sel.any():
            ii = idx[sel]
            speed = np.linalg.norm(ubar[sel] / inter[sel, None] - state.v[ii, :g], axis=1)
            rho_f, mu = float(s.rho.value), float(s.mu.value)
            beta[ii] = K.share[sel] * self.law.beta(
                speed, state.r[ii], rho_f, mu, g, a[sel] if self.law.dense else None
            )
            if self._model_b:  # the whole fluid-particle force: the drag over alpha
                beta[ii] /= p1_mean[sel]
        b = beta[idx]
        R = K.spread(b / np.where(K.inside, inter, 1.0), n_own)[:, 0] / vol_c
        M = K.spread(b[:, None] * state.v[idx, :g], n_own) / vol_c[:, None]
        if extra is not None:
            M -= K.spread(np.where(K.inside[:, None], extra[idx, :g], 0.0), n_own) / vol_c[:, None]
        if self._vans:  # no pressure fraction: the fluid's alpha carries it
            phi = np.zeros_like(phi)
        ex = s.exchange
        res_dofs = ex.resistance.function_space.dofmap.list[:n_own]
        mom_dofs = ex.momentum.function_space.dofmap.list[:n_own]
        for f in (ex.resistance, ex.momentum, ex.resistance_mean, ex.pressure_fraction):
            f.x.array[:] = 0.0
        # cell constants in the DG fields (Lagrange bases sum to one)
        ex.resistance.x.array[res_dofs] = R[:, None]
        ex.momentum.x.array.reshape(-1, g)[mom_dofs] = M[:, None, :]
        pf = ex.pressure_fraction
        pf_dofs = pf.function_space.dofmap.list[:n_own]
        ex.resistance_mean.x.array[ex.resistance_mean.function_space.dofmap.list[:n_own, 0]] = R
        if not self._p1_void:
            pf.x.array[pf_dofs[:, 0]] = phi
        for f in (ex.resistance, ex.momentum, ex.resistance_mean, pf):
            f.x.scatter_forward()
        cells = K.cells
        if self._p1_void:  # phi_u projected as the closures' void fraction is (P1)
            # (unclipped where particles overlap, as the DG0 one: the balance is exact)
            pf.x.array[:] = self._smoothed(phi, clip=False)
            cells = np.concatenate([cells, np.flatnonzero((pf.x.array[pf_dofs] != 0).any(1))])
        s.set_exchange_cells(np.unique(cells))
        return beta, K

    def _smoothed(self, phi, clip: bool = True) -> np.ndarray:
        """The spread solid fraction ``phi`` (owned cells; with ``clip`` at most 1) as P1
        dof values (local with ghosts): the lumped-mass projection, or the Helmholtz
        filter. Linear in phi (unclipped). Collective."""
        n_own = len(phi)
        self._phi_cells.x.array[:n_own] = np.minimum(phi, 1.0) if clip else phi
        self._phi_cells.x.scatter_forward()
        return self._p1_values(self._phi_form).copy()


class VolumeAveraged(Averaged):
    name = "vans"
    _vans = True

    def adjust_regimes(self, state, resolved, ratio) -> None:
        """VANS: every particle is unresolved, by definition."""
        resolved[:] = False
        self._warn_small_cells(state, ratio)

    def _warn_small_cells(self, state, ratio) -> None:
        """VANS averages over cells: warn once when a particle sits in a cell smaller
        than 1.5 d (d/h > 1/1.5) while the smoothing length is below 1.5 d."""
        small = np.flatnonzero(ratio > 1 / 1.5)
        if self._warned_cells or not len(small):
            return
        k = int(small[np.argmax(ratio[small])])
        d = 2 * state.r[k]
        ball = self.params.void_fraction_kernel == "ball"
        key = "smoothing_length" if ball else "void_fraction_filter"
        length = self.smoothing_length if ball else self.params.void_fraction_filter
        if length >= 1.5 * d:
            return
        self._warned_cells = True
        warnings.warn(
            f"VANS: particle {int(state.id[k])} (d = {d:.3g} m) is in a cell of h = "
            f"{d / ratio[k]:.3g} m, smaller than 1.5 d ({len(small)} particles so): the void "
            f"fraction is then not an average over many particles; raise {key} "
            f"(now {length:.3g} m) to 2 d or more, or use coarser cells",
            stacklevel=4,
        )

    def _set_fluid_void_fraction(self, phi, phi_new=None) -> None:
        """VANS: the solver's void fraction, 1 minus the spread solid fraction ``phi``
        (owned cells) projected onto P1 (lumped mass), or filtered by the Helmholtz
        filter of ``void_fraction_filter``, bounded below by ``min_void_fraction``.
        ``phi_new``: the part of ``phi`` of particles injected this step, taken out of
        the history's void fraction too (``VANSSolver.add_to_void_fraction_history``).
        Collective."""
        lower = self.params.min_void_fraction
        self.solver.set_void_fraction(np.clip(1.0 - self._smoothed(phi), lower, 1.0))
        if phi_new is not None:
            self.solver.add_to_void_fraction_history(-self._smoothed(phi_new), lower)

    def remove_from_void_fraction_history(self, state, sink, leaving) -> None:
        """VANS: the particles ``leaving`` (a mask over ``state``, the same on every rank:
        removed at the outlet after this step) are taken out of the void fraction's
        history, spread as ``sink`` (this step's) spread them, as if they had never been
        there: their sudden absence from the next void fraction is then no
        ``d(alpha)/dt`` mass sink. Other sinks: nothing to do. Collective."""
        if not self._vans or sink.kernel is None or not np.any(leaving):
            return
        K = sink.kernel
        n_own = self.projector.loc.num_owned
        vol = np.where(leaving[K.idx], state.volume[K.idx] * K.share, 0.0)
        phi = K.spread(vol, n_own)[:, 0] / self.projector.cell_volume[:n_own]
        self.solver.add_to_void_fraction_history(self._smoothed(phi), self.params.min_void_fraction)
