"""A fixed bed of unresolved spheres (3D): pressure drop against Ergun, Re 0.1 to 100.

The Brinkman method's unresolved regime with the averaged sink (docs/method.md
section 4), or VANS (``--method vans``, section 3). Two beds fill a channel whose four
sides are free-slip planes (so the bed stands for an unbounded one):

- ``--bed lattice``: a simple cubic lattice of 2 mm spheres at porosity 0.5, ten layers
  deep, the sides halfway between lattice rows;
- ``--bed random``: a random packing, 3648 spheres cut out of the interior of the
  settled 100,000-sphere bed of ``demos/beds`` (12 d wide, 18 d deep; porosity 0.406,
  measured by sampling), the spheres cut by the box's faces counted with their part
  inside (``--kernel overlap``).

The liquid enters uniformly at the superficial velocity U and the steady Navier-Stokes
flow through the frozen bed is solved, the drag coefficients iterated to a fixed point
with the flow (they are lagged in a time step). The pressure drop is compared with
Ergun's

    dp / L = 150 mu (1 - eps)^2 U / (eps^3 d^2) + 1.75 rho (1 - eps) U^2 / (eps^3 d)

in the bed's interior (lattice: between sections two spacings inside its ends; random:
3 d inside; the target, within 5 %) and over the whole bed (lower: the end layers'
spreading reaches out of the bed), for the Gidaspow closure (Ergun below alpha = 0.8,
so the comparison tests the coupling, not the closure) and the others (their own
fixed-bed resistances differ from Ergun's: docs/method.md section 4).

    tools/run python3 demos/packed_bed.py [--bed lattice|random] [--re 0.1,1,10,100]
        [--cells 1,2] [--laws ...] [--method brinkman|vans] [--kernel ball|centre|overlap]
        [--smoothing L/d] [--filter Ls/d] [--shift s]

``--cells`` is the number of mesh cubes per lattice spacing (random bed: per 1.2 d; six
tetrahedra each): every mesh is unresolved. ``--kernel`` is how a particle is spread
over the cells (``CouplingParameters.void_fraction_kernel``), ``--shift`` moves the
lattice along the flow by that fraction of a spacing (off the cubes). Outputs: the
table on screen, output/packed_bed.csv; the last line says whether Gidaspow's bulk met
5 % of Ergun.
"""

from __future__ import annotations

import argparse
import dataclasses
import gzip
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from mpi4py import MPI

from fem_dem.io import write_table

D = 2e-3  # sphere diameter (m)
EPS = 0.5  # porosity of the lattice bed
S = D * (np.pi / 6 / (1 - EPS)) ** (1 / 3)  # lattice spacing: (pi/6) (d/s)^3 = 1 - eps
ROWS = 4  # lattice rows across (y and z)
LAYERS = 10  # lattice layers along the flow (x)
UP, DOWN = 6, 6  # empty spacings up- and downstream of the bed
MU, RHO = 1e-3, 998.0
SIDES = (3, 11, 12, 13)  # facet tags of the four free-slip sides (WALL is 3)
BEDS = Path(__file__).resolve().parent / "beds"
# the random bed: a box cut out of the interior of the settled 100,000-sphere bed
# (demos/beds/bed1e5.data.gz, 2 mm spheres poured along -z into a 120 x 120 mm box,
# about 49 mm deep), 12 d wide and 18 d deep, 20 d from the walls of the box it was
# poured in and 2.5 d above its floor; the liquid flows along its z
RANDOM_BOX = ((40e-3, 64e-3), (40e-3, 64e-3), (5e-3, 41e-3))
RANDOM_H = 2.4e-3  # the random bed's mesh cube at --cells 1 (1.2 d)


@dataclass
class Bed:
    """A frozen bed across a channel of square section W x W (free-slip sides): the
    sphere centres (mesh coordinates, flow along x), the bed from x0 to x0 + length,
    the mesh cubes (nx, n_across), the sections of the interior pressure drop and of
    the whole bed's, and the porosity Ergun is given."""

    name: str
    centres: np.ndarray
    width: float
    x0: float
    length: float
    total: float
    cubes: tuple[int, int]
    interior: tuple[float, float]
    whole: tuple[float, float]
    porosity: float


