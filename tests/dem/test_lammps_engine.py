"""The LAMMPS DEM engine (``fem_dem.dem.lammps_engine``) against analytic contact results
and against the numba engine on the same physics (docs/method.md 5d)."""

from __future__ import annotations

import numpy as np
import pytest
from mpi4py import MPI

from fem_dem.dem import DEM, Material, ParticleState
from fem_dem.dem.lammps_engine import LammpsDEM, lammps_available

from .test_contacts import collide, hertz_time, pair_state

pytestmark = pytest.mark.skipif(not lammps_available(), reason="python3-lammps not installed")

E, NU, R, RHO, G = 1e7, 0.25, 1e-3, 2500.0, 9.81
ENGINES = [DEM, LammpsDEM]
SELF = MPI.COMM_SELF  # the serial tests run LAMMPS on this process alone


def engine(cls, *a, **kw):
    return cls(*a, comm=SELF, **kw) if cls is LammpsDEM else cls(*a, **kw)


@pytest.mark.validation
@pytest.mark.parametrize("e", [0.3, 0.5, 0.9])
def test_head_on_restitution_and_duration_equal_the_numba_engine(e):
    """Head-on, 1 m/s: the restitution is e (LAMMPS' coeff_restitution damping is the
    numba engine's), the duration Hertz's. With the whole contact inside one ``step``
    call the two engines agree to round-off (1e-12); each call boundary inside it costs
    LAMMPS's set-up force, whose damping sees the full-step velocity (docs/method.md
    5d): 1.7e-5 of the velocity with calls of 20 steps, 10 times less with 200."""
    out = {}
    for chunk in (20, 2000):
        for cls in ENGINES:
            s = pair_state()
            mat = [Material(E=E, nu=NU, restitution=e, friction=0.3)]
            dem = engine(cls, s, mat, gravity=(0, 0, 0), dt=2e-7)
            if chunk == 20:
                tc = collide(dem, chunk=chunk)
                assert s.v[1, 0] - s.v[0, 0] == pytest.approx(e, rel=1e-2)
                if e == 0.9:
                    assert tc == pytest.approx(hertz_time(1.0), rel=3e-2)
            else:
                dem.step(chunk)
                assert dem.n_contacts == 0 and s.v[1, 0] > 0  # the contact is over
            out[cls, chunk] = s.v.copy()
    print(f"e = {e}: numba {out[DEM, 20][1, 0] * 2:.7f}, LAMMPS {out[LammpsDEM, 20][1, 0] * 2:.7f}")
    assert np.abs(out[LammpsDEM, 2000] - out[DEM, 2000]).max() < 1e-12 * e
    assert np.abs(out[LammpsDEM, 20] - out[DEM, 20]).max() < 1e-4 * e


def wall_impact(cls, vn, vt, mu, e, dt=1e-7):
    s = ParticleState(
        x=[[0, 0, R + 1e-6]], v=[[vt, 0, -vn]], w=np.zeros((1, 3)), r=[R], rho=RHO, type=0
    )
    dem = engine(
        cls, s, [Material(E=E, nu=NU, restitution=e, friction=mu)], gravity=(0, 0, 0), dt=dt
    )
    dem.add_wall((0, 0, 0), (0, 0, 1))
    collide(dem)
    return s


@pytest.mark.validation
def test_oblique_wall_impact_sliding_regime():
    """Gross sliding at a wall: v_t' = v_t - mu (1 + e) v_n, w' r = 5/2 mu (1 + e) v_n, in
    both engines; the two agree within 1e-4 of the speeds."""
    vn, vt, mu, e = 0.5, 2.0, 0.1, 0.9
    out = {}
    for cls in ENGINES:
        s = wall_impact(cls, vn, vt, mu, e)
        assert s.v[0, 2] == pytest.approx(e * vn, rel=1e-3)
        assert s.v[0, 0] == pytest.approx(vt - mu * (1 + e) * vn, rel=1e-2)
        assert s.w[0, 1] * R == pytest.approx(2.5 * mu * (1 + e) * vn, rel=1e-2)
        out[cls] = np.concatenate([s.v[0], s.w[0] * R])
    assert np.abs(out[LammpsDEM] - out[DEM]).max() < 1e-4 * vt


