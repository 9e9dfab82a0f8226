"""Exact and analytic channel flows: Poiseuille (in the P2/P1 space) and Brinkman (cosh)."""

from __future__ import annotations

import numpy as np
import pytest
import ufl
from dolfinx import fem
from mpi4py import MPI

from fem_dem.fluid import FluidParameters, FluidSolver, Inlet, Outlet, Wall
from fem_dem.fluid.verification import convergence_rates, errors
from fem_dem.mesh import Tags, rectangle, retag_walls

L, H = 2.0, 1.0


def poiseuille_solver(stabilization, comm=MPI.COMM_WORLD, mu=0.01):
    tm = rectangle(comm, (0, 0), (L, H), (12, 6))
    bcs = {Tags.INLET: Inlet(U=1.0, profile="parabolic"), Tags.WALL: Wall(), Tags.OUTLET: Outlet()}
    return FluidSolver(tm, bcs, FluidParameters(rho=1.0, mu=mu, stabilization=stabilization))


def poiseuille_errors(s, mu=0.01):
    x = ufl.SpatialCoordinate(s.mesh)
    u_ex = ufl.as_vector([6.0 * x[1] * (H - x[1]) / H**2, 0.0])
    p_ex = 12.0 * mu / H**2 * (L - x[0])
    return errors(s, u_ex, p_ex)


@pytest.mark.validation
@pytest.mark.parametrize("stabilization", [True, False], ids=["stab", "galerkin"])
@pytest.mark.parametrize("convection", [True, False], ids=["navier-stokes", "stokes"])
def test_poiseuille_exact(stabilization, convection):
    s = poiseuille_solver(stabilization)
    s.solve_steady(convection=convection)
    e = poiseuille_errors(s)
    print("Poiseuille errors", e)
    assert max(e) < 1e-10


@pytest.mark.validation
def test_poiseuille_transient_from_rest():
    """BDF2 from rest with a ramped inlet settles on the exact Poiseuille flow."""
    tm = rectangle(MPI.COMM_WORLD, (0, 0), (L, H), (12, 6))
    bcs = {
        Tags.INLET: Inlet(U=1.0, profile="parabolic", ramp_time=0.5),
        Tags.WALL: Wall(),
        Tags.OUTLET: Outlet(),
    }
    s = FluidSolver(tm, bcs, FluidParameters(rho=1.0, mu=0.1))
    for _ in range(200):
        s.step(0.05)
    e = poiseuille_errors(s, mu=0.1)
    print("transient Poiseuille errors", e)
    assert max(e) < 1e-8


def brinkman_channel_errors(N, ell=0.2, mu=1.0, G=1.0, scheme=None, dt=0.05):
    """Uniform chi = 1: u(y) = G/sigma (1 - cosh((y - H/2)/ell) / cosh(H/(2 ell))). By
    Newton, or with ``scheme`` by time stepping to the steady state from rest."""
    K = ell**2  # sigma = mu/K, ell = sqrt(mu/sigma)
    sigma = mu / K

    def profile(x, t):
        return np.vstack(
            [
                G / sigma * (1 - np.cosh((x[1] - H / 2) / ell) / np.cosh(H / 2 / ell)),
                np.zeros(x.shape[1]),
            ]
        )

    tm = rectangle(MPI.COMM_WORLD, (0, 0), (L, H), (2 * N, N))
    bcs = {Tags.INLET: Inlet(profile=profile), Tags.WALL: Wall(), Tags.OUTLET: Outlet()}
    params = FluidParameters(rho=1.0, mu=mu, K=K, eta=2.0)
    if scheme is not None:
        params.scheme = scheme
    s = FluidSolver(tm, bcs, params)
    s.chi.x.array[:] = 1.0
    if scheme is None:
        s.solve_steady()
    else:
        s.march_to_steady(dt)
    x = ufl.SpatialCoordinate(s.mesh)
    u_ex = ufl.as_vector(
        [G / sigma * (1 - ufl.cosh((x[1] - H / 2) / ell) / np.cosh(H / 2 / ell)), 0.0]
    )
    return np.array(errors(s, u_ex, G * (L - x[0])))


