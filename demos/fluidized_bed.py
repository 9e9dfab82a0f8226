"""A liquid-fluidized bed in VANS (3D): pressure drop and bed height against the inflow.

Glass beads (d = 1 mm, 2500 kg/m^3) in water fill the bottom of a square column
(10 x 10 x 40 mm); the water enters uniformly through the bottom (x = 0, gravity along
-x; the four sides are free-slip planes, so the walls hold no weight). The bed is first
let settle by the DEM alone from a loose lattice (``settled_bed``), and every run starts
from that packed bed (a bed still settling would make the packed rows' pressure drop a
transient one). For each superficial velocity U the coupled VANS CFD-DEM runs (soft
Hertz-Mindlin contacts with sub-steps, Gidaspow drag, the exact-overlap void fraction on
cells of 2.5 d, Helmholtz-filtered) until the bed is steady, then the pressure drop
across the column, the bed height and the porosity inside the bed are averaged over the
last 40 % of the run.

- Above minimum fluidization the bed hangs in the liquid, so the pressure drop is its
  buoyant weight per unit area, ``N (rho_p - rho_f) V g / A`` (target: within 5 %).
- Below it the bed is packed and the pressure drop follows Ergun at its porosity.
- The minimum fluidization velocity: measured where the packed rows' pressure drop
  (fitted as Ergun's ``a U + b U^2``) reaches the weight, against Ergun's at the
  settled bed's porosity inside it (``interior_porosity``; target: within 10 %), at its
  core's (``core_porosity``, away from the walls' looser layer) and Wen & Yu's (1966)
  ``Re_mf = sqrt(33.7^2 + 0.0408 Ar) - 33.7``; and the bed's expansion against
  Richardson-Zaki, ``U / U_t = alpha^n`` (n from Garside & Al-Dibouni).

    tools/run mpirun -n 2 python3 demos/fluidized_bed.py [--n 2000] [--u 0.4,0.7,3,4]
        [--t-end 0.6] [--dt 0.004] [--law gidaspow] [--kernel ball|centre|overlap]
        [--filter 2] [--ranks-per-run 1] [--out output/fluidized_bed]

``--u`` is in units of the Wen-Yu minimum fluidization velocity (7.98 mm/s). The ranks
run different inflows at once (``--ranks-per-run`` ranks share one run; this mesh of
8.4k dofs is too small to split). The water enters at the superficial velocity U (the
VANS inlet divides it by the void fraction there). The void fraction is smoothed by
the Helmholtz filter over L_s = 2 d (``--filter``): without it the pressure oscillates
from step to step and grows (our reading: the ``d(alpha)/dt`` term feeding on the
beads' jitter), and beads are thrown out of the bed within 0.2-0.4 s (measured: at 3
and 2 U_mf with 4 ms steps, at 0.7 U_mf with 2 ms; docs/method.md section 3). With it
the 2 U_mf row stays steady at 2 and 4 ms and the two agree within 2 % (pressure drop)
and 1 % (height); the step is 4 ms. Outputs in ``--out``: the table on screen and in
fluidized_bed.csv, the plot fluidized_bed.png (pressure drop over the weight, with
Ergun's, and bed height against U / U_mf, with the weight, both U_mf and
Richardson-Zaki), and per velocity fields_u*.xdmf (u, p, void fraction every
0.05 s, for ParaView), particles_u*.vtp and snapshot_u*.png (the beads at the end,
coloured by their vertical speed); the last line says whether the targets were met.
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
    from fem_dem.cases.settling import terminal_velocity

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


def _substeps(dt: float) -> int:
    from fem_dem.dem import rayleigh_time

    return int(np.ceil(dt / (0.2 * rayleigh_time(D / 2, RHO_P, _material()))))


def settled_bed(n: int, dt: float = 2e-3, seed: int = 1) -> np.ndarray:
    """The loose lattice of ``initial_bed`` let settle in the column under its buoyant
    weight by the DEM alone (the same contacts and sub-steps, no liquid), until every
    bead is at rest (below 1 mm/s), so that each run starts from the same packed bed."""
    from fem_dem.dem import DEM, ParticleState

    x = initial_bed(n, seed)
    st = ParticleState(
        x=x, v=np.zeros_like(x), w=np.zeros_like(x), r=np.full(n, D / 2), rho=RHO_P, type=0, dim=3
    )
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


def run(
    u_over_umf: float,
    n: int,
    t_end: float,
    comm,
    dt: float = DT,
    stabilization=False,
    kernel: str = "overlap",
    filter_length: float = 0.0,
    law: str = "gidaspow",
    out: Path | None = None,
    x0: np.ndarray | None = None,
) -> dict:
    from fem_dem.coupling import CouplingParameters, Simulation
    from fem_dem.dem import DEM, ParticleState
    from fem_dem.fluid import FluidParameters, Inlet, Outlet, Symmetry, VANSSolver
    from fem_dem.fluid.probes import evaluate
    from fem_dem.mesh import Tags, box, retag_walls

    U = u_over_umf * wen_yu_umf()
    planes = dict(zip(SIDES[1:], ((1, W), (2, 0.0), (2, W)), strict=True))  # one per side
    tm = retag_walls(box(comm, (0, 0, 0), (H, W, W), CELLS), planes)
    bcs = {Tags.INLET: Inlet(U=U, profile="uniform", ramp_time=0.05), Tags.OUTLET: Outlet()}
    bcs.update({t: Symmetry() for t in SIDES})
    # slow flow through a bed (cell Reynolds number ~ 70, held by the drag): Galerkin
    fluid = VANSSolver(tm, bcs, FluidParameters(rho=RHO_F, mu=MU, stabilization=stabilization))
    x = (initial_bed(n) if x0 is None else x0).copy()
    st = ParticleState(
        x=x, v=np.zeros_like(x), w=np.zeros_like(x), r=np.full(n, D / 2), rho=RHO_P, type=0, dim=3
    )
    n_sub = _substeps(dt)
    dem = DEM(st, [_material()], gravity=(-G, 0, 0), dt=dt / n_sub, contact="soft")
    dem.add_box((0, 0, 0), (H, W, W))
    cp = CouplingParameters(
        drag_law=law,
        unresolved_sink="vans",
        smoothing_length=2 * D if kernel == "ball" else 0.0,
        ball_order=4,
        void_fraction_kernel=kernel,
        void_fraction_filter=filter_length * D,
    )
    sim = Simulation(fluid, dem, dt, n_sub, coupling=cp)
    g = (np.arange(6) + 0.5) / 6 * W
    yy, zz = np.meshgrid(g, g)

    def section(xs):
        pts = np.column_stack([np.full(yy.size, xs), yy.ravel(), zz.ravel()])
        return float(np.mean(evaluate(fluid.p, pts)))

    t0 = time.perf_counter()
    dps, heights, porosities = [], [], []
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
            porosities.append(interior_porosity(st.x, st.r))
    if fields is not None:
        fields.close()
        if comm.rank == 0:
            from fem_dem.runner import write_vtp

            write_vtp(out / f"particles_{tag}.vtp", st)
            snapshot(st, U, out / f"snapshot_{tag}.png")
    weight = n * (RHO_P - RHO_F) * np.pi * D**3 / 6 * G / W**2
    height = float(np.mean(heights))
    alpha = 1 - n * np.pi * D**3 / 6 / (height * W**2)
    return dict(
        u_over_umf=u_over_umf,
        U=U,
        particles=n,
        dp=float(np.mean(dps)),
        weight=weight,
        height=height,
        alpha=alpha,
        porosity=float(np.mean(porosities)),
        alpha_rz=richardson_zaki_alpha(U),
        max_speed=float(np.abs(st.v).max()),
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
    return float((-a + np.sqrt(a * a + 4 * b * w)) / (2 * b))


def measured_umf(rows: list[dict]) -> float:
    """The minimum fluidization velocity of the runs: where the packed rows' pressure
    drop, fitted as Ergun's ``a U + b U^2`` (least squares, through the origin), reaches
    the bed's weight. NaN without a packed row (U below Wen-Yu's U_mf)."""
    packed = [r for r in rows if r["u_over_umf"] < 1.0]
    if not packed:
        return float("nan")
    U = np.array([r["U"] for r in packed])
    dp = np.array([r["dp"] for r in packed])
    A = np.column_stack([U, U**2]) if len(packed) > 1 else U[:, None]
    coef = np.linalg.lstsq(A, dp, rcond=None)[0]
    a, b = coef[0], (coef[1] if len(coef) > 1 else 0.0)
    if b < 0 or a <= 0:  # no inertial part to be seen: the viscous line alone
        a, b = float(np.linalg.lstsq(U[:, None], dp, rcond=None)[0][0]), 0.0
    w = packed[0]["weight"]
    return float(w / a) if b == 0 else float((-a + np.sqrt(a * a + 4 * b * w)) / (2 * b))


def plots(rows: list[dict], umf: float, path: Path, eps: float = float("nan")) -> None:
    """Pressure drop over the weight and bed height against U / U_mf, with the weight,
    Ergun's pressure drop for the packed bed at porosity ``eps`` (over the packed rows'
    height), the measured and Wen-Yu's U_mf, and Richardson-Zaki's bed height."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    u0 = wen_yu_umf()
    x = np.array([r["u_over_umf"] for r in rows])
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    ax[0].plot(x, [r["dp"] / r["weight"] for r in rows], "o", label="fem-dem (VANS)")
    ax[0].axhline(1.0, color="k", lw=0.8, label="buoyant weight")
    packed = [r for r in rows if r["u_over_umf"] < 1.0]
    if packed and np.isfinite(eps):
        from fem_dem.coupling.drag import ergun_coefficients

        a, b = ergun_coefficients(eps, D, MU, RHO_F)
        uu = np.linspace(0.0, ergun_umf(eps), 50)
        dp = (a * uu + b * uu * uu) * packed[0]["height"] / packed[0]["weight"]
        ax[0].plot(uu / u0, dp, "--", color="C2", label=f"Ergun, porosity {eps:.3f}")
    ax[0].axvline(1.0, color="grey", ls=":", label="U_mf, Wen-Yu")
    if np.isfinite(umf):
        ax[0].axvline(umf / u0, color="C1", ls="--", label=f"U_mf measured ({umf / u0:.2f})")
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