@pytest.mark.validation
def test_oblique_wall_impact_sticking_regime_agrees_with_numba():
    """Small v_t / v_n at a wall: the contact sticks (Mindlin's history matters); the
    tangential impulse is below mu J_n, I dw = R J_t, and the two engines' velocities
    and spins agree within 1e-3 of v_t."""
    vn, vt, mu, e = 1.0, 0.05, 0.5, 0.9
    m = RHO * 4 / 3 * np.pi * R**3
    out = {}
    for cls in ENGINES:
        s = wall_impact(cls, vn, vt, mu, e)
        jt, jn = m * (vt - s.v[0, 0]), m * (1 + e) * vn
        assert 0 < jt < mu * jn
        assert 0.4 * m * R**2 * s.w[0, 1] == pytest.approx(R * jt, rel=1e-6)
        out[cls] = np.concatenate([s.v[0], s.w[0] * R])
    print("sticking impact, numba:", out[DEM], "LAMMPS:", out[LammpsDEM])
    assert np.abs(out[LammpsDEM] - out[DEM]).max() < 1e-3 * vt


@pytest.mark.validation
def test_sliding_to_rolling_and_rolling_resistance_on_a_plane():
    """Launched sliding, a sphere rolls at 5/7 of its speed (both engines, 2e-3); with
    rolling resistance mu_r it then decelerates at 5/7 mu_r g (the numba engine's
    constant torque, LAMMPS's rolling spring once it slides), within 2 %."""
    for mu_r in (0.0, 0.02):
        decel = {}
        for cls in ENGINES:
            s = ParticleState(
                x=[[0, 0, R]], v=[[0.2, 0, 0]], w=np.zeros((1, 3)), r=[R], rho=RHO, type=0
            )
            mat = [Material(E=1e9, nu=NU, restitution=0.5, friction=0.5, rolling_friction=mu_r)]
            dem = engine(cls, s, mat, gravity=(0, 0, -G), dt=1e-6)
            dem.add_wall((0, 0, 0), (0, 0, 1))
            dem.step(25000)  # slipping ends after v0 (2/7) / (mu g) ~ 0.012 s
            v1, t1 = s.v[0, 0], dem.t
            if mu_r == 0:
                assert v1 == pytest.approx(5 / 7 * 0.2, rel=2e-3)
                assert s.w[0, 1] * R == pytest.approx(v1, rel=2e-3)
            dem.step(20000)
            decel[cls] = (v1 - s.v[0, 0]) / (dem.t - t1)
        print(
            f"mu_r = {mu_r}: deceleration numba {decel[DEM]:.5f}, LAMMPS {decel[LammpsDEM]:.5f}"
            f" m/s^2, 5/7 mu_r g = {5 / 7 * mu_r * G:.5f}"
        )
        for cls in ENGINES:
            if mu_r:
                assert decel[cls] == pytest.approx(5 / 7 * mu_r * G, rel=2e-2)
            else:
                assert abs(decel[cls]) < 1e-3


@pytest.mark.validation
@pytest.mark.parametrize("factor", [0.95, 1.05])
def test_incline_sticks_below_the_friction_angle_and_slides_above(factor):
    """A non-rotating sphere on an incline of tan(theta) = factor mu_f: at rest below, at
    g (sin - mu cos) above, in both engines."""
    mu = 0.3
    theta = np.arctan(factor * mu)
    for cls in ENGINES:
        s = ParticleState(
            x=[[0, 0, R]], v=np.zeros((1, 3)), w=np.zeros((1, 3)), r=[R], rho=RHO, type=0
        )
        dem = engine(
            cls,
            s,
            [Material(E=E, nu=NU, restitution=0.5, friction=mu)],
            gravity=(G * np.sin(theta), 0, -G * np.cos(theta)),
            dt=5e-7,
            rotation=False,
        )
        dem.add_wall((0, 0, 0), (0, 0, 1))
        dem.step(40000)
        v0, t0 = s.v[0, 0], dem.t
        dem.step(20000)
        a = (s.v[0, 0] - v0) / (dem.t - t0)
        if factor < 1:
            assert abs(s.v[0, 0]) < 1e-6
        else:
            assert a == pytest.approx(G * (np.sin(theta) - mu * np.cos(theta)), rel=1e-2)


