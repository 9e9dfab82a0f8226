"""The filter-clogging study (docs/method.md section 7): 2, 4, 6 and 8 mL of 2 mm glass
beads onto the filter, in the Brinkman method and in VANS, with the friction runs and a
mesh-convergence study of the 4 mL Brinkman case, and the 3D rows.

    tools/run python3 demos/filter_clogging/study.py                 # the eight cases
    tools/run python3 demos/filter_clogging/study.py --friction --mesh   # and the rest
    tools/run python3 demos/filter_clogging/study.py --3d            # and the 3D cases
    tools/run python3 demos/filter_clogging/study.py --cases brinkman_4ml vans_4ml
    tools/run python3 demos/filter_clogging/study.py --report        # table and plots only

Each case runs as ``mpirun -n RANKS fem-dem run CASE --out OUT/NAME``: a finished case
(its summary.json says so, for the same case) is not run again, an interrupted one is
resumed from its checkpoint (``--resume``), so the study can be stopped and restarted at
any time. At the end (and with ``--report``) it prints one table of every case run so far
and writes ``OUT/study.csv``, ``OUT/study.md`` and the plots ``OUT/pressure_drop.png``
(pressure drop and its deposit share against the solid volume, both methods),
``OUT/deposit.png`` (deposit spread against the solid volume), ``OUT/pressure_time.png``
(pressure drop against time, every case) and, with ``--mesh``, ``OUT/mesh.png`` (pressure
drop and deposit spread against h over the window 1.0-1.5 s, the finest mesh run to
1.5 s only, with the observed orders). ``--3d`` adds the 3D cases (``THREE_D``: the files
in ``demos/filter_clogging/3d``, named ``3d_<stem>``); their rows are printed beside the
2D rows of the same solid volume (a half-depth case's volume counts both halves), and the
plots carry both dimensions. The table's "dp/Darcy bound" is the deposit's
share over the bound its resistance field allows (``fem_dem.run.darcy_column_bound``); a run
whose summary lacks the bound gets it from its last checkpoint, written into its summary.

The peer (optional): ``--peer DIR`` runs an OpenFOAM DPMFoam set-up of the same 4 mL case
(a ``run.sh`` in DIR that leaves a ``results.txt`` in ``$OF_FILTER_WORK``, such as the one
described in the README) in this invocation, or ``--peer-results FILE`` reads the
``results.txt`` of an earlier peer run; its wall time per simulated second and its deposit
are printed beside fem-dem's.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np

from fem_dem.run.report import wall_per_simulated_second

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
VOLUMES = (2, 4, 6, 8)  # mL
METHODS = ("brinkman", "vans")
D = 2e-3  # bead diameter (m), as in the case files
# the mesh study: h_filter of the 4 mL Brinkman case (d/h = 2.7, 4, 6; ratio 1.5), with
# dt = 2 h (the case's CFL of 1.8 at the filter kept: dt and h refined together)
MESH_H = (0.75e-3, 0.5e-3, 1e-3 / 3)
# the mesh study compares the meshes over one window, 1.0-1.5 s, with the deposit at rest
# (from about 0.6 s): the finest mesh runs to 1.5 s only (7.5 steps of 1 s per step of the
# 0.5 mm case, 2.25 times its dofs). On the two coarser meshes the means over 1.0-1.5 s and
# over 4.5-5 s differ by 0.07 and 4.6 Pa of 4861 Pa, the deposit's spread not at all.
MESH_T_END = 1.5
MESH_WINDOW = (1.0, 1.5)


# the 3D rows (``--3d``): the VANS case over the whole depth, the Brinkman one over half
# of it (the whole depth is beyond this machine: docs/filter-clogging.md)
THREE_D = ("3d_vans_4ml", "3d_brinkman_4ml_half")
# each method's and dimension's mesh at the filter (mm): the plots' base rows
BASE_H = {("brinkman", 2): 0.5, ("vans", 2): 3.0, ("brinkman", 3): 0.8, ("vans", 3): 3.0}


def case_file(name: str) -> Path:
    """A study name's case file: ``3d_<stem>`` in ``3d/``, the others beside this script."""
    return HERE / "3d" / f"{name[3:]}.toml" if name.startswith("3d_") else HERE / f"{name}.toml"


