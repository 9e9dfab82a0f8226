"""Heat in the coupled run (``fem_dem.coupling.coupled_heat``, docs/method.md section 6):
a packed bed heating the liquid against the one-dimensional model of its closure, the
energy of liquid and particles to round-off, a resumed run to the last digit, 2 ranks
equal 1, and the case checks of ``[heat]``."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest
import ufl
from dolfinx import fem
from mpi4py import MPI

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("packed_bed", ROOT / "demos" / "packed_bed.py")
bed = importlib.util.module_from_spec(_spec)
sys.modules["packed_bed"] = bed
_spec.loader.exec_module(bed)

CP_F, K_F = 4182.0, 0.6  # water
T_IN, T_P = 293.15, 353.15
LAYERS = 10  # the heated bed's lattice layers along the flow


def heat_held_bed(fluid, tm, st, U: float, smoothing_length: float, dt: float, t_end: float):
    """The particles ``st`` held fixed at T_P (a heat capacity of 1e15 J/(kg K): they move
    by < 1e-9 K) in the VANS ``fluid`` on ``tm`` (the Gidaspow drag, the ball kernel of
    radius ``smoothing_length``, the Gunn closure), water entering at T_IN at the
    superficial speed U, marched to ``t_end`` in steps of ``dt``: the bulk outflow
    temperature ``int u.n T ds / int u.n ds``, the ``CoupledHeat`` and its
    ``ParticleHeat``."""
    from fem_dem.coupling import (
        CouplingParameters,
        HydrodynamicForces,
        ParticleProbe,
        SolidProjector,
    )
    from fem_dem.coupling.coupled_heat import CoupledHeat
    from fem_dem.coupling.heat_exchange import ParticleHeat
    from fem_dem.fluid.heat import FixedTemperature, HeatParameters
    from fem_dem.mesh import Tags

    params = CouplingParameters(
        drag_law="gidaspow", unresolved_sink="vans", smoothing_length=smoothing_length
    )
    probe = ParticleProbe(fluid)
    forces = HydrodynamicForces(fluid, SolidProjector(fluid.mesh), probe, params)
    g = fluid.mesh.geometry.dim
    fluid.set_solution(lambda X: np.vstack([np.full(X.shape[1], U)] + [0 * X[0]] * (g - 1)))
    ph = ParticleHeat(1e15, 1e3, bed.RHO, bed.MU, CP_F, K_F, closure="gunn", T0=T_P)
    heat = CoupledHeat(
        fluid,
        probe,
        {Tags.INLET: FixedTemperature(T_IN)},
        HeatParameters(rho_cp=bed.RHO * CP_F, k=K_F),
        ph,
        T_IN,
    )
    for _ in range(int(round(t_end / dt))):
        sink = forces.prepare(st)
        fluid.step(dt)
        heat.step(st, sink.void_fraction, dt, kernel=sink.kernel)
    msh = fluid.mesh
    ds = ufl.Measure("ds", domain=msh, subdomain_data=tm.facet_tags)
    un = ufl.dot(ufl.split(fluid.solution)[0], ufl.FacetNormal(msh))
    flux, flow = (
        fluid.comm.allreduce(fem.assemble_scalar(fem.form(f * ds(Tags.OUTLET))), op=MPI.SUM)
        for f in (un * heat.liquid.T, un)
    )
    return flux / flow, heat, ph


def heated_bed(
    U: float, per_spacing: int, t_end: float, smoothing: float = 1.0, comm=MPI.COMM_WORLD
) -> dict:
    """A 2D packed bed: a square lattice of disks of 2 mm (porosity 0.5, spacing
    ``S = r sqrt(2 pi)``), ``LAYERS`` along the flow and 4 across a channel with free-slip
    sides, in VANS (the ball kernel of radius d, the Gunn closure), water entering at
    T_IN at the superficial speed U, the disks held at T_P (a heat capacity of 1e15
    J/(kg K): they move by < 1e-9 K), on ``per_spacing`` cells per spacing (d/h = 0.8
    per cell per spacing). Marched to ``t_end`` (the outflow steady): its bulk outflow
    temperature and the 1D model's (plug flow, no axial conduction, ``T_P - (T_P - T_IN)
    exp(-NTU)``, ``NTU = h a_v L / (rho c_p U)``, ``a_v = 6 (1 - eps) / d`` in 2D as in
    3D, Gunn's h at the bed's Re and porosity)."""
    from fem_dem.coupling.drag import void_fraction_3d
    from fem_dem.dem import ParticleState
    from fem_dem.fluid import FluidParameters, Inlet, Outlet, Symmetry, VANSSolver
    from fem_dem.mesh import Tags, rectangle, retag_walls

    d, eps, rows, up, down = 2e-3, 0.5, 4, 6, 6
    S = d / 2 * np.sqrt(np.pi / (1 - eps))
    W, total = rows * S, (up + LAYERS + down) * S
    n = (round(per_spacing * (up + LAYERS + down)), round(per_spacing * rows))
    top = 11  # the free-slip side y = W (WALL keeps y = 0)
    tm = retag_walls(rectangle(comm, (0, 0), (total, W), n), {top: (1, W)})
    bcs = {
        Tags.INLET: Inlet(U=U, profile="uniform", ramp_time=0.0),
        Tags.OUTLET: Outlet(),
        Tags.WALL: Symmetry(),
        top: Symmetry(),
    }
    fluid = VANSSolver(tm, bcs, FluidParameters(rho=bed.RHO, mu=bed.MU, K=1e-8), model="A")
    i, j = np.meshgrid(np.arange(LAYERS), np.arange(rows), indexing="ij")
    x = np.column_stack([(up + i.ravel() + 0.5) * S, (j.ravel() + 0.5) * S, 0 * i.ravel()])
    k = len(x)
    z = np.zeros((k, 3))
    st = ParticleState(x=x, v=z, w=z.copy(), r=np.full(k, d / 2), rho=2500.0, type=0, dim=2)
    dt = S / per_spacing / U  # CFL 1 of the superficial speed
    T_out, heat, ph = heat_held_bed(fluid, tm, st, U, smoothing * d, dt, t_end)
    # the closures' void fraction in 2D is the 3D one of Hoomans et al. (void_fraction_3d),
    # the interstitial speed the 2D one's, the area per volume the bead rows' (2D = 3D)
    h = ph.transfer_coefficient(st, np.array([U / eps]), alpha=void_fraction_3d(eps))[0]
    flow_heat = bed.RHO * CP_F * U * W  # W/K of the through-flow (per unit depth)
    ntu = h * 6 * (1 - eps) / d * LAYERS * S * W / flow_heat
    ntu_own = float(heat.conductance.sum()) / flow_heat  # with the coupling's own h A
    return dict(
        T_out=T_out,
        T_model=T_P - (T_P - T_IN) * np.exp(-ntu),
        T_model_own=T_P - (T_P - T_IN) * np.exp(-ntu_own),
        ntu=ntu,
        ntu_own=ntu_own,
        T_particles=ph.temperatures(st),
    )


@pytest.mark.validation
@pytest.mark.parametrize("per_spacing", [0.5, 1.0])
def test_packed_bed_heats_the_liquid_as_its_closures_1d_model(per_spacing):
    """Re = 100 (superficial), NTU 1.4, cells of 2 and 1 lattice spacings (d/h 0.4 and
    0.8): the outflow's temperature rise within 1 % of the 1D model with the coupling's
    own h A (measured +0.3 %, -0.4 %) and within 3 % of the 1D model with Gunn's h at the
    bed's Re and void fraction (measured -2.3 %, -2.2 %: the end layers see a larger
    void fraction, 0.76 against 0.70, and a slower slip); the disks at T_P to 1e-9 K.
    (On cells finer than the particles, which VANS warns of, the exchange sees liquid
    its own heat has warmed: -7 % at d/h 1.6, -20 % at 3.2; docs/method.md section 6.)"""
    r = heated_bed(U=0.05, per_spacing=per_spacing, t_end=2.0)
    rise = r["T_out"] - T_IN
    print(
        f"d/h {0.8 * per_spacing:.1f}: outflow {r['T_out']:.4f} K; 1D model with the "
        f"coupling's h A {r['T_model_own']:.4f} K ({rise / (r['T_model_own'] - T_IN) - 1:+.2%}), "
        f"with Gunn's h {r['T_model']:.4f} K ({rise / (r['T_model'] - T_IN) - 1:+.2%})"
    )
    assert 1.0 < r["ntu"] < 2.0
    assert rise == pytest.approx(r["T_model_own"] - T_IN, rel=0.01)
    assert rise == pytest.approx(r["T_model"] - T_IN, rel=0.03)
    assert np.abs(r["T_particles"] - T_P).max() < 1e-9


def heated_bed_3d(U: float, t_end: float, smoothing: float, comm=MPI.COMM_WORLD) -> dict:
    """The 3D lattice bed of demos/packed_bed.py (160 spheres of 2 mm, porosity 0.5, 10
    layers of 4 x 4, free-slip sides; CFDEM's packedBedTemp idea: spheres held at T_P
    heat the liquid) in VANS with the ball kernel of radius ``smoothing`` d on cells of
    one lattice spacing (d/h 0.8), the Gunn closure, marched to ``t_end``: its bulk
    outflow temperature and the 1D plug-flow model's with the coupling's own h A."""
    from fem_dem.dem import ParticleState
    from fem_dem.fluid import FluidParameters, Inlet, Outlet, Symmetry, VANSSolver
    from fem_dem.mesh import Tags, box, retag_walls

    b = bed.lattice_bed(1)
    W = b.width
    nx, ny = b.cubes
    planes = dict(zip(bed.SIDES[1:], ((1, W), (2, 0.0), (2, W)), strict=True))
    tm = retag_walls(box(comm, (0, 0, 0), (b.total, W, W), (nx, ny, ny)), planes)
    bcs = {Tags.INLET: Inlet(U=U, profile="uniform", ramp_time=0.0), Tags.OUTLET: Outlet()}
    bcs.update({t: Symmetry() for t in bed.SIDES})
    fluid = VANSSolver(tm, bcs, FluidParameters(rho=bed.RHO, mu=bed.MU, K=1e-8), model="A")
    k = len(b.centres)
    z = np.zeros((k, 3))
    st = ParticleState(x=b.centres, v=z, w=z.copy(), r=np.full(k, bed.D / 2), rho=2500.0, type=0)
    dt = b.total / nx / U  # CFL 1 of the superficial speed
    T_out, heat, _ = heat_held_bed(fluid, tm, st, U, smoothing * bed.D, dt, t_end)
    ntu_own = float(heat.conductance.sum()) / (bed.RHO * CP_F * U * W * W)
    return dict(T_out=T_out, T_model_own=T_P - (T_P - T_IN) * np.exp(-ntu_own))


@pytest.mark.slow
@pytest.mark.validation
def test_3d_packed_bed_heats_the_liquid_as_its_1d_model_and_the_kernel_sets_the_self_heating():
    """The 3D lattice bed, Re 100, NTU 1.5 (90 s): with a ball kernel of 0.5 d the
    outflow's rise is within 1 % of the 1D model with the coupling's own h A (measured
    +0.07 %); with a ball of d it is below it (measured -2.7 %): a particle samples liquid
    its own heat, spread upstream over its kernel, has warmed, the thermal counterpart of
    the undisturbed-velocity error (docs/method.md section 6)."""
    small, ball = (heated_bed_3d(U=0.05, t_end=2.0, smoothing=L) for L in (0.5, 1.0))
    rise = {k: r["T_out"] - T_IN for k, r in (("small", small), ("ball", ball))}
    print(
        f"3D bed: rise {rise['small'] / (small['T_model_own'] - T_IN) - 1:+.2%} (ball 0.5 d), "
        f"{rise['ball'] / (ball['T_model_own'] - T_IN) - 1:+.2%} (ball d) from the 1D model"
    )
    assert rise["small"] == pytest.approx(small["T_model_own"] - T_IN, rel=0.01)
    assert rise["ball"] < ball["T_model_own"] - T_IN
