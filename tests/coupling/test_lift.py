"""Lift forces on unresolved particles (fem_dem.coupling.lift; docs/method.md section 4,
"Lift forces"): the shear lift against Saffman's formula with Mei's correction, the
rotational lift against Oesterle & Dinh's and its Rubinow-Keller limit, the vorticity
at the particles of a P2 flow, and the third law of the lift's exchange with every sink
that has a reaction."""

from __future__ import annotations

import math

import numpy as np
import pytest
from mpi4py import MPI

from fem_dem.coupling.lift import (
    lift_force,
    magnus,
    mei_correction,
    rotational_lift_coefficient,
    saffman_mei,
)
from fem_dem.coupling.parameters import CouplingParameters

from .test_forces import setup, sink_integrals

RHO, MU = 1000.0, 1e-3


def _saffman_scalar(d, w, gamma, rho, mu):
    """Saffman-Mei's magnitude 1.615 mu d w Re_s^1/2 f, written from the papers' scalars."""
    re_p, re_s = rho * d * w / mu, rho * d * d * gamma / mu
    b = re_s / (2 * re_p)
    if re_p <= 40:
        f = (1 - 0.3314 * math.sqrt(b)) * math.exp(-re_p / 10) + 0.3314 * math.sqrt(b)
    else:
        f = 0.0524 * math.sqrt(b * re_p)
    return 1.615 * mu * d * w * math.sqrt(re_s) * f


@pytest.mark.parametrize("w, gamma", [(0.01, 10.0), (0.1, 50.0), (1e-7, 1.0)])
def test_shear_lift_is_saffman_mei_towards_the_faster_liquid(w, gamma):
    """A sphere lagging the liquid (slip +x) in the shear u = (gamma y, 0, 0) (vorticity
    -gamma e_z): the lift is along +y, towards the faster liquid, of Saffman's magnitude
    times Mei's factor, at Re_p = 10 (f = 0.516), 100 (the Re_p > 40 branch) and 1e-4
    (f -> 1: Saffman's 1.615 mu d w Re_s^1/2)."""
    d = 1e-3
    F = saffman_mei([[w, 0, 0]], [[0, 0, -gamma]], [[0, 0, 0]], [d], RHO, MU)
    assert F[0, 0] == 0 and F[0, 2] == 0
    assert F[0, 1] == pytest.approx(_saffman_scalar(d, w, gamma, RHO, MU), rel=1e-12)
    re_p, re_s = RHO * d * w / MU, RHO * d * d * gamma / MU
    if re_p < 0.1:
        assert mei_correction(re_p, re_s) == pytest.approx(1.0, abs=1e-3)
        saffman = 1.615 * MU * d * w * math.sqrt(re_s)
        assert F[0, 1] == pytest.approx(saffman, rel=1e-3)
    if re_p == pytest.approx(10.0):
        assert mei_correction(re_p, re_s) == pytest.approx(0.51601, rel=1e-4)


def test_lift_is_zero_without_slip_or_vorticity_and_reverses_with_the_slip():
    """No slip or no vorticity: no force (not NaN); a particle leading the liquid is
    pushed the other way, with the same magnitude; the force is normal to slip and
    vorticity."""
    rng = np.random.default_rng(0)
    slip, vort = rng.normal(size=(5, 3)) * 0.05, rng.normal(size=(5, 3)) * 20
    d = np.full(5, 2e-3)
    zero = np.zeros((5, 3))
    for f in (saffman_mei, magnus):
        np.testing.assert_array_equal(f(zero, vort, zero, d, RHO, MU), 0.0)
        np.testing.assert_array_equal(f(slip, zero, zero, d, RHO, MU), 0.0)
    F = saffman_mei(slip, vort, zero, d, RHO, MU)
    np.testing.assert_allclose(saffman_mei(-slip, vort, zero, d, RHO, MU), -F, rtol=1e-14)
    np.testing.assert_allclose(np.einsum("ij,ij->i", F, slip), 0.0, atol=1e-15)
    np.testing.assert_allclose(np.einsum("ij,ij->i", F, vort), 0.0, atol=1e-13)


