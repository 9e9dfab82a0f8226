"""Unresolved settling: one particle in a closed water-filled box, coupled two ways
(Brinkman method, drag law + drag reaction as point forces; or VANS), against the
drag-law ODE.

    tools/run python3 demos/settling_unresolved.py            # the table of the note
    tools/run python3 demos/settling_unresolved.py --quick    # 2D only, seconds
    tools/run python3 demos/settling_unresolved.py --smoothing  # the Ls rows only
    tools/run python3 demos/settling_unresolved.py --method vans  # the same in VANS

``--method vans``: the VANS liquid and coupling, the particle spread over the cells by
its exact overlaps (``void_fraction_kernel="overlap"``; at these d/h, the cell that
holds it), its drag's reaction the semi-implicit exchange of that cell; the point-force
rows only (``--smoothing`` is the Brinkman method's ball of the drag).

For each case (dimension, particle density, diameter d, cells per box side) it prints
d/h, the drag-law terminal velocity v_t, the coupled speed relative to the ODE's at
the same time after 4, 8 and 16 particle response times tau (from 8 tau on the ODE is
within 0.03 % of v_t), whether the speed at 8 tau is within 2 % of v_t, and the run
time. The excess over v_t is the
liquid the particle sets moving around itself (its self-induced velocity): in 3D it
grows like d/h and settles; in 2D (a disk of unit depth stands for a row of beads
across the depth, whose drag per unit depth does not depend on d) it grows with time
and like (d/h)^2 (docs/method.md section 8 wants 2 % for the unresolved regime: the
"pass" column). The last rows give the drag a smoothing length Ls: it sees the mean of u
over a ball of radius Ls and pushes on the same ball, so its impulse is shared with more
liquid. Writes output/settling_unresolved.csv.

The rows meant to pass (``required``) are those where the README has the excess under
2 %: point forces up to d/h = 0.007 in 2D and 0.03 in 3D, a smoothing length up to
d/h = 0.1. The others document the known excess at larger d/h and are informative (their
pass column in brackets). The last line is "all targets met" (exit 0) or "FAILED: ..."
on stderr (exit 1) if a required row misses 2 %, the same exit code on every rank.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from mpi4py import MPI

from fem_dem.cases.settling import run_settling
from fem_dem.coupling.parameters import CouplingParameters
from fem_dem.io import write_table
from fem_dem.verdict import report_targets

CASES_2D = [(2, rho, 2e-4, n, 0.08, 0.0) for rho in (2500.0, 1200.0) for n in (2, 4, 8, 16)]
# 3D: 4 cells per side, the box (and so h) shrinking; one 8-cell box of the same h as
# the 20 mm one (the box size at fixed h)
CASES_3D = [
    (3, rho, 2e-4, 4, L, 0.0) for rho in (2500.0, 1200.0) for L in (0.04, 0.02, 0.01, 0.005)
]
CASES_3D += [(3, 2500.0, 2e-4, 8, 0.04, 0.0)]
# the same particles with a smoothing length Ls (drag on the ball mean of u, its reaction
# spread over the ball): d/h = 0.028 and 0.14 in 2D, 0.092 in 3D
CASES_SMOOTH = [(2, 2500.0, 2e-4, 16, 0.08, Ls) for Ls in (5e-3, 1e-2)]
# 1 mm falls 60 mm in 16 tau: a box twice as large, the same cells
CASES_SMOOTH += [(2, 2500.0, 1e-3, 32, 0.16, Ls) for Ls in (0.0, 5e-3, 1e-2)]
CASES_SMOOTH += [(3, 2500.0, 2e-4, 4, 0.005, Ls) for Ls in (1.25e-3, 2.5e-3)]

TOLERANCE = 0.02  # speed at 8 tau within 2 % of v_t (docs/method.md, section 8)
# largest d/h with the excess under 2 % (README): point forces in 2D (the 0.0071 rows) and
# 3D, and with a smoothing length
MAX_D_OVER_H = {2: 0.0075, 3: 0.03}
MAX_D_OVER_H_SMOOTHED = 0.1


def required(dim: int, d_over_h: float, Ls: float) -> bool:
    """Whether the row is meant to pass (within the regime the README gives 2 % for);
    the others document the self-induced excess."""
    return d_over_h <= (MAX_D_OVER_H_SMOOTHED if Ls > 0 else MAX_D_OVER_H[dim])


def check(rows: list[dict]) -> list[str]:
    """The required rows that miss the 2 % (an empty list if none does)."""
    return [
        f"{row['dim']}D rho_p {row['rho_p']:.0f} d/h {row['d_over_h']:.4f}"
        f" Ls {row['Ls'] * 1e3:g} mm: speed at 8 tau {row['err_v_t_8tau'] * 100:+.2f} % from v_t"
        f" (> {TOLERANCE * 100:g} %)"
        for row in rows
        if row["required"] and not row["pass"]
    ]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="2D cases only")
    ap.add_argument("--smoothing", action="store_true", help="the smoothing-length cases only")
    ap.add_argument("--method", default="brinkman", choices=["brinkman", "vans"])
    ap.add_argument("--out", default=None, help="default output/settling_unresolved[_vans].csv")
    args = ap.parse_args()
    vans = args.method == "vans"
    if vans and args.smoothing:
        raise SystemExit("--smoothing is the Brinkman method's ball of the drag: not with vans")
    out = args.out or f"output/settling_unresolved{'_vans' if vans else ''}.csv"
    cases = CASES_2D if args.quick else CASES_2D + CASES_3D + ([] if vans else CASES_SMOOTH)
    if args.smoothing:
        cases = CASES_SMOOTH
    comm = MPI.COMM_WORLD
    rows = []
    head = f"{'dim':>3} {'rho_p':>6} {'d mm':>6} {'n':>3} {'Ls mm':>5} {'d/h':>7} {'v_t m/s':>9}"
    head += f" {'4 tau':>8} {'8 tau':>8} {'16 tau':>8} {'pass':>5} {'time s':>7}"
    if comm.rank == 0:
        how = "VANS" if vans else "Brinkman method, point forces"
        print(f"one particle settling in a closed water box ({how}): coupled / ODE speed - 1")
        print(head)
        print("-" * len(head))
    for dim, rho, d, n, L, Ls in cases:
        t0 = time.perf_counter()
        r = run_settling(
            dim=dim,
            d=d,
            rho_p=rho,
            n_cells=n,
            box_size=L,
            n_tau=16,
            coupling=(
                CouplingParameters(unresolved_sink="vans", void_fraction_kernel="overlap")
                if vans
                else CouplingParameters(smoothing_length=Ls)
            ),
            comm=comm,
        )
        el = time.perf_counter() - t0
        errs = [float(np.interp(k * r.tau, r.t, r.v / r.v_ode)) - 1 for k in (4, 8, 16)]
        v8 = float(np.interp(8 * r.tau, r.t, r.v))
        ok = abs(v8 / r.v_terminal - 1) <= TOLERANCE  # (a NaN fails)
        req = required(dim, r.d_over_h, Ls)
        row = dict(dim=dim, rho_p=rho, d=d, n=n, Ls=Ls, d_over_h=r.d_over_h, v_t=r.v_terminal)
        row.update(err_4tau=errs[0], err_8tau=errs[1], err_16tau=errs[2])
        row.update(err_v_t_8tau=v8 / r.v_terminal - 1, required=req, seconds=el)
        row["pass"] = ok
        rows.append(row)
        mark = "yes" if ok else "no"
        if comm.rank == 0:
            print(
                f"{dim:3d} {rho:6.0f} {d * 1e3:6.2f} {n:3d} {Ls * 1e3:5.2f} {r.d_over_h:7.4f}"
                f" {r.v_terminal:9.5f}"
                f" {errs[0]:+8.4f} {errs[1]:+8.4f} {errs[2]:+8.4f}"
                f" {mark if req else f'({mark})':>5} {el:7.1f}",
                flush=True,
            )
    if comm.rank == 0:
        out = write_table(out, rows)
        print("pass: speed at 8 tau within 2 % of v_t; (in brackets): informative, d/h beyond")
        print("the regime of 2 % (the known self-induced excess)")
        print(f"wrote {out}")

    n_req = sum(row["required"] for row in rows)
    misses = check(rows) if comm.rank == 0 else None
    report_targets(misses, comm, f"{n_req} of {len(rows)} rows required, all within 2 %")


if __name__ == "__main__":
    main()
