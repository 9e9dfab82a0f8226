"""Filter-case benchmark: wall time per simulated second, by part, against the peer.

Runs filter-clogging cases with ``fem-dem run`` (each in a fresh process, one after
the other, never two at once) and prints for each case and rank count one line::

    case-bench case=<name> ranks=<n> s_per_sim_s=<x> peer_s_per_sim_s=<y> ratio=<x/y> peer=<source>

``s_per_sim_s`` is the run's whole wall time (set-up included, as the peer's) over
the simulated time; ``steps_s_per_sim_s`` the same for the time steps alone. Then one
``case-bench-part`` line per part of the step (``summary.json``'s ``time_by_part``,
rank 0: injection, particles -> mesh, the fluid's assembly and solve, point
evaluation, forces, the DEM's neighbour lists, contacts and integration, output,
checkpoints, the time series, and ``other``, what no part covers).

The peer is OpenFOAM's DPMFoam on the same channel (point particles, 4760 cells, one
core), the serial ``dpm`` run of its set-up's ``run.sh``, whose ``results.txt`` has
the line ``dpm dpm wall_s=.. sim_s=.. wall_per_sim_s=..``. With ``--peer-dir DIR``
(the peer's set-up) and OpenFOAM in the environment (``FEM_DEM_EXTRAS="openfoam time"
tools/run ...`` installs it; ``FEM_DEM_MOUNTS=DIR`` makes DIR visible inside), the
benchmark runs it first, to the same end time, and the line says ``peer=measured``;
with ``--peer FILE`` it reads a given ``results.txt`` (``peer=results.txt``); without
either, ``peer=none`` and the ratio is ``nan``. Debian 13's OpenFOAM v1912 package
stops at the first step of the peer's cases (its function objects: a fault of v1912
built with GCC 12 or later), so here the peer runs on a Debian 12 host (its own
``run.sh`` installs v1912 there) and its ``results.txt`` is given with ``--peer``.

    tools/run python3 demos/bench_cases.py    # vans_4ml serial, brinkman_4ml on 2 ranks, to 1 s
    tools/run python3 demos/bench_cases.py --cases vans_4ml:1 --t-end 0.5 --peer results.txt

The beads are injected from t = 0.2 s and at rest from about 0.8 s, so a run to 1 s
holds the liquid alone, the injection and the deposit's build-up. Each case runs as
its file says (its outputs, snapshots and checkpoints included). The outputs go to
``output/bench_cases/<case>_<ranks>/`` (replaced on every run of the benchmark). The
figures are figures, not targets; the benchmark fails (exit 1, "FAILED: ..." on
stderr) if a run fails.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

from fem_dem.verdict import report_targets

CASES = "demos/filter_clogging/{}.toml"
DEFAULT = "vans_4ml:1,brinkman_4ml:2"


def measure_peer(peer_dir: str, t_end: float, work: Path) -> str:
    """Run the peer's 2D set (``run.sh``: the clean-filter runs and the serial ``dpm``
    run to ``t_end``, not its 2-rank and 'stick' variants) in ``work``; the path of its
    ``results.txt``."""
    if shutil.which("DPMFoam") is None:
        raise SystemExit(
            "bench_cases: --peer-dir needs OpenFOAM: run under "
            'FEM_DEM_EXTRAS="openfoam time" tools/run ... (it installs the Debian package)'
        )
    script = Path(peer_dir) / "run.sh"
    if not script.is_file():
        raise SystemExit(f"bench_cases: {script} not found (--peer-dir: the peer's set-up)")
    if work.exists():
        shutil.rmtree(work)
    env = dict(os.environ, OF_FILTER_WORK=str(work), OF_FILTER_END=f"{t_end:g}")
    env.update(OF_FILTER_END_NP2="0", OF_FILTER_STICK="0")
    proc = subprocess.run(["bash", str(script)], env=env, capture_output=True, text=True)
    if proc.returncode != 0:
        sys.stderr.write(proc.stderr[-2000:])
        logs = " ".join(f.read_text(errors="replace") for f in work.glob("*/log.*Foam"))
        why = ""
        if 'IOstream "sha1"' in logs:  # the GCC 12 regression of v1912's function objects
            why = (
                ": Debian 13's OpenFOAM v1912 stops at its function objects (IOstream "
                "'sha1', a known fault of v1912 built with GCC 12 or later); run the peer's "
                "run.sh on a Debian 12 host and give its results.txt with --peer"
            )
        raise SystemExit(f"bench_cases: the peer's run.sh failed (exit {proc.returncode}){why}")
    return str(work / "results.txt")


def peer_figure(path: str | None, source: str = "results.txt") -> tuple[float, str]:
    """The peer's wall time per simulated second from its ``results.txt`` (the serial
    ``dpm`` run), and where it came from."""
    if path is None:
        return math.nan, "none"
    text = Path(path).read_text()
    m = re.search(r"^dpm\s+dpm\s.*?wall_per_sim_s=([\d.eE+-]+)", text, re.M)
    if m is None:
        raise SystemExit(f"bench_cases: {path} has no 'dpm dpm ... wall_per_sim_s=' line")
    return float(m.group(1)), source


def run_case(name: str, ranks: int, t_end: float, out: Path) -> dict:
    """``fem-dem run`` of the case to ``t_end`` on ``ranks`` ranks; its summary."""
    cmd = ["fem-dem", "run", CASES.format(name), "--out", str(out), "--overwrite"]
    cmd += ["--set", f"time.t_end={t_end}"]
    if ranks > 1:
        cmd = ["mpirun", "-n", str(ranks), *cmd]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        sys.stderr.write(proc.stderr[-2000:])
        raise RuntimeError(f"{name} on {ranks} rank(s): exit {proc.returncode}")
    summary = json.loads((out / "summary.json").read_text())
    summary["process_wall_s"] = wall
    return summary


def lines(name: str, ranks: int, s: dict, peer: float, source: str) -> list[str]:
    sim_t = s["t"]
    steps_wall = sum(v["s"] for v in s["time_by_part"].values())
    x = s["process_wall_s"] / sim_t
    ratio = x / peer  # nan without the peer
    out = [
        f"case-bench case={name} ranks={ranks} s_per_sim_s={x:.1f} "
        f"peer_s_per_sim_s={peer:.1f} ratio={ratio:.2f} peer={source} "
        f"steps_s_per_sim_s={steps_wall / sim_t:.1f} steps={s['steps']} dofs={s['dofs']}"
    ]
    for part, v in s["time_by_part"].items():
        out.append(
            f"case-bench-part case={name} ranks={ranks} part={part} "
            f"ms_per_step={v['ms_per_step']:.3f} share={v['share']:.3f}"
        )
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cases", default=DEFAULT, help="name:ranks,... (default %(default)s)")
    ap.add_argument("--t-end", type=float, default=1.0, help="simulated time (s)")
    ap.add_argument("--peer", default=None, help="the peer's results.txt")
    ap.add_argument("--peer-dir", default=None, help="the peer's set-up: run it first")
    ap.add_argument("--out", default="output/bench_cases")
    args = ap.parse_args()
    if args.peer_dir is not None:
        results = measure_peer(args.peer_dir, args.t_end, Path(args.out) / "peer")
        peer, source = peer_figure(results, "measured")
    else:
        peer, source = peer_figure(args.peer)
    misses = []
    for item in args.cases.split(","):
        name, _, ranks = item.partition(":")
        ranks = int(ranks or 1)
        out = Path(args.out) / f"{name}_{ranks}"
        try:
            s = run_case(name, ranks, args.t_end, out)
        except RuntimeError as e:
            misses.append(str(e))
            continue
        print("\n".join(lines(name, ranks, s, peer, source)), flush=True)
    report_targets(misses)


if __name__ == "__main__":
    main()