def test_rotational_lift_has_the_rubinow_keller_limit_and_oesterle_dinh_coefficient():
    """A sphere moving at V along +x through still liquid, spinning at Omega0 about +z:
    the Magnus force is along +y (omega x v); at small Reynolds numbers it is Rubinow &
    Keller's pi r^3 rho Omega0 V; at Re_p = 20, Re_r = 10 the coefficient is Oesterle &
    Dinh's 0.45 + (Re_r/Re_p - 0.45) exp(-0.05684 Re_r^0.4 Re_p^0.3)."""
    d, V, om = 1e-4, 1e-4, 0.5
    F = magnus([[-V, 0, 0]], [[0, 0, 0]], [[0, 0, om]], [d], RHO, MU)
    rk = math.pi * (d / 2) ** 3 * RHO * om * V
    assert F[0, 0] == 0 and F[0, 2] == 0
    assert F[0, 1] == pytest.approx(rk, rel=2e-3)
    re_p, re_r = 20.0, 10.0
    c = 0.45 + (re_r / re_p - 0.45) * math.exp(-0.05684 * re_r**0.4 * re_p**0.3)
    assert rotational_lift_coefficient(re_p, re_r) == pytest.approx(c, rel=1e-14)
    assert c == pytest.approx(0.48521, abs=1e-5)  # by hand: 0.45 + 0.05 exp(-0.35073)
    # the liquid's own rotation counts half: a sphere turning with the liquid (spin =
    # vorticity / 2) feels no Magnus force
    np.testing.assert_array_equal(
        magnus([[-V, 0, 0]], [[0, 0, 2 * om]], [[0, 0, om]], [d], RHO, MU), 0.0
    )


def test_2d_lift_is_per_unit_depth_with_the_spheres_force_per_volume():
    """In 2D the disk's force per unit depth over its area (its volume per unit depth)
    is the sphere's force over its volume, as for the drag."""
    r = np.array([1e-3, 2e-3])
    slip = np.array([[0.02, 0.01, 0.0], [-0.01, 0.03, 0.0]])
    vort = np.array([[0.0, 0.0, -30.0], [0.0, 0.0, 12.0]])
    spin = np.array([[0.0, 0.0, 5.0], [0.0, 0.0, -3.0]])
    names = ("saffman_mei", "magnus")
    F3 = lift_force(names, slip, vort, spin, r, RHO, MU, 3)
    F2 = lift_force(names, slip, vort, spin, r, RHO, MU, 2)
    np.testing.assert_allclose(
        F2 / (np.pi * r**2)[:, None], F3 / (4 / 3 * np.pi * r**3)[:, None], rtol=1e-14
    )


def test_bad_force_names_are_refused():
    with pytest.raises(ValueError, match="unknown force 'safman'"):
        CouplingParameters(forces=("safman",))
    with pytest.raises(ValueError, match="twice"):
        CouplingParameters(forces=("magnus", "magnus"))
    assert CouplingParameters(forces=["magnus"]).forces == ("magnus",)


@pytest.mark.parametrize("dim", [2, 3])
def test_vorticity_at_the_particles_of_a_shear_flow(dim):
    """The probe's vorticity in the flow of ``setup`` (2D: u = (sin 3y + x^2, xy - 1/2),
    curl u = y - 3 cos 3y; 3D: u = (sin 3y, xz, 1 - y^2), curl u = (-2y - x, 0, z - 3 cos
    3y)) at random points: the P2 interpolant's curl, within its error at 1/32 and 1/10
    cells."""
    rng = np.random.default_rng(2)
    pts = rng.uniform(0.05, 0.95, size=(20, 3))
    if dim == 2:
        pts[:, 2] = 0.0
    _, _, hf, _ = setup(MPI.COMM_WORLD, dim, 0.01, pts[:1])
    om = hf.probe.vorticity(pts)
    x, y, z = pts.T
    if dim == 2:
        exact = np.stack([0 * x, 0 * x, y - 3 * np.cos(3 * y)], 1)
        tol = 2e-3
    else:
        exact = np.stack([-2 * y - x, 0 * x, z - 3 * np.cos(3 * y)], 1)
        tol = 5e-2
    np.testing.assert_allclose(om, exact, atol=tol)


