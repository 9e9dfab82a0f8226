"""Hydrodynamic forces: the resolved particles' force and torque balance the fluid's
Brinkman sink to round-off (third law); unresolved ones follow the drag law."""

from __future__ import annotations

import numpy as np
import pytest
import ufl
from dolfinx import fem
from mpi4py import MPI

from fem_dem.coupling import CellLocator, HydrodynamicForces, ParticleProbe, SolidProjector
from fem_dem.coupling.drag import drag_force, get_law
from fem_dem.coupling.parameters import CouplingParameters
from fem_dem.dem import ParticleState
from fem_dem.fluid import FluidParameters, FluidSolver, Outlet, VANSSolver, Wall
from fem_dem.mesh import Tags, box, rectangle
from forms.navier_stokes import brinkman_resistance


def setup(
    comm, dim, d, centres, sink="drag", smoothing=0.0, solver=FluidSolver, pressure=None, **coupling
):
    n = len(centres)
    tm = (
        rectangle(comm, (0, 0), (1, 1), (32, 32))
        if dim == 2
        else box(comm, (0, 0, 0), (1, 1, 1), (10, 10, 10))
    )
    s = solver(
        tm,
        {Tags.INLET: Outlet(), Tags.WALL: Wall(), Tags.OUTLET: Outlet()},
        FluidParameters(rho=1000.0, mu=1e-3, K=1e-6),
    )
    u = s.solution.sub(0).collapse()
    if dim == 2:
        u.interpolate(lambda x: np.vstack([np.sin(3 * x[1]) + x[0] ** 2, x[0] * x[1] - 0.5]))
    else:
        u.interpolate(lambda x: np.vstack([np.sin(3 * x[1]), x[0] * x[2], 1 - x[1] ** 2]))
    p = s.solution.sub(1).collapse()
    p.interpolate(pressure or (lambda x: 2 * x[0] - x[1]))
    s.set_solution(u, p)
    rng = np.random.default_rng(4)
    x = np.zeros((n, 3))
    x[:, :dim] = np.asarray(centres)[:, :dim]
    v = np.zeros((n, 3))
    v[:, :dim] = rng.normal(scale=0.1, size=(n, dim))
    w = rng.normal(size=(n, 3))
    if dim == 2:
        w[:, :2] = 0
    r = np.broadcast_to(np.asarray(d, dtype=float) / 2, (n,)).copy()
    state = ParticleState(x=x, v=v, w=w, r=r, rho=2500.0, type=0, dim=dim)
    proj = SolidProjector(s.mesh, order=8)
    params = CouplingParameters(
        unresolved_sink=sink, smoothing_length=smoothing, projection_order=8, **coupling
    )
    hf = HydrodynamicForces(s, proj, ParticleProbe(s), params)
    return s, state, hf, hf.prepare(state)


def varying_pressure(x):
    """A pressure whose gradient varies from cell to cell (a linear one would not tell
    the adjoint of the void fraction's projection from the cell mean of grad p)."""
    return 2 * x[0] - x[1] + np.sin(7 * x[0]) * np.cos(5 * x[1])


def pressure_fraction_on_exchange_cells(s) -> float:
    """Asserts that the solver's exchange cells (what its step integrates) hold all of
    its pressure fraction phi_u: its integral over them equals that over the mesh, which
    is returned. Collective."""
    pf = s.exchange.pressure_fraction
    on_cells, whole = (
        s.comm.allreduce(fem.assemble_scalar(fem.form(pf * m)), op=MPI.SUM)
        for m in (s.exchange_measure(), ufl.dx(domain=s.mesh))
    )
    assert on_cells == pytest.approx(whole, rel=1e-12)
    return whole