@pytest.mark.validation
@pytest.mark.parametrize("scheme", [None, "projection"], ids=["newton", "projection"])
def test_brinkman_channel_cosh_profile(scheme):
    """By Newton, and by the projection scheme's steps to the steady state (the resistance
    in its velocity step and its correction)."""
    Ns = [4, 8, 16, 32]
    E = np.array([brinkman_channel_errors(N, scheme=scheme) for N in Ns])
    h = 1.0 / np.array(Ns)
    r = [convergence_rates(E[:, k], h) for k in range(3)]
    print("Brinkman channel errors", E, "rates", r)
    # the coarsest mesh (h = ell * 1.25) does not resolve the boundary layer yet
    assert np.all(r[0][1:] >= 2.8) and np.all(r[1][1:] >= 1.8) and np.all(r[2][1:] >= 1.8)
    plateau_l2 = 0.2**2 * np.sqrt(L * H)  # |G/sigma| over the channel
    assert E[-1, 0] / plateau_l2 < 1e-4


def test_set_solid_rejects_out_of_range():
    s = poiseuille_solver(True)
    with pytest.raises(ValueError, match="clip"):
        s.set_solid(chi=np.full(s.chi.x.array.shape, 1.5))


def test_unknown_boundary_tag_is_named():
    tm = rectangle(MPI.COMM_WORLD, (0, 0), (L, H), (4, 2))
    with pytest.raises(ValueError, match="99"):
        FluidSolver(tm, {99: Wall(), Tags.OUTLET: Outlet()})


def test_bad_parameters_are_named():
    with pytest.raises(ValueError, match="mu"):
        FluidParameters(mu=-1.0).validate()
    tm = rectangle(MPI.COMM_WORLD, (0, 0), (L, H), (4, 2))
    s = FluidSolver(tm, {Tags.INLET: Outlet(), Tags.WALL: Wall(), Tags.OUTLET: Outlet()})
    with pytest.raises(ValueError, match="time step"):
        s.step(0.0)
    assert isinstance(fem.Function(s.V), fem.Function)


@pytest.mark.validation
def test_symmetry_half_channel_is_poiseuille():
    """Half a channel with a symmetry plane on its axis gives the exact half profile."""
    tm = retag_walls(rectangle(MPI.COMM_WORLD, (0, 0), (L, H / 2), (12, 4)), {7: (1, H / 2)})

    def half(x, t):
        return np.vstack([6.0 * x[1] * (H - x[1]) / H**2, 0 * x[0]])

    from fem_dem.fluid import Symmetry

    bcs = {Tags.INLET: Inlet(profile=half), Tags.WALL: Wall(), Tags.OUTLET: Outlet(), 7: Symmetry()}
    s = FluidSolver(tm, bcs, FluidParameters(rho=1.0, mu=0.01))
    s.solve_steady()
    assert max(poiseuille_errors(s)[:2]) < 1e-10


def test_cfl_time_step():
    s = poiseuille_solver(True)
    s.solve_steady()
    h_min = s.comm.allreduce(s.h.x.array.min(), op=MPI.MIN)
    dt = s.cfl_time_step(cfl=0.5, dt_max=1.0)
    # |u| <= 1.5 (parabola of mean 1), so dt >= 0.5 h_min / 1.5 and <= 0.5 h_max / max|u|
    assert 0.5 * h_min / 1.5 * (1 - 1e-12) <= dt <= 1.0
    s.step(dt)
    assert s.cfl_time_step(cfl=10.0, dt_max=1.0) <= 1.2 * dt * (1 + 1e-12)  # growth limit


@pytest.mark.parametrize("scheme", ["coupled", "projection"])
def test_outlet_backflow_term_is_zero_where_the_liquid_leaves(scheme):
    """The backflow stabilization (Outlet.backflow, -beta rho/2 min(b.n, 0) (u, v)_ds)
    acts only where liquid enters through the outlet: a channel starting from rest, whose
    outlet only ever sees outflow, gives the same steps with it on (the default) and off,
    to round-off; a negative beta is refused."""
    sols = []
    for beta in (1.0, 0.0):
        tm = rectangle(MPI.COMM_WORLD, (0, 0), (L, H), (12, 6))
        bcs = {
            Tags.INLET: Inlet(U=1.0, profile="parabolic", ramp_time=0.2),
            Tags.WALL: Wall(),
            Tags.OUTLET: Outlet(backflow=beta),
        }
        s = FluidSolver(tm, bcs, FluidParameters(rho=1.0, mu=0.1, scheme=scheme))
        for _ in range(10):
            s.step(0.05)
        sols.append(s.solution.x.array.copy())
    scale = np.abs(sols[1]).max()
    assert np.abs(sols[0] - sols[1]).max() < 1e-12 * scale
    with pytest.raises(ValueError, match="Outlet.backflow"):
        Outlet(backflow=-1.0)