@pytest.mark.validation
@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("sink", ["drag", "drag-smoothed", "averaged", "vans"])
def test_lift_balances_the_sink(dim, sink):
    """The shear and rotational lift on unresolved particles, with resolved ones beside
    them: the particles' exchange forces (drag, penalty and lift) sum to the fluid's
    whole sink to round-off, the lift's reaction in it (point forces, spread over the
    ball, or over the VANS kernel), and the lift is what ``lift_force`` gives for the
    probe's u, vorticity and the particles' v and spin."""
    forces = ("saffman_mei", "magnus")
    if dim == 2:
        d, centres = [0.3, 0.05, 0.05, 0.06], [[0.3, 0.3, 0.3], [0.71, 0.36, 0.6], [0.4, 0.8, 0]]
    else:
        d, centres = (
            [0.35, 0.06, 0.06, 0.08],
            [[0.3, 0.3, 0.3], [0.71, 0.36, 0.64], [0.4, 0.8, 0.3]],
        )
    centres.append([0.8, 0.55, 0.7])
    if sink == "vans":
        s, state, hf, prepared = vans_setup_with(dim, d[1:], centres[1:], forces)
    else:
        kw = dict(
            sink="averaged" if sink == "averaged" else "drag",
            smoothing=0.1 if sink != "drag" else 0.0,
            forces=forces,
        )
        s, state, hf, prepared = setup(MPI.COMM_WORLD, dim, d, centres, **kw)
    F, _, rep = hf.compute(state, prepared)
    unres = ~rep.resolved
    assert unres.sum() == 3
    # the lift from the probe's values at the start of the step (here: the same field)
    u, _ = hf.probe.evaluate(state.x)
    slip = np.zeros((state.n, 3))
    slip[:, :dim] = u - state.v[:, :dim]
    vort = hf.probe.vorticity(state.x)
    rho, mu = float(s.rho.value), float(s.mu.value)
    expect = lift_force(forces, slip, vort, state.w, state.r, rho, mu, dim)
    np.testing.assert_allclose(rep.lift[unres], expect[unres], rtol=1e-12)
    np.testing.assert_array_equal(rep.lift[~unres], 0.0)
    assert np.abs(rep.lift).sum() > 1e-3 * np.abs(rep.exchange).sum()
    if sink == "vans":
        sink_F = vans_sink_force(s, dim)
        total = F[:, :dim]
    else:
        sink_F, _ = sink_integrals(s)
        total = rep.exchange[:, :dim] if sink != "averaged" else F[:, :dim]
    scale = np.abs(total).sum()
    np.testing.assert_allclose(total.sum(axis=0), sink_F, rtol=0, atol=1e-10 * scale)


def vans_setup_with(dim, d, centres, forces):
    from fem_dem.fluid import VANSSolver

    return setup(
        MPI.COMM_WORLD,
        dim,
        d,
        centres,
        sink="vans",
        smoothing=0.1,
        solver=VANSSolver,
        drag_law="gidaspow",
        forces=forces,
    )


def vans_sink_force(s, dim):
    """int (R u - M - (1 - alpha) grad p) dx: the VANS fluid's whole particle sink
    (model A), with the exchange's quadrature."""
    import ufl
    from dolfinx import fem

    u, p = ufl.split(s.solution)
    ex = s.exchange
    dx = ufl.Measure("dx", s.mesh, metadata={"quadrature_degree": ex.degree})
    f = ex.resistance * u - ex.momentum - (1 - s.alpha) * ufl.grad(p)
    return np.array(
        [s.comm.allreduce(fem.assemble_scalar(fem.form(f[k] * dx)), op=MPI.SUM) for k in range(dim)]
    )


@pytest.mark.mpi
@pytest.mark.skipif(MPI.COMM_WORLD.size < 2, reason="needs mpirun -n 2")
def test_lift_on_two_ranks_equals_one():
    """The point-force sink with the lift on 2 ranks: the particles' forces equal the
    serial ones (rank 0, COMM_SELF)."""
    from ..conftest import on_rank0

    forces = ("saffman_mei", "magnus")
    d = [0.02, 0.03, 0.02]
    centres = [[0.71, 0.36, 0.64], [0.45, 0.75, 0.4], [0.5, 0.5, 0.5]]
    _, st2, hf2, sk2 = setup(MPI.COMM_WORLD, 3, d, centres, forces=forces)
    F2, _, _ = hf2.compute(st2, sk2)

    def check():
        _, st1, hf1, sk1 = setup(MPI.COMM_SELF, 3, d, centres, forces=forces)
        F1, _, _ = hf1.compute(st1, sk1)
        np.testing.assert_allclose(F2, F1, rtol=1e-10, atol=1e-14)

    on_rank0(check)
