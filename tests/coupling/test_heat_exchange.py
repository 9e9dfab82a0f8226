"""Heat exchange between particles and the liquid (fem_dem.coupling.heat_exchange): the
Nusselt closures at independent points and their limits, a particle cooling in a uniform
liquid against the lumped analytic solution, and the energy of a particle and a liquid
(fem_dem.fluid.heat) together kept to round-off through the point sources."""

from __future__ import annotations

import math

import numpy as np
import pytest
import ufl
from dolfinx import fem, geometry
from mpi4py import MPI

from fem_dem.coupling.heat_exchange import ParticleHeat, gunn, ranz_marshall
from fem_dem.dem import ParticleState
from fem_dem.fluid.heat import Adiabatic, HeatParameters, TemperatureSolver
from fem_dem.mesh import Tags, rectangle

# MFiX's DEM convection test (legacy_tests/dem-tests/convection, in CGS with the IT
# calorie, 4.1868 J): a 3.6 mm bead of 8.85 g/cm^3 and 0.013145 cal/(g K) at rest in
# gas at 6 m/s (1.1854e-3 g/cm^3, 1.8603e-4 g/(cm s), 1.2396e-4 cal/(s cm K), 0.23878
# cal/(g K)); its analytic temperature after 1 s: 329.301 K
CAL = 4.1868
D, RHO_P, CP_P, K_P = 3.6e-3, 8850.0, 0.013145 * CAL * 1e3, 50.0
RHO_G, MU_G, CP_G, K_G = 1.1854, 1.8603e-5, 0.23878 * CAL * 1e3, 1.2396e-4 * CAL * 1e2


def test_nusselt_closures_at_independent_points():
    """Ranz-Marshall: 2 at rest (conduction into an infinite medium), 2 + 6 * 7^(1/3) =
    13.477 at Re = 100, Pr = 7. Gunn: 2 at rest in a lone sphere's limit alpha = 1, and
    by hand at alpha = 0.4, Re = 50, Pr = 0.7; out of (0, 1] refused."""
    assert ranz_marshall(0.0, 0.7) == pytest.approx(2.0)
    assert ranz_marshall(100.0, 7.0) == pytest.approx(2 + 6 * 7 ** (1 / 3), rel=1e-14)
    assert gunn(0.0, 0.7, 1.0) == pytest.approx(2.0)
    a, re, pr = 0.4, 50.0, 0.7
    by_hand = (7 - 4 + 0.8) * (1 + 0.7 * 50**0.2 * 0.7 ** (1 / 3)) + (
        1.33 - 0.96 + 0.192
    ) * 50**0.7 * 0.7 ** (1 / 3)
    assert gunn(re, pr, a) == pytest.approx(by_hand, rel=1e-14)
    with pytest.raises(ValueError, match="alpha in"):
        gunn(1.0, 0.7, 1.2)


def _bead(dim, T0):
    x = np.zeros((1, 3))
    x[0, :2] = (0.4, 0.55)
    st = ParticleState(
        x=x, v=np.zeros((1, 3)), w=np.zeros((1, 3)), r=np.array([D / 2]), rho=RHO_P, type=0, dim=dim
    )
    heat = ParticleHeat(CP_P, K_P, RHO_G, MU_G, CP_G, K_G, T0=T0)
    return st, heat


@pytest.mark.parametrize("dim", [2, 3])
def test_a_particle_cools_as_the_lumped_solution_says(dim):
    """MFiX's convection test: a 373.15 K bead at rest in 298.15 K gas at 6 m/s. T_p =
    T_f + (T_0 - T_f) exp(-t / tau), tau = m c_p / (h A) with Ranz-Marshall's h, to
    1e-12 after 1 s in steps of 0.01 s (the exponential integrator is exact for a held
    T_f), and MFiX's analytic 329.301 K to its last digit; the same in 2D (a disk
    standing for beads: the same tau); the Biot number small (lumping holds)."""
    st, heat = _bead(dim, 373.15)
    T_f, w = 298.15, 6.0
    re = RHO_G * w * D / MU_G
    h = ranz_marshall(re, CP_G * MU_G / K_G) * K_G / D
    tau = RHO_P * math.pi * D**3 / 6 * CP_P / (h * math.pi * D**2)
    for _ in range(100):
        heat.step(st, np.array([T_f]), np.array([w]), 0.01)
    exact = T_f + (373.15 - T_f) * math.exp(-1.0 / tau)
    T = heat.temperatures(st)[0]
    print(f"{dim}D: T_p(1 s) = {T:.6f} K, exact {exact:.6f} K, tau = {tau:.3f} s")
    assert T == pytest.approx(exact, rel=1e-12)
    assert T == pytest.approx(329.301, abs=5e-4)
    assert heat.biot(st, np.array([w]))[0] < 0.1


@pytest.mark.parametrize("degree", [1, 2])
def test_particle_and_liquid_keep_their_energy(degree):
    """A hot bead (350 K) in a closed, adiabatic square of still water at 300 K: each
    step the bead gives the liquid what it loses, as a point source (the adjoint of the
    point value), so the liquid's energy change (its BDF combination) equals the bead's
    loss to 1e-12 of the liquid's energy, and the liquid's source integrates to it."""
    tm = rectangle(MPI.COMM_SELF, (0, 0), (1, 1), (8, 8))
    conds = {t: Adiabatic() for t in (Tags.INLET, Tags.OUTLET, Tags.WALL)}
    s = TemperatureSolver(tm, conds, HeatParameters(rho_cp=4.18e6, k=0.6, degree=degree), T0=300.0)
    st, heat = _bead(2, 350.0)
    heat.cp_f, heat.k_f, heat.rho_f, heat.mu = 4180.0, 0.6, 1000.0, 1e-3  # water
    msh = tm.mesh
    tree = geometry.bb_tree(msh, 2)
    pts = st.x.copy()
    cells = geometry.compute_colliding_cells(
        msh, geometry.compute_collisions_points(tree, pts), pts
    ).array[:1]
    dt = 5.0
    C = heat.heat_capacity(st)[0]
    E, Tp = [s.energy()], [heat.temperatures(st)[0]]
    for _ in range(4):
        T_f = s.T.eval(pts, cells)
        Q = heat.step(st, T_f, np.zeros(1), dt)
        s.set_point_sources(pts, cells, -Q)
        src = fem.assemble_scalar(fem.form(s.source * ufl.dx))
        assert src == pytest.approx(-Q[0], rel=1e-12)
        s.step(dt)
        E.append(s.energy())
        Tp.append(heat.temperatures(st)[0])
    E, Tp = np.array(E), np.array(Tp)
    tol = 1e-12 * E.max()
    assert E[1] - E[0] == pytest.approx(-C * (Tp[1] - Tp[0]), abs=tol)
    liquid = 1.5 * E[2:] - 2.0 * E[1:-1] + 0.5 * E[:-2]
    np.testing.assert_allclose(liquid, -C * np.diff(Tp)[1:], rtol=0, atol=tol)
    assert Tp[-1] < 350.0 - 1e-3  # it did cool
