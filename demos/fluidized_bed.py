"""A liquid-fluidized bed in VANS (3D): pressure drop and bed height against the inflow.

Glass beads (d = 1 mm, 2500 kg/m^3) in water fill the bottom of a square column
(10 x 10 x 40 mm); the water enters uniformly through the bottom (x = 0, gravity along
-x; the four sides are free-slip planes, so the walls hold no weight). The bed is first
let settle by the DEM alone from a loose lattice (``settled_bed``), and every run starts
from that packed bed (a bed still settling would make the packed rows' pressure drop a
transient one). For each superficial velocity U the coupled VANS CFD-DEM runs (soft
Hertz-Mindlin contacts with sub-steps, Gidaspow drag, the exact-overlap void fraction on
cells of 2.5 d, unfiltered, the liquid's continuity without the ``d(alpha)/dt`` term)
until the bed is steady, then the pressure drop across the column and inside the bed,
the bed height and the porosity inside the bed are averaged over the last 40 % of the
run.

- Above minimum fluidization the bed hangs in the liquid, so the pressure drop is its
  buoyant weight per unit area, ``N (rho_p - rho_f) V g / A`` (target: within 5 %).
- Below it the bed is packed and the pressure drop follows Ergun at its porosity.
- The minimum fluidization velocity inside the bed: where the packed rows' pressure
  gradient there (2 d above the distributor to 3 d below the top, fitted as Ergun's
  ``a U + b U^2``) reaches the buoyant weight per volume there, the balance Ergun's
  estimate is made of; against Ergun's at the settled bed's porosity inside it
  (``interior_porosity``; target: within 10 %), at its core's (``core_porosity``, away
  from the walls' looser layer) and Wen & Yu's (1966) ``Re_mf = sqrt(33.7^2 + 0.0408 Ar)
  - 33.7``. The whole bed's (its pressure drop reaching its weight) is printed beside it:
  it is higher, because the cells of 2.5 d smear the bed's top and the distributor's
  ordered layer (docs/method.md section 3). The bed's expansion against Richardson-Zaki,
  ``U / U_t = alpha^n`` (n from Garside & Al-Dibouni).

    tools/run mpirun -n 2 python3 demos/fluidized_bed.py [--n 2000] [--u 0.4,0.7,3,4]
        [--t-end 0.6] [--dt 0.004] [--law gidaspow] [--kernel ball|centre|overlap]
        [--filter 0] [--alpha-rate off|on] [--frozen] [--ranks-per-run 1]
        [--engine numba|lammps] [--out output/fluidized_bed]

``--u`` is in units of the Wen-Yu minimum fluidization velocity (7.98 mm/s). The ranks
run different inflows at once (``--ranks-per-run`` ranks share one run; this mesh of
8.4k dofs is too small to split). The water enters at the superficial velocity U (the
VANS inlet divides it by the void fraction there). With the ``d(alpha)/dt`` term
(``--alpha-rate on``) the run is unstable unless the void fraction is smoothed by the
Helmholtz filter over L_s = 2 d (``--filter 2``): the pressure oscillates from step to
step and grows and beads are thrown out of the bed within 0.2-0.4 s (measured: at 3 and
2 U_mf with 4 ms steps and no filter, at 0.4 and 0.7 U_mf with L_s = d, at 0.7 U_mf with
2 ms); without the term the unfiltered runs measured are steady (0.7 U_mf to 0.4 s, and
the four inflows of the table to 0.6 s, with 4 ms steps). The filter over 2 d biases the bed's
interior porosity upwards (its exponential tail spreads the bed's top into it) and puts
the interior pressure gradient of the frozen bed 11 % below Ergun's, so the demo runs
without the term and unfiltered (docs/method.md section 3). ``--frozen`` solves instead
the steady flow through the settled bed held fixed, at each ``--u``, and prints its
pressure drop inside the bed and across it against Ergun's (at the exact porosity
profile, and at the profile averaged over the cells' height), and the void fraction
the beads see there against the exact one. Outputs in ``--out``: the table on screen and in
fluidized_bed.csv, the plot fluidized_bed.png (pressure drop over the weight, whole and
inside, with Ergun's, and bed height against U / U_mf, with the weight, the U_mf and
Richardson-Zaki), and per velocity fields_u*.xdmf (u, p, void fraction every 0.05 s, for
ParaView), particles_u*.vtp and snapshot_u*.png (the beads at the end, coloured by their
vertical speed); the last line says whether the targets were met (``--frozen``: its
table, frozen_bed.csv, and no targets).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI

from fem_dem.io import write_table

D, RHO_P = 1e-3, 2500.0
RHO_F, MU, G = 998.0, 1e-3, 9.81
W = 10 * D  # column width (y and z)
H = 40 * D  # column height (x)
CELLS = (16, 4, 4)  # 2.5 mm cubes: h / d = 2.5 (4.3 mm cell diameter)
SIDES = (3, 11, 12, 13)
DT = 4e-3  # the fluid step (s); the soft contacts take sub-steps


def slab_porosity(x: np.ndarray, r: np.ndarray, lo: float, hi: float) -> float:
    """The porosity of the column between the sections x = lo and x = hi: one minus the
    exact volume of the spheres (centres ``x[:, 0]``, radii ``r``, all inside the column's
    cross-section) between them, over the slab's volume ``W^2 (hi - lo)``."""

    def below(t):  # the part of each sphere below x = t (a spherical cap)
        h = np.clip(t - (x[:, 0] - r), 0.0, 2 * r)
        return np.pi * h * h * (3 * r - h) / 3

    return float(1.0 - np.sum(below(hi) - below(lo)) / (W * W * (hi - lo)))


