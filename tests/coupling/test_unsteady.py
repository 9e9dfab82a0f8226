"""Added mass and history force on unresolved particles (fem_dem.coupling.unsteady;
docs/method.md section 4, "Added mass and history force"): a sphere released from rest
in a quiescent liquid with Stokes drag against the analytic solution of its
Basset-Boussinesq-Oseen equation, with the added mass alone and with the history force;
the window's error; the reaction the liquid gets one step later; a resumed run."""

from __future__ import annotations

import numpy as np
import pytest
from mpi4py import MPI
from scipy.special import wofz

from fem_dem.cases.settling import run_settling
from fem_dem.constants import G
from fem_dem.coupling.parameters import CouplingParameters
from fem_dem.coupling.unsteady import basset_weights

D, RHO_P, RHO_F, MU = 2e-4, 2500.0, 998.0, 1e-3


def bbo_from_rest(t, d, rho_p, rho_f, mu, c_vm=0.5, basset=True):
    """The settling speed of a sphere released from rest in a quiescent liquid, Stokes
    drag, added mass ``c_vm rho_f V`` and the Basset force (from t = 0)::

        (m + m_a) dv/dt = (m - m_f) g - 6 pi mu r v - K_B int_0^t v'(s) / sqrt(t - s) ds

    By Laplace transform, with ``a = 6 pi mu r / M``, ``b = sqrt(pi) K_B / M``
    (``M = m + m_a``) and ``s1, s2`` the roots of ``z^2 + b z + a``,
    ``v = v_t (1 + (s2 E(s1) - s1 E(s2)) / (s1 - s2))``, ``E(s) = exp(s^2 t) erfc(-s
    sqrt t) = w(-i s sqrt t)`` (Faddeeva; complex roots allowed); without the Basset
    force ``v = v_t (1 - exp(-a t))``."""
    r = d / 2
    V = 4 / 3 * np.pi * r**3
    M = rho_p * V + c_vm * rho_f * V
    a = 6 * np.pi * mu * r / M
    vt = (rho_p - rho_f) * V * G / (6 * np.pi * mu * r)
    t = np.asarray(t, float)
    if not basset:
        return vt * (1 - np.exp(-a * t))
    b = np.sqrt(np.pi) * 6 * r**2 * np.sqrt(np.pi * rho_f * mu) / M
    disc = np.sqrt(complex(b * b - 4 * a))
    s1, s2 = (-b + disc) / 2, (-b - disc) / 2

    def E(s):
        return wofz(-1j * s * np.sqrt(t))

    return (vt * (1 + (s2 * E(s1) - s1 * E(s2)) / (s1 - s2))).real


def test_the_analytic_solution_starts_at_rest_and_ends_at_stokes():
    """The reference itself: v(0) = 0, the start at the buoyant weight over the mass and
    added mass, the long-time tail of the history force towards the Stokes speed, and
    the history force slows the approach (below the added-mass-only solution)."""
    t = np.array([0.0, 1e-3, 1e-2, 10.0])
    v = bbo_from_rest(t, D, RHO_P, RHO_F, MU)
    vt = (RHO_P - RHO_F) * G * D**2 / (18 * MU)
    assert v[0] == pytest.approx(0.0, abs=1e-12)
    # the history force's t^-1/2 tail: v -> v_t (1 - r sqrt(rho_f / mu) / sqrt(pi t)),
    # 1.8 % below v_t at 10 s
    tail = vt * (1 - D / 2 * np.sqrt(RHO_F / MU) / np.sqrt(np.pi * t[-1]))
    assert v[-1] == pytest.approx(tail, rel=1e-4)
    no_b = bbo_from_rest(t, D, RHO_P, RHO_F, MU, basset=False)
    assert np.all(v[1:3] < no_b[1:3])
    # released from rest: at first only the buoyant weight acts on the mass and the
    # added mass (the drag and the history force start from zero)
    g_eff = (RHO_P - RHO_F) * G / (RHO_P + 0.5 * RHO_F)
    assert bbo_from_rest(1e-9, D, RHO_P, RHO_F, MU) / 1e-9 == pytest.approx(g_eff, rel=1e-3)


def _settle(forces, n_tau=8.0, steps_per_tau=100.0, window=0.1, rho_p=RHO_P):
    c = CouplingParameters(
        unresolved_sink="one_way", drag_law="stokes", forces=forces, history_window=window
    )
    return run_settling(
        dim=3, d=D, rho_p=rho_p, n_cells=2, n_tau=n_tau, steps_per_tau=steps_per_tau, coupling=c
    )


