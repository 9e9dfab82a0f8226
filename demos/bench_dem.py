"""DEM benchmark: fem-dem against LIGGGHTS 3.8 on settled beds of 1e4 and 1e5 spheres.

The beds of demos/beds (2 mm glass-like spheres, rho = 2500 kg/m^3, settled in an
open box) are run at rest with Hertz-Mindlin contacts (E = 5e6 Pa, nu = 0.3, e = 0.5,
mu_f = 0.4), dt = 1e-5 s, skin 0.4 mm, gravity -z, walls x = 0, Lx, y = 0, Ly, z = 0:
the time per step is then dominated by the contacts. For each size it prints
particle-steps per second on one core with the split (neighbour search, contacts,
integration; numba compilation excluded and reported apart), then runs the same bed,
parameters, skin, dt and starting positions with Debian's LIGGGHTS (one process), and
prints both, their ratio, and for each the packing fraction (centres in the central
box, away from walls and the free surface) and mean coordination number at the end.
With ``--engines numba,lammps`` (or ``lammps`` alone) the same bed is also run by
fem-dem's LAMMPS engine (``fem_dem.dem.lammps_engine``, the numba engine's contact law
mapped onto LAMMPS's ``pair granular``), on the ranks the script runs on.

    tools/run python3 demos/bench_dem.py [--beds DIR] [--steps-1e4 N] [--steps-1e5 N]
        [--engines numba,lammps,liggghts]
    tools/run mpirun -n 2 python3 demos/bench_dem.py --engines numba,lammps

The last line of each size reads
``dem-bench N=<n> fem-dem=<x> liggghts=<y> ratio=<x/y>`` (particle-steps per second),
and with the LAMMPS engine ``dem-scale N=<n> engine=<name> ranks=<r> s_per_step=<x>
rss_mb_per_rank=<y>`` per engine (the numba engine replicated on every rank, LAMMPS
decomposed).

Targets (``check``): for each bed, fem-dem's packing fraction and coordination number
within 2 % of LIGGGHTS's, and the LAMMPS engine's within 5e-4 (relative) of the numba
engine's (``ENGINE_TOLERANCE``; the numba engine runs with LIGGGHTS's torque lever arms,
``contact_point=False``, the LAMMPS engine with ``r - delta/2``: O(delta/d) apart in the
torques); the speed ratio is a figure, not a target. The last line is "all targets met"
(exit 0) or "FAILED: ..." on stderr (exit 1).
"""

from __future__ import annotations

import argparse
import gzip
import os
import re
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from fem_dem.dem import DEM, Material, ParticleState
from fem_dem.verdict import report_targets

MAT = Material(E=5e6, nu=0.3, restitution=0.5, friction=0.4)
DT, SKIN, G = 1e-5, 0.4e-3, 9.81
TOLERANCE = 0.02  # packing fraction and coordination within 2 % of LIGGGHTS's
ENGINE_TOLERANCE = 5e-4  # the LAMMPS engine's against the numba engine's (relative)


def check(results: list[tuple[int, dict, dict]], engines=()) -> list[str]:
    """The targets missed by ``[(N, fem-dem result, LIGGGHTS result), ...]`` (dicts with
    "phi" and "Z"; None where not run) and ``[(N, numba result, LAMMPS engine result)]``;
    an empty list if all are met."""
    misses = []
    for rows, ref, tol in (
        (results, "LIGGGHTS", TOLERANCE),
        (engines, "the numba engine", ENGINE_TOLERANCE),
    ):
        for n, f, lg in rows:
            if f is None or lg is None:
                continue
            for key, name in (("phi", "packing fraction"), ("Z", "coordination")):
                dev = f[key] / lg[key] - 1 if ref == "LIGGGHTS" else lg[key] / f[key] - 1
                if not abs(dev) <= tol:  # (a NaN misses too)
                    a, b = (f[key], lg[key]) if ref == "LIGGGHTS" else (lg[key], f[key])
                    misses.append(
                        f"N={n}: {name} {a:.4f} vs {ref} {b:.4f} "
                        f"({dev * 100:+.3f} %, beyond {tol * 100:g} %)"
                    )
    return misses


def rss_mb() -> float:
    """This process's resident memory now (MB)."""
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e6


def read_bed(path: Path):
    """LAMMPS/LIGGGHTS granular data file -> (ids, diameters, densities, x (N, 3), box)."""
    with gzip.open(path, "rt") if path.suffix == ".gz" else open(path) as f:
        text = f.read()
    head, atoms = text.split("Atoms", 1)
    box = np.array(
        [
            [float(v) for v in re.search(rf"(\S+)\s+(\S+)\s+{a}lo {a}hi", head).groups()]
            for a in "xyz"
        ]
    )
    rows = np.array(
        [line.split() for line in atoms.strip().splitlines() if line.strip()], dtype=float
    )
    return rows[:, 0].astype(int), rows[:, 2], rows[:, 3], rows[:, 4:7], box