def interior_slab(x: np.ndarray) -> tuple[float, float] | None:
    """The sections (lo, hi) of the bed's interior, away from its ends: 2 d above the
    distributor and 3 d below the bed's top (the 95th percentile of the centres plus a
    radius), where neither the flat distributor's ordered layer nor the loose surface
    counts. None for a bed too thin for such a slab (at most d thick)."""
    top = float(np.percentile(x[:, 0], 95)) + D / 2
    lo, hi = 2 * D, top - 3 * D
    return (lo, hi) if hi > lo + D else None


def interior_porosity(x: np.ndarray, r: np.ndarray) -> float:
    """The porosity inside the bed (``interior_slab``), exact; NaN for a bed too thin."""
    slab = interior_slab(x)
    return slab_porosity(x, r, *slab) if slab else float("nan")


def core_porosity(x: np.ndarray, r: np.ndarray, samples: int = 400_000) -> float:
    """The porosity of the bed's core: as ``interior_porosity``'s slab, but only farther
    than 2 d from the side walls, where the flat walls' looser layer (about 0.56 within
    half a diameter of them) has died out; sampled at ``samples`` random points (a fixed
    seed: the same bed gives the same value). Spheres of one size (a point is solid when
    its nearest centre is within that sphere's radius)."""
    from scipy.spatial import cKDTree

    slab = interior_slab(x)
    if slab is None:
        return float("nan")
    lo, hi = slab
    rng = np.random.default_rng(0)
    pts = np.column_stack(
        [rng.uniform(lo, hi, samples), *rng.uniform(2 * D, W - 2 * D, (2, samples))]
    )
    dist, k = cKDTree(x).query(pts)
    return float(np.mean(dist >= r[k]))


def wen_yu_umf() -> float:
    ar = RHO_F * (RHO_P - RHO_F) * G * D**3 / MU**2
    return (np.sqrt(33.7**2 + 0.0408 * ar) - 33.7) * MU / (RHO_F * D)


def richardson_zaki_alpha(u: float) -> float:
    """Void fraction of the expanded bed: U = U_t alpha^n (U_t from Schiller-Naumann)."""
    from fem_dem.coupling.drag import terminal_velocity

    ut = terminal_velocity(D, RHO_P, RHO_F, MU, 3, "schiller-naumann")
    re_t = RHO_F * ut * D / MU
    n = (5.1 + 0.27 * re_t**0.9) / (1 + 0.1 * re_t**0.9)  # Garside & Al-Dibouni (1977)
    return float((u / ut) ** (1 / n))