def sink_integrals(s):
    """int f dx and int x x f dx over the domain, f the fluid's whole particle sink:
    sigma_B (u - u_s) (solver quadrature) + beta_h u - m_p (the exchange's rule)."""
    u, p = ufl.split(s.solution)
    x = ufl.SpatialCoordinate(s.mesh)
    g = s.mesh.geometry.dim
    ex = s.exchange
    parts = [(brinkman_resistance(s.chi, s.eta, s.mu, s.K) * (u - s.u_s), s.dx)]
    if ex is not None:
        md = {"quadrature_degree": ex.degree}
        f = ex.resistance * u - ex.momentum - ex.pressure_fraction * ufl.grad(p)
        parts.append((f, ufl.Measure("dx", s.mesh, metadata=md)))

    def integ(fun):
        val = sum(fem.assemble_scalar(fem.form(fun(f) * dx)) for f, dx in parts)
        return s.comm.allreduce(val, op=MPI.SUM)

    F = np.array([integ(lambda f, k=k: f[k]) for k in range(g)])
    if g == 2:
        L = np.array([0.0, 0.0, integ(lambda f: x[0] * f[1] - x[1] * f[0])])
    else:
        L = np.array(
            [
                integ(lambda f: x[1] * f[2] - x[2] * f[1]),
                integ(lambda f: x[2] * f[0] - x[0] * f[2]),
                integ(lambda f: x[0] * f[1] - x[1] * f[0]),
            ]
        )
    return F, L


@pytest.mark.validation
@pytest.mark.parametrize("dim", [2, 3])
def test_resolved_forces_balance_the_sink(dim):
    d = 0.3 if dim == 2 else 0.35
    centres = [[0.3, 0.3, 0.3], [0.7, 0.35, 0.65], [0.45, 0.75, 0.4]]
    s, state, hf, sink = setup(MPI.COMM_WORLD, dim, d, centres)
    F, T, rep = hf.compute(state, sink)
    assert rep.resolved.all()
    sink_F, sink_L = sink_integrals(s)
    g = dim
    scale = np.abs(F[:, :g]).sum()
    assert scale > 0
    np.testing.assert_allclose(F[:, :g].sum(axis=0), sink_F, rtol=0, atol=1e-10 * scale)
    L = T.sum(axis=0) + np.cross(state.x, F).sum(axis=0)
    np.testing.assert_allclose(L, sink_L, rtol=0, atol=1e-10 * np.abs(sink_L).max())


@pytest.mark.validation
@pytest.mark.parametrize("smoothing", [0.0, 0.08], ids=["point", "smoothed"])
@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("law", ["schiller-naumann", "gidaspow"])
def test_mixed_forces_balance_the_sink(dim, smoothing, law):
    """Resolved (penalty) and unresolved (drag-reaction point forces, at the centre or
    spread over a ball, one ball cut by the wall) particles together: their exchange
    forces sum to the fluid's whole sink; angular momentum too with point forces."""
    d = [0.3, 0.02, 0.02, 0.03, 0.3] if dim == 2 else [0.35, 0.03, 0.03, 0.05, 0.35]
    centres = [[0.3, 0.3, 0.3], [0.71, 0.36, 0.64], [0.45, 0.75, 0.4], [0.8, 0.96, 0.2]]
    centres.append([0.62, 0.68, 0.7])
    s, state, hf, sink = setup(MPI.COMM_WORLD, dim, d, centres, smoothing=smoothing, drag_law=law)
    F, T, rep = hf.compute(state, sink)
    np.testing.assert_array_equal(rep.resolved, [True, False, False, False, True])
    sink_F, sink_L = sink_integrals(s)
    Fx = rep.exchange[:, :dim]
    scale = np.abs(Fx).sum()
    np.testing.assert_allclose(Fx.sum(axis=0), sink_F, rtol=0, atol=1e-10 * scale)
    L = T.sum(axis=0) + np.cross(state.x, rep.exchange).sum(axis=0)
    if smoothing == 0:
        np.testing.assert_allclose(L, sink_L, rtol=0, atol=1e-10 * np.abs(sink_L).max())
    else:  # a spread force has a moment about x_i, ~ beta Ls^2 curl u: not given back
        np.testing.assert_allclose(L, sink_L, rtol=1e-2)
    # the unresolved exchange alone is a drag law's share: not a negligible part
    assert np.abs(Fx[1:4]).sum() > 1e-3 * scale


