"""The liquid's temperature (fem_dem.fluid.heat, forms/heat.py): manufactured solutions
(spatial rates of P1 and P2 with and without SUPG in 2D, P1 in 3D; BDF2 in time), the
energy balance with a boundary heat flux to round-off, bad input refused."""

from __future__ import annotations

import numpy as np
import pytest
import ufl
from dolfinx import default_scalar_type, fem
from mpi4py import MPI

from fem_dem.fluid.heat import (
    Adiabatic,
    FixedTemperature,
    HeatFlux,
    HeatParameters,
    TemperatureSolver,
)
from fem_dem.fluid.verification import convergence_rates
from fem_dem.mesh import Tags, box, rectangle

RHO_CP, K = 1.0, 0.05  # Peclet number U L / kappa ~ 20: SUPG matters on the coarse meshes


def _mesh(dim, N, comm=MPI.COMM_WORLD):
    if dim == 2:
        return rectangle(comm, (0, 0), (1, 1), (N, N))
    return box(comm, (0, 0, 0), (1, 1, 1), (N, N, N))


def _exact(x, t=None, lib=ufl):
    """T(x) = 1 + sin(pi x) sin(pi y) + x / 2 (times (1 + t/2 + sin t) with a time)."""
    T = 1 + lib.sin(np.pi * x[0]) * lib.sin(np.pi * x[1]) + 0.5 * x[0]
    if len(x) > 2 and x[2] is not None:
        T = T + 0.25 * lib.cos(np.pi * x[2]) * x[1]
    if t is not None:
        T = T * (1 + 0.5 * t + lib.sin(t))
    return T


def _velocity(x, dim):
    b = [1.0 + 0.5 * ufl.sin(x[1]), 0.5 * ufl.cos(x[0])]
    if dim == 3:
        b.append(0.3 * ufl.sin(x[0] + x[1]))
    return ufl.as_vector(b)


def _solver(dim, N, degree, stab, t=None):
    tm = _mesh(dim, N)
    x = ufl.SpatialCoordinate(tm.mesh)
    xs = [x[i] for i in range(dim)] + ([None] if dim == 2 else [])
    b = _velocity(x, dim)
    tc = None if t is None else fem.Constant(tm.mesh, default_scalar_type(t))
    Te = _exact(xs, tc)
    dTdt = None
    if tc is not None:  # d/dt of the time factor (1 + t/2 + sin t)
        dTdt = _exact(xs) * (0.5 + ufl.cos(tc))
    q = RHO_CP * ufl.dot(b, ufl.grad(Te)) - ufl.div(K * ufl.grad(Te))
    if dTdt is not None:
        q = q + RHO_CP * dTdt

    def value(xx, tt=None):
        return _exact([xx[0], xx[1], xx[2] if dim == 3 else None], tt, np)

    bc = FixedTemperature(value if t is None else (lambda xx, tt: value(xx, tt)))
    conds = {Tags.INLET: bc, Tags.OUTLET: bc, Tags.WALL: bc}
    p = HeatParameters(rho_cp=RHO_CP, k=K, degree=degree, stabilization=stab)
    T0 = value if t is None else (lambda xx: value(xx, t))
    s = TemperatureSolver(tm, conds, p, velocity=b, T0=T0, source=q)
    return s, Te, tc


def _error(s, Te):
    e = fem.form((s.T - Te) ** 2 * ufl.dx(metadata={"quadrature_degree": 8}))
    return np.sqrt(s.comm.allreduce(fem.assemble_scalar(e), op=MPI.SUM))


@pytest.mark.mms
@pytest.mark.parametrize("degree, stab", [(1, True), (1, False), (2, True), (2, False)])
def test_steady_rates_2d(degree, stab):
    """The steady advection-diffusion MMS (Dirichlet all round): L2 rate >= degree + 0.9
    (P1: 2, P2: 3), with and without SUPG."""
    Ns = [8, 16, 32]
    E = []
    for N in Ns:
        s, Te, _ = _solver(2, N, degree, stab)
        s.solve_steady()
        E.append(_error(s, Te))
    r = convergence_rates(np.array(E), 1.0 / np.array(Ns, float))
    print(f"P{degree} SUPG {stab}: L2 errors {E}, rates {r}")
    assert np.all(r >= degree + 0.9)


@pytest.mark.mms
def test_steady_rates_3d():
    """P1 in 3D with SUPG: L2 rate >= 1.8 on N = 4, 8, 12."""
    Ns = [4, 8, 12]
    E = []
    for N in Ns:
        s, Te, _ = _solver(3, N, 1, True)
        s.solve_steady()
        E.append(_error(s, Te))
    r = convergence_rates(np.array(E), 1.0 / np.array(Ns, float))
    print(f"3D P1: L2 errors {E}, rates {r}")
    assert np.all(r >= 1.8)


@pytest.mark.mms
def test_bdf2_rate_in_time():
    """The transient MMS to t = 1 on a P2 mesh fine enough for the time error to lead:
    the error at t = 1 falls at rate >= 1.8 in dt (BDF1 start, BDF2 after)."""
    E = []
    dts = [0.1, 0.05, 0.025]
    for dt in dts:
        s, Te, tc = _solver(2, 32, 2, True, t=0.0)
        n = int(round(1.0 / dt))
        for k in range(n):
            tc.value = (k + 1) * dt
            s.set_fixed_temperatures((k + 1) * dt)
            s.step(dt)
        E.append(_error(s, Te))
    r = convergence_rates(np.array(E), np.array(dts))
    print(f"BDF2: errors {E}, rates {r}")
    assert np.all(r >= 1.8)


def test_the_energy_changes_by_the_boundary_heat_flow_only():
    """Pure conduction in a closed square, a flux g through the inlet side, the others
    adiabatic: int rho c_p T changes by g |inlet| dt in each step (the BDF combination of
    the energies) to round-off, P1 and P2."""
    for degree in (1, 2):
        tm = _mesh(2, 12)
        g, dt = 250.0, 0.01
        conds = {Tags.INLET: HeatFlux(g), Tags.WALL: Adiabatic(), Tags.OUTLET: Adiabatic()}
        p = HeatParameters(rho_cp=4.2e6, k=0.6, degree=degree)
        s = TemperatureSolver(tm, conds, p, T0=lambda x: 300.0 + 5 * x[0] * x[1])
        E = [s.energy()]
        for _ in range(5):
            s.step(dt)
            E.append(s.energy())
        E = np.array(E)
        # to round-off: 1e-12 of the energy itself (the heat of a step is 2e-9 of it)
        tol = 1e-12 * E.max()
        assert E[1] - E[0] == pytest.approx(g * 1.0 * dt, abs=tol)
        bdf = 1.5 * E[2:] - 2.0 * E[1:-1] + 0.5 * E[:-2]
        np.testing.assert_allclose(bdf, g * dt, rtol=0, atol=tol)


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="rho_cp must be a positive number"):
        HeatParameters(rho_cp=0.0, k=1.0)
    with pytest.raises(ValueError, match="degree must be 1 or 2"):
        HeatParameters(rho_cp=1.0, k=1.0, degree=3)
    tm = _mesh(2, 4)
    with pytest.raises(TypeError, match="FixedTemperature, HeatFlux or Adiabatic"):
        TemperatureSolver(tm, {Tags.WALL: 300.0}, HeatParameters(rho_cp=1.0, k=1.0))
    s = TemperatureSolver(tm, {}, HeatParameters(rho_cp=1.0, k=1.0), T0=300.0)
    s.step(0.1)
    with pytest.raises(ValueError, match="constant steps"):
        s.step(0.2)