def _release(rho_p, forces, n_steps, dt):
    """A sphere released from rest in the middle of a closed box of quiescent water,
    one-way coupling, Stokes drag: its times and vertical speeds (positive down)."""
    from fem_dem.coupling import Simulation
    from fem_dem.dem import DEM, Material, ParticleState
    from fem_dem.fluid import FluidParameters, FluidSolver, Wall
    from fem_dem.mesh import Tags, box

    L = 0.04
    tm = box(MPI.COMM_WORLD, (0, 0, 0), (L, L, L), (2, 2, 2))
    walls = {Tags.WALL: Wall(), Tags.INLET: Wall(), Tags.OUTLET: Wall()}
    fl = FluidSolver(tm, walls, FluidParameters(rho=RHO_F, mu=MU))
    st = ParticleState(
        x=np.array([[0.0213, 0.0231, 0.0197]]),
        v=np.zeros((1, 3)),
        w=np.zeros((1, 3)),
        r=np.array([D / 2]),
        rho=rho_p,
        type=0,
        dim=3,
    )
    dem = DEM(st, [Material()], gravity=(0, -G, 0), dt=dt, contact="nonsmooth")
    c = CouplingParameters(unresolved_sink="one_way", drag_law="stokes", forces=forces)
    sim = Simulation(fl, dem, dt, coupling=c)
    t, v = np.zeros(n_steps), np.zeros(n_steps)
    for k in range(n_steps):
        sim.step()
        t[k], v[k] = sim.t, -st.v[0, 1]
    return t, v


@pytest.mark.validation
def test_sphere_released_from_rest_follows_the_bbo_solution():
    """One-way coupling (the liquid stays at rest, as the analytic solution has it),
    Stokes drag, 50 steps per response time m / (3 pi mu d): the speed within 1 % of the
    analytic solution at 0.5, 1, 2 and 4 response times, with the added mass alone and
    with the history force too (a window longer than the run); and a light sphere rising
    (100 kg/m^3: its added mass 5 times its mass, which an explicit added mass could
    not carry) with both, at 0.5 to 4 of its response time (m + m_a) / (3 pi mu d).
    Without them the glass sphere follows the plain exponential, more than 5 % off."""
    plain = _settle((), n_tau=4, steps_per_tau=50)
    for forces in (("virtual_mass",), ("virtual_mass", "basset")):
        r = _settle(forces, n_tau=4, steps_per_tau=50)
        basset = "basset" in forces
        for k in (0.5, 1, 2, 4):
            i = int(np.argmin(np.abs(r.t - k * r.tau)))
            ref = bbo_from_rest(r.t[i], D, RHO_P, RHO_F, MU, basset=basset)
            print(f"{forces} t = {r.t[i] / r.tau:.2f} tau: v {r.v[i]:.6f}, exact {ref:.6f}")
            assert r.v[i] == pytest.approx(ref, rel=1e-2)
            if k == 1:
                assert abs(plain.v[i] / ref - 1) > 0.05
    rho_l = 100.0
    tau = (rho_l + 0.5 * RHO_F) * D**2 / (18 * MU)  # (m + m_a) / (3 pi mu d)
    t, v = _release(rho_l, ("virtual_mass", "basset"), 200, tau / 50)
    for k in (0.5, 1, 2, 4):
        i = int(np.argmin(np.abs(t - k * tau)))
        ref = bbo_from_rest(t[i], D, rho_l, RHO_F, MU)
        print(f"light sphere t = {t[i] / tau:.2f} tau: v {v[i]:.6f}, exact {ref:.6f}")
        assert ref < 0 and v[i] == pytest.approx(ref, rel=1e-2)


@pytest.mark.slow
def test_a_short_history_window_errs_as_its_dropped_tail_says():
    """A window of one response time on the same sphere, 100 steps per response time:
    the dropped tail of the history integral makes the particle too fast late in the
    run. Against the analytic solution at 8 tau (measured: 0.02 % with a window longer
    than the run, 29.5 % with one of tau, 37.4 % without the history force) the error
    lies between the full window's and that of no history force."""
    tau = _settle(("virtual_mass", "basset"), n_tau=0.1).tau
    short = _settle(("virtual_mass", "basset"), window=tau)
    full = _settle(("virtual_mass", "basset"))
    no_hist = _settle(("virtual_mass",))
    ref = bbo_from_rest(full.t[-1], D, RHO_P, RHO_F, MU)
    e_short, e_full, e_none = (abs(x.v[-1] / ref - 1) for x in (short, full, no_hist))
    print(f"at 8 tau: full window {e_full:.4f}, one tau {e_short:.4f}, no history {e_none:.4f}")
    assert e_full < e_short < e_none


