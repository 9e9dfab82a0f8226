"""Hydrodynamic forces: the resolved particles' force and torque balance the fluid's
Brinkman sink to round-off (third law); unresolved ones follow the drag law."""

from __future__ import annotations

import numpy as np
import pytest
import ufl
from dolfinx import fem
from mpi4py import MPI

from fem_dem.coupling import HydrodynamicForces, ParticleProbe, SolidProjector
from fem_dem.coupling.drag import drag_force
from fem_dem.dem import ParticleState
from fem_dem.fluid import FluidParameters, FluidSolver, Outlet, Wall
from fem_dem.mesh import Tags, box, rectangle
from forms.navier_stokes import brinkman_resistance


def setup(comm, dim, d, centres):
    n = len(centres)
    tm = (
        rectangle(comm, (0, 0), (1, 1), (32, 32))
        if dim == 2
        else box(comm, (0, 0, 0), (1, 1, 1), (10, 10, 10))
    )
    s = FluidSolver(
        tm, {Tags.WALL: Wall(), Tags.OUTLET: Outlet()}, FluidParameters(rho=1000.0, mu=1e-3, K=1e-6)
    )
    u = s.w.sub(0).collapse()
    if dim == 2:
        u.interpolate(lambda x: np.vstack([np.sin(3 * x[1]) + x[0] ** 2, x[0] * x[1] - 0.5]))
    else:
        u.interpolate(lambda x: np.vstack([np.sin(3 * x[1]), x[0] * x[2], 1 - x[1] ** 2]))
    p = s.w.sub(1).collapse()
    p.interpolate(lambda x: 2 * x[0] - x[1])
    s.w.x.array[s._V_to_W] = u.x.array
    s.w.x.array[s._Q_to_W] = p.x.array
    s.w.x.scatter_forward()
    rng = np.random.default_rng(4)
    x = np.zeros((n, 3))
    x[:, :dim] = np.asarray(centres)[:, :dim]
    v = np.zeros((n, 3))
    v[:, :dim] = rng.normal(scale=0.1, size=(n, dim))
    w = rng.normal(size=(n, 3))
    if dim == 2:
        w[:, :2] = 0
    state = ParticleState(x=x, v=v, w=w, r=np.full(n, d / 2), rho=2500.0, type=0, dim=dim)
    proj = SolidProjector(s.mesh, order=8)
    proj.project(state, s.chi, s.u_s)
    return s, state, HydrodynamicForces(s, proj, ParticleProbe(s))


def sink_integrals(s):
    """int sigma_B (u - u_s) dx and int x x sigma_B (u - u_s) dx over the domain."""
    u = ufl.split(s.w)[0]
    f = brinkman_resistance(s.chi, s.eta, s.mu, s.K) * (u - s.u_s)
    x = ufl.SpatialCoordinate(s.mesh)
    g = s.mesh.geometry.dim

    def integ(e):
        return s.comm.allreduce(fem.assemble_scalar(fem.form(e * ufl.dx)), op=MPI.SUM)

    F = np.array([integ(f[k]) for k in range(g)])
    if g == 2:
        L = np.array([0.0, 0.0, integ(x[0] * f[1] - x[1] * f[0])])
    else:
        L = np.array(
            [
                integ(x[1] * f[2] - x[2] * f[1]),
                integ(x[2] * f[0] - x[0] * f[2]),
                integ(x[0] * f[1] - x[1] * f[0]),
            ]
        )
    return F, L


@pytest.mark.validation
@pytest.mark.parametrize("dim", [2, 3])
def test_resolved_forces_balance_the_sink(dim):
    d = 0.3 if dim == 2 else 0.35
    centres = [[0.3, 0.3, 0.3], [0.7, 0.35, 0.65], [0.45, 0.75, 0.4]]
    s, state, hf = setup(MPI.COMM_WORLD, dim, d, centres)
    F, T, rep = hf.compute(state)
    assert rep.resolved.all()
    sink_F, sink_L = sink_integrals(s)
    g = dim
    scale = np.abs(F[:, :g]).sum()
    assert scale > 0
    np.testing.assert_allclose(F[:, :g].sum(axis=0), sink_F, rtol=0, atol=1e-10 * scale)
    L = T.sum(axis=0) + np.cross(state.x, F).sum(axis=0)
    np.testing.assert_allclose(L, sink_L, rtol=0, atol=1e-10 * np.abs(sink_L).max())


def test_unresolved_particles_follow_the_drag_law():
    centres = [[0.31, 0.52, 0], [0.66, 0.27, 0]]
    s, state, hf = setup(MPI.COMM_WORLD, 2, 0.02, centres)  # d/h = 0.64
    F, T, rep = hf.compute(state)
    assert not rep.resolved.any()
    u, gp = hf.probe.evaluate(state.x)
    ref = drag_force(state.v[:, :2] - u, state.r, 1000.0, 1e-3, 2) - state.volume[:, None] * gp
    np.testing.assert_allclose(F[:, :2], ref, rtol=1e-12)
    assert np.all(T == 0)


@pytest.mark.mpi
@pytest.mark.skipif(MPI.COMM_WORLD.size < 2, reason="needs mpirun -n 2")
def test_forces_parallel_equal_serial():
    centres = [[0.3, 0.3, 0], [0.7, 0.5, 0], [0.5, 0.8, 0], [0.2, 0.7, 0]]
    par = setup(MPI.COMM_WORLD, 2, 0.25, centres)
    ser = setup(MPI.COMM_SELF, 2, 0.25, centres)
    Fp, Tp, _ = par[2].compute(par[1])
    Fs, Ts, _ = ser[2].compute(ser[1])
    np.testing.assert_allclose(Fp, Fs, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(Tp, Ts, rtol=1e-10, atol=1e-14)
