"""A liquid-fluidized bed in VANS (3D): pressure drop and bed height against the inflow.

Glass beads (d = 1 mm, 2500 kg/m^3) in water fill the bottom of a square column; the
water enters uniformly through the bottom (x = 0, gravity along -x; the four sides are
free-slip planes, so the walls hold no weight). The bed is first let settle by the DEM
alone from a loose lattice (``settled_bed``), and every run starts from that packed
bed (a bed still settling would make the packed rows' pressure drop a transient one).
For each superficial velocity U the
coupled VANS CFD-DEM runs (soft Hertz-Mindlin contacts with sub-steps, Di Felice drag
at the particles' ball void fraction) until the bed is steady, then the pressure drop
across the column and the bed height are averaged over the last part of the run.

- Above minimum fluidization the bed hangs in the liquid, so the pressure drop is its
  buoyant weight per unit area, ``N (rho_p - rho_f) V g / A`` (target: within 5 %).
- Below it the bed is packed and the pressure drop follows Ergun at its porosity.
- The minimum fluidization velocity: measured where the packed rows' pressure drop
  (fitted as Ergun's ``a U + b U^2``) reaches the weight (target: within 10 % of Wen &
  Yu (1966), ``Re_mf = sqrt(33.7^2 + 0.0408 Ar) - 33.7``; Ergun's at the packed bed's
  porosity is printed beside it), and the bed's expansion against Richardson-Zaki,
  ``U / U_t = alpha^n`` (n from Garside & Al-Dibouni).

    tools/run python3 demos/fluidized_bed.py [--n 1500] [--u 0.4,0.7,2,3] [--t-end 0.6]
        [--kernel ball|centre|overlap] [--filter Ls/d] [--out output/fluidized_bed]

``--u`` is in units of the Wen-Yu minimum fluidization velocity (7.98 mm/s); about 6
minutes per velocity on one core. The water enters at the superficial velocity U (the
VANS inlet divides it by the void fraction there). Outputs in ``--out``: the table on
screen and in fluidized_bed.csv, the plot fluidized_bed.png (pressure drop over the
weight and bed height against U / U_mf, with the weight, both U_mf and
Richardson-Zaki), and per velocity fields_u*.xdmf (u, p, void fraction every 0.05 s,
for ParaView), particles_u*.vtp and snapshot_u*.png (the beads at the end, coloured by
their vertical speed); the last line says whether the targets were met.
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
H = 60 * D  # column height (x)
CELLS = (24, 4, 4)  # 2.5 mm cubes: h / d = 2.5 (4.3 mm cell diameter)
SIDES = (3, 11, 12, 13)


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
    dt: float = 2e-3,
    stabilization=False,
    kernel: str = "ball",
    filter_length: float = 0.0,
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
        drag_law="di-felice",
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
    dps, heights = [], []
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


def plots(rows: list[dict], umf: float, path: Path) -> None:
    """Pressure drop over the weight and bed height against U / U_mf, with the weight,
    the measured and Wen-Yu's U_mf, and Richardson-Zaki's bed height."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    u0 = wen_yu_umf()
    x = np.array([r["u_over_umf"] for r in rows])
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    ax[0].plot(x, [r["dp"] / r["weight"] for r in rows], "o", label="fem-dem (VANS)")
    ax[0].axhline(1.0, color="k", lw=0.8, label="buoyant weight")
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
    ap.add_argument("--n", type=int, default=1500, help="number of beads")
    ap.add_argument("--u", default="0.4,0.7,2,3", help="inflow / Wen-Yu U_mf")
    ap.add_argument("--t-end", type=float, default=0.6, help="simulated time per inflow (s)")
    ap.add_argument("--kernel", default="ball", choices=["ball", "centre", "overlap"])
    ap.add_argument("--filter", type=float, default=0.0, help="Helmholtz filter length / d")
    ap.add_argument("--out", default="output/fluidized_bed", help="folder of the outputs")
    args = ap.parse_args()
    comm = MPI.COMM_WORLD
    us = [float(v) for v in args.u.split(",")]
    if args.n < 1 or args.t_end <= 0 or min(us) <= 0:
        raise SystemExit("need --n >= 1, --t-end > 0 and --u > 0")
    out = Path(args.out)
    x0 = settled_bed(args.n)  # every run starts from the same packed bed
    kw = dict(kernel=args.kernel, filter_length=args.filter, out=out, x0=x0)
    rows = [run(u, args.n, args.t_end, comm, **kw) for u in us]
    umf = measured_umf(rows)
    fluidized = [r for r in rows if r["u_over_umf"] > 1.2]
    worst = max((abs(r["dp"] / r["weight"] - 1) for r in fluidized), default=0.0)
    if comm.rank == 0:
        print(
            f"{args.n} glass beads of {D * 1e3:g} mm in water, column {W * 1e3:g} x "
            f"{W * 1e3:g} mm; Wen-Yu U_mf = {wen_yu_umf() * 1e3:.2f} mm/s; VANS, Di Felice, "
            f"kernel {args.kernel}, filter {args.filter:g} d"
        )
        print(
            f"{'U/U_mf':>6} {'U mm/s':>7} {'dp Pa':>8} {'weight Pa':>9} {'dp/weight':>9} "
            f"{'height mm':>9} {'alpha':>6} {'RZ alpha':>8} {'s':>6}"
        )
        for r in rows:
            print(
                f"{r['u_over_umf']:6.2f} {r['U'] * 1e3:7.2f} {r['dp']:8.2f} {r['weight']:9.2f} "
                f"{r['dp'] / r['weight']:9.4f} {r['height'] * 1e3:9.2f} {r['alpha']:6.3f} "
                f"{r['alpha_rz']:8.3f} {r['seconds']:6.0f}"
            )
        u0 = wen_yu_umf()
        if np.isfinite(umf):
            eps = min(rows, key=lambda r: r["U"])["alpha"]
            print(
                f"U_mf from the packed rows' Ergun fit and the weight: {umf * 1e3:.2f} mm/s, "
                f"{umf / u0 - 1:+.1%} from Wen-Yu's {u0 * 1e3:.2f} mm/s; Ergun at the "
                f"packed bed's porosity {eps:.3f}: {ergun_umf(eps) * 1e3:.2f} mm/s"
            )
        plots(rows, umf, out / "fluidized_bed.png")
        print(f"table: {write_table(out / 'fluidized_bed.csv', rows)}")
        print(
            f"plot: {out / 'fluidized_bed.png'}; per velocity: fields_u*.xdmf (ParaView: u, "
            f"p, void_fraction), particles_u*.vtp, snapshot_u*.png in {out}"
        )
    misses = (
        [f"fluidized bed pressure drop {100 * worst:.1f} % from its weight (target 5 %)"]
        if worst > 0.05
        else []
    )
    if np.isfinite(umf) and abs(umf / wen_yu_umf() - 1) > 0.10:
        misses.append(f"U_mf {umf / wen_yu_umf() - 1:+.1%} from Wen-Yu (target 10 %)")
    report_targets(misses, comm, f"fluidized rows within {100 * worst:.1f} % of the weight")


if __name__ == "__main__":
    main()