@pytest.mark.validation
@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("law", ["schiller-naumann", "beetstra"])
@pytest.mark.parametrize("kernel", ["ball", "overlap", "centre"])
@pytest.mark.parametrize("varying", [False, True], ids=["linear-p", "varying-grad-p"])
def test_averaged_forces_balance_the_sink(dim, law, kernel, varying):
    """The averaged sink (volume, drag and pressure-gradient force spread over a ball,
    one ball cut by the wall, or by the exact overlaps) with resolved particles: the
    particles' whole forces
    (drag and pressure-gradient force) sum to the fluid's whole sink, phi_u grad p
    included, to round-off; the ball void fraction sees the neighbours. With the
    overlap and centre kernels phi_u is P1 (as the closures' void fraction) and the
    pressure-gradient force its adjoint: a pressure whose gradient varies from cell to
    cell tells that from the cell mean of grad p; the solver's exchange cells hold all
    of phi_u."""
    d = [0.3, 0.05, 0.05, 0.06, 0.3] if dim == 2 else [0.35, 0.06, 0.06, 0.08, 0.35]
    centres = [[0.3, 0.3, 0.3], [0.71, 0.36, 0.64], [0.75, 0.38, 0.62], [0.8, 0.96, 0.2]]
    centres.append([0.62, 0.68, 0.7])
    s, state, hf, sink = setup(
        MPI.COMM_WORLD,
        dim,
        d,
        centres,
        sink="averaged",
        smoothing=0.1 if kernel == "ball" else 0.0,
        drag_law=law,
        void_fraction_kernel=kernel,
        pressure=varying_pressure if varying else None,
    )
    F, T, rep = hf.compute(state, sink)
    np.testing.assert_array_equal(rep.resolved, [True, False, False, False, True])
    sink_F, _ = sink_integrals(s)
    scale = np.abs(F[:, :dim]).sum()
    np.testing.assert_allclose(F[:, :dim].sum(axis=0), sink_F, rtol=0, atol=1e-10 * scale)
    un = slice(1, 4)
    assert np.abs(rep.exchange[un]).sum() > 1e-3 * scale
    # what the fluid step integrates (its exchange cells) is all of phi_u
    assert pressure_fraction_on_exchange_cells(s) > 0
    if not varying:
        # the pressure-gradient force is the mean of grad p = (2, -1): exactly -V (2, -1)
        gp = np.zeros(dim)
        gp[:2] = (2.0, -1.0)
        pressure = F[un, :dim] - rep.exchange[un, :dim]
        np.testing.assert_allclose(pressure, -state.volume[un, None] * gp, rtol=1e-10)


def vans_setup(comm, dim, d, centres, kernel, filt=0.0, model="A"):
    """``setup`` for VANS with the kernel, filter and model given, Gidaspow, and the
    ``varying_pressure``."""
    return setup(
        comm,
        dim,
        d,
        centres,
        sink="vans",
        smoothing=0.1 if kernel == "ball" else 0.0,
        solver=lambda *a, **k: VANSSolver(*a, model=model, **k),
        pressure=varying_pressure,
        drag_law="gidaspow",
        void_fraction_kernel=kernel,
        void_fraction_filter=filt,
    )