def packing_fraction(x, r, box):
    """Solid fraction from the centres in the central box (20 % margin from the side walls,
    from the floor and from the highest centre)."""
    top = x[:, 2].max()
    lo = np.array([box[0, 0], box[1, 0], 0.0]) + 0.2 * np.array(
        [box[0, 1] - box[0, 0], box[1, 1] - box[1, 0], top]
    )
    hi = np.array([box[0, 1], box[1, 1], top]) - 0.2 * np.array(
        [box[0, 1] - box[0, 0], box[1, 1] - box[1, 0], top]
    )
    inside = np.all((x >= lo) & (x <= hi), axis=1)
    return float(np.sum(4 / 3 * np.pi * r[inside] ** 3) / np.prod(hi - lo))


def coordination(x, r):
    """Mean number of touching neighbours per particle (particle-particle contacts)."""
    from fem_dem.dem.neighbors import build_pairs

    pi, pj, _ = build_pairs(np.ascontiguousarray(x), r, 0.0, 3)
    d = np.linalg.norm(x[pj] - x[pi], axis=1)
    return 2.0 * np.count_nonzero(d < r[pi] + r[pj]) / len(r)


def run_fem_dem(path: Path, steps: int, engine: str = "numba"):
    ids, dia, rho, x, box = read_bed(path)
    state = ParticleState(x=x, v=np.zeros_like(x), w=np.zeros_like(x), r=0.5 * dia, rho=rho, type=0)
    mem0 = rss_mb()
    t0 = time.perf_counter()
    if engine == "lammps":  # its lever arms are r - delta/2 (contact_point=True)
        from fem_dem.dem.lammps_engine import LammpsDEM

        dem = LammpsDEM(state, [MAT], gravity=(0, 0, -G), dt=DT, skin=SKIN, box=box.T)
    else:
        dem = DEM(state, [MAT], gravity=(0, 0, -G), dt=DT, skin=SKIN, contact_point=False)
    dem.add_box(box[:, 0], box[:, 1], open_top=True)
    dem.step(1)  # compiles (or loads from the numba cache) every kernel
    t_compile = time.perf_counter() - t0
    dem.timings.__init__()
    t0 = time.perf_counter()
    dem.step(steps)
    wall = time.perf_counter() - t0
    tm = dem.timings
    x_end = state.x
    return {
        "rate": len(ids) * steps / wall,
        "wall": wall,
        "s_per_step": wall / steps,
        "rss": rss_mb() - mem0,
        "compile": t_compile,
        "split": (tm.neighbors, tm.contacts, tm.integration),
        "rebuilds": tm.rebuilds,
        "phi": packing_fraction(x_end, state.r, box),
        "Z": coordination(x_end, state.r),
        "drift": float(np.abs(x_end - x).max()),
        "max_overlap": dem.max_overlap,
    }


LIGGGHTS_INPUT = """\
atom_style granular
atom_modify map array
boundary f f f
newton off
communicate single vel yes
units si
read_data {data}
neighbor {skin} bin
neigh_modify delay 0
fix m1 all property/global youngsModulus peratomtype {E}
fix m2 all property/global poissonsRatio peratomtype {nu}
fix m3 all property/global coefficientRestitution peratomtypepair 1 {e}
fix m4 all property/global coefficientFriction peratomtypepair 1 {mu}
pair_style gran model hertz tangential history
pair_coeff * *
timestep {dt}
fix gravi all gravity {g} vector 0.0 0.0 -1.0
fix w1 all wall/gran model hertz tangential history primitive type 1 xplane {xlo}
fix w2 all wall/gran model hertz tangential history primitive type 1 xplane {xhi}
fix w3 all wall/gran model hertz tangential history primitive type 1 yplane {ylo}
fix w4 all wall/gran model hertz tangential history primitive type 1 yplane {yhi}
fix w5 all wall/gran model hertz tangential history primitive type 1 zplane {zlo}
fix integr all nve/sphere
thermo_style custom step atoms ke cpu
thermo {steps}
run 1
reset_timestep 0
run {steps}
write_dump all custom {dump} id radius x y z modify sort id
"""


def run_liggghts(path: Path, steps: int):
    exe = shutil.which("liggghts")
    if exe is None:
        raise RuntimeError("liggghts is not installed: it is in tools/packages.txt (Debian)")
    ids, dia, rho, x, box = read_bed(path)
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "bed.data"
        with gzip.open(path, "rt") if path.suffix == ".gz" else open(path) as f:
            data.write_text(f.read())
        dump = Path(tmp) / "final.dump"
        (Path(tmp) / "in.bench").write_text(
            LIGGGHTS_INPUT.format(
                data=data,
                skin=SKIN,
                E=MAT.E,
                nu=MAT.nu,
                e=MAT.restitution,
                mu=MAT.friction,
                dt=DT,
                g=G,
                xlo=box[0, 0],
                xhi=box[0, 1],
                ylo=box[1, 0],
                yhi=box[1, 1],
                zlo=box[2, 0],
                steps=steps,
                dump=dump,
            )
        )
        env = {**os.environ, "OMP_NUM_THREADS": "1"}
        out = subprocess.run(
            [exe, "-in", "in.bench", "-log", "none", "-echo", "none"],
            cwd=tmp,
            capture_output=True,
            text=True,
            env=env,
            check=False,
        )
        if out.returncode != 0 or not dump.exists():
            raise RuntimeError(f"LIGGGHTS failed:\n{out.stdout[-3000:]}\n{out.stderr[-2000:]}")
        m = re.findall(
            r"Loop time of (\S+) on 1 procs for (\d+) steps with (\d+) atoms", out.stdout
        )
        wall, nst, nat = float(m[-1][0]), int(m[-1][1]), int(m[-1][2])
        rows = np.loadtxt(dump, skiprows=9)
    xe, re_ = rows[:, 2:5], rows[:, 1]
    order = np.argsort(ids)
    return {
        "rate": nat * nst / wall,
        "wall": wall,
        "atoms": nat,
        "phi": packing_fraction(xe, re_, box),
        "Z": coordination(xe, re_),
        "drift": float(np.abs(xe - x[order]).max()),
    }