def main() -> None:
    from fem_dem.verdict import report_targets

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=2000, help="number of beads")
    ap.add_argument("--u", default="0.4,0.7,3,4", help="inflow / Wen-Yu U_mf")
    ap.add_argument("--t-end", type=float, default=0.6, help="simulated time per inflow (s)")
    ap.add_argument("--dt", type=float, default=DT, help="fluid time step (s)")
    ap.add_argument("--kernel", default="overlap", choices=["ball", "centre", "overlap"])
    ap.add_argument("--law", default="gidaspow", help="dense drag closure (drag_law)")
    ap.add_argument("--filter", type=float, default=2.0, help="Helmholtz filter length / d")
    ap.add_argument(
        "--ranks-per-run",
        type=int,
        default=1,
        help="ranks that share one inflow's run (the others run other inflows at once)",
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
    groups = world.size // k
    comm = world.Split(world.rank // k, world.rank)
    kw = dict(dt=args.dt, kernel=args.kernel, filter_length=args.filter, law=args.law)
    kw.update(out=out, x0=x0)
    mine = [run(u, args.n, args.t_end, comm, **kw) for u in us[world.rank // k :: groups]]
    gathered = world.gather(mine if comm.rank == 0 else [], root=0)
    rows = sorted((r for part in gathered for r in part), key=lambda r: r["U"]) if gathered else []
    rows = world.bcast(rows, root=0)
    wall = time.perf_counter() - t0
    umf = measured_umf(rows)
    r0 = np.full(args.n, D / 2)
    eps = interior_porosity(x0, r0)  # of the packed bed every run starts from
    eps_core = core_porosity(x0, r0)
    umf_ergun = ergun_umf(eps)
    # fluidized: well above the measured U_mf (Wen-Yu's if no packed row measured it)
    u_fl = 1.2 * (umf if np.isfinite(umf) else wen_yu_umf())
    fluidized = [r for r in rows if r["U"] > u_fl]
    worst = max((abs(r["dp"] / r["weight"] - 1) for r in fluidized), default=0.0)
    if world.rank == 0:
        print(
            f"{args.n} glass beads of {D * 1e3:g} mm in water, column {W * 1e3:g} x "
            f"{W * 1e3:g} x {H * 1e3:g} mm; Wen-Yu U_mf = {wen_yu_umf() * 1e3:.2f} mm/s; "
            f"VANS, {args.law}, kernel {args.kernel}, filter {args.filter:g} d, dt "
            f"{args.dt * 1e3:g} ms; {world.size} rank(s), {k} per run"
        )
        print(
            f"{'U/U_mf':>6} {'U mm/s':>7} {'dp Pa':>8} {'weight Pa':>9} {'dp/weight':>9} "
            f"{'height mm':>9} {'alpha':>6} {'inside':>6} {'RZ alpha':>8} {'s':>6}"
        )
        for r in rows:
            print(
                f"{r['u_over_umf']:6.2f} {r['U'] * 1e3:7.2f} {r['dp']:8.2f} {r['weight']:9.2f} "
                f"{r['dp'] / r['weight']:9.4f} {r['height'] * 1e3:9.2f} {r['alpha']:6.3f} "
                f"{r['porosity']:6.3f} {r['alpha_rz']:8.3f} {r['seconds']:6.0f}"
            )
        print(
            "alpha: from the bed's height (95th percentile of the centres + d/2); inside: "
            "the exact porosity between 2 d above the distributor and 3 d below the top"
        )
        u0 = wen_yu_umf()
        if np.isfinite(umf):
            print(
                f"U_mf from the packed rows' Ergun fit and the weight: {umf * 1e3:.2f} mm/s; "
                f"Ergun at the settled bed's porosity inside it ({eps:.3f}): "
                f"{umf_ergun * 1e3:.2f} mm/s ({umf / umf_ergun - 1:+.1%}); at its core's "
                f"(> 2 d from the walls, {eps_core:.3f}): {ergun_umf(eps_core) * 1e3:.2f} mm/s "
                f"({umf / ergun_umf(eps_core) - 1:+.1%}); Wen-Yu {u0 * 1e3:.2f} mm/s "
                f"({umf / u0 - 1:+.1%})"
            )
        plots(rows, umf, out / "fluidized_bed.png", eps)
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
    if np.isfinite(umf) and not abs(umf / umf_ergun - 1) <= 0.10:  # NaN: a bed too thin
        misses.append(f"U_mf {umf / umf_ergun - 1:+.1%} from Ergun's (target 10 %)")
    report_targets(misses, world, f"fluidized rows within {100 * worst:.1f} % of the weight")


if __name__ == "__main__":
    main()