@pytest.mark.validation
@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize(
    "kernel, filt, model",
    [
        ("ball", 0.0, "A"),
        ("centre", 0.0, "A"),
        ("overlap", 0.0, "A"),
        ("overlap", 0.1, "A"),
        ("overlap", 0.0, "B"),
    ],
    ids=["ball", "centre", "overlap", "overlap-filtered", "overlap-model-B"],
)
def test_vans_forces_balance_the_sink(dim, kernel, filt, model):
    """VANS, every kernel, with and without the Helmholtz filter: the particles' whole
    forces (drag and pressure-gradient force) sum to the fluid's sink, the exchange
    ``R u - M`` plus the reaction ``(1 - alpha) grad p`` of model A's ``-alpha grad p``,
    to round-off (the pressure-gradient force is the adjoint of the void fraction's
    projection; the cell mean of grad p would miss it by 0.7 % in a fixed bed). One
    particle is cut by the outlet: with ``"overlap"`` it counts with its part inside.
    Model B: the fluid carries -grad p itself, and the particles' whole force (the drag
    over the void fraction) is the exchange alone."""
    d = [0.01, 0.012, 0.01, 0.011, 0.012] if dim == 2 else [0.03, 0.035, 0.03, 0.03, 0.035]
    centres = [[0.3, 0.3, 0.3], [0.71, 0.36, 0.64], [0.72, 0.37, 0.62], [0.8, 0.93, 0.2]]
    centres.append([1.0 - 0.3 * d[4], 0.55, 0.45])  # cut by the outlet x = 1
    s, state, hf, sink = vans_setup(MPI.COMM_WORLD, dim, d, centres, kernel, filt, model)
    F, _, rep = hf.compute(state, sink)
    assert not rep.resolved.any()
    u, p = ufl.split(s.solution)
    ex = s.exchange
    dx = ufl.Measure("dx", s.mesh, metadata={"quadrature_degree": ex.degree})
    f = ex.resistance * u - ex.momentum
    if model == "A":
        f = f - (1 - s.alpha) * ufl.grad(p)

    def integ(e):
        return s.comm.allreduce(fem.assemble_scalar(fem.form(e * dx)), op=MPI.SUM)

    sink_F = np.array([integ(f[k]) for k in range(dim)])
    scale = np.abs(F[:, :dim]).sum()
    np.testing.assert_allclose(F[:, :dim].sum(axis=0), sink_F, rtol=0, atol=1e-10 * scale)
    # each part on its own: the drag against the exchange, the pressure-gradient force
    # against (1 - alpha) grad p (a small part of the whole here)
    pressure = F[:, :dim] - rep.exchange[:, :dim]
    if model == "A":
        p_sink = np.array([integ(-(1 - s.alpha) * ufl.grad(p)[k]) for k in range(dim)])
        np.testing.assert_allclose(
            pressure.sum(axis=0), p_sink, rtol=0, atol=1e-10 * np.abs(pressure).sum()
        )
    else:  # the drag over alpha: above model A's drag by 1/alpha, no pressure force
        np.testing.assert_array_equal(pressure, 0.0)
        a_model = vans_setup(MPI.COMM_WORLD, dim, d, centres, kernel)
        _, _, rep_a = a_model[2].compute(a_model[1], a_model[3])
        ratio = rep.exchange[:, :dim] / rep_a.exchange[:, :dim]
        np.testing.assert_allclose(ratio, ratio[:, :1] * np.ones(dim), rtol=1e-10)
        assert np.all(ratio > 1.0)
        if dim == 3:  # the closures see the fluid's alpha itself: the divisor, exactly
            np.testing.assert_allclose(ratio[:, 0], 1 / rep.void_fraction, rtol=1e-10)
    # and the solid is all there
    share = sink.kernel.share
    solid = integ((1 - s.alpha) * ufl.as_ufl(1.0))
    expect = (state.volume * share).sum()
    assert solid == pytest.approx(expect, rel=1e-9)
    if kernel == "overlap":  # the part inside x < 1 of a disk / sphere at 1 - 0.3 d
        r, c = d[4] / 2, 0.2 * d[4]  # the cap outside: height c
        if dim == 2:
            seg = r * r * np.arccos((r - c) / r) - (r - c) * np.sqrt(2 * r * c - c * c)
            exact, tol = 1 - seg / (np.pi * r * r), 1e-9
        else:
            exact, tol = 1 - c * c * (3 * r - c) / (4 * r**3), 1e-2  # (3D quadrature)
        assert share[-1] == pytest.approx(exact, rel=tol)
        assert np.all(share[:-1] > 1 - 1e-9)
    else:
        np.testing.assert_array_equal(share, 1.0)