def _print_fem_dem(label: str, f: dict) -> None:
    nb, co, it = f["split"]
    tot = nb + co + it
    print(
        f"  {label}: {f['rate']:.4g} particle-steps/s ({f['wall']:.2f} s; set-up/compile "
        f"{f['compile']:.2f} s apart); split: neighbours {nb / tot:.1%}, contacts "
        f"{co / tot:.1%}, integration {it / tot:.1%}; {f['rebuilds']} rebuilds; "
        f"max overlap/d {f['max_overlap']:.4f}"
    )


def main() -> None:
    from mpi4py import MPI

    comm = MPI.COMM_WORLD
    here = Path(__file__).resolve().parent
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--beds", type=Path, default=here / "beds")
    parser.add_argument("--steps-1e4", type=int, default=2000)
    parser.add_argument("--steps-1e5", type=int, default=300)
    parser.add_argument("--sizes", default="1e4,1e5")
    parser.add_argument(
        "--engines",
        default="numba,liggghts",
        help="comma-separated: numba (fem-dem's), lammps (fem-dem's LAMMPS engine), "
        "liggghts (the peer, serial only)",
    )
    args = parser.parse_args()
    engines = args.engines.split(",")
    unknown = set(engines) - {"numba", "lammps", "liggghts"}
    if unknown:
        raise SystemExit(f"--engines: unknown {sorted(unknown)}; use numba, lammps, liggghts")
    if comm.size > 1 and "liggghts" in engines:
        raise SystemExit("--engines liggghts runs serially: leave it out under mpirun")
    say = print if comm.rank == 0 else (lambda *a, **k: None)
    results, pairs = [], []
    for size in args.sizes.split(","):
        path = args.beds / f"bed{size}.data.gz"
        if not path.exists():
            raise SystemExit(
                f"bed file {path} not found: pass --beds DIR (a folder with bed{size}.data.gz)"
            )
        steps = args.steps_1e4 if size == "1e4" else args.steps_1e5
        n = int(float(size))
        f = run_fem_dem(path, steps) if "numba" in engines else None
        fl = run_fem_dem(path, steps, "lammps") if "lammps" in engines else None
        lg = run_liggghts(path, steps) if "liggghts" in engines else None
        say(f"\nbed N = {n}, {steps} steps, dt = {DT} s, skin = {SKIN} m, {comm.size} rank(s)")
        for label, r in (("fem-dem numba ", f), ("fem-dem LAMMPS", fl)):
            if r is not None:
                say_rank = _print_fem_dem if comm.rank == 0 else (lambda *a: None)
                say_rank(label, r)
        if lg is not None:
            say(f"  liggghts      : {lg['rate']:.4g} particle-steps/s ({lg['wall']:.2f} s)")
        for label, r in (("numba", f), ("LAMMPS engine", fl), ("liggghts", lg)):
            if r is not None:
                say(
                    f"  {label}: packing fraction {r['phi']:.5f}, coordination {r['Z']:.4f}, "
                    f"max displacement from the start {r['drift']:.2e} m"
                )
        for name, r in (("numba", f), ("lammps", fl)):
            if r is not None:
                rss = comm.allreduce(r["rss"], op=MPI.MAX)
                say(
                    f"dem-scale N={n} engine={name} ranks={comm.size} "
                    f"s_per_step={r['s_per_step']:.4g} rss_mb_per_rank={rss:.0f}"
                )
        if f is not None and lg is not None:
            say(
                f"dem-bench N={n} fem-dem={f['rate']:.4g} liggghts={lg['rate']:.4g} "
                f"ratio={f['rate'] / lg['rate']:.3f}",
                flush=True,
            )
        results.append((n, f, lg))
        pairs.append((n, f, fl))
    if comm.rank == 0:
        report_targets(
            check(results, pairs),
            summary=f"packing fraction and coordination within {TOLERANCE * 100:g} % of "
            f"LIGGGHTS's, the LAMMPS engine's within {ENGINE_TOLERANCE:g} of the numba engine's",
        )


if __name__ == "__main__":
    main()