def case_list(args) -> list[tuple[str, Path, list[str]]]:
    """(name, case file, --set overrides) of every case asked for."""
    cases = []
    names = args.cases or [f"{m}_{v}ml" for m in METHODS for v in VOLUMES]
    if args.friction and not args.cases:
        names += ["brinkman_4ml_friction", "brinkman_8ml_friction"]
    if args.three_d and not args.cases:
        names += list(THREE_D)
    known = sorted(p.stem for p in HERE.glob("*.toml"))
    known += sorted(f"3d_{p.stem}" for p in (HERE / "3d").glob("*.toml"))
    for n in names:
        f = case_file(n)
        if not f.exists():
            sys.exit(f"study: no case file {f} (the cases are {known})")
        cases.append((n, f, []))
    if args.mesh:
        for h in MESH_H:
            if math.isclose(h, 0.5e-3):
                if "brinkman_4ml" not in names:  # the 0.5 mm mesh is the 4 mL case itself
                    cases.append(("brinkman_4ml", HERE / "brinkman_4ml.toml", []))
                continue
            cases.append(
                (
                    f"brinkman_4ml_h{h * 1e6:.0f}um",
                    HERE / "brinkman_4ml.toml",
                    [f"mesh.h_filter={h!r}", f"time.dt={2 * h!r}"]
                    + [f"time.t_end={whole_steps(MESH_T_END if h < 0.5e-3 else 5.0, 2 * h)!r}"],
                )
            )
    return cases


def whole_steps(t_end: float, dt: float) -> float:
    """t_end rounded up to a whole number of steps of dt (a case's t_end must be one)."""
    return math.ceil(t_end / dt - 1e-9) * dt


def finished(out: Path, case: Path, sets: list[str]) -> bool:
    """The case, with these overrides, ran to its end into ``out``: the summary says
    finished, at the case's t_end, with the case's fingerprint (the keys that change the
    physics: an edited case file is run again)."""
    from fem_dem import case as cs

    s = out / "summary.json"
    if not s.exists():
        return False
    d = json.loads(s.read_text())
    c, problems = cs.load(case, sets)
    if problems:
        return False
    return (
        d["status"] == "finished"
        and d.get("fingerprint") == cs.fingerprint(c)
        and d["t"] >= c.time.t_end - 1e-6 * c.time.dt
    )


def run_case(name, case, sets, args) -> int:
    out = Path(args.out) / name
    sets = sets + ([f"time.t_end={args.t_end!r}"] if args.t_end is not None else [])
    if finished(out, case, sets):
        print(f"study: {name}: finished earlier ({out}), not run again", flush=True)
        return 0
    cmd = ["fem-dem", "run", str(case), "--out", str(out)]
    for s in sets:
        cmd += ["--set", s]
    if (out / "checkpoint" / "latest").exists():
        cmd.append("--resume")
    elif out.exists():  # an earlier attempt that never wrote a checkpoint: start it again
        cmd.append("--overwrite")
    if args.ranks > 1:
        cmd = ["mpirun", "-n", str(args.ranks), *cmd]
    print(f"study: {name}: {' '.join(cmd)}", flush=True)
    return subprocess.call(cmd, cwd=ROOT)


def darcy_bound_of(out: Path) -> float | None:
    """The deposit's Darcy bound (``fem_dem.run.darcy_column_bound``) of a finished run
    whose summary lacks it: from the state of its last checkpoint (the run's end),
    written into its summary's diagnostics."""
    from fem_dem import case as cs
    from fem_dem.run import Run, darcy_column_bound, restore_newest_valid

    s = out / "summary.json"
    d = json.loads(s.read_text())
    diag = d.setdefault("diagnostics", {})
    if "dp_deposit_darcy_bound" in diag:
        return diag["dp_deposit_darcy_bound"]
    if not (out / "checkpoint").exists():
        return None
    case, problems = cs.load(out / "case.toml", [])
    if problems:
        return None
    run = Run(case, out, quiet=True)
    sim = run.build()
    t = restore_newest_valid(sim, out / "checkpoint")
    if abs(t - d["t"]) > 1e-6:
        return None  # the checkpoint is not the run's end
    sim.forces.prepare(sim.dem.state, None)  # the particles' penalty, as a step makes it
    b = darcy_column_bound(sim.fluid, case)
    if not b:
        return None
    diag["dp_darcy_bound_clean"] = b["dp_bound_clean"]
    diag["dp_deposit_darcy_bound"] = b["dp_deposit_bound"]
    s.write_text(json.dumps(d, indent=1, default=str))
    return b["dp_deposit_bound"]


