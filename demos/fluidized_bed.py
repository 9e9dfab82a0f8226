"""A liquid-fluidized bed in VANS (3D): pressure drop and bed height against the inflow.

Glass beads (d = 1 mm, 2500 kg/m^3) in water fill the bottom of a square column; the
water enters uniformly through the bottom (x = 0, gravity along -x; the four sides are
free-slip planes, so the walls hold no weight). For each superficial velocity U the
coupled VANS CFD-DEM runs (soft Hertz-Mindlin contacts with sub-steps, Di Felice drag
at the particles' ball void fraction) until the bed is steady, then the pressure drop
across the column and the bed height are averaged over the last part of the run.

- Above minimum fluidization the bed hangs in the liquid, so the pressure drop is its
  buoyant weight per unit area, ``N (rho_p - rho_f) V g / A`` (target: within 5 %).
- Below it the bed is packed and the pressure drop follows Ergun at its porosity.
- The minimum fluidization velocity of Wen & Yu (1966), ``Re_mf = sqrt(33.7^2 + 0.0408
  Ar) - 33.7``, and the bed's expansion against Richardson-Zaki, ``U / U_t =
  alpha^n`` (n from Garside & Al-Dibouni), are printed beside the measurement.

    tools/run python3 demos/fluidized_bed.py [--n 1500] [--u 0.5,2,3] [--t-end 0.6]

``--u`` is in units of the Wen-Yu minimum fluidization velocity (7.98 mm/s); about 6
minutes per velocity on one core. The water enters at the superficial velocity U (the
VANS inlet divides it by the void fraction there). Outputs: the table on screen,
output/fluidized_bed.csv; the last line says whether the fluidized rows met 5 %.
"""

from __future__ import annotations

import argparse
import time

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


def run(
    u_over_umf: float,
    n: int,
    t_end: float,
    comm,
    dt: float = 2e-3,
    stabilization=False,
    kernel: str = "ball",
    filter_length: float = 0.0,
) -> dict:
    from fem_dem.coupling import CouplingParameters, Simulation
    from fem_dem.dem import DEM, Material, ParticleState, rayleigh_time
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
    x = initial_bed(n)
    st = ParticleState(
        x=x, v=np.zeros_like(x), w=np.zeros_like(x), r=np.full(n, D / 2), rho=RHO_P, type=0, dim=3
    )
    mat = Material(E=1e7, nu=0.25, restitution=0.5, friction=0.3)
    n_sub = int(np.ceil(dt / (0.2 * rayleigh_time(D / 2, RHO_P, mat))))
    dem = DEM(st, [mat], gravity=(-G, 0, 0), dt=dt / n_sub, contact="soft")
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
    while sim.t < t_end - 1e-9:
        sim.step()
        if sim.t >= 0.6 * t_end:  # the last 40 %: the bed is steady
            # from the distributor (the inlet) to above the bed: the whole bed's drag
            dps.append(section(0.0) - section(H - 0.5 * D))
            heights.append(float(np.percentile(st.x[:, 0], 95)) + D / 2)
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


def main() -> None:
    from fem_dem.verdict import report_targets

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=1500, help="number of beads")
    ap.add_argument("--u", default="0.5,2,3", help="inflow / Wen-Yu U_mf")
    ap.add_argument("--t-end", type=float, default=0.6, help="simulated time per inflow (s)")
    ap.add_argument("--kernel", default="ball", choices=["ball", "centre", "overlap"])
    ap.add_argument("--filter", type=float, default=0.0, help="Helmholtz filter length / d")
    args = ap.parse_args()
    comm = MPI.COMM_WORLD
    us = [float(v) for v in args.u.split(",")]
    if args.n < 1 or args.t_end <= 0 or min(us) <= 0:
        raise SystemExit("need --n >= 1, --t-end > 0 and --u > 0")
    rows = [
        run(u, args.n, args.t_end, comm, kernel=args.kernel, filter_length=args.filter) for u in us
    ]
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
        print(f"table: {write_table('output/fluidized_bed.csv', rows)}")
    misses = (
        [f"fluidized bed pressure drop {100 * worst:.1f} % from its weight (target 5 %)"]
        if worst > 0.05
        else []
    )
    report_targets(misses, comm, f"fluidized rows within {100 * worst:.1f} % of the weight")


if __name__ == "__main__":
    main()
