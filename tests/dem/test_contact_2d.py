"""The 2D Hertz contact law ("bead_row", docs/method.md 5a) against its analytic solution.

A disk has the mass of a metre of depth. The bead-row law makes it a row of beads at
the spacing ``s`` of their diameter along the depth: the force per unit depth is the
Hertz-Mindlin force of one bead contact computed with the mass ``m* s`` of one spacing,
divided by ``s``. One spacing then follows the Hertz ODE of a contact of mass
``m* s``: these tests check contact time, maximum overlap, restitution of head-on and
wall impacts, and the overlaps of a column at rest under a load, against the closed
forms evaluated here from E, nu, d and rho (not from the code's tables).
"""

from __future__ import annotations

import numpy as np
import pytest

from fem_dem.dem import DEM, Material, ParticleState

E, NU, R, RHO = 1e7, 0.25, 1e-3, 2500.0
D = 2 * R
E_PAIR = E / (2 * (1 - NU**2))  # E* of two beads of the same material (and of a wall)
M_DISK = RHO * np.pi * R**2  # kg per metre of depth
# Hertz: delta_max = (15 m* v^2 / (16 E* sqrt(R*)))^(2/5), t_c = 2 I delta_max / v with
# I = int_0^1 dx / sqrt(1 - x^(5/2)) = 1.47160
T_FACTOR = 2 * 1.471609


def hertz_impact(m_star, r_star, v):
    dmax = (15 * m_star * v**2 / (16 * E_PAIR * np.sqrt(r_star))) ** 0.4
    return dmax, T_FACTOR * dmax / v


def impact(dem, s, gap_of, limit=10**6):
    """Step until the contact closes; returns (duration, maximum overlap)."""
    t0, dmax = None, 0.0
    for _ in range(limit):
        dem.step(1)
        g = gap_of(s)
        if g < 0 and t0 is None:
            t0 = dem.t
        dmax = max(dmax, -g)
        if t0 is not None and g >= 0:
            return dem.t - t0, dmax
    raise AssertionError("contact did not end")


def pair(v0, e, law="bead_row", dt=5e-8):
    s = ParticleState(
        x=[[0, 0], [D + 1e-7, 0]],
        v=[[v0 / 2, 0], [-v0 / 2, 0]],
        w=np.zeros((2, 3)),
        r=[R, R],
        rho=RHO,
        type=0,
        dim=2,
    )
    mat = Material(E=E, nu=NU, restitution=e, friction=0.3)
    dem = DEM(s, [mat], gravity=(0, 0, 0), dt=dt, law_2d=law)
    return s, dem


def pair_gap(s):
    return np.linalg.norm(s.x[1] - s.x[0]) - 2 * R


@pytest.mark.validation
@pytest.mark.parametrize("v0", [0.1, 0.9])
def test_2d_head_on_impact_is_hertz_of_one_bead_spacing(v0):
    """Elastic: the contact of one spacing s = d of the two disks (mass m* s, with
    m* = M_DISK / 2 per metre) is the Hertz contact of that mass and R* = r / 2."""
    s, dem = pair(v0, 1.0)
    tc, dmax = impact(dem, s, pair_gap)
    dmax_ref, tc_ref = hertz_impact(M_DISK / 2 * D, R / 2, v0)
    print(
        f"v0 {v0}: overlap {dmax / D:.4f} d (Hertz {dmax_ref / D:.4f} d), "
        f"contact {tc:.4e} s (Hertz {tc_ref:.4e} s)"
    )
    assert dmax == pytest.approx(dmax_ref, rel=5e-3)
    assert tc == pytest.approx(tc_ref, rel=5e-3)
    assert s.v[1, 0] - s.v[0, 0] == pytest.approx(v0, rel=1e-6)


@pytest.mark.validation
@pytest.mark.parametrize("e", [0.3, 0.5, 0.9])
def test_2d_head_on_restitution(e):
    s, dem = pair(0.9, e)
    impact(dem, s, pair_gap)
    assert (s.v[1, 0] - s.v[0, 0]) / 0.9 == pytest.approx(e, rel=1e-2)


