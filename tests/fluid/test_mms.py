"""Method of manufactured solutions: spatial rates (2D, 3D, stabilization on/off), BDF2 in time."""

from __future__ import annotations

import numpy as np
import pytest
import ufl
from mpi4py import MPI

from fem_dem.fluid import FluidParameters, FluidSolver
from fem_dem.fluid.verification import (
    convergence_rates,
    errors,
    mms_steady,
    mms_transient,
)
from fem_dem.mesh import Tags, box, rectangle

MU = 0.1  # Re = U L / nu ~ 30: Newton from the Stokes guess converges on every level


def steady_errors(dim, N, stabilization, comm=MPI.COMM_WORLD, convection=True):
    """Errors (u L2, u H1, p L2) of the steady NS-Brinkman MMS on an N^dim mesh."""
    case = mms_steady(dim)
    if dim == 2:
        tm = rectangle(comm, (0, 0), (1, 1), (N, N))
    else:
        tm = box(comm, (0, 0, 0), (1, 1, 1), (N, N, N))
    params = FluidParameters(rho=1.0, mu=MU, K=MU / 10, stabilization=stabilization)
    s = FluidSolver(tm, case.conditions(MU), params)
    s.source = case.source(s, convection=convection)
    s.chi.interpolate(case.chi)
    s.u_s.interpolate(case.u_s)
    s.solve_steady(convection=convection)
    x = ufl.SpatialCoordinate(s.mesh)
    return np.array(errors(s, case.u_ufl(x), case.p_ufl(x)))


def assert_rates(Ns, E, minimum):
    h = 1.0 / np.asarray(Ns, float)
    for k, (name, rmin) in enumerate(zip(("u L2", "u H1", "p L2"), minimum, strict=True)):
        r = convergence_rates(E[:, k], h)
        print(f"{name}: errors {E[:, k]}, rates {r}")
        assert np.all(r >= rmin), f"{name} rates {r} below {rmin}"


@pytest.mark.mms
@pytest.mark.parametrize("stabilization", [True, False], ids=["stab", "galerkin"])
def test_steady_rates_2d(stabilization):
    Ns = [8, 16, 32, 64]
    E = np.array([steady_errors(2, N, stabilization) for N in Ns])
    assert_rates(Ns, E, (2.8, 1.8, 1.8))


@pytest.mark.mms
@pytest.mark.parametrize("stabilization", [True, False], ids=["stab", "galerkin"])
def test_steady_rates_3d(stabilization):
    Ns = [3, 5, 8]
    E = np.array([steady_errors(3, N, stabilization) for N in Ns])
    assert_rates(Ns, E, (2.8, 1.8, 1.8))


@pytest.mark.mms
def test_stokes_brinkman_rates_2d():
    Ns = [8, 16, 32]
    E = np.array([steady_errors(2, N, True, convection=False) for N in Ns])
    assert_rates(Ns, E, (2.8, 1.8, 1.8))


def transient_errors(dt, T=1.0, N=16, comm=MPI.COMM_WORLD, scheme="coupled", dirichlet=False):
    """(u L2, u H1, p L2) errors at T of the BDF2 (BDF1 first step) run of the transient
    MMS: the exact velocity on inlet and walls and the exact traction on the outlet, or
    with ``dirichlet`` the exact velocity on the whole boundary (the pressure is then
    determined up to a constant: zero mean on both sides; p = g(t) (x + y) has the mean
    g(t) on the unit square)."""
    case = mms_transient()
    tm = rectangle(comm, (0, 0), (1, 1), (N, N))
    conditions = case.conditions(MU)
    if dirichlet:
        exact = conditions[Tags.INLET]
        conditions = {Tags.INLET: exact, Tags.WALL: exact, Tags.OUTLET: exact}
    params = FluidParameters(rho=1.0, mu=MU, K=MU / 10, scheme=scheme)
    s = FluidSolver(tm, conditions, params)
    s.source = case.source(s, convection=True)
    s.chi.interpolate(case.chi)

    def mean(t):
        return 1.0 + np.sin(2.0 * t) if dirichlet else 0.0

    s.set_initial(case.u_numpy(0.0), lambda x: case.p(x, 0.0, np) - mean(0.0))
    n = round(T / dt)
    for _ in range(n):
        s.step(dt)
    x = ufl.SpatialCoordinate(s.mesh)
    return errors(s, case.u_ufl(x, s.t), case.p_ufl(x, s.t) - mean(s.t))


def transient_error(dt, T=1.0, N=16, comm=MPI.COMM_WORLD):
    """Velocity L2 error at T of ``transient_errors`` (exact outlet traction)."""
    return transient_errors(dt, T, N, comm)[0]


@pytest.mark.mms
def test_bdf2_temporal_rate():
    dts = np.array([0.2, 0.1, 0.05, 0.025])
    E = np.array([transient_error(dt) for dt in dts])
    r = convergence_rates(E, dts)
    print("BDF2 errors", E, "rates", r)
    assert np.all(r >= 1.8), r
