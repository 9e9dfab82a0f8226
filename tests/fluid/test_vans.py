"""The volume-averaged Navier-Stokes solver (VANS, model A): manufactured solutions with a
varying void fraction converge at the Taylor-Hood rates of the fluid solver (2D, 3D);
with alpha = 1 it is the FluidSolver; the mass balance holds; checkpoints keep alpha."""

from __future__ import annotations

import numpy as np
import pytest
import ufl
from dolfinx import fem
from mpi4py import MPI

from fem_dem.fluid import FluidParameters, FluidSolver, Inlet, Outlet, VANSSolver, Wall
from fem_dem.fluid.verification import errors, mms_vans
from fem_dem.mesh import Tags, box, rectangle
from tests.fluid.test_mms import assert_rates

MU = 0.1


def vans_errors(dim, N, stabilization=True, convection=True, comm=MPI.COMM_WORLD, model="A"):
    """Errors (u L2, u H1, p L2) of the steady VANS-Brinkman MMS on an N^dim mesh."""
    case = mms_vans(dim)
    if dim == 2:
        tm = rectangle(comm, (0, 0), (1, 1), (N, N))
    else:
        tm = box(comm, (0, 0, 0), (1, 1, 1), (N, N, N))
    params = FluidParameters(rho=1.0, mu=MU, K=MU / 10, stabilization=stabilization)
    s = VANSSolver(tm, case.dirichlet_conditions(), params, superficial_inlet=False, model=model)
    s.set_void_fraction(case.alpha)
    s.source = case.source(s, convection=convection)
    s.mass_source = case.mass_source(s)
    s.chi.interpolate(case.chi)
    s.u_s.interpolate(case.u_s)
    s.solve_steady(convection=convection)
    x = ufl.SpatialCoordinate(s.mesh)
    return np.array(errors(s, case.u_ufl(x), case.p_ufl(x)))


@pytest.mark.mms
@pytest.mark.parametrize("model", ["A", "B"])
@pytest.mark.parametrize("stabilization", [True, False], ids=["stab", "galerkin"])
def test_vans_rates_2d(stabilization, model):
    Ns = [8, 16, 32]
    E = np.array([vans_errors(2, N, stabilization, model=model) for N in Ns])
    assert_rates(Ns, E, (2.8, 1.8, 1.8))


@pytest.mark.mms
@pytest.mark.parametrize("model", ["A", "B"])
def test_vans_rates_3d(model):
    Ns = [3, 5, 8]
    E = np.array([vans_errors(3, N, model=model) for N in Ns])
    assert_rates(Ns, E, (2.8, 1.8, 1.8))


def test_model_b_is_not_model_a():
    """The two models differ where alpha varies: model B's solver given model A's
    manufactured source misses the solution by far more than the discretization error
    (so the rates of model B above test its own form); a bad model name is refused."""
    case = mms_vans(2)
    tm = rectangle(MPI.COMM_WORLD, (0, 0), (1, 1), (16, 16))
    params = FluidParameters(rho=1.0, mu=MU, K=MU / 10)
    a = VANSSolver(tm, case.dirichlet_conditions(), params, superficial_inlet=False)
    b = VANSSolver(tm, case.dirichlet_conditions(), params, superficial_inlet=False, model="B")
    for s in (a, b):
        s.set_void_fraction(case.alpha)
        s.source = case.source(a, convection=True)  # model A's source for both
        s.mass_source = case.mass_source(s)
        s.chi.interpolate(case.chi)
        s.u_s.interpolate(case.u_s)
        s.solve_steady(convection=True)
    x = ufl.SpatialCoordinate(a.mesh)
    ea = errors(a, case.u_ufl(x), case.p_ufl(x))
    eb = errors(b, case.u_ufl(x), case.p_ufl(x))
    assert eb[2] > 20 * ea[2]
    with pytest.raises(ValueError, match="model must be 'A' or 'B'"):
        VANSSolver(tm, case.dirichlet_conditions(), params, model="C")