# ------------------------------------------------------------------------ the table
def row_of(name: str, out: Path) -> dict | None:
    s = out / "summary.json"
    if not s.exists():
        return None
    d = json.loads(s.read_text())
    case, diag, fin = d["case"], d.get("diagnostics", {}), d.get("final", {})
    m = diag.get("means", {})
    n = int(case["injection"]["count"])
    d_p = float(case["injection"]["diameter"])
    mesh = case["mesh"]
    dim = 3 if mesh.get("depth") else 2
    half = dim == 3 and bool(mesh.get("half_depth"))
    if dim == 2:
        # V_s = N L_depth pi d^2 / 4 with L_depth = Q / (U H) = 31.4 mm
        L_depth = (4.0 / 3600.0) / (0.885 * 0.04)
        volume = n * L_depth * math.pi * d_p**2 / 4
        eps, eps3 = fin.get("deposit_porosity"), fin.get("deposit_porosity_3d")
    else:  # the spheres' volume, both halves of a half-depth case
        volume = (2 if half else 1) * n * math.pi * d_p**3 / 6
        eps, eps3 = None, fin.get("deposit_porosity")  # the true porosity
    dep = fin.get("deposited", 0)
    r = {
        "case": name,
        "dim": dim,
        "half_depth": half,
        "method": case["coupling"]["method"],
        "contacts": case["contacts"]["model"]
        + (
            f", mu {case['contacts']['material'][0]['friction']:g}"
            if case["contacts"]["model"] != "nonsmooth"
            else ""
        ),
        "h_filter_mm": float(case["mesh"]["h_filter"]) * 1e3,
        "volume_mL": volume * 1e6,
        "particles": n,
        "t_s": d["t"],
        "dp_Pa": m.get("dp_filter"),
        "dp_clean_Pa": diag.get("dp_filter_clean"),
        "dp_deposit_Pa": diag.get("dp_deposit"),
        "dp_inlet_outlet_Pa": m.get("dp_inlet_outlet"),
        "deposit_x_mm": fin.get("deposit_x", math.nan) * 1e3 if "deposit_x" in fin else None,
        "deposit_y_mm": fin.get("deposit_y", math.nan) * 1e3 if "deposit_y" in fin else None,
        "deposited": dep,
        "porosity_2d": eps,
        "porosity_3d": eps3,
        "face_coverage": fin.get("face_coverage"),
        "wall_s": d["wall_time_s"],
        # a resumed row's: from its checkpoint on
        "wall_per_sim_s": wall_per_simulated_second(d),
        "ranks": d["ranks"],
        "status": d["status"],
    }
    # the deposit's share against its Darcy bound (an upper bound: the resistance field
    # in strips of uniform flux; fem_dem.run.darcy_column_bound)
    bound = diag.get("dp_deposit_darcy_bound")
    if bound is None and d["status"] == "finished":
        bound = darcy_bound_of(out)
    r["dp_deposit_bound_Pa"] = bound
    if bound and r["dp_deposit_Pa"] is not None:
        r["dp_deposit_over_bound"] = r["dp_deposit_Pa"] / bound
    # the deposit's pressure drop against Kozeny-Carman (viscous) and Ergun (viscous and
    # inertial) for a uniform layer of the same beads, porosity (3D equivalent) and solid
    # volume spread over the channel height
    if eps3 and (eps is not None or dim == 3) and dep and r["dp_deposit_Pa"] is not None:
        H = 0.04
        U = float(case["boundary"]["inlet"]["velocity"])
        mu = float(case["fluid"]["viscosity"])
        K_kc = d_p**2 * eps3**3 / (180 * (1 - eps3) ** 2)
        # the deposit spread as a uniform layer over the channel's cross-section: the
        # region it occupies (2D: an area per unit depth) over the section
        if dim == 2:
            L = dep * math.pi * d_p**2 / 4 / (1 - eps) / H
        else:
            W = float(mesh["depth"]) / (2 if half else 1)
            L = dep * math.pi * d_p**3 / 6 / (1 - eps3) / (H * W)
        r["dp_kc_layer_Pa"] = mu * U * L / K_kc
        r["dp_deposit_over_kc"] = r["dp_deposit_Pa"] / r["dp_kc_layer_Pa"]
        # Ergun (1952) with its inertial term: at U = 0.885 m/s the beads' Reynolds
        # number is 1.8e3, and the inertial term is some 30 times the viscous one
        from fem_dem.coupling.drag import ergun_coefficients

        a, b = ergun_coefficients(eps3, d_p, mu, float(case["fluid"]["density"]))
        r["dp_ergun_layer_Pa"] = L * (a * U + b * U**2)
        r["dp_deposit_over_ergun"] = r["dp_deposit_Pa"] / r["dp_ergun_layer_Pa"]
    return r