@pytest.mark.validation
def test_2d_wall_impact_is_hertz_of_one_bead_spacing():
    """At a wall: spacing s = d, mass M_DISK s, R* = r; restitution as given."""
    v0 = 0.9
    for e in (1.0, 0.5):
        s = ParticleState(
            x=[[0, R + 1e-7]], v=[[0, -v0]], w=np.zeros((1, 3)), r=[R], rho=RHO, type=0, dim=2
        )
        dem = DEM(s, [Material(E=E, nu=NU, restitution=e)], gravity=(0, 0, 0), dt=5e-8)
        dem.add_wall((0, 0), (0, 1))
        tc, dmax = impact(dem, s, lambda s: s.x[0, 1] - R)
        if e == 1.0:
            dmax_ref, tc_ref = hertz_impact(M_DISK * D, R, v0)
            assert dmax == pytest.approx(dmax_ref, rel=5e-3)
            assert tc == pytest.approx(tc_ref, rel=5e-3)
        assert s.v[0, 1] / v0 == pytest.approx(e, rel=1e-2)


@pytest.mark.validation
def test_2d_bead_row_is_far_stiffer_than_the_sphere_force_on_a_metre_of_disk():
    """The per_disk law (the sphere's force on a metre of depth) is the Hertz contact of
    a mass 1/s = 500 times larger: the overlap grows by 500^(2/5) = 12 (the probe of the
    4 mL filter case that motivated the row law overlapped the filter face by 0.23 d)."""
    s, dem = pair(0.9, 1.0)
    _, d_row = impact(dem, s, pair_gap)
    s, dem = pair(0.9, 1.0, law="per_disk", dt=5e-7)
    _, d_disk = impact(dem, s, pair_gap)
    assert d_disk / d_row == pytest.approx((1 / D) ** 0.4, rel=1e-2)
    assert d_row < 0.05 * D < d_disk


@pytest.mark.validation
def test_2d_column_at_rest_under_load_has_the_static_hertz_overlaps():
    """A column of 6 disks on a floor, gravity and a load P (N per metre of depth) on the
    top disk, damped to rest. Contact k (counted from the top) carries
    F' = P + k M_DISK g per metre, so each bead contact carries F = F' s, and its overlap
    is the static Hertz one, delta = (3 F / (4 E* sqrt(R*)))^(2/3)."""
    n, g = 6, 9.81
    P = 500.0 * D  # a pressure drop of 500 Pa across one disk's width
    gap = 1e-7
    x = [[0, R + gap + k * (D + gap)] for k in range(n)]
    s = ParticleState(
        x=x, v=np.zeros((n, 2)), w=np.zeros((n, 3)), r=[R] * n, rho=RHO, type=0, dim=2
    )
    mat = Material(E=E, nu=NU, restitution=0.1, friction=0.3)
    dem = DEM(s, [mat], gravity=(0, -g, 0), dt=5e-6, rotation=False)
    dem.add_wall((0, 0), (0, 1))
    f = np.zeros((n, 3))
    f[-1, 1] = -P
    dem.set_external(f, np.zeros((n, 3)))
    for _ in range(40):
        dem.step(500)
    # at rest: what is left oscillates with an amplitude v / omega below 1e-13 m
    assert np.abs(s.v).max() < 1e-8
    y = s.x[:, 1]
    floor = R - y[0]
    pairs = 2 * R - np.diff(y)  # contact k below disk n-1-k from the top ...
    load = P + M_DISK * g * np.arange(n, 0, -1)  # carried by the contact under disk i
    ref_floor = (3 * load[0] * D / (4 * E_PAIR * np.sqrt(R))) ** (2 / 3)
    ref_pairs = (3 * load[1:] * D / (4 * E_PAIR * np.sqrt(R / 2))) ** (2 / 3)
    print(f"floor overlap {floor / D:.3e} d (static Hertz {ref_floor / D:.3e} d)")
    assert floor == pytest.approx(ref_floor, rel=1e-3)
    np.testing.assert_allclose(pairs, ref_pairs, rtol=1e-3)