def lattice_bed(cells: int = 1, shift: float = 0.0) -> Bed:
    """The simple cubic lattice (porosity 0.5), moved by ``shift`` spacings along the
    flow, on ``cells`` mesh cubes per spacing; the interior two spacings inside its
    ends, the whole bed three spacings outside them."""
    i, j, k = np.meshgrid(np.arange(LAYERS), np.arange(ROWS), np.arange(ROWS), indexing="ij")
    x = (UP + i.ravel() + 0.5 + shift) * S
    c = np.column_stack([x, (j.ravel() + 0.5) * S, (k.ravel() + 0.5) * S])
    x0, L = UP * S, LAYERS * S
    return Bed(
        "lattice",
        c,
        ROWS * S,
        x0,
        L,
        (UP + LAYERS + DOWN) * S,
        (cells * (UP + LAYERS + DOWN), cells * ROWS),
        (x0 + 2 * S, x0 + L - 2 * S),
        (x0 - 3 * S, x0 + L + 3 * S),
        EPS,
    )


def random_bed(cells: int = 1) -> Bed:
    """The random packing: every sphere of the settled bed that reaches into
    ``RANDOM_BOX`` (those cut by the box's faces count with their part inside), the box's
    z along the flow, 5 d of liquid before and after it, on mesh cubes of ``RANDOM_H /
    cells``. Its porosity is measured between the interior sections (3 d inside the
    bed's ends) by sampling a grid of 4 million points, independently of the coupling."""
    from scipy.spatial import cKDTree

    with gzip.open(BEDS / "bed1e5.data.gz", "rt") as f:
        lines = f.read().splitlines()
    start = next(i for i, ln in enumerate(lines) if ln.strip() == "Atoms") + 1
    a = np.array([ln.split() for ln in lines[start:] if ln.strip()], dtype=float)
    if not np.allclose(a[:, 2], D):
        raise ValueError("bed1e5.data.gz: the spheres are not all of diameter D")
    xyz = a[:, 4:7]
    lo = np.array([b[0] for b in RANDOM_BOX])
    hi = np.array([b[1] for b in RANDOM_BOX])
    gap = np.linalg.norm(np.maximum(np.maximum(lo - xyz, xyz - hi), 0.0), axis=1)
    xyz = xyz[gap < D / 2] - lo
    up = 5 * D
    W, L = hi[0] - lo[0], hi[2] - lo[2]
    centres = np.column_stack([xyz[:, 2] + up, xyz[:, 0], xyz[:, 1]])
    total = up + L + up
    interior = (up + 3 * D, up + L - 3 * D)
    # the porosity of the interior slab, by sampling (a regular grid, 4e6 points)
    m = 160
    g = (np.arange(m) + 0.5) / m
    gx = interior[0] + g * (interior[1] - interior[0])
    X, Y, Z = np.meshgrid(gx, g * W, g * W, indexing="ij")
    dist, _ = cKDTree(centres).query(np.column_stack([X.ravel(), Y.ravel(), Z.ravel()]))
    eps = float(np.mean(dist > D / 2))
    bed = Bed(
        "random", centres, W, up, L, total, (0, 0), interior, (up - 2 * D, up + L + 2 * D), eps
    )
    return dataclasses.replace(bed, cubes=random_bed_cubes(bed, cells))


def random_bed_cubes(bed: Bed, cells: int) -> tuple[int, int]:
    """The random bed's mesh cubes (along, across) at ``cells`` cubes per RANDOM_H."""
    h = RANDOM_H / cells
    return round(bed.total / h), round(bed.width / h)


def ergun(u: float, length: float, eps: float) -> float:
    """Ergun's pressure drop (Pa) over ``length`` at superficial velocity ``u``."""
    from fem_dem.coupling.drag import ergun_coefficients

    a, b = ergun_coefficients(eps, D, MU, RHO)
    return (a * u + b * u**2) * length


