"""Hertz-Mindlin contact physics against analytic results (docs/method.md 5a, 8)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from fem_dem.dem import DEM, Material, ParticleState

E, NU, R, RHO = 1e7, 0.25, 1e-3, 2500.0


def pair_state(v0=1.0, gap=1e-5, dim=3, tangential=0.0):
    x = [[0, 0, 0], [2 * R + gap, 0, 0]]
    v = [[0.5 * v0, 0.5 * tangential, 0], [-0.5 * v0, -0.5 * tangential, 0]]
    return ParticleState(x=x, v=v, w=np.zeros((2, 3)), r=[R, R], rho=RHO, type=0, dim=dim)


def hertz_time(v0):
    Es = 1 / (2 * (1 - NU**2) / E)
    Rs, ms = R / 2, RHO * 4 / 3 * np.pi * R**3 / 2
    return 2.87 * (ms**2 / (Rs * Es**2 * v0)) ** 0.2


def collide(dem, limit=10**6, chunk=1):
    """Step (``chunk`` steps at a time) until the single contact closes; returns its
    duration."""
    t0 = None
    for _ in range(limit):
        dem.step(chunk)
        if dem.n_contacts and t0 is None:
            t0 = dem.t
        if t0 is not None and dem.n_contacts == 0:
            return dem.t - t0
    raise AssertionError("contact did not end")


@pytest.mark.validation
@pytest.mark.parametrize("e", [0.3, 0.5, 0.9])
def test_head_on_restitution(e):
    s = pair_state()
    dem = DEM(s, [Material(E=E, nu=NU, restitution=e, friction=0.3)], gravity=(0, 0, 0), dt=2e-7)
    tc = collide(dem)
    e_meas = (s.v[1, 0] - s.v[0, 0]) / 1.0
    print(f"e = {e}: measured {e_meas:.6f}, contact time / Hertz {tc / hertz_time(1.0):.4f}")
    assert e_meas == pytest.approx(e, rel=1e-2)


@pytest.mark.validation
def test_elastic_contact_duration_is_hertz():
    s = pair_state(v0=0.5)
    dem = DEM(s, [Material(E=E, nu=NU, restitution=1.0, friction=0.0)], gravity=(0, 0, 0), dt=1e-7)
    tc = collide(dem)
    assert tc == pytest.approx(hertz_time(0.5), rel=2e-2)
    assert s.v[1, 0] - s.v[0, 0] == pytest.approx(0.5, rel=1e-6)


def wall_impact(vn, vt, mu, e, dim=3):
    x = [[0, 0, R + 1e-6]]
    s = ParticleState(x=x, v=[[vt, 0, -vn]], w=np.zeros((1, 3)), r=[R], rho=RHO, type=0)
    dem = DEM(s, [Material(E=E, nu=NU, restitution=e, friction=mu)], gravity=(0, 0, 0), dt=1e-7)
    dem.add_wall((0, 0, 0), (0, 0, 1))
    collide(dem)
    return s


@pytest.mark.validation
def test_oblique_impact_sliding_regime():
    """Gross sliding: v_t' = v_t - mu (1 + e) v_n, w' r = 5/2 mu (1 + e) v_n (sphere)."""
    vn, vt, mu, e = 0.5, 2.0, 0.1, 0.9
    s = wall_impact(vn, vt, mu, e)
    assert s.v[0, 2] == pytest.approx(e * vn, rel=1e-3)
    assert s.v[0, 0] == pytest.approx(vt - mu * (1 + e) * vn, rel=1e-2)
    assert s.w[0, 1] * R == pytest.approx(2.5 * mu * (1 + e) * vn, rel=1e-2)


@pytest.mark.validation
def test_oblique_impact_sticking_regime_reverses_less_than_sliding_bound():
    """Small v_t/v_n: the contact sticks; the tangential impulse is below mu J_n and the
    surface velocity v_t - w r after impact is below the incoming one (Mindlin)."""
    vn, vt, mu, e = 1.0, 0.05, 0.5, 0.9
    s = wall_impact(vn, vt, mu, e)
    jt = RHO * 4 / 3 * np.pi * R**3 * (vt - s.v[0, 0])
    jn = RHO * 4 / 3 * np.pi * R**3 * (1 + e) * vn
    assert 0 < jt < mu * jn
    # angular and linear tangential impulses agree: I dw = R J_t
    m = RHO * 4 / 3 * np.pi * R**3
    assert 0.4 * m * R**2 * s.w[0, 1] == pytest.approx(R * jt, rel=1e-6)
    assert abs(s.v[0, 0] - s.w[0, 1] * R) < vt


@pytest.mark.validation
@pytest.mark.parametrize("dim,ratio", [(3, 5 / 7), (2, 2 / 3)])
def test_sliding_to_rolling_on_a_plane(dim, ratio):
    """A sphere (disk) launched sliding on a plane rolls at 5/7 (2/3) of its speed.

    Stiff (E = 1e9) so that the resting overlap, which shortens the rolling radius, is
    small: a disk of unit depth weighs 750 times the sphere."""
    g = 9.81
    s = ParticleState(
        x=[[0, R, 0]], v=[[0.2, 0, 0]], w=np.zeros((1, 3)), r=[R], rho=RHO, type=0, dim=dim
    )
    dem = DEM(
        s, [Material(E=1e9, nu=NU, restitution=0.5, friction=0.5)], gravity=(0, -g, 0), dt=1e-6
    )
    dem.add_wall((0, 0, 0), (0, 1, 0))
    dem.step(20000)  # slipping ends after v0 (1 - ratio) / (mu g) ~ 0.02 s
    assert s.v[0, 0] == pytest.approx(ratio * 0.2, rel=2e-3)
    assert -s.w[0, 2] * R == pytest.approx(s.v[0, 0], rel=2e-3)  # rolling without slip


@pytest.mark.validation
def test_bouncing_elastic_rebound_height():
    g, h0 = 9.81, 0.01
    s = ParticleState(
        x=[[0, 0, R + h0]], v=np.zeros((1, 3)), w=np.zeros((1, 3)), r=[R], rho=RHO, type=0
    )
    dem = DEM(s, [Material(E=E, nu=NU, restitution=1.0, friction=0.0)], gravity=(0, 0, -g), dt=2e-6)
    dem.add_wall((0, 0, 0), (0, 0, 1))
    bounces, peaks, prev_vz = 0, [], 0.0
    while bounces < 11:
        dem.step(1)
        vz = s.v[0, 2]
        if prev_vz > 0 >= vz:
            peaks.append(s.x[0, 2] - R)
            bounces += 1
        prev_vz = vz
    print("rebound heights", peaks[:3], peaks[-1])
    assert peaks[9] == pytest.approx(h0, rel=1e-3)


def box_gas(n=60, seed=0, e=1.0, mu=0.0):
    rng = np.random.default_rng(seed)
    L = 0.02
    xs = np.stack(np.meshgrid(*[np.linspace(0.003, L - 0.003, 4)] * 3), -1).reshape(-1, 3)[:n]
    s = ParticleState(
        x=xs,
        v=rng.normal(scale=0.3, size=(len(xs), 3)),
        w=np.zeros((len(xs), 3)),
        r=np.full(len(xs), R),
        rho=RHO,
        type=0,
    )
    dem = DEM(s, [Material(E=E, nu=NU, restitution=e, friction=mu)], gravity=(0, 0, 0), dt=2e-7)
    return s, dem, L


@pytest.mark.validation
def test_momentum_conserved_in_particle_contacts():
    """Free particles (no walls), friction on: linear and angular momentum to round-off."""
    s, dem, _ = box_gas(e=0.5, mu=0.4)
    s.v += np.array([0.0, 0.0, 0.0])
    s.x[:, 0] *= 0.5  # crowd them so that they collide
    s.w[:] = np.random.default_rng(1).normal(scale=100.0, size=s.w.shape)

    def momenta():
        p = s.momentum()
        L = np.sum(np.cross(s.x, s.mass[:, None] * s.v), axis=0) + np.sum(
            s.inertia[:, None] * s.w, axis=0
        )
        return p, L

    p0, L0 = momenta()
    collisions = 0
    for _ in range(200):
        dem.step(10)
        collisions += dem.n_contacts
    p1, L1 = momenta()
    assert collisions > 0
    scale_p = np.sum(s.mass * np.linalg.norm(s.v, axis=1))
    scale_L = np.sum(s.mass * np.linalg.norm(s.v, axis=1) * np.linalg.norm(s.x, axis=1))
    assert np.max(np.abs(p1 - p0)) < 1e-12 * scale_p
    assert np.max(np.abs(L1 - L0)) < 1e-10 * scale_L


@pytest.mark.validation
def test_energy_conserved_elastic_box():
    s, dem, L = box_gas(e=1.0, mu=0.0)
    dem.add_box((0, 0, 0), (L, L, L))
    K0 = s.kinetic_energy()
    contacts_started, prev = 0, 0
    while contacts_started < 1000:
        dem.step(20)
        if dem.n_contacts > prev:
            contacts_started += dem.n_contacts - prev
        prev = dem.n_contacts
    # measure when no contact is active (all energy kinetic)
    for _ in range(10000):
        if dem.n_contacts == 0:
            break
        dem.step(1)
    print("collisions counted", contacts_started, "energy drift", s.kinetic_energy() / K0 - 1)
    assert abs(s.kinetic_energy() / K0 - 1) < 1e-3


def test_time_step_warning_and_bad_input():
    s = pair_state()
    with pytest.warns(UserWarning, match="Rayleigh"):  # 0.58 Rayleigh times: marginal
        DEM(s, [Material(E=1e9)], dt=5e-6)
    with pytest.raises(ValueError, match="Rayleigh times.*sub-steps"):  # 11.7: would blow up
        DEM(s, [Material(E=1e9)], dt=1e-4)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        DEM(s, [Material(E=1e7)], dt=1e-7)
    with pytest.raises(ValueError, match="restitution"):
        DEM(s, [Material(restitution=0.0)], dt=1e-7)
    with pytest.raises(ValueError, match="materials"):
        st = pair_state()
        st.type[:] = 1
        DEM(st, [Material()], dt=1e-7)
    with pytest.raises(ValueError, match="shape"):
        ParticleState(
            x=np.zeros((3, 4)), v=np.zeros((3, 3)), w=np.zeros((3, 3)), r=[R] * 3, rho=RHO, type=0
        )


@pytest.mark.validation
@pytest.mark.parametrize("e", [0.3, 0.8])
def test_linear_spring_dashpot_restitution_and_duration(e):
    """Linear model: e exact, contact time pi / sqrt(k/m* - (g/2m*)^2)."""
    k = 200.0
    s = pair_state(v0=0.2)
    dem = DEM(
        s,
        [Material(E=E, nu=NU, restitution=e, friction=0.0)],
        gravity=(0, 0, 0),
        dt=1e-6,
        model="linear",
        k_linear=k,
    )
    tc = collide(dem)
    ms = RHO * 4 / 3 * np.pi * R**3 / 2
    beta = np.log(e) / np.sqrt(np.log(e) ** 2 + np.pi**2)
    g = -2 * beta * np.sqrt(k * ms)
    t_exact = np.pi / np.sqrt(k / ms - (g / (2 * ms)) ** 2)
    assert (s.v[1, 0] - s.v[0, 0]) / 0.2 == pytest.approx(e, rel=1e-2)
    assert tc == pytest.approx(t_exact, abs=2e-6)  # the end is seen to within a step (1e-6 s)


@pytest.mark.validation
def test_two_types_with_a_pair_override():
    """Type 0 - type 1 impacts use the pair's restitution; each type's own value otherwise."""
    mats = [Material(E=E, nu=NU, restitution=0.9), Material(E=2 * E, nu=0.3, restitution=0.5)]
    for types, e in (((0, 1), 0.3), ((1, 1), 0.5)):
        s = pair_state()
        s.type[:] = types
        dem = DEM(
            s, mats, gravity=(0, 0, 0), dt=2e-7, pair_overrides={(0, 1): {"restitution": 0.3}}
        )
        collide(dem)
        assert s.v[1, 0] - s.v[0, 0] == pytest.approx(e, rel=1e-2)
    with pytest.raises(ValueError, match="does not exist"):
        DEM(pair_state(), mats, dt=2e-7, pair_overrides={(0, 5): {"friction": 0.1}})


@pytest.mark.filterwarnings("ignore:DEM time step")  # free fall: no contact to resolve
def test_buoyant_weight():
    """In a fluid of density rho_f the particle falls with (1 - rho_f/rho_p) g."""
    for rho_f in (0.0, 998.0, RHO):
        s = ParticleState(
            x=[[0, 0, 0]], v=np.zeros((1, 3)), w=np.zeros((1, 3)), r=[R], rho=RHO, type=0
        )
        dem = DEM(s, [Material()], gravity=(0, 0, -9.81), dt=2e-5, fluid_density=rho_f)
        dem.step(500)
        assert s.v[0, 2] == pytest.approx(-9.81 * (1 - rho_f / RHO) * 0.01, abs=1e-15)


def test_remove_keeps_the_others_and_their_history():
    s, dem, L = box_gas(e=0.5, mu=0.4)
    s.x[:, 0] *= 0.5
    dem.step(300)
    keep_ids = s.id[5:]
    hist_before = {
        (int(s.id[i]), int(s.id[j])): h.copy()
        for i, j, h in zip(dem.pi, dem.pj, dem.hist, strict=True)
        if i >= 5 and j >= 5
    }
    mask = np.zeros(s.n, dtype=bool)
    mask[:5] = True
    dem.remove(mask)
    assert list(s.id) == list(keep_ids)
    hist_after = {
        (int(s.id[i]), int(s.id[j])): h for i, j, h in zip(dem.pi, dem.pj, dem.hist, strict=True)
    }
    for k, h in hist_before.items():
        np.testing.assert_array_equal(hist_after[k], h)
    dem.step(10)  # and it goes on