def test_basset_weights_integrate_the_kernel():
    """``c_j dt`` is the kernel ``1 / sqrt(t - s)`` integrated over the j-th step back:
    their sum over n steps is its integral over the window, ``2 sqrt(n dt)``."""
    dt = 1e-3
    c = basset_weights(50, dt)
    assert np.sum(c) * dt == pytest.approx(2 * np.sqrt(50 * dt), rel=1e-12)
    assert c[0] == pytest.approx(2 / np.sqrt(dt))
    assert np.all(np.diff(c) < 0)


def _two_way(comm, steps=6):
    """A sphere accelerating from rest in a closed box, two-way (point forces), with the
    added mass and the history force. Returns the simulation and, per step, the fluid's
    sink after it, its report, the particle's velocity before it and the external force
    the DEM held over it."""
    from fem_dem.coupling import Simulation
    from fem_dem.dem import DEM, Material, ParticleState
    from fem_dem.fluid import FluidParameters, FluidSolver, Wall
    from fem_dem.mesh import Tags, box

    from .test_forces import sink_integrals

    L = 0.04
    tm = box(comm, (0, 0, 0), (L, L, L), (4, 4, 4))
    walls = {Tags.WALL: Wall(), Tags.INLET: Wall(), Tags.OUTLET: Wall()}
    fl = FluidSolver(tm, walls, FluidParameters(rho=RHO_F, mu=MU))
    x = np.array([[0.0213, 0.0231, 0.0197]])
    st = ParticleState(
        x=x, v=np.zeros((1, 3)), w=np.zeros((1, 3)), r=np.array([D / 2]), rho=RHO_P, type=0, dim=3
    )
    dt = 5e-4
    dem = DEM(st, [Material()], gravity=(0, -G, 0), dt=dt, contact="nonsmooth")
    c = CouplingParameters(forces=("virtual_mass", "basset"))
    sim = Simulation(fl, dem, dt, coupling=c)
    out = {"sink": [], "report": [], "v": [], "f_ext": []}
    for _ in range(steps):
        out["v"].append(st.v[0].copy())
        sim.step()
        out["sink"].append(sink_integrals(fl)[0])
        out["report"].append(sim.last_report)
        out["f_ext"].append(st.f_ext[0].copy())
    out["v"].append(st.v[0].copy())
    return sim, out


def test_the_liquid_gets_the_unsteady_forces_one_step_later():
    """Two-way coupling (point forces) of a sphere accelerating from rest with the added
    mass and history force: in each step the fluid's sink is the drag of this step plus
    what the unsteady forces gave the particle over the previous step, ``m dv/dt`` less
    its weight and its other forces, to round-off."""
    sim, out = _two_way(MPI.COMM_WORLD)
    st = sim.dem.state
    m = st.mass[0]
    weight = (m - RHO_F * st.volume[0]) * np.array([0.0, -G, 0.0])
    for k in range(1, len(out["sink"])):
        prev = out["report"][k - 1]
        others = out["f_ext"][k - 1] - prev.unsteady[0]  # drag and pressure force
        given = m * (out["v"][k] - out["v"][k - 1]) / sim.dt - weight - others
        assert np.abs(given).max() > 1e-3 * np.abs(prev.exchange[0]).max()
        np.testing.assert_allclose(
            out["sink"][k] - out["report"][k].exchange[0],
            given,
            rtol=0,
            atol=1e-9 * np.abs(given).max(),
        )


@pytest.mark.mpi
@pytest.mark.skipif(MPI.COMM_WORLD.size < 2, reason="needs mpirun -n 2")
def test_unsteady_forces_on_two_ranks_equal_one():
    """The two-way run on 2 ranks: the particle's velocity and forces equal the serial
    ones (rank 0, COMM_SELF) to the solver tolerance."""
    from ..conftest import on_rank0

    _, two = _two_way(MPI.COMM_WORLD)

    def check():
        _, one = _two_way(MPI.COMM_SELF)
        np.testing.assert_allclose(two["v"], one["v"], rtol=1e-8, atol=1e-14)
        np.testing.assert_allclose(two["f_ext"], one["f_ext"], rtol=1e-8, atol=1e-16)

    on_rank0(check)