def test_averaged_void_fraction_is_the_packing_s():
    """The ball void fraction of a particle inside a uniform square lattice of disks
    (solid fraction pi/4 (d/s)^2 = 0.503) is the lattice's, though the cells are larger
    than the spacing, and a lone particle's is 1 - V / |ball| (area fractions here)."""
    d, sp = 0.02, 0.025
    g = np.arange(0.3, 0.7 + 1e-9, sp)
    lattice = [[a, b, 0] for a in g for b in g]
    lone = [0.15, 0.15, 0]
    s, state, hf, sink = setup(
        MPI.COMM_WORLD,
        2,
        d,
        [*lattice, lone],
        sink="averaged",
        smoothing=0.08,
        drag_law="beetstra",
        void_fraction_3d=False,
    )
    mid = int(np.argmin(np.linalg.norm(state.x[:-1, :2] - 0.5, axis=1)))
    phi = np.pi / 4 * (d / sp) ** 2
    assert 1 - sink.void_fraction[mid] == pytest.approx(phi, rel=0.01)  # measured 0.4 %
    # the lone disk's ball: exactly its area over the ball's, since every cell the disk
    # touches lies inside the ball (the ball mean of a cell-wise fraction is exact there)
    assert 1 - sink.void_fraction[-1] == pytest.approx((d / 0.16) ** 2, rel=1e-10)


@pytest.mark.parametrize("sink", ["drag", "penalty"])
def test_unresolved_particles_follow_the_drag_law(sink):
    centres = [[0.31, 0.52, 0], [0.66, 0.27, 0]]
    s, state, hf, ps = setup(MPI.COMM_WORLD, 2, 0.02, centres, sink)  # d/h = 0.64
    F, T, rep = hf.compute(state, ps)
    assert not rep.resolved.any()
    u, gp = hf.probe.evaluate(state.x)
    law = hf.params.drag_law
    ref = drag_force(u - state.v[:, :2], state.r, 1000.0, 1e-3, 2, law) - state.volume[:, None] * gp
    np.testing.assert_allclose(F[:, :2], ref, rtol=1e-12)
    assert np.all(T == 0)
    # "penalty": the particles' volume is in chi_s; "drag": only in the solid fraction
    assert (s.chi.x.array.max() > 0) == (sink == "penalty")
    assert s.solid_fraction.x.array.max() > 0


def three_disks_in_one_cell(r=0.003):
    """Centres of three disks of radius r inside the triangle of the 32 x 32 unit square
    that holds (0.5, 0.5) (around its incentre, no overlap), and that triangle's area."""
    msh = rectangle(MPI.COMM_SELF, (0, 0), (1, 1), (32, 32)).mesh
    c = int(CellLocator.of(msh).locate(np.array([[0.501, 0.502, 0.0]]))[0])
    X = msh.geometry.x[msh.geometry.dofmap[c], :2]
    edges = [np.linalg.norm(X[(k + 1) % 3] - X[(k + 2) % 3]) for k in range(3)]
    centre = (edges[0] * X[0] + edges[1] * X[1] + edges[2] * X[2]) / sum(edges)
    e1, e2 = X[1] - X[0], X[2] - X[0]
    area = 0.5 * abs(e1[0] * e2[1] - e1[1] * e2[0])
    inradius = 2 * area / sum(edges)
    off = 1.5 * r
    assert off + r < inradius and off * np.sqrt(3) > 2 * r  # inside the cell, apart
    th = 2 * np.pi * np.arange(3) / 3 + 0.1
    pts = centre + off * np.column_stack([np.cos(th), np.sin(th)])
    return [[px, py, 0.0] for px, py in pts], area


