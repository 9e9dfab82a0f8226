"""Particles injected while a run goes on: count and rate from a start time (the liquid
alone before), no overlap with particles or walls, inside the region, reproducible by
seed, the fluid's velocity or a given one, the state in the checkpoints, a full region
waits, bad parameters refused; on 2 ranks the same particles as serially."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from mpi4py import MPI

from fem_dem.coupling import InjectionParameters, Injector, Simulation
from fem_dem.dem import DEM, Material, ParticleState
from fem_dem.fluid import FluidParameters, FluidSolver, Inlet, Outlet, Wall
from fem_dem.fluid.probes import evaluate
from fem_dem.mesh import Tags, rectangle

DT = 2e-3
U = 0.05  # mean inlet velocity (m/s)


def channel(comm=MPI.COMM_SELF, steady=False):
    tm = rectangle(comm, (0, 0), (0.04, 0.01), (40, 10))
    bcs = {Tags.INLET: Inlet(U=U, profile="parabolic"), Tags.WALL: Wall(), Tags.OUTLET: Outlet()}
    fl = FluidSolver(tm, bcs, FluidParameters(rho=998.0, mu=1e-3, K=1e-8))
    if steady:
        fl.solve_steady()
    return fl


def empty(dim=2):
    z = np.zeros((0, 3))
    return ParticleState(x=z, v=z, w=z, r=[], rho=2500.0, type=0, dim=dim)


def dem_in_box(state, lo, hi, dt=DT):
    g = (0, -9.81, 0) if state.dim == 2 else (0, 0, -9.81)
    dem = DEM(state, [Material(E=1e6)], gravity=g, dt=dt, contact="nonsmooth")
    dem.add_box(lo, hi)
    return dem


def params(**kw):
    base = dict(
        lo=(0.005, 0.002),
        hi=(0.02, 0.008),
        count=10,
        rate=500.0,
        diameter=5e-4,
        density=2500.0,
        velocity="fluid",
    )
    return InjectionParameters(**{**base, **kw})


def check_placement(dem, first, p):
    """The particles from index ``first`` on: inside the region shrunk by their radius,
    apart from every particle and on the inner side of every wall by their radius."""
    s = dem.state
    x, r = s.x[first:, : s.dim], s.r[first:]
    assert np.all(x >= np.array(p.lo) + r[:, None]) and np.all(x <= np.array(p.hi) - r[:, None])
    if s.dim == 2:
        assert not s.x[:, 2].any()
    allx = s.x[:, : s.dim]
    d = np.linalg.norm(allx[first:, None] - allx[None], axis=2)
    gap = d - r[:, None] - s.r[None]
    gap[np.arange(len(r)), first + np.arange(len(r))] = np.inf  # each one with itself
    assert gap.min() >= 0.0
    dw = np.einsum("nwk,wk->nw", s.x[first:, None, :] - dem.wall_p[None], dem.wall_n)
    assert np.all(dw >= r[:, None])


def test_count_and_rate_from_the_start_time_with_the_liquid_alone_before():
    """2 per step from t_start = 5 steps, 7 in all: nothing (and no coupling) before,
    then 2, 4, 6, 7, and no more; the liquid ran alone meanwhile."""
    fl = channel()
    dem = dem_in_box(empty(), (0, 0), (0.04, 0.01))
    inj = Injector(params(count=7, rate=1000.0, t_start=5 * DT))
    sim = Simulation(fl, dem, dt=DT, injectors=[inj])
    counts, reports = [], []
    for _ in range(12):
        sim.step()
        counts.append(dem.state.n)
        reports.append(sim.last_report is not None)
    # the step from t starts with due(t) = floor(1000 (t - 0.01)): 0 up to t = 0.01
    assert counts == [0] * 6 + [2, 4, 6, 7, 7, 7]
    assert reports == [False] * 6 + [True] * 6
    assert inj.placed == 7 and inj.waiting == 0 and dem.state.id.tolist() == list(range(7))
    assert sim.fluid.n_steps == 12


def test_due_counts_a_fractional_rate_and_given_velocity_is_used():
    """DEM alone: rate 300/s from t = 0.1 s, 40 in all; the given velocity exactly."""
    dem = dem_in_box(empty(), (0, 0), (0.04, 0.04))
    p = params(
        lo=(0, 0), hi=(0.04, 0.04), count=40, rate=300.0, t_start=0.1, velocity=(0.01, -0.02)
    )
    inj = Injector(p)
    got = []
    for t in (0.0, 0.1, 0.105, 0.11, 0.2, 1.0, 2.0):
        inj.inject_dem(dem, t)
        got.append(dem.state.n)
    assert got == [0, 0, 1, 3, 30, 40, 40]
    np.testing.assert_array_equal(dem.state.v, np.tile([0.01, -0.02, 0.0], (40, 1)))
    assert not dem.state.w.any() and np.all(dem.state.rho == 2500.0)
    check_placement(dem, 0, p)
    with pytest.raises(ValueError, match="velocity='fluid' needs the fluid"):
        Injector(params(lo=(0, 0), hi=(0.04, 0.04))).inject_dem(dem, 1.0)


@pytest.mark.parametrize("dim", [2, 3])
def test_no_overlap_with_particles_or_walls_and_inside_the_region(dim):
    """Polydisperse particles into a box with particles in it and an inclined wall that
    cuts off a corner of the region: every one apart from the others and the walls."""
    L = 0.02
    big = np.array([[0.005, 0.005, 0.01], [0.015, 0.01, 0.01], [0.01, 0.015, 0.01]])
    if dim == 2:
        big[:, 2] = 0.0
    st = ParticleState(
        x=big, v=0 * big, w=0 * big, r=np.full(3, 1.5e-3), rho=2500.0, type=0, dim=dim
    )
    dem = dem_in_box(st, (0,) * dim, (L,) * dim)
    # wall through (0, 0.014) with normal (1, -1): the corner y > x + 0.014 is behind it
    dem.add_wall((0.0, 0.014, 0.0), (1.0, -1.0, 0.0))
    count = 120 if dim == 2 else 150
    p = params(
        lo=(0,) * dim,
        hi=(L,) * dim,
        count=count,
        rate=1e4,
        diameter=1e-3,
        diameter_spread=0.4,
        velocity=(0.0,) * dim,
        seed=5,
    )
    inj = Injector(p)
    assert inj.inject_dem(dem, 1.0) == count and inj.waiting == 0
    s = dem.state
    np.testing.assert_array_equal(s.x[:3], big)  # the ones there stay
    check_placement(dem, 3, p)
    d = 2 * s.r[3:]
    assert d.min() >= 0.6e-3 and d.max() <= 1.4e-3
    assert d.min() < 0.7e-3 and d.max() > 1.3e-3  # the spread is used
    assert s.id.tolist() == list(range(3 + count))


def test_same_seed_same_particles_other_seed_other_ones():
    def run(seed):
        dem = dem_in_box(empty(), (0, 0), (0.04, 0.01))
        p = params(count=30, rate=100.0, diameter_spread=0.3, velocity=(0.0, 0.0), seed=seed)
        inj = Injector(p)
        for t in (0.05, 0.15, 0.3):
            inj.inject_dem(dem, t)
        return dem.state.x.copy(), dem.state.r.copy()

    a, b, c = run(7), run(7), run(8)
    assert len(a[1]) == 30
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert np.abs(a[0] - c[0]).max() > 1e-3 and np.abs(a[1] - c[1]).max() > 1e-6


def test_fluid_velocity_is_the_velocity_at_the_centre():
    """In the Poiseuille channel the injected particles get u(x_i): compared with a
    direct point evaluation of the collapsed velocity."""
    fl = channel(steady=True)
    dem = dem_in_box(empty(), (0, 0), (0.04, 0.01))
    p = params(lo=(0.002, 0.0), hi=(0.03, 0.01), count=25, rate=1e5)
    inj = Injector(p)
    sim = Simulation(fl, dem, dt=DT)
    sim.add_injector(inj)
    sim.step()  # at t = 0 none is due (the first comes at t_start + 1/rate)
    assert dem.state.n == 0
    assert inj.inject(sim) == 25
    assert inj.inject(sim) == 0  # nothing more due at the same time: step adds none
    s = dem.state
    u = evaluate(fl.u, s.x)
    np.testing.assert_allclose(s.v[:, :2], u, rtol=1e-12, atol=1e-15)
    assert not s.v[:, 2].any() and not s.w.any()
    # across the channel: near-wall ones slow, central ones near 1.5 U
    assert s.v[:, 0].min() < 0.6 * U and s.v[:, 0].max() > 1.3 * U
    check_placement(dem, 0, p)


def make(comm=MPI.COMM_SELF, injectors=True):
    fl = channel(comm)
    dem = dem_in_box(empty(), (0, 0), (0.04, 0.01))
    p = params(count=16, rate=1000.0, t_start=2 * DT, diameter_spread=0.2, seed=11)
    return Simulation(fl, dem, dt=DT, injectors=[Injector(p)] if injectors else None)


def snapshot(sim):
    s = sim.dem.state
    return [
        s.x.copy(),
        s.v.copy(),
        s.w.copy(),
        s.r.copy(),
        s.id.copy(),
        sim.fluid.solution.x.array.copy(),
    ]


def test_checkpoint_mid_injection_continues_exactly(tmp_path):
    """12 steps at 2 per step from step 3 (16 in all) = 6 steps, checkpoint, restore
    in a new Simulation, 6 steps: the same particles (positions, sizes, velocities,
    ids) and fluid to 1e-12."""
    ref = make()
    for _ in range(12):
        ref.step()
    a = snapshot(ref)
    assert len(a[3]) == 16
    first = make()
    first.run(6 * DT, checkpoint_every=3, checkpoint_dir=tmp_path)
    assert first.dem.state.n == 6 and 0 < first.injectors[0].placed < 16
    again = make()
    assert again.restore(tmp_path) == pytest.approx(6 * DT)
    assert again.injectors[0].placed == 6
    for _ in range(6):
        again.step()
    b = snapshot(again)
    assert again.injectors[0].placed == 16
    np.testing.assert_array_equal(a[4], b[4])
    for u, v in zip(a, b, strict=True):
        np.testing.assert_allclose(u, v, rtol=1e-12, atol=1e-15)


def test_checkpoints_with_and_without_injectors(tmp_path):
    """A checkpoint of a run without injectors loads into one with them (they start
    afresh: the liquid ran alone first); one with an injector does not load into a
    Simulation without."""
    plain = make(injectors=False)
    plain.step()
    plain.checkpoint(tmp_path / "plain")
    later = make()
    later.restore(tmp_path / "plain")
    assert later.injectors[0].placed == 0 and later.dem.state.n == 0
    for _ in range(4):  # steps from t = 1, 2, 3, 4 DT: 0, 0, 2, 4 due
        later.step()
    assert later.dem.state.n == 4
    later.checkpoint(tmp_path / "inj")
    with pytest.raises(ValueError, match="1 injector"):
        make(injectors=False).restore(tmp_path / "inj")


def test_full_region_waits_warns_once_and_fills_when_room_frees():
    dem = dem_in_box(empty(), (0, 0), (0.02, 0.02))
    p = params(lo=(0, 0), hi=(0.004, 0.004), count=10, rate=1e3, diameter=1.8e-3, velocity=(0, 0))
    inj = Injector(p)
    with pytest.warns(UserWarning, match=r"region \[0.0, 0.0\]..\[0.004, 0.004\] is full") as rec:
        n = inj.inject_dem(dem, 1.0)
    assert 1 <= n <= 4 and inj.waiting == 10 - n  # at most 4 disks of 1.8 mm fit in 4 mm
    assert f"{10 - n} particle(s) waiting" in str(rec[0].message)
    check_placement(dem, 0, p)
    placed = n
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # warned once: no second warning
        for k in range(40):
            dem.remove(dem.state.x[:, 1] < 0.005)  # room frees up (they leave)
            placed += inj.inject_dem(dem, 1.0 + k)
            check_placement(dem, 0, p)
            if placed == 10:
                break
    assert placed == inj.placed == 10 and inj.waiting == 0 and inj.warned


@pytest.mark.parametrize(
    ("change", "field"),
    [
        (dict(lo=(0.0, float("nan"))), "lo"),
        (dict(hi=(0.02,)), "hi"),
        (dict(lo=(0.0, 0.0, 0.0)), "lo and hi"),
        (dict(hi=(0.02, 0.002)), "lo must be below hi"),
        (dict(count=-1), "count"),
        (dict(count=2.5), "count"),
        (dict(rate=0.0), "rate"),
        (dict(rate=float("inf")), "rate"),
        (dict(t_start=float("nan")), "t_start"),
        (dict(diameter=0.0), "diameter"),
        (dict(diameter=0.007), "diameter does not fit"),
        (dict(diameter=4e-3, diameter_spread=0.6), "diameter does not fit"),
        (dict(diameter_spread=1.0), "diameter_spread"),
        (dict(density=-1.0), "density"),
        (dict(material=-1), "material"),
        (dict(velocity="still"), "velocity"),
        (dict(velocity=(0.0, 0.0, 0.0)), "velocity"),
        (dict(seed=-3), "seed"),
        (dict(max_tries=0), "max_tries"),
    ],
)
def test_bad_parameters_are_refused(change, field):
    with pytest.raises(ValueError, match=rf"InjectionParameters\.{field}"):
        params(**change)


def test_injectors_that_do_not_fit_the_simulation_are_refused():
    fl = channel()
    dem = dem_in_box(empty(), (0, 0), (0.04, 0.01))
    sim = Simulation(fl, dem, dt=DT)
    with pytest.raises(
        ValueError,
        match=r"region lo=\[0.03, 0.002\], hi=\[0.05, 0.008\].*"
        r"extent lo=\[0.0, 0.0\], hi=\[0.04, 0.01\]",
    ):
        sim.add_injector(Injector(params(lo=(0.03, 0.002), hi=(0.05, 0.008))))
    with pytest.raises(ValueError, match="2D"):
        sim.add_injector(Injector(params(lo=(0, 0, 0), hi=(0.01, 0.01, 0.01))))
    with pytest.raises(ValueError, match="material"):
        sim.add_injector(Injector(params(material=1)))
    assert sim.injectors == []


@pytest.mark.mpi
@pytest.mark.skipif(MPI.COMM_WORLD.size < 2, reason="needs mpirun -n 2")
def test_two_ranks_inject_the_serial_particles():
    """On 2 ranks every rank holds the same particles, and they are the serial ones:
    positions and sizes exactly (they do not depend on the fluid), the fluid velocity
    they are given to the parallel evaluation's round-off."""
    comm = MPI.COMM_WORLD

    def run(c):
        sim = make(c)
        for _ in range(3):  # t = 0, 1, 2 DT: none due yet
            sim.step()
        inj = sim.injectors[0]
        assert sim.dem.state.n == 0 and inj.inject(sim) == 2
        first = snapshot(sim)[:5]
        for _ in range(3):
            sim.step()
        return first, snapshot(sim)[:5], inj.rng.bit_generator.state

    par_first, par_later, par_rng = run(comm)
    ser_first, ser_later, ser_rng = run(MPI.COMM_SELF)
    # identical on every rank, to the bit
    for arr in par_first + par_later:
        for other in comm.allgather(arr):
            np.testing.assert_array_equal(other, arr)
    assert comm.allgather(par_rng) == [par_rng] * comm.size
    # the serial run's: positions, radii and ids exactly; velocities to round-off
    assert par_rng == ser_rng and len(par_later[3]) == 6  # 2 more at 4 and 5 DT
    for k in (0, 3, 4):
        np.testing.assert_array_equal(par_first[k], ser_first[k])
    np.testing.assert_allclose(par_first[1], ser_first[1], rtol=1e-8, atol=1e-12)
    assert np.abs(par_first[1]).max() > 0.1 * U
    np.testing.assert_array_equal(par_later[3], ser_later[3])
    np.testing.assert_allclose(par_later[0], ser_later[0], rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(par_later[1], ser_later[1], rtol=1e-6, atol=1e-9)