COLUMNS = [
    ("case", "case", "{}"),
    ("dim", "dim", "{}D"),
    ("method", "method", "{}"),
    ("contacts", "contacts", "{}"),
    ("volume_mL", "V_s mL", "{:.1f}"),
    ("particles", "N", "{}"),
    ("t_s", "t s", "{:.2f}"),
    ("dp_Pa", "dp Pa", "{:.0f}"),
    ("dp_deposit_Pa", "deposit dp Pa", "{:.0f}"),
    ("dp_deposit_over_bound", "dp/Darcy bound", "{:.2f}"),
    ("dp_deposit_over_kc", "dp/KC layer", "{:.2f}"),
    ("dp_deposit_over_ergun", "dp/Ergun layer", "{:.2f}"),
    ("deposit_x_mm", "x mm", "{:.1f}"),
    ("deposit_y_mm", "y mm", "{:.1f}"),
    ("deposited", "deposited", "{}"),
    ("porosity_2d", "2D porosity", "{:.3f}"),
    ("porosity_3d", "3D porosity (2D: equiv.)", "{:.3f}"),
    ("face_coverage", "face covered", "{:.1%}"),
    ("wall_s", "wall s", "{:.0f}"),
    ("wall_per_sim_s", "wall s / sim s", "{:.0f}"),
    ("ranks", "ranks", "{}"),
]


def fmt(v, f):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    try:
        return f.format(v)
    except (ValueError, TypeError):
        return str(v)


def table(rows: list[dict]) -> str:
    head = "| " + " | ".join(c[1] for c in COLUMNS) + " |"
    sep = "|" + "|".join("---" for _ in COLUMNS) + "|"
    body = ["| " + " | ".join(fmt(r.get(k), f) for k, _, f in COLUMNS) + " |" for r in rows]
    return "\n".join([head, sep, *body])


def peer_lines(path: Path) -> dict:
    """The ``dpm`` line of an OpenFOAM peer's results.txt as a dict."""
    for line in path.read_text().splitlines():
        words = line.split()
        if len(words) > 1 and words[0] == "dpm" and words[1] == "dpm":  # the serial run
            return dict(re.findall(r"(\w+)=([-+\w.]+)", line))
    return {}


