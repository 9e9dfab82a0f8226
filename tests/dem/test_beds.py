"""Many-particle physics: a settled bed at rest, the incline threshold, non-smooth contacts."""

from __future__ import annotations

import numpy as np
import pytest

from fem_dem.dem import DEM, Material, ParticleState, rayleigh_time

R, RHO = 1e-3, 2500.0


def lattice(nx, ny, nz, spacing, jitter, seed, dim=3):
    rng = np.random.default_rng(seed)
    idx = np.stack(np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij"), -1)
    x = (idx.reshape(-1, 3) + 0.5) * spacing
    x += rng.uniform(-jitter, jitter, x.shape)
    if dim == 2:
        x[:, 2] = 0.0
    return x


@pytest.mark.validation
def test_settled_bed_comes_to_rest_without_creep():
    """288 spheres poured into a box settle: KE falls by orders of magnitude, overlaps stay
    below 1 % of d, and over a long further run the bed does not compact or drift.

    A little rolling resistance (mu_r = 0.02) stops the free rolling of the top layer;
    isolated caged particles ("rattlers") may still turn slowly, so creep is judged on
    the bed: its mean displacement and the height of its centre of mass."""
    mat = Material(E=5e6, nu=0.3, restitution=0.5, friction=0.4, rolling_friction=0.02)
    x = lattice(6, 6, 8, 2.2 * R, 0.1 * R, seed=2)
    s = ParticleState(
        x=x, v=np.zeros_like(x), w=np.zeros_like(x), r=np.full(len(x), R), rho=RHO, type=0
    )
    dt = 0.15 * rayleigh_time(R, RHO, mat)
    dem = DEM(s, [mat], gravity=(0, 0, -9.81), dt=dt)
    L = 6 * 2.2 * R
    dem.add_box((0, 0, 0), (L, L, 1.0), open_top=True)
    energies = []
    for _ in range(100):
        dem.step(1000)
        energies.append(s.kinetic_energy())
    assert energies[-1] < 1e-6 * max(energies)
    assert dem.max_overlap < 0.01
    x0 = s.x.copy()
    dem.step(20000)
    d = np.linalg.norm(s.x - x0, axis=1) / (2 * R)
    dz_com = abs(s.x[:, 2].mean() - x0[:, 2].mean()) / (2 * R)
    print(
        f"KE final/peak {energies[-1] / max(energies):.2e}, max overlap/d {dem.max_overlap:.4f},"
        f" over {20000 * dt:.2f} s: mean displacement {d.mean():.2e} d, max {d.max():.2e} d,"
        f" centre of mass {dz_com:.2e} d, coordination {dem.coordination_number():.2f}"
    )
    assert d.mean() < 1e-3 and dz_com < 1e-4
    assert dem.max_overlap < 0.01
    assert dem.coordination_number() > 3.0


@pytest.mark.validation
@pytest.mark.parametrize("mu", [0.3, 0.5])
def test_incline_stick_slip_threshold(mu):
    """A non-rotating particle on an incline sticks for tan(theta) < mu_f, slides above."""
    g = 9.81
    mat = Material(E=1e7, nu=0.25, restitution=0.5, friction=mu)
    results = {}
    for factor in (0.95, 1.05):
        theta = np.arctan(factor * mu)
        s = ParticleState(
            x=[[0, 0, R]], v=np.zeros((1, 3)), w=np.zeros((1, 3)), r=[R], rho=RHO, type=0
        )
        dem = DEM(
            s, [mat], gravity=(g * np.sin(theta), 0, -g * np.cos(theta)), dt=5e-7, rotation=False
        )
        dem.add_wall((0, 0, 0), (0, 0, 1))
        dem.step(40000)  # settle the normal contact (damped)
        x0, t0 = s.x[0, 0], dem.t
        dem.step(40000)
        results[factor] = (s.x[0, 0] - x0) / (dem.t - t0)
    stick, slide = results[0.95], results[1.05]
    a_slide = g * (np.sin(np.arctan(1.05 * mu)) - mu * np.cos(np.arctan(1.05 * mu)))
    print(f"mu={mu}: drift speed below threshold {stick:.3e} m/s, above {slide:.3e} m/s")
    assert abs(stick) < 1e-6
    assert slide > 0.5 * a_slide * 0.02  # accelerating at about g (sin - mu cos)


def column(n=20):
    x = np.zeros((n, 3))
    x[:, 2] = R + np.arange(n) * 2.0 * R * 1.001
    return ParticleState(
        x=x, v=np.zeros_like(x), w=np.zeros_like(x), r=np.full(n, R), rho=RHO, type=0
    )


@pytest.mark.validation
def test_nonsmooth_column_at_rest_with_large_steps():
    mat = Material(E=1e7, nu=0.25, restitution=0.5, friction=0.3)
    hertz_dt = 0.2 * rayleigh_time(R, RHO, mat)
    dt = 60 * hertz_dt
    s = column()
    dem = DEM(s, [mat], gravity=(0, 0, -9.81), dt=dt, contact="nonsmooth", tol=1e-6)
    dem.add_wall((0, 0, 0), (0, 0, 1))
    dem.step(400)
    gaps = np.diff(s.x[:, 2]) - 2 * R
    print(
        f"dt = {dt / hertz_dt:.0f} x Hertz step: min gap {gaps.min() / (2 * R):.2e} d, "
        f"max |v| {np.abs(s.v).max():.2e}, iterations {dem.last_nonsmooth}"
    )
    assert gaps.min() > -1e-4 * 2 * R
    assert s.x[0, 2] - R > -1e-4 * 2 * R
    # at rest: what remains is the solver tolerance, tol d / dt per contact of the chain
    assert np.abs(s.v).max() < 20 * 1e-6 * 2 * R / dt


@pytest.mark.validation
def test_nonsmooth_drop_onto_bed_stops_without_rebound():
    mat = Material(E=1e7, nu=0.25, restitution=0.5, friction=0.3)
    x = lattice(5, 5, 2, 2.0 * R, 0.0, seed=0)
    x[:, 2] -= R * 0.0
    drop = np.array([[5 * R, 5 * R, 2 * 2 * R + R + 0.01]])
    s = ParticleState(
        x=np.vstack([x, drop]),
        v=np.zeros((len(x) + 1, 3)),
        w=np.zeros((len(x) + 1, 3)),
        r=np.full(len(x) + 1, R),
        rho=RHO,
        type=0,
    )
    dem = DEM(s, [mat], gravity=(0, 0, -9.81), dt=2e-4, contact="nonsmooth", tol=1e-6)
    dem.add_box((0, 0, 0), (10 * R, 10 * R, 1.0), open_top=True)
    vz = []
    for _ in range(300):
        dem.step(1)
        vz.append(s.v[-1, 2])
    vz = np.array(vz)
    hit = np.argmax(vz > -1e-9)  # first step without downward motion
    assert hit > 0
    tol_v = 1e-6 * 2 * R / 2e-4  # the solver tolerance as a velocity
    print(
        f"impact at step {hit}: max upward speed after it {vz[hit:].max():.2e} m/s "
        f"(impact speed {-vz[hit - 1]:.3f} m/s)"
    )
    assert vz[hit:].max() < 10 * tol_v  # no rebound
    assert np.abs(s.v).max() < 10 * tol_v


def _line(gaps, v0):
    """Spheres on the x axis, the first moving at v0 towards the others at rest."""
    x = [0.0]
    for g in gaps:
        x.append(x[-1] + 2 * R + g)
    n = len(x)
    v = np.zeros((n, 3))
    v[0, 0] = v0
    return ParticleState(
        x=np.array([[xi, 0.0, 0.0] for xi in x]),
        v=v,
        w=np.zeros((n, 3)),
        r=np.full(n, R),
        rho=RHO,
        type=0,
    )


# steps that carry a particle 0.09 d to 1.4 d (0.45 to 7 skins), with start gaps that put
# the first touch anywhere within a step
LARGE_STEPS = [(0.9, 2e-4), (0.9, 1e-3), (1.4, 1e-3), (1.4, 2e-3)]


@pytest.mark.parametrize("offset", [0.05, 0.37, 0.73])
@pytest.mark.parametrize("v0, dt", LARGE_STEPS)
def test_nonsmooth_fast_impact_on_a_wall_is_perfectly_inelastic(v0, dt, offset):
    """A sphere at v0 onto a wall, moving several neighbour-list skins per step: it stops
    at first touch (no penetration beyond the solver's tolerance, no rebound), whatever
    part of a step the touch falls in. This needs the constraints to take in every gap
    the step's motion can close, not only those within the skin: with the skin alone, a
    sphere at 0.9 m/s and 1 ms starting its last step 0.275 d from the wall (outside the
    0.2 d skin) runs 0.175 d into it and comes back out at 0.35 m/s."""
    mat = Material(E=1e7, nu=0.25, restitution=0.5, friction=0.3)
    gap0 = (5 + offset) * v0 * dt
    s = ParticleState(
        x=np.array([[0.0, 0.0, R + gap0]]),
        v=np.array([[0.0, 0.0, -v0]]),
        w=np.zeros((1, 3)),
        r=np.array([R]),
        rho=RHO,
        type=0,
    )
    dem = DEM(s, [mat], gravity=(0, 0, 0), dt=dt, contact="nonsmooth", tol=1e-6)
    dem.add_wall((0, 0, 0), (0, 0, 1))
    gaps, vz = [], []
    for _ in range(12):
        dem.step(1)
        gaps.append(s.x[0, 2] - R)
        vz.append(s.v[0, 2])
    tol = 1e-6 * 2 * R
    assert min(gaps) > -2 * tol, f"ran {-min(gaps) / (2 * R):.3f} d into the wall"
    assert max(vz) < 2 * tol / dt, f"rebound at {max(vz):.3g} m/s"
    assert abs(gaps[-1]) < 1e-4 * 2 * R and abs(vz[-1]) < 2 * tol / dt  # at rest on it


@pytest.mark.parametrize("v0, dt", LARGE_STEPS)
def test_nonsmooth_fast_impacts_in_a_row_share_the_momentum(v0, dt):
    """A sphere at v0 runs into a row of two at rest, 3.3 and 0.55 step-lengths apart
    (the first impact 0.3 of a step into its step): every impact perfectly inelastic,
    so the three end moving together at v0 / 3 (momentum conserved) with closed gaps,
    none run into its neighbour."""
    mat = Material(E=1e7, nu=0.25, restitution=0.5, friction=0.3)
    step = v0 * dt
    s = _line([3.3 * step, 0.55 * step], v0)
    dem = DEM(s, [mat], gravity=(0, 0, 0), dt=dt, contact="nonsmooth", tol=1e-6)
    tol = 1e-6 * 2 * R
    worst = 0.0
    for _ in range(15):
        dem.step(1)
        worst = min(worst, (np.diff(s.x[:, 0]) - 2 * R).min())
    assert worst > -3 * tol, f"ran {-worst / (2 * R):.3f} d into a neighbour"
    np.testing.assert_allclose(s.v[:, 0], v0 / 3, rtol=1e-3)
    np.testing.assert_allclose(np.diff(s.x[:, 0]) - 2 * R, 0.0, atol=1e-4 * 2 * R)


@pytest.mark.parametrize("v0, dt", LARGE_STEPS)
def test_nonsmooth_fast_head_on_pair_stops_at_first_touch(v0, dt):
    """Two spheres at v0 head-on: the gap closes at 2 v0 dt per step, and one step
    starts 1.6 step-lengths apart (beyond the skin plus one particle's reach, within
    both reaches). They stop at first touch: no overlap beyond the tolerance, no
    separation after it (momentum zero)."""
    mat = Material(E=1e7, nu=0.25, restitution=0.5, friction=0.3)
    step = v0 * dt
    s = _line([3.8 * 2 * step], v0)
    s.v[1, 0] = -v0
    dem = DEM(s, [mat], gravity=(0, 0, 0), dt=dt, contact="nonsmooth", tol=1e-6)
    tol = 1e-6 * 2 * R
    gaps = []
    for _ in range(10):
        dem.step(1)
        gaps.append(s.x[1, 0] - s.x[0, 0] - 2 * R)
    assert min(gaps) > -2 * tol, f"ran {-min(gaps) / (2 * R):.3f} d into each other"
    np.testing.assert_allclose(s.v[:, 0], 0.0, atol=2 * tol / dt)
    assert abs(gaps[-1]) < 1e-4 * 2 * R


def test_nonsmooth_restart_during_fast_motion_is_exact():
    """A restart (state_dict / load_state_dict) while the contact list is grown for fast
    particles (list_skin above the skin) continues bit for bit."""
    mat = Material(E=1e7, nu=0.25, restitution=0.5, friction=0.3)
    v0, dt = 1.4, 1e-3

    def make():
        s = _line([3.3 * v0 * dt, 0.55 * v0 * dt, 0.3 * R], v0)
        s.v[3, 0] = -0.5 * v0
        return DEM(s, [mat], gravity=(0, 0, -9.81), dt=dt, contact="nonsmooth", tol=1e-6)

    ref = make()
    ref.step(13)
    dem = make()
    dem.step(3)
    assert dem.list_skin > dem.skin  # the list was grown
    saved = {k: np.copy(v) for k, v in dem.state_dict().items()}
    again = make()
    again.load_state_dict(saved)
    again.step(10)
    np.testing.assert_array_equal(again.state.x, ref.state.x)
    np.testing.assert_array_equal(again.state.v, ref.state.v)


def test_nonsmooth_squeezed_particle_stops_at_the_wall():
    """Two spheres at v0 close in head-on on a third at rest between them, just off
    their axis: the contacts squeeze it out sideways, from rest (no predicted reach)
    to 0.3 v0, into a wall 0.45 d beyond it. It stops at first touch: no penetration
    beyond the solver's tolerance, and at rest against the wall."""
    mat = Material(E=1e7, nu=0.25, restitution=0.5, friction=0.3)
    v0, dt = 1.0, 1e-3
    h = 0.3 * R  # B's offset from the axis of A and C
    dx = np.sqrt((2 * R) ** 2 - h**2)
    x = np.array([[-dx - 0.5 * v0 * dt, 0, 0], [0, h, 0], [dx + 0.5 * v0 * dt, 0, 0]])
    wall_y = h + R + 0.45 * 2 * R
    s = ParticleState(
        x=x,
        v=np.array([[v0, 0, 0], [0, 0, 0], [-v0, 0, 0]]),
        w=np.zeros((3, 3)),
        r=np.full(3, R),
        rho=RHO,
        type=0,
    )
    dem = DEM(s, [mat], gravity=(0, 0, 0), dt=dt, contact="nonsmooth", tol=1e-6)
    dem.add_wall((0, wall_y, 0), (0, -1, 0))
    gaps, vmax = [], 0.0
    for _ in range(8):
        dem.step(1)
        gaps.append(wall_y - s.x[1, 1] - R)
        vmax = max(vmax, s.v[1, 1])
    tol = 1e-6 * 2 * R
    assert vmax > 0.2 * v0  # it was squeezed out
    assert min(gaps) > -2 * tol
    assert abs(s.v[1, 1]) < 2 * tol / dt


def test_nonsmooth_overlap_pushed_out_faster_than_predicted_is_solved_again():
    """Two spheres at rest overlapping by 4 % of a radius (accepted at the start), with
    a skin of 1 % of a radius: the contact pushes them apart at overlap / dt, more than
    half a skin beyond their predicted reach (0), so the step is solved again with that
    reach (counted in ``timings.contact_retries``). The overlap is gone after that
    step, and they separate at no more than the push-out speed (the velocity-level
    condition g >= 0 turns an overlap into a separation speed overlap / dt)."""
    mat = Material(E=1e7, nu=0.25, restitution=0.5, friction=0.3)
    dt = 1e-3
    s = _line([-0.04 * R], 0.0)
    dem = DEM(s, [mat], gravity=(0, 0, 0), dt=dt, contact="nonsmooth", tol=1e-6, skin=0.01 * R)
    dem.step(1)
    tol = 1e-6 * 2 * R
    assert dem.timings.contact_retries == 1
    assert s.x[1, 0] - s.x[0, 0] - 2 * R > -2 * tol
    dem.step(5)
    assert dem.timings.contact_retries == 1
    assert s.v[1, 0] - s.v[0, 0] < (0.04 * R + 2 * tol) / dt