def bed_pressure_drop(
    re: float,
    bed: Bed,
    law: str,
    comm,
    smoothing: float = 1.0,
    max_it=30,
    method: str = "brinkman",
    kernel: str = "ball",
    filter_length: float = 0.0,
    vans_model: str = "A",
    scheme: str = "newton",
) -> dict:
    """Steady flow through the ``bed`` at the superficial Reynolds number ``re`` (rho U
    d / mu): the pressure drop between its whole-bed sections and between its interior
    ones, Ergun's over the same lengths, the particles' force and the fixed-point
    count. ``smoothing`` and ``filter_length`` are in units of d. ``scheme``:
    ``"newton"`` (the steady solve, the drag coefficients by fixed point) or a
    transient scheme (``"coupled"``, ``"projection"``) stepped until the pressure drop
    changes by less than 1e-6 of itself per step (the step count in ``iterations``)."""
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
    W = bed.width
    nx, ny = bed.cubes
    # one tag per free-slip plane: y = 0 keeps WALL, y = W, z = 0, z = W get their own
    planes = dict(zip(SIDES[1:], ((1, W), (2, 0.0), (2, W)), strict=True))
    tm = retag_walls(box(comm, (0, 0, 0), (bed.total, W, W), (nx, ny, ny)), planes)
    bcs = {Tags.INLET: Inlet(U=U, profile="uniform"), Tags.OUTLET: Outlet()}
    bcs.update({t: Symmetry() for t in SIDES})
    extra = {"model": vans_model} if method == "vans" else {}
    solver = VANSSolver if method == "vans" else FluidSolver
    transient = "coupled" if scheme == "newton" else scheme
    fluid = solver(tm, bcs, FluidParameters(rho=RHO, mu=MU, K=1e-8, scheme=transient), **extra)
    x = bed.centres
    k = len(x)
    st = ParticleState(
        x=x, v=np.zeros((k, 3)), w=np.zeros((k, 3)), r=np.full(k, D / 2), rho=2500.0, type=0, dim=3
    )
    params = CouplingParameters(
        drag_law=law,
        unresolved_sink="vans" if method == "vans" else "averaged",
        smoothing_length=smoothing * D if kernel == "ball" else 0.0,
        void_fraction_kernel=kernel,
        void_fraction_filter=filter_length * D,
    )
    projector = SolidProjector(fluid.mesh, order=params.projection_order)
    forces = HydrodynamicForces(fluid, projector, ParticleProbe(fluid), params)
    # Initial guess: the uniform flow (the drag coefficients of the first sink see it)
    fluid.set_solution(lambda X: np.vstack([np.full(X.shape[1], U), 0 * X[0], 0 * X[0]]))
    t0 = time.perf_counter()
    # sections: a grid of points on x = const planes, a half-cell inside the sides
    g = (np.arange(12) + 0.5) / 12 * W
    yy, zz = np.meshgrid(g, g)

    def section(xs):
        pts = np.column_stack([np.full(yy.size, xs), yy.ravel(), zz.ravel()])
        return float(np.mean(evaluate(fluid.p, pts)))

    dp_prev, iterations = np.inf, 0
    if scheme != "newton":  # the transient scheme's steps to its steady state
        dt = min(bed.total / nx / U, RHO * (bed.total / nx) ** 2 / MU)  # CFL 1, or viscous 1
        while iterations < max_it:
            iterations += 1
            sink = forces.prepare(st)
            fluid.step(dt)
            dp = section(bed.whole[0]) - section(bed.whole[1])
            if abs(dp - dp_prev) <= 1e-6 * abs(dp):
                break
            dp_prev = dp
    elif re > 20:  # Newton needs a start near the steady flow: march there in time first
        steps = 40
        dt = 2 * bed.total / U / steps  # two flow-through times
        for _ in range(steps):
            forces.prepare(st)
            fluid.step(dt)
    while scheme == "newton" and iterations < max_it:
        iterations += 1
        sink = forces.prepare(st)
        if iterations == 1 and 1 < re <= 20:  # from Stokes: Newton's basin is larger
            fluid.solve_steady(convection=False)
        fluid.solve_steady(convection=re > 1)
        dp = section(bed.whole[0]) - section(bed.whole[1])
        if abs(dp - dp_prev) <= 1e-6 * abs(dp):
            break
        dp_prev = dp
    dp_bulk = section(bed.interior[0]) - section(bed.interior[1])
    F, _, _ = forces.compute(st, sink)
    return dict(
        bed=bed.name,
        re=re,
        cells=nx,
        law=law,
        kernel=kernel,
        filter=filter_length,
        model=vans_model if method == "vans" else "",
        d_over_h=float(np.nanmedian(sink.d_over_h)),
        porosity=bed.porosity,
        void=float(np.nanmedian(sink.void_fraction)),
        dofs=fluid.num_dofs,
        dp=dp,
        ergun=ergun(U, bed.length, bed.porosity),
        dp_bulk=dp_bulk,
        ergun_bulk=ergun(U, bed.interior[1] - bed.interior[0], bed.porosity),
        force_x=float(F[:, 0].sum()),
        area=W * W,
        iterations=iterations,
        seconds=time.perf_counter() - t0,
    )