def plots(rows: list[dict], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    base = [
        r
        for r in rows
        if r["contacts"] == "nonsmooth"
        and abs(r["h_filter_mm"] - BASE_H[r["method"], r["dim"]]) < 1e-6
    ]
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    fig2, bx = plt.subplots(1, 2, figsize=(10, 4))
    styles = {
        ("brinkman", 2): "o-",
        ("vans", 2): "s--",
        ("brinkman", 3): "D-",
        ("vans", 3): "P--",
    }
    for (m, dim), mk in styles.items():
        rs = sorted(
            (r for r in base if r["method"] == m and r["dim"] == dim),
            key=lambda r: r["volume_mL"],
        )
        if not rs:
            continue
        v = [r["volume_mL"] for r in rs]
        lab = f"{m}, {dim}D" + (" (half depth)" if any(r["half_depth"] for r in rs) else "")
        ax[0].plot(v, [r["dp_Pa"] for r in rs], mk, label=lab, ms=8 if dim == 3 else 6)
        ax[1].plot(v, [r["dp_deposit_Pa"] for r in rs], mk, label=lab, ms=8 if dim == 3 else 6)
        bx[0].plot(v, [r["deposit_x_mm"] for r in rs], mk, label=lab, ms=8 if dim == 3 else 6)
        bx[1].plot(v, [r["deposit_y_mm"] for r in rs], mk, label=lab, ms=8 if dim == 3 else 6)
    fr = [r for r in rows if r["contacts"] != "nonsmooth"]
    if fr:
        v = [r["volume_mL"] for r in fr]
        ax[0].plot(v, [r["dp_Pa"] for r in fr], "^", label="brinkman, friction")
        ax[1].plot(v, [r["dp_deposit_Pa"] for r in fr], "^", label="brinkman, friction")
        bx[0].plot(v, [r["deposit_x_mm"] for r in fr], "^", label="brinkman, friction")
        bx[1].plot(v, [r["deposit_y_mm"] for r in fr], "^", label="brinkman, friction")
    for a, t in zip(
        ax, ("pressure drop, filter + deposit (Pa)", "the deposit's share (Pa)"), strict=True
    ):
        a.set_xlabel("solid volume (mL)")
        a.set_ylabel(t)
        a.legend()
    for a, t in zip(bx, ("deposit x spread (mm)", "deposit y spread (mm)"), strict=True):
        a.set_xlabel("solid volume (mL)")
        a.set_ylabel(t)
        a.legend()
    fig.tight_layout()
    fig.savefig(out / "pressure_drop.png", dpi=100)
    fig2.tight_layout()
    fig2.savefig(out / "deposit.png", dpi=100)
    fig3, cx = plt.subplots(figsize=(8, 4.5))
    for r in rows:
        ts = out / r["case"] / "timeseries.csv"
        data = np.genfromtxt(ts, delimiter=",", names=True)
        cx.plot(data["t"], data["dp_filter"], label=r["case"])
    cx.set_xlabel("t (s)")
    cx.set_ylabel("pressure drop, filter + deposit (Pa)")
    cx.set_ylim(bottom=4000)
    cx.legend(fontsize=7, ncol=2)
    fig3.tight_layout()
    fig3.savefig(out / "pressure_time.png", dpi=100)
    plt.close("all")


def window_of(out: Path, row: dict, t0: float, t1: float) -> dict | None:
    """The mesh study's quantities of one run over the window (t0, t1]: the mean pressure
    drop, its deposit share, the deposit's spread and count at t1, and the clean filter's
    pressure drop (before the first injection: deterministic, unlike the deposit)."""
    data = np.genfromtxt(out / row["case"] / "timeseries.csv", delimiter=",", names=True)
    t = data["t"]
    if t[-1] < t1 - 1e-9:
        return None
    inside = (t > t0 + 1e-9) & (t <= t1 + 1e-9)
    last = np.nonzero(t <= t1 + 1e-9)[0][-1]
    dp = float(np.mean(data["dp_filter"][inside]))
    clean = row["dp_clean_Pa"]
    return {
        "h_filter_mm": row["h_filter_mm"],
        "dp_clean_Pa": clean,
        "dp_Pa": dp,
        "dp_deposit_Pa": dp - clean if clean is not None else None,
        "dp_deposit_over_bound": (dp - clean) / row["dp_deposit_bound_Pa"]
        if clean is not None and row.get("dp_deposit_bound_Pa")
        else None,
        "deposit_x_mm": float(data["deposit_x"][last]) * 1e3,
        "deposit_y_mm": float(data["deposit_y"][last]) * 1e3,
        "deposited": int(data["deposited"][last]),
    }


def observed_order(f1: float, f2: float, f3: float, ratio: float = 1.5) -> tuple[float, str]:
    """Richardson's observed order from three meshes (coarse, medium, fine) refined by a
    constant ratio, and a word on it: an order needs differences of one sign that shrink."""
    e1, e2 = f1 - f2, f2 - f3
    if e2 == 0 or e1 == 0 or (e1 > 0) != (e2 > 0):
        return math.nan, "differences change sign: not in the asymptotic range (or noise)"
    q = e1 / e2
    p = math.log(q) / math.log(ratio)
    return p, "converging" if q > 1 else "differences grow: not converging"


def mesh_study(rows: list[dict], out: Path) -> list[str]:
    """Pressure drop and deposit spread against h over the window MESH_WINDOW, and the
    observed order from the three meshes (a constant ratio of 1.5)."""
    rs = sorted(
        (r for r in rows if r["case"].startswith("brinkman_4ml") and r["contacts"] == "nonsmooth"),
        key=lambda r: -r["h_filter_mm"],
    )
    rs = [r for r in rs if any(abs(r["h_filter_mm"] - hh * 1e3) < 1e-6 for hh in MESH_H)]
    if len(rs) != len(MESH_H):
        return []
    t0, t1 = MESH_WINDOW
    ws = [window_of(out, r, t0, t1) for r in rs]
    if any(w is None for w in ws):
        return [f"mesh study: not every mesh has run to {t1:g} s yet"]
    lines = [
        f"mesh study (4 mL, Brinkman; means over {t0:g}-{t1:g} s, the deposit at t = {t1:g} s):",
        "  h mm    clean dp Pa   dp Pa     deposit dp Pa   over Darcy bound   x mm   y mm"
        "   deposited",
    ]
    for w in ws:
        lines.append(
            f"  {w['h_filter_mm']:.3f}   {fmt(w['dp_clean_Pa'], '{:9.2f}')}   "
            f"{w['dp_Pa']:8.2f}   {fmt(w['dp_deposit_Pa'], '{:8.2f}')}        "
            f"{fmt(w['dp_deposit_over_bound'], '{:6.3f}')}             "
            f"{w['deposit_x_mm']:5.1f}  {w['deposit_y_mm']:5.1f}  {w['deposited']}"
        )
    # (no order for the spread: the deposit's arrangement is chaotic, in steps of a disk)
    for key in ("dp_clean_Pa", "dp_Pa", "dp_deposit_Pa", "dp_deposit_over_bound"):
        f = [w[key] for w in ws]
        if None in f:
            continue
        p, word = observed_order(*f)
        lines.append(
            f"  observed order of {key}: {fmt(p, '{:.2f}')} "
            f"(differences {f[0] - f[1]:+.3g}, {f[1] - f[2]:+.3g}; {word})"
        )
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    hs = [w["h_filter_mm"] for w in ws]
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    ax[0].plot(hs, [w["dp_Pa"] for w in ws], "o-", label=f"with the deposit ({t0:g}-{t1:g} s)")
    ax[0].plot(hs, [w["dp_clean_Pa"] for w in ws], "s--", label="clean filter")
    ax[0].set_ylabel("pressure drop, filter + deposit (Pa)")
    ax[0].legend()
    ax[1].plot(hs, [w["deposit_x_mm"] for w in ws], "o-", label="x")
    ax[1].plot(hs, [w["deposit_y_mm"] for w in ws], "s-", label="y")
    ax[1].set_ylabel(f"deposit spread at {t1:g} s (mm)")
    ax[1].legend()
    for a in ax:
        a.set_xlabel("h at the filter (mm)")
    fig.tight_layout()
    fig.savefig(out / "mesh.png", dpi=100)
    plt.close(fig)
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--cases", nargs="*", help="case names (file stems in demos/filter_clogging)")
    ap.add_argument("--friction", action="store_true", help="also the 4 and 8 mL friction runs")
    ap.add_argument(
        "--mesh", action="store_true", help="also the mesh study of the 4 mL Brinkman case"
    )
    ap.add_argument(
        "--3d",
        dest="three_d",
        action="store_true",
        help=f"also the 3D cases ({', '.join(THREE_D)})",
    )
    ap.add_argument("--ranks", type=int, default=2, help="MPI ranks per case (default 2)")
    ap.add_argument("--out", default=str(ROOT / "output" / "filter_clogging"))
    ap.add_argument(
        "--t-end", type=float, default=None, help="end time of every case (default: the files' 5 s)"
    )
    ap.add_argument(
        "--report",
        action="store_true",
        help="print the table and plots of what has run; run nothing",
    )
    ap.add_argument("--peer", help="a folder with the OpenFOAM peer's run.sh: run it too")
    ap.add_argument("--peer-results", help="the results.txt of an earlier peer run")
    args = ap.parse_args(argv)
    if args.ranks < 1:
        ap.error("--ranks must be >= 1")
    out = Path(args.out).resolve()  # the runs start in the checkout
    args.out = str(out)
    out.mkdir(parents=True, exist_ok=True)
    cases = case_list(args)
    failed = []
    if not args.report:
        for name, case, sets in cases:
            code = run_case(name, case, sets, args)
            if code != 0:
                print(f"study: {name} ended with exit code {code}; the others go on", flush=True)
                failed.append(name)
    peer_file = Path(args.peer_results) if args.peer_results else None
    if args.peer and not args.report:
        work = out / "peer"
        env = dict(os.environ, OF_FILTER_WORK=str(work), OF_FILTER_END_NP2="0", OF_FILTER_STICK="0")
        print(
            f"study: the peer: bash {Path(args.peer) / 'run.sh'} (OF_FILTER_WORK={work})",
            flush=True,
        )
        if subprocess.call(["bash", str(Path(args.peer) / "run.sh")], env=env) == 0:
            peer_file = work / "results.txt"
        else:
            print("study: the peer's run failed (see its output above)", flush=True)
    seen, rows = set(), []
    for name, _, _ in (
        cases
        if not args.report
        else [(p.name, None, None) for p in sorted(out.iterdir()) if (p / "summary.json").exists()]
    ):
        if name in seen:
            continue
        seen.add(name)
        r = row_of(name, out / name)
        if r is not None:
            rows.append(r)
    if not rows:
        print("study: no case has run yet")
        return 1 if failed else 0
    # the 3D rows beside the 2D rows of the same solid volume
    rows.sort(key=lambda r: (round(r["volume_mL"]), r["contacts"], r["method"], r["dim"]))
    text = table(rows)
    print("\n" + text)
    lines = mesh_study(rows, out)
    for ln in lines:
        print(ln)
    if peer_file is not None and peer_file.exists():
        p = peer_lines(peer_file)
        if p:
            ours = [r for r in rows if r["case"] in ("brinkman_4ml", "vans_4ml")]
            print(
                "\nthe peer (OpenFOAM DPMFoam, point particles, 4 mL) beside fem-dem's 4 mL "
                "cases:"
            )
            print(
                f"  peer:    {p.get('wall_per_sim_s')} s wall per simulated s, deposit dp "
                f"{p.get('ddp_Pa')} Pa ({float(p.get('ddp_rel', 'nan')):+.2%}), x spread "
                f"{p.get('x_spread_mm')} mm, y spread {p.get('y_spread_mm')} mm"
            )
            for r in ours:
                print(
                    f"  fem-dem, {r['case'].split('_')[0]}: "
                    f"{fmt(r['wall_per_sim_s'], '{:.0f}')} s wall per simulated s on "
                    f"{r['ranks']} ranks, deposit dp {fmt(r['dp_deposit_Pa'], '{:.0f}')} Pa, "
                    f"x spread {fmt(r['deposit_x_mm'], '{:.1f}')} mm, "
                    f"y spread {fmt(r['deposit_y_mm'], '{:.1f}')} mm"
                )
    with open(out / "study.csv", "w", newline="") as fh:
        keys = sorted({k for r in rows for k in r})
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    (out / "study.md").write_text(text + "\n\n" + "\n".join(lines) + "\n")
    try:
        plots(rows, out)
    except Exception as e:  # the table stands without the plots
        print(f"study: no plots ({e})")
    print(f"\nstudy: table in {out / 'study.md'} and {out / 'study.csv'}; plots in {out}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
