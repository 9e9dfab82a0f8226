"""The VANS coupling (``unresolved_sink = "vans"`` with a ``VANSSolver``) in the coupled
time loop: a settling particle reaches the drag law's terminal velocity (2D, 3D)."""

from __future__ import annotations

import numpy as np
import pytest
from mpi4py import MPI

from fem_dem.cases.settling import G, drag_law_ode, terminal_velocity
from fem_dem.coupling import CouplingParameters, Simulation
from fem_dem.dem import DEM, Material, ParticleState
from fem_dem.fluid import FluidParameters, VANSSolver, Wall
from fem_dem.mesh import Tags, box, rectangle


def settle_vans(
    dim,
    d=2e-4,
    rho_p=2500.0,
    L=0.08,
    n=4,
    n_tau=8.0,
    per_tau=4.0,
    comm=None,
    engine="numba",
    contact="nonsmooth",
):
    """One particle released at rest in a closed water box of n cells per side, coupled
    by VANS for n_tau response times: (times, speeds, ODE speeds, fluid alpha range).
    ``engine = "lammps"`` (or ``contact = "soft"``): the particle on LAMMPS
    (``LammpsDEM``; or the numba engine's velocity Verlet) with soft contacts of a
    material soft enough for the step (the particle touches nothing)."""
    from fem_dem.coupling.drag import drag_coefficient

    rho_f, mu = 998.0, 1e-3
    law = "schiller-naumann"
    vt = terminal_velocity(d, rho_p, rho_f, mu, dim, law)
    vol = np.pi * d**2 / 4 if dim == 2 else np.pi * d**3 / 6
    tau = rho_p * vol / drag_coefficient(vt, d / 2, rho_f, mu, dim, law)
    dt = tau / per_tau
    comm = comm or MPI.COMM_WORLD
    tm = (
        rectangle(comm, (0, 0), (L, L), (n, n))
        if dim == 2
        else box(comm, (0,) * 3, (L,) * 3, (n,) * 3)
    )
    walls = {Tags.WALL: Wall(), Tags.INLET: Wall(), Tags.OUTLET: Wall()}
    fluid = VANSSolver(tm, walls, FluidParameters(rho=rho_f, mu=mu))
    x = np.zeros((1, 3))
    x[0, :dim] = 0.5 * L + np.array([0.0123, 0.0311, 0.0217])[:dim] * L / n
    st = ParticleState(
        x=x, v=np.zeros((1, 3)), w=np.zeros((1, 3)), r=np.array([d / 2]), rho=rho_p, type=0, dim=dim
    )
    soft = [Material(E=20.0)]  # Rayleigh time 5 steps
    if engine == "lammps":
        from fem_dem.dem.lammps_engine import LammpsDEM

        dem = LammpsDEM(st, soft, gravity=(0, -G, 0), dt=dt, comm=comm)
    elif contact == "soft":
        dem = DEM(st, soft, gravity=(0, -G, 0), dt=dt)
    else:
        dem = DEM(st, [Material()], gravity=(0, -G, 0), dt=dt, contact="nonsmooth")
    cp = CouplingParameters(drag_law=law, unresolved_sink="vans", smoothing_length=2 * d)
    sim = Simulation(fluid, dem, dt, coupling=cp)
    steps = int(np.ceil(n_tau * per_tau))
    t, v = np.zeros(steps), np.zeros(steps)
    for k in range(steps):
        sim.step()
        t[k], v[k] = sim.t, -st.v[0, 1]
    a = fluid.alpha.x.array
    amin = comm.allreduce(float(a.min()), op=MPI.MIN)
    return t, v, drag_law_ode(t, d, rho_p, rho_f, mu, dim, law), vt, amin


def liquid_speeds(sim, fluid, steps: int) -> list[float]:
    """The liquid's largest speed after each of ``steps`` coupled steps."""
    out = []
    for _ in range(steps):
        sim.step()
        u = fluid.velocity_values()
        local = float(np.sqrt((u**2).sum(axis=1)).max(initial=0.0))
        out.append(MPI.COMM_WORLD.allreduce(local, op=MPI.MAX))
    return out