@pytest.mark.validation
def test_external_force_torque_and_buoyancy():
    """A free sphere under a held external force and torque: a = (F + (m - rho_f V) g) / m,
    dw/dt = T / I, in both engines to round-off of the integration."""
    F, T, rho_f = np.array([[1e-4, -2e-4, 3e-5]]), np.array([[0, 2e-9, -1e-9]]), 1000.0
    out = {}
    for cls in ENGINES:
        s = ParticleState(
            x=[[0, 0, 0]], v=np.zeros((1, 3)), w=np.zeros((1, 3)), r=[R], rho=RHO, type=0
        )
        dem = engine(cls, s, [Material()], gravity=(0, 0, -G), dt=1e-5, fluid_density=rho_f)
        dem.set_external(F, T)
        dem.step(100)
        m, V, inertia = s.mass[0], s.volume[0], s.inertia[0]
        a = (F[0] + (m - rho_f * V) * np.array([0, 0, -G])) / m
        assert s.v[0] == pytest.approx(a * 1e-3, rel=1e-9, abs=1e-15)
        assert s.w[0] == pytest.approx(T[0] / inertia * 1e-3, rel=1e-9, abs=1e-12)
        out[cls] = s.x.copy()
    assert np.abs(out[LammpsDEM] - out[DEM]).max() < 1e-15


def bed(n_side=5, layers=6, seed=1):
    rng = np.random.default_rng(seed)
    g = np.stack(
        np.meshgrid(np.arange(n_side), np.arange(n_side), np.arange(layers), indexing="ij"), -1
    ).reshape(-1, 3)
    x = g * 2.2 * R + 1.2 * R + rng.uniform(-0.1 * R, 0.1 * R, g.shape)
    return ParticleState(
        x=x, v=np.zeros_like(x), w=np.zeros_like(x), r=np.full(len(x), R), rho=RHO, type=0
    )


def settling_box(cls, comm=SELF, steps=(5, 200)):
    s = bed()
    kw = dict(comm=comm) if cls is LammpsDEM else {}
    dem = cls(
        s, [Material(E=E, nu=NU, restitution=0.5, friction=0.3)], gravity=(0, 0, -G), dt=1e-5, **kw
    )
    dem.add_box((0, 0, 0), (5 * 2.2 * R + 0.2 * R, 5 * 2.2 * R + 0.2 * R, 0.03), open_top=True)
    return s, dem


def test_a_restored_run_continues_to_the_bit():
    """Checkpointed after 1000 steps, restored into a new engine: the next 1000 steps
    equal the uninterrupted run's to the last bit (contact histories, walls, held forces
    through LAMMPS's restart file; every step call starts with the same set-up)."""
    s, dem = settling_box(LammpsDEM)
    for _ in range(5):
        dem.step(200)
    saved = dem.state_dict()
    for _ in range(5):
        dem.step(200)
    s2, dem2 = settling_box(LammpsDEM)
    dem2.load_state_dict(saved)
    for _ in range(5):
        dem2.step(200)
    assert dem.n_contacts > 50  # a bed in contact, histories in play
    assert np.array_equal(s2.x, s.x) and np.array_equal(s2.w, s.w)


def test_a_numba_checkpoint_is_refused_by_the_lammps_engine():
    s, dem = settling_box(DEM)
    dem.step(10)
    saved = dem.state_dict()
    _, other = settling_box(LammpsDEM)
    with pytest.raises(ValueError, match="numba DEM engine"):
        other.load_state_dict(saved)


def test_add_and_remove_keep_both_engines_alike():
    """Injection and outflow: added particles get fresh ids and land, removed ones leave
    LAMMPS too; the bed's state equals the numba engine's within 1e-6 of a radius after a
    short settling (chaos amplifies round-off over longer)."""
    out = {}
    for cls in ENGINES:
        s, dem = settling_box(cls)
        dem.step(100)
        dem.remove(s.x[:, 2] > 10 * R)
        new = ParticleState(
            x=[[3 * R, 3 * R, 20 * R]], v=[[0, 0, -0.1]], w=np.zeros((1, 3)), r=[R], rho=RHO, type=0
        )
        ids = dem.add(new)
        assert ids[0] == 150  # above every id used
        dem.step(100)
        out[cls] = (s.id.copy(), s.x.copy())
        if cls is LammpsDEM:
            assert dem.lmp.get_natoms() == s.n
    assert np.array_equal(out[DEM][0], out[LammpsDEM][0])
    assert np.abs(out[DEM][1] - out[LammpsDEM][1]).max() < 1e-6 * R