@pytest.mark.parametrize("law", ["di-felice", "beetstra"])
@pytest.mark.parametrize("sink", ["drag", "penalty"])
def test_dense_closures_see_the_local_void_fraction(law, sink):
    """Three unresolved disks in one cell, one alone elsewhere: each drag law sees one
    minus the solid fraction of its cell (the disks' area over the cell's), converted to
    the equivalent 3D value (Hoomans et al. 1996) unless switched off, bounded below;
    the force is that closure's at that void fraction, plus the pressure-gradient force."""
    r = 0.003
    centres, area = three_disks_in_one_cell(r)
    centres.append([0.2, 0.8, 0.0])
    cell_area = 0.5 / 32**2
    alpha_2d = np.array([1 - 3 * np.pi * r**2 / area] * 3 + [1 - np.pi * r**2 / cell_area])
    alpha_3d = 1 - 2 / np.sqrt(np.pi * np.sqrt(3)) * (1 - alpha_2d) ** 1.5
    for kw, alpha in (
        ({}, alpha_3d),
        ({"void_fraction_3d": False}, alpha_2d),
        ({"min_void_fraction": 0.97}, np.maximum(alpha_3d, 0.97)),
    ):
        s, state, hf, ps = setup(MPI.COMM_SELF, 2, 2 * r, centres, sink, drag_law=law, **kw)
        F, _, rep = hf.compute(state, ps)
        assert not rep.resolved.any()
        np.testing.assert_allclose(rep.void_fraction, alpha, rtol=1e-12)
        u, gp = hf.probe.evaluate(state.x)
        ref = get_law(law).force(u - state.v[:, :2], state.r, 1000.0, 1e-3, 2, alpha)
        np.testing.assert_allclose(F[:, :2], ref - state.volume[:, None] * gp, rtol=1e-12)
    # denser cell, more resistance per particle than the lone disk at the same slip
    b = get_law(law).beta(0.01, r, 1000.0, 1e-3, 2, alpha_3d)
    assert b[0] > b[3] and alpha_2d[0] < 0.85 < alpha_2d[3]


