"""The VANS form of the pressure-correction scheme (models A and B): BDF2's second order
in time with a void fraction that varies in space and time, Taylor-Hood's rates at its
steady state, the projection fluid's steps with alpha = 1, the mass balance, and a
checkpoint that continues bitwise (the kept velocity preconditioner built from the void
fraction it was built with)."""

from __future__ import annotations

import numpy as np
import pytest
import ufl
from dolfinx import fem
from mpi4py import MPI

from fem_dem.fluid import FluidParameters, FluidSolver, VANSSolver
from fem_dem.fluid.verification import convergence_rates, errors, mms_vans
from fem_dem.mesh import Tags, rectangle
from tests.fluid.test_mms import assert_rates
from tests.fluid.test_vans import MU, channel, vans_errors, vans_transient_errors


@pytest.mark.mms
@pytest.mark.parametrize(
    "model, dts, pressure, factor",
    [("A", (0.05, 0.025, 0.0125), 1.8, 2.5), ("B", (0.025, 0.0125, 0.00625), 1.6, 4.5)],
)
def test_vans_projection_bdf2_temporal_rate(model, dts, pressure, factor):
    """Second order in the velocity, as the Navier-Stokes projection scheme: model A
    measured 1.79, 1.89 (u) and 2.05, 1.97 (p) from dt = 0.05 to 0.0125, errors 2.0x (u)
    and 0.66x (p) the coupled scheme's at the smallest step; model B reaches second order
    later: 1.87, 1.93 (u) and 1.67, 1.80 (p) from 0.025 to 0.00625, u 4.1x the coupled
    scheme's at 0.0125."""
    dts = np.array(dts)
    E = np.array([vans_transient_errors(dt, "projection", model) for dt in dts])
    ru, rp = convergence_rates(E[:, 0], dts), convergence_rates(E[:, 1], dts)
    print(f"VANS-{model} projection u L2", E[:, 0], ru, "p L2", E[:, 1], rp)
    assert np.all(ru >= 1.75) and ru[-1] > ru[0]
    assert np.all(rp >= pressure - 0.1) and rp[-1] >= pressure
    ref = vans_transient_errors(dts[-1], "coupled", model)
    assert E[-1, 0] < factor * ref[0] and E[-1, 1] < factor * ref[1]


def steady_errors(N, model):
    """(u L2, u H1, p L2) of the steady VANS MMS (``test_vans.vans_errors``' case)
    reached by the projection scheme's steps from rest (dt = 1.6 / N: the same CFL on
    every mesh)."""
    case = mms_vans(2)
    tm = rectangle(MPI.COMM_WORLD, (0, 0), (1, 1), (N, N))
    params = FluidParameters(rho=1.0, mu=MU, K=MU / 10, scheme="projection")
    s = VANSSolver(tm, case.dirichlet_conditions(), params, superficial_inlet=False, model=model)
    s.set_void_fraction(case.alpha)
    s.source = case.source(s, convection=True)
    s.mass_source = case.mass_source(s)
    s.chi.interpolate(case.chi)
    s.u_s.interpolate(case.u_s)
    n = s.march_to_steady(1.6 / N)
    x = ufl.SpatialCoordinate(s.mesh)
    e = np.array(errors(s, case.u_ufl(x), case.p_ufl(x)))
    print(f"VANS-{model} projection steady N={N}: {n} steps, errors {e}")
    return e


@pytest.mark.mms
@pytest.mark.parametrize("model", ["A", "B"])
def test_vans_projection_steady_state_spatial_rates(model):
    """Its steady state has Taylor-Hood's rates (model A measured 3.17, 3.24 in u L2 on
    8, 16, 32 cells; B 3.11, 3.06), the errors within 1 % of Newton's coupled ones at
    32 cells (116-124 steps)."""
    Ns = [8, 16, 32]
    E = np.array([steady_errors(N, model) for N in Ns])
    assert_rates(Ns, E, (2.8, 1.8, 1.8))
    ref = vans_errors(2, Ns[-1], model=model)
    assert np.all(E[-1] < 1.05 * ref), (E[-1], ref)