def channel(comm, cls, **kw):
    tm = rectangle(comm, (0, 0), (0.04, 0.01), (40, 10))
    bcs = {Tags.INLET: Inlet(U=0.05, profile="parabolic"), Tags.WALL: Wall(), Tags.OUTLET: Outlet()}
    return cls(tm, bcs, FluidParameters(rho=998.0, mu=1e-3, K=1e-8), **kw)


def test_unit_void_fraction_is_the_fluid_solver():
    """alpha = 1: five BDF2 steps of the VANS solver equal the FluidSolver's to
    round-off (the forms are the same equations, written with alpha)."""
    a, b = channel(MPI.COMM_SELF, FluidSolver), channel(MPI.COMM_SELF, VANSSolver)
    for _ in range(5):
        a.step(2e-3)
        b.step(2e-3)
    scale = np.abs(a.solution.x.array).max()
    np.testing.assert_allclose(b.solution.x.array, a.solution.x.array, rtol=0, atol=1e-10 * scale)


def test_mass_balance_and_checkpoint_with_a_varying_void_fraction():
    """A bed-like void fraction dip across the channel, changing in time: the flux of
    alpha u in equals the flux out plus the volume integral of d(alpha)/dt, to
    round-off (the continuity equation tested with q = 1); a state_dict round trip
    continues bitwise (the void fraction's history included)."""

    def alpha_at(t):
        return lambda x: 1.0 - (0.4 + 0.1 * np.sin(50 * t)) * np.exp(
            -(((x[0] - 0.02) / 0.004) ** 2)
        )

    s = channel(MPI.COMM_SELF, VANSSolver)
    dt = 2e-3
    for k in range(6):
        s.set_void_fraction(alpha_at((k + 1) * dt))
        s.step(dt)
    m = s.fluid_mass_balance(Tags.INLET, Tags.OUTLET)
    assert m["inflow"] > 0
    # the storage term of the last step: BDF2 (constant dt) of the void fraction at
    # t^n+1, t^n, t^n-1 (the solver's history has moved on: rebuild them)
    V = s.alpha.function_space
    a2, a1, a0 = (fem.Function(V) for _ in range(3))
    a2.interpolate(alpha_at(6 * dt))
    a1.interpolate(alpha_at(5 * dt))
    a0.interpolate(alpha_at(4 * dt))
    storage = fem.assemble_scalar(fem.form((1.5 * a2 - 2.0 * a1 + 0.5 * a0) / dt * ufl.dx))
    assert abs(m["imbalance"] - storage) < 1e-10 * m["inflow"]
    assert abs(storage) > 1e-3 * m["inflow"]  # the storage term is not negligible here
    # checkpoint round trip
    d = s.state_dict()
    t = channel(MPI.COMM_SELF, VANSSolver)
    t.load_state_dict(d)
    for solver in (s, t):
        solver.set_void_fraction(alpha_at(7 * dt))
        solver.step(dt)
    np.testing.assert_array_equal(t.solution.x.array, s.solution.x.array)
    np.testing.assert_array_equal(t.alpha_nm1.x.array, s.alpha_nm1.x.array)


def test_bad_void_fraction_is_refused():
    s = channel(MPI.COMM_SELF, VANSSolver)
    with pytest.raises(ValueError, match="void fraction"):
        s.set_void_fraction(lambda x: 0.0 * x[0])
    with pytest.raises(ValueError, match="shape"):
        s.set_void_fraction(np.ones(3))
    with pytest.raises(ValueError, match="VANSSolver"):
        s.load_state_dict(channel(MPI.COMM_SELF, FluidSolver).state_dict())