def main() -> int:
    from fem_dem.coupling.drag import LAWS
    from fem_dem.coupling.parameters import KERNELS
    from fem_dem.verdict import report_targets

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--bed", default="lattice", choices=["lattice", "random"])
    ap.add_argument("--re", default="0.1,1,10,100", help="superficial Reynolds numbers")
    ap.add_argument(
        "--cells", default="1,2", help="mesh cubes per lattice spacing (random bed: per 1.2 d)"
    )
    ap.add_argument("--laws", default="gidaspow,beetstra,koch-hill,di-felice")
    ap.add_argument("--kernel", default="ball", choices=KERNELS, help="void_fraction_kernel")
    ap.add_argument("--smoothing", type=float, default=1.0, help="ball radius / d")
    ap.add_argument("--filter", type=float, default=0.0, help="vans: Helmholtz filter length / d")
    ap.add_argument("--shift", type=float, default=0.0, help="lattice shift along x / spacing")
    ap.add_argument("--method", default="brinkman", choices=["brinkman", "vans"])
    ap.add_argument("--model", default="A", choices=["A", "B"], help="vans: model A or B")
    args = ap.parse_args()
    comm = MPI.COMM_WORLD
    res = [float(v) for v in args.re.split(",")]
    cells = [int(v) for v in args.cells.split(",")]
    laws = args.laws.split(",")
    unknown = [x for x in laws if x not in LAWS]
    if unknown or min(res) <= 0 or min(cells) < 1:
        raise SystemExit(f"bad --laws {unknown} (choose from {sorted(LAWS)}), --re or --cells")
    if args.filter and args.method != "vans":
        raise SystemExit("--filter filters the VANS void fraction: it needs --method vans")
    if args.bed == "random" and args.kernel != "overlap":
        raise SystemExit(
            "--bed random is cut out of a larger bed: 535 of its spheres lie partly outside "
            "the box, and only --kernel overlap counts them with their part inside (the "
            "ball would put their whole volume in, the centre drop them): use --kernel overlap"
        )
    if args.bed == "lattice":
        beds = {c: lattice_bed(c, args.shift) for c in cells}
    else:  # one read and one porosity sampling of the packing, a mesh per cells value
        one = random_bed(1)
        beds = {c: dataclasses.replace(one, cubes=random_bed_cubes(one, c)) for c in cells}
    kw = dict(
        method=args.method, kernel=args.kernel, filter_length=args.filter, vans_model=args.model
    )
    rows = [
        bed_pressure_drop(r, beds[c], law, comm, args.smoothing, **kw)
        for law in laws
        for c in cells
        for r in res
    ]
    if comm.rank == 0:
        b = beds[cells[0]]
        print(
            f"{args.bed} bed: {len(b.centres)} spheres of {D * 1e3:g} mm, porosity "
            f"{b.porosity:.4f}, {b.length * 1e3:.1f} mm deep, {b.width * 1e3:.1f} mm wide, "
            f"free-slip sides; {args.method}"
            f"{' model ' + args.model if args.method == 'vans' else ''}, kernel {args.kernel}"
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
