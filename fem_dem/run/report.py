"""The end-of-run report printed from the summary."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def wall_per_simulated_second(summary: dict) -> float | None:
    """A ``summary.json``'s wall time per simulated second: this process's wall time over
    the simulated time it stepped (from ``t_start``, a resume's checkpoint, to ``t``);
    None if it stepped none."""
    t, t0 = summary["t"], summary.get("t_start", 0.0)
    return summary["wall_time_s"] / (t - t0) if t > t0 else None


def summary_lines(summary: dict, out: Path) -> list[str]:
    """The end-of-run report: pressure drops, the deposit, wall time, and the outputs."""
    d, f = summary.get("diagnostics", {}), summary.get("final", {})
    m = d.get("means", {})
    w = d.get("mean_window_s", 0.0)
    lines = [f"summary (means over the last {w:.3g} s of {summary['t']:.4g} s):"]

    def fmt(v, scale=1.0, unit="", digits=4):
        return "-" if v is None else f"{v * scale:.{digits}g}{unit}"

    if "dp_filter" in m:
        txt = f"  pressure drop, filter + deposit  {fmt(m['dp_filter'], unit=' Pa')}"
        if "dp_filter_clean" in d:
            txt += f" (clean filter {fmt(d['dp_filter_clean'], unit=' Pa')}"
            if "dp_darcy" in d:
                txt += f", Darcy {fmt(d['dp_darcy'], unit=' Pa')}"
            if d.get("dp_deposit") is not None:
                txt += f"; the deposit's share {fmt(d['dp_deposit'], unit=' Pa')}"
                if d["dp_filter_clean"]:
                    txt += f", {d['dp_deposit'] / d['dp_filter_clean']:+.2%}"
            txt += ")"
        lines.append(txt)
        if d.get("dp_deposit_note"):
            lines.append(f"  ({d['dp_deposit_note']})")
    if d.get("dp_deposit_darcy_bound") is not None:
        b = d["dp_deposit_darcy_bound"]
        ratio = (
            f" (the share is {d['dp_deposit'] / b:.2f} of it)"
            if d.get("dp_deposit") and b > 0
            else ""
        )
        lines.append(
            f"  the deposit's Darcy bound        {fmt(b, unit=' Pa')}{ratio}: its "
            "resistance in strips of uniform flux"
        )
    if "dp_inlet_outlet" in m:
        lines.append(f"  pressure drop, inlet - outlet    {fmt(m['dp_inlet_outlet'], unit=' Pa')}")
    if "deposited" in f:
        txt = (
            f"  deposit (at the end)             {f.get('deposited')} of {f.get('particles')} "
            f"particles deposited, x spread {fmt(f.get('deposit_x'), 1e3, ' mm', 3)}, "
            f"y spread {fmt(f.get('deposit_y'), 1e3, ' mm', 3)}, "
        )
        if "face_coverage" in f:  # 3D: across the depth, the face covered
            txt += (
                f"z spread {fmt(f.get('deposit_z'), 1e3, ' mm', 3)}, porosity "
                f"{fmt(f.get('deposit_porosity'), digits=3)}, filter face covered "
                f"{fmt(f.get('face_coverage'), 100, ' %', 3)}"
            )
        else:
            txt += (
                f"porosity {fmt(f.get('deposit_porosity'), digits=3)} (3D equivalent "
                f"{fmt(f.get('deposit_porosity_3d'), digits=3)})"
            )
        lines.append(txt)
    wall, t0, rate = (
        summary["wall_time_s"],
        summary.get("t_start", 0.0),
        wall_per_simulated_second(summary),
    )
    per = f", {rate:.4g} s per simulated second" if rate is not None else ""
    if t0 > 0 and rate is not None:  # a resumed run: this process's part
        per += f" (from t = {t0:.4g} s, where it resumed)"
    lines.append(
        f"  wall time                        {wall:.4g} s on {summary['ranks']} rank(s){per}"
    )
    mem = summary.get("memory_mb")
    if mem:
        lines.append(
            f"  memory (largest rank)            {mem['after_setup']:.0f} MB after set-up, "
            f"{mem['end']:.0f} MB at the end, {mem['peak']:.0f} MB peak"
        )
    lines.append(f"outputs in {out}:")
    for name, what in (
        ("timeseries.csv", "one row per step: pressure drops, deposit, counts, speeds, timings"),
        ("timeseries.png", "its plots"),
        ("summary.json", "this summary, the case as run, versions"),
        ("fields.xdmf", "u, p, chi_s, solid_fraction over time (open in ParaView)"),
        ("particles.pvd", "the particles over time (ParaView: Glyph, sphere, scale by diameter)"),
        ("snapshot_*.png", "liquid speed, pressure, particles at the output times"),
    ):
        if any(out.glob(name)):
            lines.append(f"  {name:<16} {what}")
    return lines


def fmt_x(x, dim, unit="m") -> str:
    return "(" + ", ".join(f"{v:.4g}" for v in np.asarray(x)[:dim]) + f") {unit}"


def fmt_eta(s: float) -> str:
    s = int(round(s))
    if s < 60:
        return f"{s} s"
    if s < 3600:
        return f"{s // 60} min {s % 60:02d} s"
    return f"{s // 3600} h {(s % 3600) // 60:02d} min"