@pytest.mark.mpi
@pytest.mark.skipif(MPI.COMM_WORLD.size < 2, reason="needs mpirun -n 2")
@pytest.mark.parametrize("smoothing", [0.0, 0.05])
def test_forces_parallel_equal_serial(smoothing):
    centres = [[0.3, 0.3, 0], [0.7, 0.5, 0], [0.5, 0.8, 0], [0.2, 0.7, 0], [0.5, 0.5, 0]]
    d = [0.25, 0.02, 0.25, 0.03, 0.02]  # resolved and unresolved, one on a partition face
    par = setup(MPI.COMM_WORLD, 2, d, centres, smoothing=smoothing)
    ser = setup(MPI.COMM_SELF, 2, d, centres, smoothing=smoothing)
    Fp, Tp, _ = par[2].compute(par[1], par[3])
    Fs, Ts, _ = ser[2].compute(ser[1], ser[3])
    np.testing.assert_allclose(Fp, Fs, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(Tp, Ts, rtol=1e-10, atol=1e-14)


@pytest.mark.mpi
@pytest.mark.skipif(MPI.COMM_WORLD.size < 2, reason="needs mpirun -n 2")
@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("kernel", ["ball", "overlap"])
def test_averaged_forces_parallel_equal_serial(dim, kernel):
    """The averaged sink on 2 ranks (balls or overlaps across the partition; with the
    overlap kernel the P1 pressure fraction and its adjoint, under a pressure whose
    gradient varies from cell to cell): the same forces and void fractions as serially."""
    centres = [[0.3, 0.3, 0.3], [0.7, 0.5, 0.4], [0.5, 0.52, 0.6], [0.2, 0.7, 0.5]]
    centres.append([0.5, 0.5, 0.5])
    d = [0.3, 0.05, 0.05, 0.06, 0.05] if dim == 2 else [0.35, 0.06, 0.06, 0.08, 0.06]
    kw = dict(sink="averaged", smoothing=0.1, drag_law="beetstra")
    if kernel == "overlap":
        kw.update(
            smoothing=0.0,
            void_fraction_kernel="overlap",
            pressure=varying_pressure,
        )
    par = setup(MPI.COMM_WORLD, dim, d, centres, **kw)
    ser = setup(MPI.COMM_SELF, dim, d, centres, **kw)
    Fp, _, rp = par[2].compute(par[1], par[3])
    Fs, _, rs = ser[2].compute(ser[1], ser[3])
    np.testing.assert_allclose(Fp, Fs, rtol=1e-9, atol=1e-12 * np.abs(Fs).max())
    np.testing.assert_allclose(rp.void_fraction, rs.void_fraction, rtol=1e-12)
    # the fluid's side on 2 ranks: its whole sink (phi_u's ghosts included) balances the
    # forces, and the exchange cells of each rank hold all of its phi_u
    s = par[0]
    sink_F, _ = sink_integrals(s)
    scale = np.abs(Fp[:, :dim]).sum()
    np.testing.assert_allclose(Fp[:, :dim].sum(axis=0), sink_F, rtol=0, atol=1e-10 * scale)
    pressure_fraction_on_exchange_cells(s)


@pytest.mark.mpi
@pytest.mark.skipif(MPI.COMM_WORLD.size < 2, reason="needs mpirun -n 2")
@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize(
    "kernel, filt, model",
    [("ball", 0.0, "A"), ("centre", 0.0, "A"), ("overlap", 0.1, "A"), ("overlap", 0.0, "B")],
    ids=["ball", "centre", "overlap-filtered", "overlap-model-B"],
)
def test_vans_forces_parallel_equal_serial(dim, kernel, filt, model):
    """VANS on 2 ranks (particles and their spreading across the partition, one on the
    partition face, one cut by the outlet): the same forces, void fractions and shares
    as serially, for every kernel, the filter and model B."""
    centres = [[0.3, 0.3, 0.3], [0.7, 0.5, 0.4], [0.5, 0.52, 0.6], [0.2, 0.7, 0.5]]
    centres.append([0.5, 0.5, 0.5])
    centres.append([0.996, 0.4, 0.6])
    d = [0.01, 0.012, 0.01, 0.011, 0.012, 0.012]
    if dim == 3:
        d = [0.03, 0.035, 0.03, 0.03, 0.035, 0.035]
    par = vans_setup(MPI.COMM_WORLD, dim, d, centres, kernel, filt, model)
    ser = vans_setup(MPI.COMM_SELF, dim, d, centres, kernel, filt, model)
    Fp, _, rp = par[2].compute(par[1], par[3])
    Fs, _, rs = ser[2].compute(ser[1], ser[3])
    np.testing.assert_allclose(Fp, Fs, rtol=1e-9, atol=1e-12 * np.abs(Fs).max())
    np.testing.assert_allclose(rp.void_fraction, rs.void_fraction, rtol=1e-10)
    np.testing.assert_allclose(par[3].kernel.share, ser[3].kernel.share, rtol=1e-12)


def test_exchange_quadrature_serves_every_user():
    """The averaged sinks' cell constants are exact at degree 2k, the point sink's
    polynomials need 4k: enabling the exchange again for a point sink raises the degree
    (never lowers it), and a second pressure-fraction space is refused."""
    tm = rectangle(MPI.COMM_WORLD, (0, 0), (1, 1), (4, 4))
    s = FluidSolver(tm, {Tags.INLET: Outlet(), Tags.WALL: Wall(), Tags.OUTLET: Outlet()})
    k = s.degree
    assert s.enable_exchange("P1", cell_constant=True).degree == 2 * k
    assert s.enable_exchange("P1").degree == 4 * k
    assert s.enable_exchange("P1", cell_constant=True).degree == 4 * k
    with pytest.raises(ValueError, match="another pressure_fraction space"):
        s.enable_exchange("DG0")
