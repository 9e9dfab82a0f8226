"""Unresolved regime: one particle settling in a closed water box, coupled both ways,
reaches the terminal velocity of its drag-law ODE (docs/method.md section 8: within 2 %),
in 2D and 3D, for two density ratios; the excess is the particle's self-induced
velocity and grows with d/h (demos/settling_unresolved.py gives the table)."""

from __future__ import annotations

import numpy as np
import pytest
from mpi4py import MPI

from fem_dem.cases.settling import drag_law_ode, run_settling, terminal_velocity
from fem_dem.coupling.drag import drag_coefficient
from fem_dem.coupling.parameters import CouplingParameters


def test_reference_ode():
    """The reference: the terminal velocity balances the buoyant weight, the ODE
    approaches it, and in the Stokes limit v_t = (rho_p - rho_f) g d^2 / (18 mu)."""
    d, rho_p, rho_f, mu = 2e-4, 2500.0, 998.0, 1e-3
    vt = terminal_velocity(d, rho_p, rho_f, mu, 3)
    w = (rho_p - rho_f) * 9.81 * np.pi * d**3 / 6
    assert drag_coefficient(vt, d / 2, rho_f, mu, 3, "schiller-naumann") * vt == pytest.approx(
        w, rel=1e-12
    )
    v = drag_law_ode(np.array([0.01, 0.05, 0.2]), d, rho_p, rho_f, mu, 3)
    assert np.all(np.diff(v) > 0) and v[-1] == pytest.approx(vt, rel=1e-6)
    small = 2e-6  # Re = 7e-6: the Schiller-Naumann correction is 4e-5
    stokes = (rho_p - rho_f) * 9.81 * small**2 / (18 * mu)
    assert terminal_velocity(small, rho_p, rho_f, mu, 3) == pytest.approx(stokes, rel=1e-3)
    # a 2D disk stands for beads of the same diameter: the same terminal velocity
    assert terminal_velocity(d, rho_p, rho_f, mu, 2) == pytest.approx(vt, rel=1e-12)


@pytest.mark.validation
@pytest.mark.parametrize("rho_p", [2500.0, 1200.0])
@pytest.mark.parametrize("dim, n_cells, box_size", [(2, 4, 0.08), (3, 4, 0.04)], ids=["2D", "3D"])
def test_unresolved_settling_reaches_terminal_velocity(dim, n_cells, box_size, rho_p):
    r = run_settling(dim=dim, d=2e-4, rho_p=rho_p, n_cells=n_cells, box_size=box_size)
    print(f"{dim}D rho_p {rho_p}: d/h {r.d_over_h:.4f}, v / v_t - 1 = {r.error:+.4f}")
    assert r.d_over_h < 0.02
    assert abs(r.error) < 0.02
    assert r.fluid_speed > 1e-4 * r.v_terminal  # the liquid does feel the particle


@pytest.mark.validation
def test_self_induced_velocity_grows_with_d_over_h():
    """2D: the liquid the particle drags along makes it fall faster, more so on finer
    meshes (its impulse is shared with less liquid)."""
    errs = [run_settling(dim=2, d=2e-4, n_cells=n, box_size=0.08).error for n in (4, 8)]
    print("2D errors at d/h = 0.007, 0.014:", errs)
    assert 0 < errs[0] < errs[1]


@pytest.mark.validation
def test_smoothing_length_removes_most_of_the_self_induced_velocity():
    """2D, d/h = 0.14: 18 % too fast with point forces; with the drag on the mean of u
    over a ball of radius Ls = 10 d and its reaction spread over it, within 3 %."""
    kw = dict(dim=2, d=1e-3, n_cells=16, box_size=0.08)
    point = run_settling(**kw).error
    smooth = run_settling(coupling=CouplingParameters(smoothing_length=1e-2), **kw).error
    print(f"2D d/h = 0.14: point forces {point:+.4f}, Ls = 10 d {smooth:+.4f}")
    assert point > 0.1
    assert abs(smooth) < 0.03


@pytest.mark.mpi
@pytest.mark.skipif(MPI.COMM_WORLD.size < 2, reason="needs mpirun -n 2")
@pytest.mark.parametrize("dim", [2, 3])
def test_settling_parallel_equals_serial(dim):
    """The coupled unresolved run (point forces on the fluid) on 2 ranks = serial."""
    kw = dict(dim=dim, d=2e-4, n_cells=4, box_size=0.08 if dim == 2 else 0.04, n_tau=2)
    par = run_settling(comm=MPI.COMM_WORLD, **kw)
    ser = run_settling(comm=MPI.COMM_SELF, **kw)
    np.testing.assert_allclose(par.v, ser.v, rtol=1e-8)
    assert par.fluid_speed == pytest.approx(ser.fluid_speed, rel=1e-8)


@pytest.mark.parametrize("n_cells", [4, 16])
def test_one_way_coupling_settles_at_the_drag_law_speed_at_any_d_over_h(n_cells):
    """The one-way method (``sinks/one_way.py``, registered by one line) puts nothing
    into the fluid: the liquid stays at rest to the last bit, so the particle's drag
    sees the undisturbed slip at any d/h and it settles at the drag law's terminal
    velocity (the explicit step's fixed point is exact), where the point forces' own
    disturbance makes it settle faster (+12 % at d/h 0.028 in 2D)."""
    one_way = CouplingParameters(unresolved_sink="one_way")
    r = run_settling(dim=2, n_cells=n_cells, n_tau=16, coupling=one_way)
    assert r.fluid_speed == 0.0
    assert abs(r.error) < 1e-6, (r.d_over_h, r.error)
    two_way = run_settling(dim=2, n_cells=n_cells, n_tau=16)
    assert two_way.fluid_speed > 0 and two_way.error > 10 * abs(r.error)
