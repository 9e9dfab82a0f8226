"""A fixed bed of unresolved spheres (3D): pressure drop against Ergun, Re 0.1 to 100.

The Brinkman method's unresolved regime with the averaged sink (docs/method.md
section 4), or VANS (``--method vans``, section 3): a simple cubic lattice of 2 mm
spheres at porosity 0.5, ten layers deep, fills a channel whose four sides are
free-slip planes halfway between lattice rows (so the bed stands for an unbounded
one); the liquid enters uniformly at the superficial velocity U and the steady
Navier-Stokes flow through the frozen bed is solved, the drag coefficients iterated to
a fixed point with the flow (they are lagged in a time
step). The pressure drop is compared with Ergun's

    dp / L = 150 mu (1 - eps)^2 U / (eps^3 d^2) + 1.75 rho (1 - eps) U^2 / (eps^3 d)

in the bed's interior (between sections two spacings inside its ends: L = six
spacings; the target, within 5 %) and over the whole bed (sections three spacings up-
and downstream, L = ten spacings: lower, since the balls of the end layers reach out
of the bed and see a larger void fraction), for the Gidaspow closure (Ergun below
alpha = 0.8, so the comparison tests the coupling, not the closure) and the others
(their own fixed-bed resistances differ from Ergun's: docs/method.md section 4).

    tools/run python3 demos/packed_bed.py [--re 0.1,1,10,100] [--cells 1,2] [--laws ...]
        [--method brinkman|vans] [--smoothing L/d] [--shift s]

``--cells`` is the number of mesh cubes per lattice spacing (six tetrahedra each; d/h
about 0.57 per cube): every mesh is unresolved. ``--shift`` moves the lattice along the
flow by that fraction of a spacing (off the cubes). Outputs: the table on screen,
output/packed_bed.csv; the last line says whether Gidaspow's bulk met 5 % of Ergun.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from mpi4py import MPI

from fem_dem.io import write_table

D = 2e-3  # sphere diameter (m)
EPS = 0.5  # bed porosity
S = D * (np.pi / 6 / (1 - EPS)) ** (1 / 3)  # lattice spacing: (pi/6) (d/s)^3 = 1 - eps
ROWS = 4  # lattice rows across (y and z)
LAYERS = 10  # lattice layers along the flow (x)
UP, DOWN = 6, 6  # empty spacings up- and downstream of the bed
MU, RHO = 1e-3, 998.0
SIDES = (3, 11, 12, 13)  # facet tags of the four free-slip sides (WALL is 3)


def ergun(u: float, length: float = LAYERS * S) -> float:
    """Ergun's pressure drop (Pa) over ``length`` at superficial velocity ``u``."""
    a, b = 150 * MU * (1 - EPS) ** 2 / (EPS**3 * D**2), 1.75 * RHO * (1 - EPS) / (EPS**3 * D)
    return (a * u + b * u**2) * length


def lattice(shift: float = 0.0) -> np.ndarray:
    """Sphere centres (n, 3) of the bed, moved by ``shift`` spacings along the flow."""
    i, j, k = np.meshgrid(np.arange(LAYERS), np.arange(ROWS), np.arange(ROWS), indexing="ij")
    x = (UP + i.ravel() + 0.5 + shift) * S
    return np.column_stack([x, (j.ravel() + 0.5) * S, (k.ravel() + 0.5) * S])


