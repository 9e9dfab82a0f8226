"""The projection (incremental pressure-correction) scheme: BDF2 in time (Dirichlet and
traction outlets), Taylor-Hood's spatial rates and DFG 2D-1 at its steady state, the
filter's Darcy law and a penalized block at the filter case's time steps, the same
answer on 1 and 2 ranks."""

from __future__ import annotations

import numpy as np
import pytest
import ufl
from dolfinx import fem
from mpi4py import MPI

from fem_dem.cases.dfg import run_dfg
from fem_dem.cases.filter_channel import FilterChannel, FilterGeometry
from fem_dem.fluid import FluidParameters, FluidSolver, Inlet, Outlet, Wall
from fem_dem.fluid.verification import convergence_rates, errors, mms_steady
from fem_dem.mesh import Tags, box, rectangle, retag_walls

from .test_mms import MU, assert_rates, steady_errors, transient_errors


def dirichlet_mms_errors(dt, scheme):
    """(u L2, p L2) at T = 1 of the transient MMS with the exact velocity on the whole
    boundary (``test_mms.transient_errors``)."""
    e = transient_errors(dt, scheme=scheme, dirichlet=True)
    return e[0], e[2]


@pytest.mark.mms
def test_projection_bdf2_temporal_rate():
    """Rotational incremental pressure correction with BDF2: second order in the velocity
    (measured 1.36, 1.57, 1.80, 1.91 from dt = 0.2 to 0.0125: it reaches 2 from below)
    and in the pressure (2.19, 2.18, 2.00, 1.93), errors within 2.5x of the coupled
    scheme's at the smallest step."""
    dts = np.array([0.05, 0.025, 0.0125])
    E = np.array([dirichlet_mms_errors(dt, "projection") for dt in dts])
    ru, rp = convergence_rates(E[:, 0], dts), convergence_rates(E[:, 1], dts)
    print("projection u L2", E[:, 0], "rates", ru, "p L2", E[:, 1], "rates", rp)
    assert np.all(ru >= 1.75) and ru[-1] > ru[0]
    assert np.all(rp >= 1.8)
    ref = dirichlet_mms_errors(dts[-1], "coupled")
    assert E[-1, 0] < 2.5 * ref[0] and E[-1, 1] < 2.5 * ref[1]


@pytest.mark.mms
def test_projection_traction_outlet_bdf2_rate():
    """The MMS of the coupled scheme's BDF2 test: the exact traction on the outlet, where
    the manufactured pressure varies in time. The outlet pressure comes from the traction
    (its tangential form, with the end-of-step correction implicit) and the velocity
    step's outlet condition from the extrapolated velocity: second order in u and p
    (measured 1.89, 1.93 and 2.19, 2.08 from dt = 0.05 to 0.0125; u 1.3 times the coupled
    scheme's error at the smallest step, p 0.44 times). An outlet pressure from the normal
    derivative (``mu n.grad(u*) n - g.n``) would only repeat the step's own ``p^n``: a floor
    of 1e-3 in u, 1.7e-2 in p, falling with neither dt nor h."""
    dts = np.array([0.05, 0.025, 0.0125])
    E = np.array([transient_errors(dt, scheme="projection") for dt in dts])
    ru, rp = convergence_rates(E[:, 0], dts), convergence_rates(E[:, 2], dts)
    print("projection, traction outlet: u L2", E[:, 0], ru, "p L2", E[:, 2], rp)
    assert np.all(ru >= 1.8) and np.all(rp >= 1.8)
    ref = transient_errors(dts[-1], scheme="coupled")
    assert E[-1, 0] < 2.0 * ref[0] and E[-1, 2] < 2.0 * ref[2]


def test_projection_traction_outlet_stable_at_large_viscous_steps():
    """The outlet pressure's tangential correction is implicit: at mu dt / (rho h^2) = 5
    (32 x 32 cells, dt = 0.05), where an explicit one blows up (it is stable only below
    about 0.2), the errors are the coupled scheme's within 1.5x (measured u 1.19x, p 0.48x;
    20 at 64 x 64 cells gave the same errors)."""
    e = transient_errors(0.05, N=32, scheme="projection")
    ref = transient_errors(0.05, N=32, scheme="coupled")
    print("projection", e, "coupled", ref)
    assert e[0] < 1.5 * ref[0] and e[2] < 1.5 * ref[2]