def test_unit_void_fraction_is_the_projection_fluid():
    """alpha = 1: five steps of the VANS projection scheme equal the Navier-Stokes
    projection scheme's to round-off."""
    a = channel(MPI.COMM_SELF, FluidSolver)
    b = channel(MPI.COMM_SELF, VANSSolver)
    for s in (a, b):
        s.params.scheme = "projection"
    for _ in range(5):
        a.step(2e-3)
        b.step(2e-3)
    scale = np.abs(a.solution.x.array).max()
    np.testing.assert_allclose(b.solution.x.array, a.solution.x.array, rtol=0, atol=1e-10 * scale)


@pytest.mark.parametrize("model", ["A", "B"])
def test_mass_balance_and_checkpoint(model):
    """A void-fraction dip across the channel, changing in time: the flux of alpha u in
    equals the flux out plus the volume integral of d(alpha)/dt within 2e-3 of the
    inflow (the corrected velocity is L2-projected onto P2: not exactly solenoidal, as
    in the Navier-Stokes projection scheme); a state_dict round trip continues bitwise,
    the kept velocity preconditioner rebuilt from the void fraction it was built with."""

    def alpha_at(t):
        return lambda x: 1.0 - (0.4 + 0.1 * np.sin(50 * t)) * np.exp(
            -(((x[0] - 0.02) / 0.004) ** 2)
        )

    def solver():
        s = channel(MPI.COMM_SELF, VANSSolver, model=model)
        s.params.scheme = "projection"
        return s

    s = solver()
    dt = 2e-3
    for k in range(8):
        s.set_void_fraction(alpha_at((k + 1) * dt))
        s.step(dt)
    assert s.pressure_correction.kept is not None and "alpha" in s.pressure_correction.kept
    m = s.fluid_mass_balance(Tags.INLET, Tags.OUTLET)
    V = s.alpha.function_space
    a2, a1, a0 = (fem.Function(V) for _ in range(3))
    a2.interpolate(alpha_at(8 * dt))
    a1.interpolate(alpha_at(7 * dt))
    a0.interpolate(alpha_at(6 * dt))
    storage = fem.assemble_scalar(fem.form((1.5 * a2 - 2.0 * a1 + 0.5 * a0) / dt * ufl.dx))
    print("imbalance", m["imbalance"], "storage", storage, "inflow", m["inflow"])
    assert abs(m["imbalance"] - storage) < 2e-3 * m["inflow"]
    assert abs(storage) > 1e-2 * m["inflow"]
    t = solver()
    t.load_state_dict(s.state_dict())
    for k in (9, 10):
        for r in (s, t):
            r.set_void_fraction(alpha_at(k * dt))
            r.step(dt)
    np.testing.assert_array_equal(t.solution.x.array, s.solution.x.array)


def duct_3d(comm):
    """A 3D duct (VANS, projection scheme: the grad-div term by component) with a void
    fraction dip about x = 0.15 m only: on 2 ranks most cells of one rank see alpha = 1
    exactly, the other's the dip."""
    from fem_dem.fluid import Inlet, Outlet, Wall
    from fem_dem.mesh import box

    tm = box(comm, (0, 0, 0), (0.2, 0.04, 0.04), (16, 4, 4))
    bcs = {Tags.INLET: Inlet(U=0.2), Tags.WALL: Wall(), Tags.OUTLET: Outlet()}
    params = FluidParameters(rho=998.0, mu=1e-3, scheme="projection")
    s = VANSSolver(tm, bcs, params)
    s.set_void_fraction(lambda x: 1.0 - 0.4 * np.exp(-(((x[0] - 0.15) / 0.01) ** 2)))
    for _ in range(4):
        s.step(1e-2)
    u = s.solution.sub(0)
    form = fem.form(ufl.inner(u, u) * ufl.dx + s.solution.sub(1) ** 2 * ufl.dx)
    return s, s.comm.allreduce(fem.assemble_scalar(form), op=MPI.SUM)


@pytest.mark.mpi
@pytest.mark.skipif(MPI.COMM_WORLD.size < 2, reason="needs mpirun -n 2")
def test_vans_projection_3d_parallel_equals_serial():
    """The 3D VANS projection step with its grad-div term, whose change where alpha < 1
    is assembled on those cells only: the same answer on 2 ranks as on 1 (the norms of
    u and p after four steps to the solvers' tolerance), whichever rank holds the dip."""
    s, par = duct_3d(MPI.COMM_WORLD)
    assert s.pressure_correction.graddiv
    _, ser = duct_3d(MPI.COMM_SELF)
    assert par == pytest.approx(ser, rel=1e-7)