def bed_pressure_drop(
    re: float,
    cells: int,
    law: str,
    comm,
    smoothing: float = 1.0,
    shift: float = 0.0,
    max_it=30,
    method: str = "brinkman",
) -> dict:
    """Steady flow through the bed at the superficial Reynolds number ``re`` (rho U d /
    mu) on a mesh of ``cells`` cubes per spacing: the pressure drop between the
    sections 3 spacings before and after the bed, Ergun's, and the fixed-point count."""
    from fem_dem.coupling import (
        CouplingParameters,
        HydrodynamicForces,
        ParticleProbe,
        SolidProjector,
    )
    from fem_dem.dem import ParticleState
    from fem_dem.fluid import FluidParameters, FluidSolver, Inlet, Outlet, Symmetry, VANSSolver
    from fem_dem.fluid.probes import evaluate
    from fem_dem.mesh import Tags, box, retag_walls

    U = re * MU / (RHO * D)
    L = (UP + LAYERS + DOWN) * S
    W = ROWS * S
    n = (cells * (UP + LAYERS + DOWN), cells * ROWS, cells * ROWS)
    # one tag per free-slip plane: y = 0 keeps WALL, y = W, z = 0, z = W get their own
    planes = dict(zip(SIDES[1:], ((1, W), (2, 0.0), (2, W)), strict=True))
    tm = retag_walls(box(comm, (0, 0, 0), (L, W, W), n), planes)
    bcs = {Tags.INLET: Inlet(U=U, profile="uniform"), Tags.OUTLET: Outlet()}
    bcs.update({t: Symmetry() for t in SIDES})
    solver = VANSSolver if method == "vans" else FluidSolver
    fluid = solver(tm, bcs, FluidParameters(rho=RHO, mu=MU, K=1e-8))
    x = lattice(shift)
    k = len(x)
    st = ParticleState(
        x=x, v=np.zeros((k, 3)), w=np.zeros((k, 3)), r=np.full(k, D / 2), rho=2500.0, type=0, dim=3
    )
    kind = "vans" if method == "vans" else "averaged"
    params = CouplingParameters(drag_law=law, unresolved_sink=kind, smoothing_length=smoothing * D)
    projector = SolidProjector(fluid.mesh, order=params.projection_order)
    forces = HydrodynamicForces(fluid, projector, ParticleProbe(fluid), params)
    # Initial guess: the uniform flow (the drag coefficients of the first sink see it)
    fluid.set_solution(lambda X: np.vstack([np.full(X.shape[1], U), 0 * X[0], 0 * X[0]]))
    t0 = time.perf_counter()
    # sections: a grid of points on x = const planes, a half-cell inside the sides
    g = (np.arange(8) + 0.5) / 8 * W
    yy, zz = np.meshgrid(g, g)

    def section(xs):
        pts = np.column_stack([np.full(yy.size, xs), yy.ravel(), zz.ravel()])
        return float(np.mean(evaluate(fluid.p, pts)))

    dp_prev, iterations = np.inf, 0
    while iterations < max_it:
        iterations += 1
        sink = forces.prepare(st)
        fluid.solve_steady(convection=re > 1)
        dp = section((UP - 3) * S) - section((UP + LAYERS + 3) * S)
        if abs(dp - dp_prev) <= 1e-6 * abs(dp):
            break
        dp_prev = dp
    # the bed's interior: between the sections two spacings inside its ends
    dp_bulk = section((UP + 2) * S) - section((UP + LAYERS - 2) * S)
    F, _, _ = forces.compute(st, sink)
    return dict(
        re=re,
        cells=cells,
        law=law,
        d_over_h=float(np.nanmedian(sink.d_over_h)),
        void=float(np.nanmedian(sink.void_fraction)),
        dofs=fluid.num_dofs,
        dp=dp,
        ergun=ergun(U),
        dp_bulk=dp_bulk,
        ergun_bulk=ergun(U, (LAYERS - 4) * S),
        force_x=float(F[:, 0].sum()),
        area=W * W,
        iterations=iterations,
        seconds=time.perf_counter() - t0,
    )


def main() -> int:
    from fem_dem.coupling.drag import LAWS
    from fem_dem.verdict import report_targets

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--re", default="0.1,1,10,100", help="superficial Reynolds numbers")
    ap.add_argument("--cells", default="1,2", help="mesh cubes per lattice spacing")
    ap.add_argument("--laws", default="gidaspow,beetstra,koch-hill,di-felice")
    ap.add_argument("--smoothing", type=float, default=1.0, help="ball radius / d")
    ap.add_argument("--shift", type=float, default=0.0, help="lattice shift along x / spacing")
    ap.add_argument("--method", default="brinkman", choices=["brinkman", "vans"])
    args = ap.parse_args()
    comm = MPI.COMM_WORLD
    res = [float(v) for v in args.re.split(",")]
    cells = [int(v) for v in args.cells.split(",")]
    laws = args.laws.split(",")
    unknown = [x for x in laws if x not in LAWS]
    if unknown or min(res) <= 0 or min(cells) < 1:
        raise SystemExit(f"bad --laws {unknown} (choose from {sorted(LAWS)}), --re or --cells")
    rows = [
        bed_pressure_drop(r, c, law, comm, args.smoothing, args.shift, method=args.method)
        for law in laws
        for c in cells
        for r in res
    ]
    if comm.rank == 0:
        print(
            f"{len(lattice())} spheres of {D * 1e3:g} mm, porosity {EPS}, bed {LAYERS} layers "
            f"({LAYERS * S * 1e3:.1f} mm), free-slip sides"
        )
        print(
            f"{'law':>10} {'cubes':>5} {'d/h':>5} {'Re':>6} {'void':>6} {'dofs':>7} "
            f"{'bulk/Ergun':>10} {'bed dp Pa':>10} {'bed/Ergun':>9} {'dpA/F':>8} {'it':>3} "
            f"{'s':>6}"
        )
        for r in rows:
            print(
                f"{r['law']:>10} {r['cells']:5d} {r['d_over_h']:5.2f} {r['re']:6g} "
                f"{r['void']:6.3f} {r['dofs']:7d} {r['dp_bulk'] / r['ergun_bulk']:10.4f} "
                f"{r['dp']:10.4g} {r['dp'] / r['ergun']:9.4f} "
                f"{r['dp'] * r['area'] / r['force_x']:8.5f} "
                f"{r['iterations']:3d} {r['seconds']:6.1f}"
            )
        out = write_table("output/packed_bed.csv", rows)
        print(f"table: {out}")
    gid = [r["dp_bulk"] / r["ergun_bulk"] - 1 for r in rows if r["law"] == "gidaspow"]
    worst = max(map(abs, gid), default=0.0)
    misses = [f"Gidaspow bed {100 * worst:.1f} % from Ergun (target 5 %)"] if worst > 0.05 else []
    report_targets(misses, comm, f"Gidaspow within {100 * worst:.1f} % of Ergun" if gid else "")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