def projection_steady_errors(dim, N, dt=0.2):
    """(u L2, u H1, p L2) of the steady NS-Brinkman MMS (``test_mms.steady_errors``'
    case) reached by the projection scheme's steps from rest."""
    case = mms_steady(dim)
    if dim == 2:
        tm = rectangle(MPI.COMM_WORLD, (0, 0), (1, 1), (N, N))
    else:
        tm = box(MPI.COMM_WORLD, (0, 0, 0), (1, 1, 1), (N, N, N))
    params = FluidParameters(rho=1.0, mu=MU, K=MU / 10, scheme="projection")
    s = FluidSolver(tm, case.conditions(MU), params)
    s.source = case.source(s, convection=True)
    s.chi.interpolate(case.chi)
    s.u_s.interpolate(case.u_s)
    n = s.march_to_steady(dt)
    x = ufl.SpatialCoordinate(s.mesh)
    e = np.array(errors(s, case.u_ufl(x), case.p_ufl(x)))
    print(f"projection steady MMS {dim}D N={N}: {n} steps, errors {e}")
    return e


@pytest.mark.mms
def test_projection_steady_state_spatial_rates_2d():
    """The projection scheme's steady state (SUPG without grad-div, its outlet pressure
    from the traction) has Taylor-Hood's rates: measured 3.09, 3.07 (u L2), 2.05, 2.03
    (u H1), 2.26, 2.05 (p L2) on 8, 16, 32 cells, the errors within 7 % of Newton's
    coupled ones at 8 and 16 cells (110-600 steps of 0.2, CFL 1.6 at N = 8). The outlet
    pressure must come from the tangential derivatives: from the normal one the scheme
    converges to u L2 errors of 0.065 and 0.024, first order."""
    Ns = [8, 16, 32]
    E = np.array([projection_steady_errors(2, N) for N in Ns])
    assert_rates(Ns, E, (2.8, 1.8, 1.8))
    ref = steady_errors(2, Ns[-1], True)
    assert np.all(E[-1] < 1.25 * ref), (E[-1], ref)


@pytest.mark.mms
@pytest.mark.slow
def test_projection_steady_state_spatial_rates_3d():
    """As in 2D on 3, 5, 8 cells per side (measured 3.05, 3.14; 1.91, 2.04; 2.28, 2.20;
    slow: about 76 s)."""
    Ns = [3, 5, 8]
    E = np.array([projection_steady_errors(3, N) for N in Ns])
    assert_rates(Ns, E, (2.8, 1.8, 1.8))


@pytest.mark.validation
def test_projection_dfg_2d1():
    """DFG 2D-1 (Re = 20) by the projection scheme's steps of 0.05 from rest: c_D within
    5e-3 of the reference as Newton's (measured 1.7e-4 against Newton's 9.0e-5 on this
    mesh, c_L 2.6e-3 against 4.3e-3, dp 3.9e-3 against 4.0e-3), and within 1e-4 of
    Newton's c_D."""
    r = run_dfg(h_cylinder=0.005, h_max=0.04, stabilization=True, scheme="projection")
    n = run_dfg(h_cylinder=0.005, h_max=0.04, stabilization=True)
    e = r.errors()
    print(f"projection DFG 2D-1: c_D={r.c_D:.6f} c_L={r.c_L:.6f} dp={r.dp:.6f} {e}")
    assert e["c_D"] < 5e-3 and e["c_L"] < 2e-2 and e["dp"] < 1e-2
    assert r.c_D == pytest.approx(n.c_D, rel=1e-4)


