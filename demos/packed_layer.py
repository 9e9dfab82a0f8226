"""A packed layer of disks, resolved or not: its pressure drop against the mesh size.

The filter deposit is a packed bed: whether its particles are resolved (d/h above the
resolved ratio, penalized) or not (a dense closure at their void fraction), the layer
should resist the flow alike (docs/method.md section 4). This study builds one layer of
2 mm disks, settled by the DEM against a wall at x = 20 mm across a 20 mm channel,
freezes it, and for meshes from d/h = 0.5 to 8 solves the steady Stokes-Brinkman flow
through it at a slow uniform inflow (free slip on the sides, so the empty channel has no
pressure drop). It prints the layer's pressure drop for each closure on the unresolved
meshes (d/h <= 2) against the finest, resolved mesh.

    tools/run python3 demos/packed_layer.py [--ratios 0.5,1,2,4,8] [--laws ...]
        [--sink averaged|drag] [--smoothing 2]

By default the unresolved particles use the averaged sink with a ball of radius 2 d;
``--sink drag --smoothing 0`` gives point forces, whose resistance saturates. The
particles' permeability K in 2D is Kozeny-Carman's for the 3D random packing of the same
beads (porosity 0.4: 3.95e-9 m^2), as in the filter case (docs/method.md section 7).
Target: with Gidaspow (Ergun), every unresolved mesh with d/h >= 1 within 10 % of the
finest resolved one (the last line, and the exit code, say whether it is met).
Outputs: the table on screen, output/packed_layer.csv.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from mpi4py import MPI

from fem_dem.io import write_table

D = 2e-3  # bead diameter (m)
L, H = 0.030, 0.020  # channel (m)
X_WALL = 0.020  # the layer rests against x = X_WALL
U = 1e-4  # inflow (m/s): particle Reynolds number 0.2
MU, RHO = 1e-3, 998.0
EPS_3D = 0.4
K_KC = D**2 * EPS_3D**3 / (180 * (1 - EPS_3D) ** 2)
TOP = 5  # facet tag of the channel's top side


def settled_layer(n: int = 40, seed: int = 3):
    """n disks poured towards the wall x = X_WALL by the DEM (non-smooth, no fluid) and
    let settle: positions (n, 3) of a random packed layer."""
    from fem_dem.dem import DEM, Material, ParticleState

    rng = np.random.default_rng(seed)
    x = np.zeros((n, 3))
    cols = int(H // (1.1 * D))
    for k in range(n):  # a loose grid upstream, jittered
        i, j = divmod(k, cols)
        x[k, 0] = X_WALL - 0.6 * D - 1.15 * D * i
        x[k, 1] = (j + 0.5) * H / cols + rng.uniform(-0.05, 0.05) * D
    st = ParticleState(
        x=x, v=np.zeros((n, 3)), w=np.zeros((n, 3)), r=np.full(n, D / 2), rho=2500.0, type=0, dim=2
    )
    dem = DEM(st, [Material(friction=0.0)], gravity=(9.81, 0, 0), dt=2e-3, contact="nonsmooth")
    dem.add_box((X_WALL - 0.05, 0.0), (X_WALL, H))
    for _ in range(400):
        dem.step()
        st.v *= 0.98  # a little damping so that the layer comes to rest
    return st.x.copy()


def layer_pressure_drop(
    ratio: float, law: str, x_p: np.ndarray, comm, smoothing=0.0, sink="drag"
) -> dict:
    """Steady Stokes-Brinkman flow through the frozen layer on a mesh of cell diameter
    D / ratio: the pressure drop between x = 5 mm and x = 28 mm."""
    from fem_dem.coupling import (
        CouplingParameters,
        HydrodynamicForces,
        ParticleProbe,
        SolidProjector,
    )
    from fem_dem.dem import ParticleState
    from fem_dem.fluid import FluidParameters, FluidSolver, Inlet, Outlet, Symmetry
    from fem_dem.fluid.probes import cross_section_mean
    from fem_dem.mesh import Tags, rectangle, retag_walls

    leg = D / ratio / np.sqrt(2)  # right triangles: the cell diameter is the hypotenuse
    n = (max(1, round(L / leg)), max(1, round(H / leg)))
    # the top side gets a tag of its own: each free-slip side is one plane
    tm = retag_walls(rectangle(comm, (0, 0), (L, H), n), {TOP: (1, H)})
    bcs = {
        Tags.INLET: Inlet(U=U, profile="uniform"),
        Tags.WALL: Symmetry(),
        TOP: Symmetry(),
        Tags.OUTLET: Outlet(),
    }
    fluid = FluidSolver(tm, bcs, FluidParameters(rho=RHO, mu=MU, K=K_KC))
    k = len(x_p)
    st = ParticleState(
        x=x_p,
        v=np.zeros((k, 3)),
        w=np.zeros((k, 3)),
        r=np.full(k, D / 2),
        rho=2500.0,
        type=0,
        dim=2,
    )
    forces = HydrodynamicForces(
        fluid,
        SolidProjector(fluid.mesh),
        ParticleProbe(fluid),
        CouplingParameters(drag_law=law, smoothing_length=smoothing, unresolved_sink=sink),
    )
    t0 = time.perf_counter()
    sink = forces.prepare(st)
    fluid.solve_steady(convection=False)
    p = fluid.p
    dp = cross_section_mean(p, 0.005, 0.0, H) - cross_section_mean(p, 0.028, 0.0, H)
    F, _, _ = forces.compute(st, sink)
    return dict(
        ratio=float(np.nanmedian(sink.d_over_h)),
        resolved=float(sink.resolved.mean()),
        void=float(np.nanmedian(sink.void_fraction)),
        dofs=fluid.num_dofs,
        dp=float(dp),
        force_x=float(F[:, 0].sum()),  # on the particles, per unit depth (N/m)
        seconds=time.perf_counter() - t0,
    )


def main() -> None:
    from fem_dem.coupling.drag import LAWS
    from fem_dem.verdict import report_targets

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--ratios", default="0.5,1,1.5,2,3,4,6,8", help="d/h of the meshes")
    ap.add_argument("--laws", default="schiller-naumann,beetstra,koch-hill,gidaspow,di-felice")
    ap.add_argument("--smoothing", type=float, default=2.0, help="smoothing length / d")
    ap.add_argument(
        "--sink", default="averaged", choices=["drag", "averaged"], help="unresolved sink"
    )
    args = ap.parse_args()
    comm = MPI.COMM_WORLD
    ratios = sorted(float(r) for r in args.ratios.split(","))
    laws = args.laws.split(",")
    unknown = [x for x in laws if x not in LAWS]
    if unknown or not ratios or min(ratios) <= 0:
        raise SystemExit(f"bad --laws {unknown} (choose from {sorted(LAWS)}) or --ratios")
    x_p = comm.bcast(settled_layer() if comm.rank == 0 else None)
    area = len(x_p) * np.pi * D**2 / 4
    thick = x_p[:, 0].max() - x_p[:, 0].min() + D
    phi2 = area / (thick * H)
    if comm.rank == 0:
        print(
            f"{len(x_p)} disks of {D * 1e3:g} mm, layer {thick * 1e3:.1f} mm thick, area "
            f"fraction {phi2:.3f}; K = {K_KC:.3g} m^2; U = {U:g} m/s (Stokes)"
        )
    rows = []
    for r in ratios:
        for law in laws if r <= 2 else laws[:1]:  # resolved meshes do not use the law
            unres = r <= 2
            row = layer_pressure_drop(
                r,
                law,
                x_p,
                comm,
                args.smoothing * D if unres else 0.0,
                args.sink if unres else "drag",
            )
            row["law"] = law if r <= 2 else "(resolved)"
            rows.append(row)
    ref = rows[-1]["dp"]
    if comm.rank == 0:
        print(
            f"{'d/h':>5} {'law':>17} {'resolved':>8} {'void':>6} {'dofs':>8} {'dp Pa':>10} "
            f"{'dp/finest':>9} {'s':>6}"
        )
        for row in rows:
            print(
                f"{row['ratio']:5.2f} {row['law']:>17} {row['resolved']:8.2f} {row['void']:6.3f} "
                f"{row['dofs']:8d} {row['dp']:10.4f} {row['dp'] / ref:9.3f} {row['seconds']:6.1f}"
            )
        out = write_table("output/packed_layer.csv", rows)
        unres = [row["dp"] / ref for row in rows if row["resolved"] == 0]
        span = f"{min(unres):.3f}-{max(unres):.3f}" if unres else "none"
        print(
            f"finest mesh (d/h = {ratios[-1]:g}): dp = {ref:.4f} Pa; unresolved meshes at "
            f"{span} of it; {out}"
        )
    gid = [
        row["dp"] / ref - 1
        for row in rows
        if row["law"] == "gidaspow" and row["resolved"] == 0 and row["ratio"] >= 0.9
    ]
    worst = max(map(abs, gid), default=0.0)
    misses = (
        [f"Gidaspow layer {100 * worst:.1f} % from the resolved one at d/h >= 1 (target 10 %)"]
        if worst > 0.1
        else []
    )
    summary = f"Gidaspow within {100 * worst:.1f} % of the resolved layer at d/h >= 1"
    report_targets(misses, comm, summary if gid else "")


if __name__ == "__main__":
    main()