def test_the_inlet_gives_the_superficial_flow_rate():
    """A void fraction of 0.5 at the inlet (a bed on the distributor): the interstitial
    inflow is twice the given velocity, so the flux of alpha u is the flow rate of the
    Navier-Stokes case (to round-off); with superficial_inlet=False it is half."""
    dip = lambda x: 1.0 - 0.5 * (x[0] < 0.004)  # noqa: E731
    flux = {}
    for sup in (True, False):
        s = channel(MPI.COMM_SELF, VANSSolver, superficial_inlet=sup)
        s.set_void_fraction(dip)
        s.step(2e-3)
        flux[sup] = s.fluid_mass_balance(Tags.INLET, Tags.OUTLET)["inflow"]
    ns = channel(MPI.COMM_SELF, FluidSolver)
    ns.step(2e-3)
    ds = ufl.Measure("ds", domain=ns.mesh, subdomain_data=ns.tmesh.facet_tags)
    n = ufl.FacetNormal(ns.mesh)
    q = -fem.assemble_scalar(fem.form(ufl.dot(ufl.split(ns.solution)[0], n) * ds(Tags.INLET)))
    assert flux[True] == pytest.approx(q, rel=1e-10)
    assert flux[False] == pytest.approx(0.5 * q, rel=1e-10)


def test_fields_file_holds_the_void_fraction(tmp_path):
    """FieldWriter on a VANSSolver also writes the void fraction (ParaView)."""
    from fem_dem.io import FieldWriter

    s = channel(MPI.COMM_SELF, VANSSolver)
    s.set_void_fraction(lambda x: 1.0 - 0.3 * (x[0] > 0.02))
    with FieldWriter(s, tmp_path / "f.xdmf") as out:
        out.write(0.0)
    assert 'Name="void_fraction"' in (tmp_path / "f.xdmf").read_text()


def vans_transient_errors(dt, scheme="coupled", model="A", T=1.0, N=16, comm=MPI.COMM_WORLD):
    """(u L2, p L2) at T of BDF2 on the transient MMS (``mms_transient``) with a void
    fraction alpha(x, t) between 0.3 and 0.9 that changes in time (the d(alpha)/dt term
    and the mass source carry it), the exact velocity on the whole boundary (the
    pressure up to its mean)."""
    from fem_dem.fluid.verification import mms_transient

    case = mms_transient()

    def alpha_np(t):
        return lambda x: 0.6 + 0.2 * np.sin(np.pi * x[0]) * np.cos(np.pi * x[1]) * (
            1 + 0.5 * np.sin(2 * t)
        )

    def dalpha_dt(t):
        return lambda x: 0.2 * np.sin(np.pi * x[0]) * np.cos(np.pi * x[1]) * np.cos(2 * t)

    def mean(t):  # of the manufactured pressure g(t) (x + y) on the unit square
        return 1.0 + np.sin(2.0 * t)

    tm = rectangle(comm, (0, 0), (1, 1), (N, N))
    params = FluidParameters(rho=1.0, mu=MU, K=MU / 10, scheme=scheme)
    s = VANSSolver(tm, case.dirichlet_conditions(), params, superficial_inlet=False, model=model)
    s.source = case.source(s, convection=True)
    # d(alpha_h)/dt of the P1 interpolant (the solver differentiates alpha_h in time)
    rate = fem.Function(s.alpha.function_space)
    s.mass_source = lambda x, t: rate + ufl.div(s.alpha * case.u_ufl(x, t))
    s.chi.interpolate(case.chi)
    s.set_void_fraction(alpha_np(0.0))  # the history: alpha at t = 0
    s.set_initial(case.u_numpy(0.0), lambda x: case.p(x, 0.0, np) - mean(0.0))
    for k in range(round(T / dt)):
        s.set_void_fraction(alpha_np((k + 1) * dt))
        rate.interpolate(dalpha_dt((k + 1) * dt))
        s.step(dt)
    x = ufl.SpatialCoordinate(s.mesh)
    e = errors(s, case.u_ufl(x, s.t), case.p_ufl(x, s.t) - mean(s.t))
    return e[0], e[2]


@pytest.mark.mms
def test_vans_bdf2_temporal_rate():
    """BDF2 keeps its second order with alpha(x, t) (rates >= 1.8; the fluid solver's
    target)."""
    dts = np.array([0.2, 0.1, 0.05, 0.025])
    E = np.array([vans_transient_errors(dt)[0] for dt in dts])
    r = np.log(E[1:] / E[:-1]) / np.log(dts[1:] / dts[:-1])
    print("VANS BDF2 errors", E, "rates", r)
    assert np.all(r >= 1.8), r