def test_projection_filter_darcy_at_large_steps():
    """The clean filter at the rig's inlet speed (0.885 m/s) with the case's steps (1 ms,
    CFL ~ 1 at the filter): the pressure drop across the filter is Darcy's within 1 %,
    as with the coupled scheme, and the flux through the filter is the inflow's."""
    geo = FilterGeometry(h_filter=1e-3, h_coarse=4e-3)
    case = FilterChannel(U=0.885, ramp_time=0.002, geometry=geo)
    case.solver.params.scheme = "projection"
    for _ in range(30):
        case.solver.step(1e-3)
    dp = case.pressure_drop()["filter"]
    ref = case.darcy_pressure_drop()
    print(f"projection: filter dp {dp:.5g} Pa, Darcy {ref:.5g} Pa")
    assert dp == pytest.approx(ref, rel=1e-2)
    s = case.solver
    x0, x1 = geo.x_filter
    from fem_dem.fluid.probes import cross_section_mean

    ux = s.solution.sub(0).collapse().sub(0).collapse()
    flux = cross_section_mean(ux, 0.5 * (x0 + x1), 0.0, geo.height) * geo.height
    assert flux == pytest.approx(case.U * geo.height, rel=2e-3)


def block_leak(scheme, dt=1e-3, steps=10):
    """Mean speed inside an impermeable penalized block (chi = 1, K = 1e-10 m^2) in a
    channel at 0.1 m/s, over the block's volume, and the inflow speed."""
    tm = rectangle(MPI.COMM_WORLD, (0, 0), (0.02, 0.01), (80, 40))
    s = FluidSolver(
        tm,
        {Tags.INLET: Inlet(U=0.1), Tags.WALL: Wall(), Tags.OUTLET: Outlet()},
        FluidParameters(rho=1000.0, mu=1e-3, K=1e-10, scheme=scheme),
    )

    def inside(x):
        return (np.abs(x[0] - 0.01) < 0.002) & (np.abs(x[1] - 0.005) < 0.002)

    s.chi.interpolate(lambda x: inside(x).astype(float))
    for _ in range(steps):
        s.step(dt)
    u = ufl.split(s.solution)[0]
    dx = ufl.Measure("dx", domain=s.mesh, metadata={"quadrature_degree": 4})

    def integral(e):
        return s.comm.allreduce(fem.assemble_scalar(fem.form(e * dx)), op=MPI.SUM)

    core = fem.Function(s.chi.function_space)  # the block less two cells on each side
    core.interpolate(
        lambda x: ((np.abs(x[0] - 0.01) < 0.0015) & (np.abs(x[1] - 0.005) < 0.0015)).astype(float)
    )
    return np.sqrt(integral(core * ufl.dot(u, u)) / integral(core))


@pytest.mark.parametrize("dt", [1e-3, 1e-2])
def test_penalized_block_stays_penalized(dt):
    """An impermeable block (sigma = mu/K = 1e7 Pa s/m^2, against rho/dt = 1e6 or 1e5)
    at the case's time step and ten times it, 0.1 m/s around it: inside it (two cells in
    from its faces) the liquid moves at the coupled scheme's speed (the Darcy seepage of
    the penalty, < 1 % of the inflow), not faster: the projection's correction carries the
    resistance, so the splitting lets nothing leak through."""
    leak_p, leak_c = block_leak("projection", dt), block_leak("coupled", dt)
    print(f"dt {dt}: RMS speed in the block: projection {leak_p:.3g} m/s, coupled {leak_c:.3g}")
    assert leak_c < 1e-2 * 0.1
    assert leak_p == pytest.approx(leak_c, rel=0.05)


