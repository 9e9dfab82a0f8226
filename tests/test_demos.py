"""The demos run and their results hold physics (small versions)."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


def assert_targets_met(out: subprocess.CompletedProcess) -> None:
    """The demo exited 0 and its last line says that it met its targets."""
    log = out.stdout[-2000:] + out.stderr[:1500] + out.stderr[-1500:]
    assert out.returncode == 0, log
    lines = out.stdout.strip().splitlines()
    assert lines and lines[-1].startswith("all targets met"), log


@pytest.mark.validation
@pytest.mark.parametrize("contact", ["nonsmooth", "soft"])
def test_settling_box_comes_to_rest(tmp_path, contact):
    """60 disks settle onto the floor of a water-filled box and come to rest, with
    either contact model (soft: Hertz-Mindlin with DEM sub-steps). The bed lands near
    0.3 s; with soft contacts its last rattlers fall below 1e-3 m/s near 0.5 s (measured
    1.4e-3 m/s at 0.5 s, 7.5e-5 m/s at 0.64 s), so the check is at 0.7 s."""
    cmd = [
        sys.executable,
        str(ROOT / "demos" / "settling_box.py"),
        "--particles",
        "60",
        "--t-end",
        "0.7",
        "--every",
        "250",
        "--out",
        str(tmp_path),
        "--contact",
        contact,
    ]
    out = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, check=False)
    assert_targets_met(out)
    rows = list(csv.DictReader(open(tmp_path / "series.csv")))
    first, last = rows[0], rows[-1]
    assert int(last["n"]) == 60
    assert float(last["max_speed"]) < 1e-3  # at rest (non-smooth: no bouncing)
    # from the upper half to a bed of 60 disks of 1 mm in a 20 mm box: ~4 layers
    assert float(last["bed_top"]) < 0.006 < float(first["bed_top"])
    assert (tmp_path / "fields.xdmf").exists() and (tmp_path / "particles.pvd").exists()
    assert list(tmp_path.glob("particles/particles_*.vtp"))
    assert list(tmp_path.glob("snapshot_*.png"))


@pytest.mark.validation
def test_settling_box_resumes(tmp_path):
    """An interrupted demo continues from its last checkpoint: the series goes on
    without gaps or repeated rows. (Too short to settle: only the particles' staying in
    the box is checked.)"""
    base = [sys.executable, str(ROOT / "demos" / "settling_box.py"), "--particles", "20"]
    base += ["--every", "20", "--no-rest-check", "--out", str(tmp_path)]
    first = subprocess.run(base + ["--t-end", "0.08"], capture_output=True, text=True, cwd=ROOT)
    assert_targets_met(first)
    assert (tmp_path / "checkpoint" / "latest").read_text().strip() == "step_00000040"
    more = base + ["--t-end", "0.12", "--resume"]
    second = subprocess.run(more, capture_output=True, text=True, cwd=ROOT)
    assert_targets_met(second)
    assert "resumed at t = 0.080 s" in second.stdout
    t = [float(row["t"]) for row in csv.DictReader(open(tmp_path / "series.csv"))]
    np.testing.assert_allclose(np.diff(t), 2e-3, rtol=1e-9)
    assert t[-1] == pytest.approx(0.12)
    bad = subprocess.run(
        base[:-1] + [str(tmp_path / "none"), "--resume"], capture_output=True, text=True, cwd=ROOT
    )
    assert bad.returncode != 0 and "no checkpoint" in bad.stderr
