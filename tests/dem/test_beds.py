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