@pytest.mark.validation
@pytest.mark.parametrize("dim", [2, 3])
def test_vans_settling_reaches_the_terminal_velocity(dim):
    """d/h far below 1: after 8 response times the speed is within 2 % of the drag-law
    terminal velocity (measured -0.008 % in 2D, -0.001 % in 3D) and from 4 response
    times on within 1 % of the drag-law ODE (measured 0.4 %; the force held over a step
    of tau/4 lags the ODE by up to 3 % while the particle accelerates); the fluid's void
    fraction holds the particle (below 1 in its cell)."""
    t, v, v_ode, vt, amin = settle_vans(dim)
    assert v[-1] == pytest.approx(vt, rel=0.02)
    np.testing.assert_allclose(v[len(v) // 2 :], v_ode[len(v) // 2 :], rtol=0.01)
    assert amin < 1.0


def test_vans_warns_of_cells_smaller_than_the_particles_and_resolves_none():
    """A particle in cells smaller than 1.5 d: one warning naming the smoothing length;
    with L = 2 d none; no particle is resolved (penalized) in VANS, whatever d/h."""
    import warnings

    from fem_dem.coupling import HydrodynamicForces, ParticleProbe, SolidProjector

    comm = MPI.COMM_WORLD
    tm = rectangle(comm, (0, 0), (0.01, 0.01), (20, 20))  # h = 0.7 mm
    walls = {Tags.WALL: Wall(), Tags.INLET: Wall(), Tags.OUTLET: Wall()}
    fluid = VANSSolver(tm, walls, FluidParameters())
    x = np.array([[0.005, 0.005, 0.0], [0.002, 0.003, 0.0]])
    z = np.zeros((2, 3))
    st = ParticleState(x=x, v=z, w=z.copy(), r=np.full(2, 1e-3), rho=2500.0, type=0, dim=2)
    for L, warns in ((1e-3, True), (4e-3, False)):
        cp = CouplingParameters(unresolved_sink="vans", smoothing_length=L)
        hf = HydrodynamicForces(fluid, SolidProjector(fluid.mesh), ParticleProbe(fluid), cp)
        with warnings.catch_warnings(record=True) as w:
            warnings.simplefilter("always")
            sink = hf.prepare(st)
            hf.prepare(st)
        msgs = [str(m.message) for m in w if "smoothing_length" in str(m.message)]
        assert len(msgs) == (1 if warns else 0), msgs
        assert not sink.resolved.any() and np.nanmax(sink.d_over_h) > 2


def test_helmholtz_filter_keeps_the_solid_volume_and_smooths():
    """void_fraction_filter = L_s: the filtered solid fraction holds the particles'
    volume (the natural boundary condition; 1e-10) and is smoother (a lower peak) than
    the unfiltered one."""
    import ufl
    from dolfinx import fem

    from fem_dem.coupling import HydrodynamicForces, ParticleProbe, SolidProjector

    comm = MPI.COMM_WORLD
    tm = rectangle(comm, (0, 0), (0.02, 0.02), (10, 10))
    walls = {Tags.WALL: Wall(), Tags.INLET: Wall(), Tags.OUTLET: Wall()}
    rng = np.random.default_rng(2)
    x = np.zeros((12, 3))
    x[:, :2] = 0.008 + rng.uniform(0, 0.004, (12, 2))
    z = np.zeros((12, 3))
    st = ParticleState(x=x, v=z, w=z.copy(), r=np.full(12, 2e-4), rho=2500.0, type=0, dim=2)
    peaks, volumes = [], []
    for Ls in (0.0, 2e-3):
        fluid = VANSSolver(tm, walls, FluidParameters())
        cp = CouplingParameters(
            unresolved_sink="vans", smoothing_length=8e-4, void_fraction_filter=Ls
        )
        HydrodynamicForces(fluid, SolidProjector(fluid.mesh), ParticleProbe(fluid), cp).prepare(st)
        solid = 1.0 - fluid.alpha
        volumes.append(comm.allreduce(fem.assemble_scalar(fem.form(solid * ufl.dx)), op=MPI.SUM))
        peaks.append(comm.allreduce(float((1.0 - fluid.alpha.x.array).max()), op=MPI.MAX))
    total = st.volume.sum()
    assert volumes[1] == pytest.approx(total, rel=1e-10)
    assert volumes[0] == pytest.approx(total, rel=1e-10)  # the lumped projection too
    assert peaks[1] < 0.5 * peaks[0]


def test_an_injected_particle_is_no_mass_source():
    """A 2 mm disk injected at rest into water at rest (an open tank: walls, the outlet
    on top). Its volume appears within one step; were it not put into the void
    fraction's history too, d(alpha)/dt would be a source of one particle volume per
    step, pushing the liquid out of its ball at about V_p / (dt 2 pi L) = 0.12 m/s. With
    it, the liquid moves only as the sinking disk drags it: at most the disk's own speed
    (g dt per step at the start), here below 0.2 g dt."""
    from fem_dem.coupling import InjectionParameters, Injector
    from fem_dem.fluid import Outlet

    d, dt, g = 2e-3, 1e-3, G
    tm = rectangle(MPI.COMM_WORLD, (0, 0), (0.02, 0.02), (10, 10))
    bcs = {Tags.WALL: Wall(), Tags.INLET: Wall(), Tags.OUTLET: Outlet()}  # outlet x = 0.02
    fluid = VANSSolver(tm, bcs, FluidParameters(rho=998.0, mu=1e-3))
    empty = ParticleState(
        x=np.zeros((0, 3)),
        v=np.zeros((0, 3)),
        w=np.zeros((0, 3)),
        r=np.zeros(0),
        rho=2500.0,
        type=0,
        dim=2,
    )
    dem = DEM(empty, [Material()], gravity=(-g, 0, 0), dt=dt, contact="nonsmooth")
    cp = CouplingParameters(unresolved_sink="vans", smoothing_length=2 * d)
    inj = Injector(
        InjectionParameters(
            lo=(0.009, 0.009),
            hi=(0.011, 0.011),
            count=1,
            rate=1e4,
            t_start=2 * dt,
            diameter=d,
            density=2500.0,
            velocity=(0.0, 0.0),
        )
    )
    sim = Simulation(fluid, dem, dt, coupling=cp, injectors=[inj])
    speeds = liquid_speeds(sim, fluid, 5)
    assert dem.state.n == 1
    print("liquid speeds", speeds, "g dt", g * dt)
    assert max(speeds) < 0.2 * g * dt


def test_a_particle_removed_at_the_outlet_is_no_mass_sink():
    """The mirror of the injection: a 2 mm disk in water at rest (the tank above) beyond
    the outlet plane (outlet_x in the middle of the tank) is removed after the first
    step. Were it not taken out of the void fraction's history, its volume would vanish
    within one step, d(alpha)/dt a sink of one particle volume, drawing the liquid into
    its ball at about 0.12 m/s; with it, the liquid keeps only what the disk's drag gave
    it in that step: below 0.2 g dt."""
    from fem_dem.fluid import Outlet

    d, dt, g = 2e-3, 1e-3, G
    tm = rectangle(MPI.COMM_WORLD, (0, 0), (0.02, 0.02), (10, 10))
    bcs = {Tags.WALL: Wall(), Tags.INLET: Wall(), Tags.OUTLET: Outlet()}
    fluid = VANSSolver(tm, bcs, FluidParameters(rho=998.0, mu=1e-3))
    st = ParticleState(
        x=np.array([[0.0103, 0.01, 0.0]]),
        v=np.zeros((1, 3)),
        w=np.zeros((1, 3)),
        r=np.array([d / 2]),
        rho=2500.0,
        type=0,
        dim=2,
    )
    dem = DEM(st, [Material()], gravity=(-g, 0, 0), dt=dt, contact="nonsmooth")
    cp = CouplingParameters(unresolved_sink="vans", smoothing_length=2 * d)
    sim = Simulation(fluid, dem, dt, coupling=cp, outlet_x=0.01)
    speeds = liquid_speeds(sim, fluid, 5)
    assert dem.state.n == 0 and sim.removed == 1
    print("liquid speeds", speeds, "g dt", g * dt)
    assert max(speeds) < 0.2 * g * dt


@pytest.mark.mpi
@pytest.mark.skipif(MPI.COMM_WORLD.size < 2, reason="needs mpirun -n 2")
def test_vans_settling_two_ranks_equal_serial():
    """The VANS coupled loop on 2 ranks follows the serial one (1e-8)."""
    _, v_par, *_ = settle_vans(2, n_tau=2.0, comm=MPI.COMM_WORLD)
    _, v_ser, *_ = settle_vans(2, n_tau=2.0, comm=MPI.COMM_SELF)
    np.testing.assert_allclose(v_par, v_ser, rtol=1e-8)


@pytest.mark.validation
def test_vans_settling_self_induced_excess_stays_small():
    """The settling disk at d/h = 0.028 (2D, 16 cells over 80 mm), where the Brinkman
    method's point forces give +12 % over the terminal velocity at 8 response times: in
    VANS, whose exchange spreads the reaction over the cell and is implicit in u, the
    excess is +1.0 % (demos/settling_unresolved.py --method vans); within 2 %."""
    from fem_dem.cases.settling import run_settling

    cp = CouplingParameters(unresolved_sink="vans", void_fraction_kernel="overlap")
    r = run_settling(dim=2, d=2e-4, rho_p=2500.0, n_cells=16, box_size=0.08, n_tau=8, coupling=cp)
    assert r.d_over_h == pytest.approx(0.0283, abs=1e-4)
    v8 = float(np.interp(8 * r.tau, r.t, r.v))
    assert v8 == pytest.approx(r.v_terminal, rel=0.02)