def test_particles_added_to_an_empty_engine_take_the_skin_and_rolling_law():
    """A run that starts with no particle (injection): the first add sets the skin (0.2 d)
    and the rolling law's radius, LAMMPS takes both, and the particle lands on the floor
    and rolls out with the numba engine's deceleration (5/7 mu_r g within 2 %)."""
    z = np.zeros((0, 3))
    mat = [Material(E=1e9, nu=NU, restitution=0.5, friction=0.5, rolling_friction=0.02)]
    empty = ParticleState(x=z, v=z, w=z, r=np.zeros(0), rho=np.zeros(0), type=np.zeros(0, int))
    dem = LammpsDEM(
        empty,
        mat,
        gravity=(0, 0, -G),
        dt=1e-6,
        comm=SELF,
        box=((-0.05, -0.01, 0), (0.05, 0.01, 0.01)),
    )
    dem.add_wall((0, 0, 0), (0, 0, 1))
    dem.step(10)
    one = ParticleState(
        x=[[0, 0, R * 1.0001]], v=[[0.2, 0, 0]], w=np.zeros((1, 3)), r=[R], rho=RHO, type=0
    )
    dem.add(one)
    assert dem.skin == pytest.approx(0.4 * R) and dem._rolling_R == R
    dem.step(25000)
    v1, t1 = dem.state.v[0, 0], dem.t
    dem.step(20000)
    decel = (v1 - dem.state.v[0, 0]) / (dem.t - t1)
    assert decel == pytest.approx(5 / 7 * 0.02 * G, rel=2e-2)


@pytest.mark.parametrize(
    "kw,match",
    [
        (dict(contact="nonsmooth"), "numba engine's only"),
        (dict(contact_point=False), "contact_point"),
    ],
)
def test_what_lammps_does_not_carry_is_refused(kw, match):
    with pytest.raises(ValueError, match=match):
        LammpsDEM(pair_state(), [Material()], gravity=(0, 0, 0), dt=1e-6, comm=SELF, **kw)


def test_2d_and_added_mass_are_refused_naming_the_numba_engine():
    s2 = ParticleState(
        x=[[0, 0, 0]], v=np.zeros((1, 3)), w=np.zeros((1, 3)), r=[R], rho=RHO, type=0, dim=2
    )
    with pytest.raises(ValueError, match="bead-row"):
        LammpsDEM(s2, [Material()], gravity=(0, -G, 0), dt=1e-6, comm=SELF)
    dem = LammpsDEM(pair_state(), [Material()], gravity=(0, 0, 0), dt=1e-6, comm=SELF)
    with pytest.raises(ValueError, match="added mass"):
        dem.set_external(np.zeros((2, 3)), np.zeros((2, 3)), added_mass=np.ones(2))


def test_a_missing_lammps_names_the_debian_package(monkeypatch):
    import builtins

    from fem_dem.dem import lammps_engine

    real = builtins.__import__

    def no_lammps(name, *a, **kw):
        if name == "lammps":
            raise ImportError("No module named 'lammps'")
        return real(name, *a, **kw)

    monkeypatch.setattr(builtins, "__import__", no_lammps)
    assert not lammps_engine.lammps_available()
    with pytest.raises(lammps_engine.LammpsUnavailable, match="python3-lammps"):
        LammpsDEM(pair_state(), [Material()], gravity=(0, 0, 0), dt=1e-6, comm=SELF)


@pytest.mark.mpi
def test_two_ranks_equal_one():
    """The settling bed on the two ranks of COMM_WORLD (LAMMPS splits it into two
    sub-domains) equals the run on one process, to the bit; the state is every
    particle's on every rank."""
    comm = MPI.COMM_WORLD
    s1, d1 = settling_box(LammpsDEM, comm=SELF)
    s2, d2 = settling_box(LammpsDEM, comm=comm)
    for _ in range(5):
        d1.step(200)
        d2.step(200)
    nlocal = d2.lmp.extract_global("nlocal")
    assert comm.allreduce(nlocal) == s2.n
    if comm.size > 1:
        assert 0 < nlocal < s2.n  # decomposed
    assert np.abs(s2.x - s1.x).max() <= 1e-12 * R