def initial_bed(n: int, seed: int = 1) -> np.ndarray:
    """n sphere centres on a loose jittered lattice at the bottom of the column."""
    rng = np.random.default_rng(seed)
    s = 1.15 * D
    per = int(W // s)
    k = np.arange(n)
    layer, rest = divmod(k, per * per)
    j, i = divmod(rest, per)
    x = np.column_stack([(layer + 0.6) * s, (i + 0.5) * W / per, (j + 0.5) * W / per])
    x += rng.uniform(-0.05, 0.05, x.shape) * D
    return x


def _material():
    from fem_dem.dem import Material

    return Material(E=1e7, nu=0.25, restitution=0.5, friction=0.3)


def beads(x: np.ndarray):
    """The beads at the centres ``x`` (a copy), at rest: the DEM's state."""
    from fem_dem.dem import ParticleState

    x = np.array(x, dtype=float)
    z = np.zeros_like(x)
    return ParticleState(x=x, v=z, w=z.copy(), r=np.full(len(x), D / 2), rho=RHO_P, type=0, dim=3)


def _substeps(dt: float) -> int:
    from fem_dem.dem import rayleigh_time

    return int(np.ceil(dt / (0.2 * rayleigh_time(D / 2, RHO_P, _material()))))


def settled_bed(n: int, dt: float = 2e-3, seed: int = 1) -> np.ndarray:
    """The loose lattice of ``initial_bed`` let settle in the column under its buoyant
    weight by the DEM alone (the same contacts and sub-steps, no liquid), until every
    bead is at rest (below 1 mm/s), so that each run starts from the same packed bed."""
    from fem_dem.dem import DEM

    st = beads(initial_bed(n, seed))
    n_sub = _substeps(dt)
    dem = DEM(
        st, [_material()], gravity=(-G, 0, 0), dt=dt / n_sub, contact="soft", fluid_density=RHO_F
    )
    dem.add_box((0, 0, 0), (H, W, W))
    for _ in range(200):  # at most 2 s, in steps of 10 ms
        dem.step(5 * n_sub)
        if np.abs(st.v).max() < 1e-3:
            return st.x.copy()
    raise RuntimeError("the bed did not come to rest within 2 s of settling")


def column(
    comm, U: float, alpha_rate: bool = False, ramp_time: float = 0.05, scheme: str = "coupled"
):
    """The VANS liquid in the column: a uniform inflow U through the bottom (ramped over
    ``ramp_time``), free-slip sides, Galerkin (slow flow through a bed: a cell Reynolds
    number of about 70, held by the drag); and a function giving the mean pressure on a
    section x = const (36 points, a half-spacing inside the sides)."""
    from fem_dem.fluid import FluidParameters, Inlet, Outlet, Symmetry, VANSSolver
    from fem_dem.fluid.probes import evaluate
    from fem_dem.mesh import Tags, box, retag_walls

    planes = dict(zip(SIDES[1:], ((1, W), (2, 0.0), (2, W)), strict=True))  # one per side
    tm = retag_walls(box(comm, (0, 0, 0), (H, W, W), CELLS), planes)
    inlet = Inlet(U=U, profile="uniform", ramp_time=ramp_time)
    bcs = {Tags.INLET: inlet, Tags.OUTLET: Outlet()}
    bcs.update({t: Symmetry() for t in SIDES})
    params = FluidParameters(rho=RHO_F, mu=MU, stabilization=False, scheme=scheme)
    fluid = VANSSolver(tm, bcs, params, alpha_rate=alpha_rate)
    g = (np.arange(6) + 0.5) / 6 * W
    yy, zz = np.meshgrid(g, g)

    def section(xs):
        pts = np.column_stack([np.full(yy.size, xs), yy.ravel(), zz.ravel()])
        return float(np.mean(evaluate(fluid.p, pts)))

    return fluid, section


def coupling(kernel: str = "overlap", filter_length: float = 0.0, law: str = "gidaspow"):
    """The VANS coupling's parameters: ``law``'s drag, the ``kernel``'s void fraction (the
    ball over 2 d), Helmholtz-filtered over ``filter_length`` d (0: none)."""
    from fem_dem.coupling import CouplingParameters

    return CouplingParameters(
        drag_law=law,
        unresolved_sink="vans",
        smoothing_length=2 * D if kernel == "ball" else 0.0,
        ball_order=4,
        void_fraction_kernel=kernel,
        void_fraction_filter=filter_length * D,
    )


def run(
    u_over_umf: float,
    n: int,
    t_end: float,
    comm,
    dt: float = DT,
    kernel: str = "overlap",
    filter_length: float = 0.0,
    law: str = "gidaspow",
    out: Path | None = None,
    x0: np.ndarray | None = None,
    alpha_rate: bool = False,
    scheme: str = "coupled",
    engine: str = "numba",
) -> dict:
    """The coupled run at the inflow ``u_over_umf`` (Wen-Yu's U_mf) from the bed ``x0``
    (``n`` beads; the loose lattice if None) to ``t_end``: the means over its last 40 %
    (pressure drop across the column and gradient inside the bed, bed height, porosity
    inside), with the outputs in ``out`` (None: none). ``engine``: the DEM's, "numba"
    or "lammps" (``LammpsDEM`` on the run's ranks)."""
    from fem_dem.coupling import Simulation
    from fem_dem.dem import DEM

    U = u_over_umf * wen_yu_umf()
    fluid, section = column(comm, U, alpha_rate, scheme=scheme)
    st = beads(initial_bed(n) if x0 is None else x0)
    n_sub = _substeps(dt)
    kw = dict(gravity=(-G, 0, 0), dt=dt / n_sub, contact="soft")
    if engine == "lammps":
        from fem_dem.dem.lammps_engine import LammpsDEM

        dem = LammpsDEM(st, [_material()], comm=comm, box=((0, 0, 0), (H, W, W)), **kw)
    else:
        dem = DEM(st, [_material()], **kw)
    dem.add_box((0, 0, 0), (H, W, W))
    sim = Simulation(fluid, dem, dt, n_sub, coupling=coupling(kernel, filter_length, law))

    t0 = time.perf_counter()
    dps, grads, heights, porosities = [], [], [], []
    fields = None
    tag = f"u{u_over_umf:g}"
    if out is not None:  # the liquid (u, p, void fraction) for ParaView, every 0.05 s
        from fem_dem.io import FieldWriter

        fields = FieldWriter(fluid, out / f"fields_{tag}.xdmf")
        fields.write(0.0)
    every = max(1, round(0.05 / dt))
    k = 0
    while sim.t < t_end - 1e-9:
        sim.step()
        k += 1
        if fields is not None and k % every == 0:
            fields.write(sim.t)
        if sim.t >= 0.6 * t_end:  # the last 40 %: the bed is steady
            # from the distributor (the inlet) to above the bed: the whole bed's drag
            dps.append(section(0.0) - section(H - 0.5 * D))
            heights.append(float(np.percentile(st.x[:, 0], 95)) + D / 2)
            slab = interior_slab(st.x)  # its porosity and the pressure gradient there
            if slab is None:  # a bed too thin for an interior
                porosities.append(np.nan)
                grads.append(np.nan)
            else:
                lo, hi = slab
                porosities.append(slab_porosity(st.x, st.r, lo, hi))
                grads.append((section(lo) - section(hi)) / (hi - lo))
    if fields is not None:
        fields.close()
        if comm.rank == 0:
            from fem_dem.run import write_vtp

            write_vtp(out / f"particles_{tag}.vtp", st)
            snapshot(st, U, out / f"snapshot_{tag}.png")
    weight = n * (RHO_P - RHO_F) * np.pi * D**3 / 6 * G / W**2
    height = float(np.mean(heights))
    alpha = 1 - n * np.pi * D**3 / 6 / (height * W**2)
    porosity = float(np.mean(porosities))
    return dict(
        u_over_umf=u_over_umf,
        U=U,
        particles=n,
        dp=float(np.mean(dps)),
        weight=weight,
        height=height,
        alpha=alpha,
        porosity=porosity,
        grad=float(np.mean(grads)),
        grad_weight=(1 - porosity) * (RHO_P - RHO_F) * G,
        alpha_rz=richardson_zaki_alpha(U),
        max_speed=float(np.abs(st.v).max()),
        seconds=time.perf_counter() - t0,
    )


def ergun_gradient(eps: float, U):
    """Ergun's pressure gradient (Pa/m) at porosity ``eps`` and superficial velocity U
    (a number or an array)."""
    from fem_dem.coupling.drag import ergun_coefficients

    a, b = ergun_coefficients(eps, D, MU, RHO_F)
    return a * U + b * U * U


def ergun_profile(x: np.ndarray, r: np.ndarray, U: float, dz: float) -> float:
    """Ergun's pressure drop across the bed at superficial velocity U, integrated over its
    porosity profile: the exact porosity of slabs dz thick from the distributor up."""
    top = float(np.max(x[:, 0] + r))
    dp = 0.0
    for lo in np.arange(0.0, top, dz):
        eps = slab_porosity(x, r, lo, lo + dz)
        if eps < 1.0:
            dp += ergun_gradient(eps, U) * dz
    return dp


def frozen(
    u_over_umf: float,
    x0: np.ndarray,
    comm,
    kernel: str = "overlap",
    filter_length: float = 0.0,
    law: str = "gidaspow",
) -> dict:
    """The steady flow through the bed ``x0`` held fixed at the inflow ``u_over_umf``
    (Wen-Yu's U_mf), its drag coefficients iterated to a fixed point with the flow: the
    pressure drop inside the bed (``interior_slab``) against Ergun's at the exact porosity
    there, and across the column against Ergun's integrated over the exact porosity
    profile (slabs of d / 4) and over that profile averaged over the cells' height (what
    cells of 2.5 d can see); the mean void fraction the beads inside see against the
    exact porosity there."""
    from fem_dem.coupling import HydrodynamicForces, ParticleProbe, SolidProjector

    slab = interior_slab(x0)
    if slab is None:
        raise SystemExit("--frozen: the bed is too thin for an interior slab; give more --n")
    lo, hi = slab
    U = u_over_umf * wen_yu_umf()
    fluid, section = column(comm, U, ramp_time=0.0)
    st = beads(x0)
    cp = coupling(kernel, filter_length, law)
    projector = SolidProjector(fluid.mesh, order=cp.projection_order)
    forces = HydrodynamicForces(fluid, projector, ParticleProbe(fluid), cp)
    fluid.set_solution(lambda X: np.vstack([np.full(X.shape[1], U), 0 * X[0], 0 * X[0]]))
    t0 = time.perf_counter()
    dp_prev = np.inf
    for it in range(30):
        sink = forces.prepare(st)
        if it == 0:
            fluid.solve_steady(convection=False)  # from Stokes: Newton's basin is larger
        fluid.solve_steady(convection=True)
        dp = section(0.0) - section(H - 0.5 * D)
        if abs(dp - dp_prev) <= 1e-6 * abs(dp):
            break
        dp_prev = dp
    else:
        if comm.rank == 0:
            print(f"warning: U = {U * 1e3:.2f} mm/s: no fixed point within 30 iterations")
    eps = slab_porosity(x0, st.r, lo, hi)
    inside = (x0[:, 0] > lo) & (x0[:, 0] < hi)
    return dict(
        u_over_umf=u_over_umf,
        U=U,
        dp_inside=section(lo) - section(hi),
        ergun_inside=ergun_gradient(eps, U) * (hi - lo),
        dp=dp,
        ergun_profile=ergun_profile(x0, st.r, U, D / 4),
        ergun_cells=ergun_profile(x0, st.r, U, H / CELLS[0]),
        porosity=eps,
        void_seen=float(np.nanmean(sink.void_fraction[inside])),  # the same on every rank
        iterations=it + 1,
        seconds=time.perf_counter() - t0,
    )


def snapshot(st, U: float, path: Path) -> None:
    """The beads in the column at the end of a run, coloured by their speed along the
    flow, with the column's outline (pyvista, off-screen)."""
    import pyvista

    pts = pyvista.PolyData(st.x)
    pts["v_x (mm/s)"] = st.v[:, 0] * 1e3
    balls = pts.glyph(
        geom=pyvista.Sphere(radius=D / 2, theta_resolution=10, phi_resolution=10),
        scale=False,
        orient=False,
    )
    pl = pyvista.Plotter(off_screen=True, window_size=(500, 1100))
    pl.add_mesh(pyvista.Box((0, H, 0, W, 0, W)).outline(), color="black")
    bar = {"vertical": True, "position_x": 0.82, "position_y": 0.3, "title": "v_x (mm/s)"}
    pl.add_mesh(balls, scalars="v_x (mm/s)", cmap="coolwarm", scalar_bar_args=bar)
    pl.add_text(f"U = {U * 1e3:.1f} mm/s", font_size=10)
    pl.camera_position = [(0.5 * H, -2.2 * H, 0.5 * W), (0.5 * H, 0.5 * W, 0.5 * W), (1, 0, 0)]
    pl.screenshot(str(path))
    pl.close()


def ergun_umf(eps: float) -> float:
    """Ergun's minimum fluidization velocity for a bed of porosity ``eps``: the U at
    which Ergun's pressure gradient equals the bed's buoyant weight per volume."""
    from fem_dem.coupling.drag import ergun_coefficients

    a, b = ergun_coefficients(eps, D, MU, RHO_F)
    w = (1 - eps) * (RHO_P - RHO_F) * G
    return float(2 * w / (a + np.sqrt(a * a + 4 * b * w)))  # the root of a U + b U^2 = w


def measured_umf(rows: list[dict], dp_key: str = "dp", weight_key: str = "weight") -> float:
    """The minimum fluidization velocity of the runs: where the packed rows' pressure
    drop ``dp_key``, fitted as Ergun's ``a U + b U^2`` (least squares, through the
    origin), reaches the bed's weight ``weight_key`` (the row keys: the whole bed's
    pressure drop and weight per area, or ``"grad"`` and ``"grad_weight"``: the pressure
    gradient inside the bed and its buoyant weight per volume there). NaN without a
    packed row (U below Wen-Yu's U_mf)."""
    packed = [r for r in rows if r["u_over_umf"] < 1.0]
    if not packed:
        return float("nan")
    U = np.array([r["U"] for r in packed])
    w = float(np.mean([r[weight_key] for r in packed]))
    dp = np.array([r[dp_key] for r in packed])
    A = np.column_stack([U, U**2]) if len(packed) > 1 else U[:, None]
    coef = np.linalg.lstsq(A, dp, rcond=None)[0]
    a, b = coef[0], (coef[1] if len(coef) > 1 else 0.0)
    if b < 0 or a <= 0:  # no inertial part to be seen: the viscous line alone
        a, b = float(np.linalg.lstsq(U[:, None], dp, rcond=None)[0][0]), 0.0
    return float(2 * w / (a + np.sqrt(a * a + 4 * b * w)))  # no cancellation as b -> 0


def plots(
    rows: list[dict], umf: float, path: Path, eps: float = float("nan"), umf_bed=float("nan")
) -> None:
    """Pressure drop over the weight (the whole bed's, and inside it) and bed height
    against U / U_mf, with the weight, Ergun's pressure drop for the packed bed at porosity
    ``eps`` (over the packed rows' height), the measured U_mf (inside the bed, and of the
    whole bed) and Wen-Yu's, and Richardson-Zaki's bed height."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    u0 = wen_yu_umf()
    x = np.array([r["u_over_umf"] for r in rows])
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    whole = [r["dp"] / r["weight"] for r in rows]
    ax[0].plot(x, whole, "o", label="fem-dem (VANS), whole bed")
    ax[0].plot(x, [r["grad"] / r["grad_weight"] for r in rows], "x", label="inside the bed")
    ax[0].axhline(1.0, color="k", lw=0.8, label="buoyant weight")
    packed = [r for r in rows if r["u_over_umf"] < 1.0]
    if packed and np.isfinite(eps):
        uu = np.linspace(0.0, ergun_umf(eps), 50)
        dp = ergun_gradient(eps, uu) * packed[0]["height"] / packed[0]["weight"]
        ax[0].plot(uu / u0, dp, "--", color="C2", label=f"Ergun, porosity {eps:.3f}")
    ax[0].axvline(1.0, color="grey", ls=":", label="U_mf, Wen-Yu")
    if np.isfinite(umf):
        ax[0].axvline(umf / u0, color="C1", ls="--", label=f"U_mf inside ({umf / u0:.2f})")
    if np.isfinite(umf_bed):
        ax[0].axvline(umf_bed / u0, color="C3", ls="-.", label=f"U_mf whole ({umf_bed / u0:.2f})")
    ax[0].set_xlabel("U / U_mf (Wen-Yu)")
    ax[0].set_ylabel("pressure drop / buoyant weight")
    ax[0].legend(fontsize=8)
    ax[1].plot(x, [r["height"] * 1e3 for r in rows], "o", label="fem-dem (VANS)")
    vol = rows[0]["particles"] * np.pi * D**3 / 6
    fl = [r for r in rows if r["u_over_umf"] > 1.0]
    if fl:
        ax[1].plot(
            [r["u_over_umf"] for r in fl],
            [vol / ((1 - r["alpha_rz"]) * W**2) * 1e3 for r in fl],
            "s--",
            label="Richardson-Zaki",
        )
    ax[1].set_xlabel("U / U_mf (Wen-Yu)")
    ax[1].set_ylabel("bed height (mm)")
    ax[1].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def share_out(task, us, world, k: int) -> list[dict]:
    """``task(u, comm)`` for every inflow ``u``, the ranks in groups of ``k`` (one
    communicator each) taking them in turn: the rows of all, sorted by U, on every rank.
    Collective."""
    groups = world.size // k
    comm = world.Split(world.rank // k, world.rank)
    mine = [task(u, comm) for u in us[world.rank // k :: groups]]
    gathered = world.gather(mine if comm.rank == 0 else [], root=0)
    rows = sorted((r for part in gathered for r in part), key=lambda r: r["U"]) if gathered else []
    return world.bcast(rows, root=0)


def frozen_table(args, us, x0, world) -> None:
    """``--frozen``: the steady flow through the settled bed ``x0`` held fixed at each
    inflow (the ranks' groups share them out), printed against Ergun's."""
    kw = dict(kernel=args.kernel, filter_length=args.filter, law=args.law)
    rows = share_out(lambda u, comm: frozen(u, x0, comm, **kw), us, world, args.ranks_per_run)
    if world.rank != 0:
        return
    print(
        f"the settled bed of {args.n} beads held fixed, steady VANS, {args.law}, kernel "
        f"{args.kernel}, filter {args.filter:g} d; porosity inside {rows[0]['porosity']:.4f}"
    )
    print(
        f"{'U/U_mf':>6} {'U mm/s':>7} {'inside Pa':>9} {'Ergun':>8} {'ratio':>6} "
        f"{'whole Pa':>8} {'Ergun':>8} {'ratio':>6} {'cells':>8} {'ratio':>6} "
        f"{'seen':>6} {'s':>5}"
    )
    for r in rows:
        print(
            f"{r['u_over_umf']:6.2f} {r['U'] * 1e3:7.2f} {r['dp_inside']:9.3f} "
            f"{r['ergun_inside']:8.3f} {r['dp_inside'] / r['ergun_inside']:6.3f} "
            f"{r['dp']:8.3f} {r['ergun_profile']:8.3f} {r['dp'] / r['ergun_profile']:6.3f} "
            f"{r['ergun_cells']:8.3f} {r['dp'] / r['ergun_cells']:6.3f} "
            f"{r['void_seen']:6.4f} {r['seconds']:5.0f}"
        )
    print(
        "inside: between 2 d above the distributor and 3 d below the top, Ergun's at the "
        "exact porosity there; whole: the column, Ergun's over the exact porosity profile "
        "(slabs of d / 4) and over the profile averaged over the cells' height; seen: the "
        "mean void fraction of the beads inside"
    )
    print(f"table: {write_table(Path(args.out) / 'frozen_bed.csv', rows)}")


def main() -> None:
    from fem_dem.verdict import report_targets

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=2000, help="number of beads")
    ap.add_argument("--u", default="0.4,0.7,3,4", help="inflow / Wen-Yu U_mf")
    ap.add_argument("--t-end", type=float, default=0.6, help="simulated time per inflow (s)")
    ap.add_argument("--dt", type=float, default=DT, help="fluid time step (s)")
    ap.add_argument("--kernel", default="overlap", choices=["ball", "centre", "overlap"])
    ap.add_argument("--law", default="gidaspow", help="dense drag closure (drag_law)")
    ap.add_argument("--filter", type=float, default=0.0, help="Helmholtz filter length / d")
    ap.add_argument(
        "--alpha-rate",
        default="off",
        choices=["on", "off"],
        help="the d(alpha)/dt term of the liquid's continuity equation",
    )
    ap.add_argument(
        "--ranks-per-run",
        type=int,
        default=1,
        help="ranks that share one inflow's run (the others run other inflows at once)",
    )
    ap.add_argument(
        "--frozen",
        action="store_true",
        help="the steady flow through the settled bed held fixed, against Ergun's",
    )
    ap.add_argument(
        "--scheme", default="coupled", choices=["coupled", "projection"], help="the fluid's"
    )
    ap.add_argument(
        "--engine",
        default="numba",
        choices=["numba", "lammps"],
        help="the DEM engine (lammps: fem_dem.dem.lammps_engine, on each run's ranks)",
    )
    ap.add_argument("--out", default="output/fluidized_bed", help="folder of the outputs")
    args = ap.parse_args()
    world = MPI.COMM_WORLD
    us = [float(v) for v in args.u.split(",")]
    if args.n < 1 or args.t_end <= 0 or args.dt <= 0 or min(us) <= 0:
        raise SystemExit("need --n >= 1, --t-end > 0, --dt > 0 and --u > 0")
    k = args.ranks_per_run
    if k < 1 or world.size % k:
        raise SystemExit(
            f"--ranks-per-run {k} must divide the number of ranks ({world.size}): "
            f"give 1 (each rank runs its own inflows) or {world.size} (one run at a time)"
        )
    out = Path(args.out)
    if world.rank == 0:
        out.mkdir(parents=True, exist_ok=True)
    world.Barrier()
    t0 = time.perf_counter()
    x0 = settled_bed(args.n)  # every run starts from the same packed bed (on every rank)
    if args.frozen:
        return frozen_table(args, us, x0, world)
    kw = dict(dt=args.dt, kernel=args.kernel, filter_length=args.filter, law=args.law)
    kw.update(alpha_rate=args.alpha_rate == "on", scheme=args.scheme, engine=args.engine)
    kw.update(out=out, x0=x0)
    rows = share_out(lambda u, comm: run(u, args.n, args.t_end, comm, **kw), us, world, k)
    wall = time.perf_counter() - t0
    # U_mf inside the bed, where the pressure gradient reaches the buoyant weight per
    # volume (the balance Ergun's estimate is made of), and of the whole bed, where the
    # pressure drop reaches the weight per area (the distributor's and the top's looser
    # layers in it)
    umf = measured_umf(rows, "grad", "grad_weight")
    umf_bed = measured_umf(rows)
    r0 = np.full(args.n, D / 2)
    eps = interior_porosity(x0, r0)  # of the packed bed every run starts from
    eps_core = core_porosity(x0, r0)
    umf_ergun = ergun_umf(eps)
    # fluidized: well above the whole bed's U_mf (Wen-Yu's if no packed row measured it)
    u_fl = 1.2 * (umf_bed if np.isfinite(umf_bed) else wen_yu_umf())
    fluidized = [r for r in rows if r["U"] > u_fl]
    worst = max((abs(r["dp"] / r["weight"] - 1) for r in fluidized), default=0.0)
    if world.rank == 0:
        print(
            f"{args.n} glass beads of {D * 1e3:g} mm in water, column {W * 1e3:g} x "
            f"{W * 1e3:g} x {H * 1e3:g} mm; Wen-Yu U_mf = {wen_yu_umf() * 1e3:.2f} mm/s; "
            f"VANS, {args.law}, kernel {args.kernel}, filter {args.filter:g} d, d(alpha)/dt "
            f"{args.alpha_rate}, dt {args.dt * 1e3:g} ms, {args.scheme} scheme, {args.engine} DEM; "
            f"{world.size} rank(s), {k} per run"
        )
        print(
            f"{'U/U_mf':>6} {'U mm/s':>7} {'dp Pa':>8} {'weight Pa':>9} {'dp/weight':>9} "
            f"{'grad/w':>6} {'height mm':>9} {'alpha':>6} {'inside':>6} {'RZ alpha':>8} "
            f"{'s':>6}"
        )
        for r in rows:
            print(
                f"{r['u_over_umf']:6.2f} {r['U'] * 1e3:7.2f} {r['dp']:8.2f} {r['weight']:9.2f} "
                f"{r['dp'] / r['weight']:9.4f} {r['grad'] / r['grad_weight']:6.3f} "
                f"{r['height'] * 1e3:9.2f} {r['alpha']:6.3f} {r['porosity']:6.3f} "
                f"{r['alpha_rz']:8.3f} {r['seconds']:6.0f}"
            )
        print(
            "grad/w: the pressure gradient over the buoyant weight per volume, "
            "both between 2 d above the distributor and 3 d below the top; alpha: from the "
            "bed's height (95th percentile of the centres + d/2); inside: the exact porosity "
            "there"
        )
        u0 = wen_yu_umf()
        if np.isfinite(umf):
            print(
                f"U_mf inside the bed (the packed rows' Ergun fit of the gradient reaching the "
                f"weight per volume): {umf * 1e3:.2f} mm/s; Ergun at the settled bed's "
                f"porosity inside it ({eps:.3f}): {umf_ergun * 1e3:.2f} mm/s "
                f"({umf / umf_ergun - 1:+.1%}); at its core's (> 2 d from the walls, "
                f"{eps_core:.3f}): {ergun_umf(eps_core) * 1e3:.2f} mm/s "
                f"({umf / ergun_umf(eps_core) - 1:+.1%}); Wen-Yu {u0 * 1e3:.2f} mm/s "
                f"({umf / u0 - 1:+.1%})"
            )
        if np.isfinite(umf_bed):
            print(
                f"U_mf of the whole bed (its pressure drop reaching its weight, the looser "
                f"layers at the distributor and the top included): {umf_bed * 1e3:.2f} mm/s "
                f"({umf_bed / umf_ergun - 1:+.1%} from Ergun's)"
            )
        plots(rows, umf, out / "fluidized_bed.png", eps, umf_bed)
        print(f"table: {write_table(out / 'fluidized_bed.csv', rows)}")
        print(
            f"plot: {out / 'fluidized_bed.png'}; per velocity: fields_u*.xdmf (ParaView: u, "
            f"p, void_fraction), particles_u*.vtp, snapshot_u*.png in {out}"
        )
        print(f"wall time {wall:.0f} s on {world.size} rank(s)")
    misses = (
        [f"fluidized bed pressure drop {100 * worst:.1f} % from its weight (target 5 %)"]
        if worst > 0.05
        else []
    )
    if not fluidized:
        misses.append(f"no row above 1.2 U_mf ({u_fl * 1e3:.2f} mm/s): the weight is untested")
    if not np.isfinite(umf):
        misses.append("U_mf not measured: no packed row (--u below 1), or a bed too thin")
    elif not abs(umf / umf_ergun - 1) <= 0.10:
        misses.append(f"U_mf {umf / umf_ergun - 1:+.1%} from Ergun's (target 10 %)")
    report_targets(misses, world, f"fluidized rows within {100 * worst:.1f} % of the weight")


if __name__ == "__main__":
    main()