def test_projection_3d_filter_channel_stays_bounded():
    """The 3D filter channel (the rig's 31.4 mm depth, cells of 5 to 8 mm, cell Reynolds
    numbers in the thousands), uniform inflow at 0.885 m/s, steps of 2 ms to 0.08 s:
    the liquid's speed stays that of a duct flow developing from a plug (the coupled
    scheme's maximum on such a mesh: 1.41 m/s). The projection step carries the
    grad-div term by component for this (``graddiv_forms``): without it the same flow
    reached 3.4 m/s by 0.08 s (and 13 m/s at 0.1 s on a like mesh before it blew up)."""
    case = FilterChannel(
        U=0.885,
        geometry=FilterGeometry(h_filter=5e-3, h_coarse=8e-3, fine_width=0.02),
        fluid=FluidParameters(rho=998.0, mu=1e-3, scheme="projection"),
        depth=0.0314,
    )
    assert case.solver.mesh.geometry.dim == 3
    speeds = []
    for _ in range(40):
        case.solver.step(2e-3)
        speeds.append(case.max_speed())
    print("max speed every 10 steps", speeds[9::10])
    assert case.solver.pressure_correction.graddiv
    assert max(speeds) < 1.6
    assert speeds[-1] > 0.885  # the flow is there


@pytest.mark.mpi
@pytest.mark.skipif(MPI.COMM_WORLD.size < 2, reason="needs mpirun -n 2")
def test_projection_parallel_equals_serial():
    out = []
    for comm in (MPI.COMM_WORLD, MPI.COMM_SELF):
        case = FilterChannel(
            U=0.885,
            ramp_time=0.002,
            comm=comm,
            geometry=FilterGeometry(h_filter=1e-3, h_coarse=8e-3),
            fluid=FluidParameters(rho=998.0, mu=1e-3, scheme="projection"),
        )
        for _ in range(4):
            case.solver.step(1e-3)
        out.append([case.pressure_drop()["filter"], case.max_speed()])
    np.testing.assert_allclose(out[0], out[1], rtol=1e-8)


def half_channel_projection(comm, steps=20):
    """Half a channel (symmetry plane on top), parabolic inflow, projection scheme: the
    components have different Dirichlet dofs (two matrix groups)."""
    from fem_dem.fluid import Symmetry

    H, L = 1.0, 4.0
    tm = retag_walls(rectangle(comm, (0, 0), (L, H / 2), (24, 6)), {7: (1, H / 2)})

    def half(x, t):
        return np.vstack([6.0 * x[1] * (H - x[1]) / H**2, 0 * x[0]])

    bcs = {Tags.INLET: Inlet(profile=half), Tags.WALL: Wall(), Tags.OUTLET: Outlet(), 7: Symmetry()}
    # Krylov tolerances well below the 1e-8 at which 1 and 2 ranks are compared (the
    # default velocity tolerance is 1e-8 itself)
    tight = {"u_ksp_rtol": 1e-12, "p_ksp_rtol": 1e-12, "m_ksp_rtol": 1e-12}
    s = FluidSolver(
        tm, bcs, FluidParameters(rho=1.0, mu=0.1, scheme="projection"), petsc_options=tight
    )
    for _ in range(steps):
        s.step(0.1)
    return s


def test_projection_symmetry_half_channel_is_poiseuille():
    """With a symmetry plane the components have their own matrices; the flow settles
    to the half Poiseuille profile (its Dirichlet inflow carried downstream)."""
    s = half_channel_projection(MPI.COMM_WORLD, steps=60)
    assert len(s.pressure_correction.groups) == 2
    X = s.V.tabulate_dof_coordinates()
    u = s.velocity_values()
    exact = 6.0 * X[:, 1] * (1.0 - X[:, 1])
    np.testing.assert_allclose(u[:, 0], exact, atol=2e-3)
    assert np.abs(u[:, 1]).max() < 2e-3


@pytest.mark.mpi
@pytest.mark.skipif(MPI.COMM_WORLD.size < 2, reason="needs mpirun -n 2")
def test_projection_symmetry_on_two_ranks():
    """The matrix groups are decided on all ranks together (a rank away from the
    symmetry plane sees one group): 2 ranks run and give the serial answer."""
    par = half_channel_projection(MPI.COMM_WORLD)
    ser = half_channel_projection(MPI.COMM_SELF)
    vp = par.comm.allreduce(float(np.abs(par.velocity_values()).max()), op=MPI.MAX)
    np.testing.assert_allclose(vp, np.abs(ser.velocity_values()).max(), rtol=1e-8)
