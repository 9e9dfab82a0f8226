"""``fem-dem run`` on small real cases: the outputs, a run killed with SIGKILL and resumed
equals an uninterrupted one, a damaged newest checkpoint falls back to the older one,
a resume into another case is refused, SIGTERM checkpoints and exits, and the running
checks stop a run (a particle leaving through the inlet, a speed above the limit)."""

from __future__ import annotations

import csv
import json
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from mpi4py import MPI

from fem_dem import case as cs
from fem_dem.cli import main

from .conftest import on_rank0

ROOT = Path(__file__).resolve().parents[1]

# a channel 20 mm x 10 mm, parabolic inflow, 6 glass disks of 0.6 mm near the inlet
# (unresolved, d/h = 0.27), non-smooth contacts; 40 steps of 2 ms
CASE = """
[mesh]
kind = "rectangle"
lo = [0.0, 0.0]
hi = [0.02, 0.01]
cells = [20, 10]

[boundary]
inlet = { type = "inlet", velocity = 0.02, profile = "parabolic" }
wall = { type = "wall" }
outlet = { type = "outlet" }

[particles]
kind = "lattice"
count = 6
diameter = 6e-4
density = 2500.0
lo = [0.002, 0.004]
hi = [0.006, 0.009]

[contacts]
model = "nonsmooth"

[time]
dt = 2e-3
t_end = 0.08

[output]
every = 10
checkpoint_every = 5
plots = false
"""
TIMING = {"fluid_assembly_s", "fluid_solve_s", "step_wall_s"}


@pytest.fixture(scope="module")
def case_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("case") / "channel.toml"
    p.write_text(CASE)
    return p


@pytest.fixture(scope="module")
def reference(case_file, tmp_path_factory):
    """The uninterrupted run (in this process)."""
    out = tmp_path_factory.mktemp("reference")
    assert main(["run", str(case_file), "--out", str(out)]) == 0
    return out


def rows(out: Path) -> list[dict]:
    return list(csv.DictReader(open(out / "timeseries.csv")))


def physics(rs: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in TIMING} for r in rs]


def particle_arrays(out: Path, k: int) -> dict:
    """The data arrays (flat) of the k-th .vtp of the particle collection."""
    entries = list(ET.parse(out / "particles.pvd").getroot().iter("DataSet"))
    root = ET.parse(out / entries[k].get("file")).getroot()
    return {a.get("Name"): np.array(a.text.split(), float) for a in root.iter("DataArray")}


def final_particles(out: Path) -> np.ndarray:
    """Positions, velocities and ids from the last .vtp of the collection."""
    arrays = particle_arrays(out, -1)
    return np.concatenate([arrays["Points"], arrays["velocity"], arrays["id"]])


def test_run_writes_every_output(reference, case_file):
    out = reference
    rs = rows(out)
    assert len(rs) == 40 and float(rs[-1]["t"]) == pytest.approx(0.08)
    for col in (
        "t",
        "dp_inlet_outlet",
        "particles",
        "kinetic_energy",
        "max_particle_speed",
        "max_fluid_speed",
        "contact_iterations",
        "fluid_solve_s",
    ):
        assert col in rs[0]
    assert float(rs[-1]["dp_inlet_outlet"]) > 0  # the liquid is driven from the inlet
    # ParaView collections: particles (.pvd + one .vtp per output) and fields (.xdmf)
    pvd = [d.get("file") for d in ET.parse(out / "particles.pvd").getroot().iter("DataSet")]
    assert len(pvd) == 5 and all((out / f).exists() for f in pvd)  # t = 0 and 4 outputs
    x = final_particles(out)
    assert np.isfinite(x).all()
    xdmf = ET.parse(out / "fields.xdmf").getroot()
    grids = xdmf.findall("Domain/Grid/Grid")
    assert len(grids) == 5
    assert {a.get("Name") for a in grids[-1].iter("Attribute")} == {
        "u",
        "p",
        "chi_s",
        "solid_fraction",
    }
    for item in grids[-1].iter("DataItem"):
        assert (out / item.text.split(":")[0]).exists()
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "finished" and s["exit_code"] == 0 and s["steps"] == 40
    assert s["final"]["particles"] == 6 and "dolfinx" in s["versions"]
    assert s["case"]["particles"]["count"] == 6
    # the case as run loads again, to the same case
    again, problems = cs.load(out / "case.toml")
    assert not problems and cs.fingerprint(again) == cs.fingerprint(cs.load(case_file)[0])
    log = (out / "run.log").read_text()
    assert "finished: t = 0.08 s, 40 steps" in log and "ETA" in log
    assert (out / "checkpoint" / "latest").read_text() == "step_00000040"


def test_sigkill_and_resume_equals_the_uninterrupted_run(reference, case_file, tmp_path):
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "fem_dem.cli", "run", str(case_file), "--out", str(out)]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    latest = out / "checkpoint" / "latest"
    t0 = time.time()
    while time.time() - t0 < 120:  # kill it once a checkpoint past step 10 exists
        if latest.exists() and int(latest.read_text().split("_")[1]) >= 10:
            break
        if proc.poll() is not None:
            break
        time.sleep(0.005)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL, "the run ended before it could be killed"
    assert not (out / "summary.json").exists()
    # what the killed run left is readable
    killed_rows = rows(out)
    assert 10 <= len(killed_rows) < 40
    for f in [d.get("file") for d in ET.parse(out / "particles.pvd").getroot().iter("DataSet")]:
        ET.parse(out / f)
    ET.parse(out / "fields.xdmf")
    assert main(["run", str(case_file), "--out", str(out), "--resume"]) == 0
    assert "resumed at t = " in (out / "run.log").read_text()
    assert physics(rows(out)) == physics(rows(reference))  # every row, to the last digit
    np.testing.assert_array_equal(final_particles(out), final_particles(reference))


def test_damaged_newest_checkpoint_falls_back_to_the_older(reference, case_file, tmp_path):
    out = tmp_path / "damaged"
    assert main(["run", str(case_file), "--out", str(out), "--set", "time.t_end=0.04"]) == 0
    ck = out / "checkpoint"
    assert sorted(p.name for p in ck.glob("step_*")) == ["step_00000015", "step_00000020"]
    f = ck / "step_00000020" / "particles.npz"
    f.write_bytes(f.read_bytes()[:100])  # truncated
    assert main(["run", str(case_file), "--out", str(out), "--resume"]) == 0
    log = (out / "run.log").read_text()
    assert "step_00000020 does not load" in log and "resumed at t = 0.030 s (step 15)" in log
    assert physics(rows(out)) == physics(rows(reference))
    np.testing.assert_array_equal(final_particles(out), final_particles(reference))


def test_projection_run_resumed_equals_the_uninterrupted_run(tmp_path):
    """With the projection scheme, whose velocity preconditioner is kept from step to
    step: a run stopped at a checkpoint and resumed takes the same steps as the
    uninterrupted one, to the last digit (each checkpoint makes the running solver
    forget its kept preconditioners, as the resumed one starts without them)."""
    case_file = tmp_path / "projection.toml"
    case_file.write_text(CASE + '\n[fluid]\nscheme = "projection"\n')
    ref, out = tmp_path / "reference", tmp_path / "resumed"
    assert main(["run", str(case_file), "--out", str(ref)]) == 0
    assert main(["run", str(case_file), "--out", str(out), "--set", "time.t_end=0.04"]) == 0
    assert main(["run", str(case_file), "--out", str(out), "--resume"]) == 0
    assert "resumed at t = 0.040 s (step 20)" in (out / "run.log").read_text()
    assert physics(rows(out)) == physics(rows(ref))  # every row, to the last digit
    np.testing.assert_array_equal(final_particles(out), final_particles(ref))


def test_resume_into_another_case_is_refused(reference, case_file, tmp_path, capsys):
    out = tmp_path / "other"
    assert main(["run", str(case_file), "--out", str(out), "--set", "time.t_end=0.01"]) == 0
    capsys.readouterr()
    code = main(
        [
            "run",
            str(case_file),
            "--out",
            str(out),
            "--resume",
            "--set",
            "particles.count=5",
            "--set",
            "mesh.cells=[20, 12]",
        ]
    )
    err = capsys.readouterr().err
    assert code == 2 and "belongs to another case" in err
    assert "particles.count: 6 -> 5" in err and "mesh.cells: [20, 10] -> [20, 12]" in err
    assert "Traceback" not in err
    # a longer run of the same case is not another case
    assert (
        main(["run", str(case_file), "--out", str(out), "--resume", "--set", "time.t_end=0.02"])
        == 0
    )
    assert len(rows(out)) == 10


def test_no_checkpoint_to_resume_from(case_file, tmp_path, capsys):
    code = main(["run", str(case_file), "--out", str(tmp_path / "none"), "--resume"])
    err = capsys.readouterr().err
    assert code == 2 and "no checkpoint" in err and "Traceback" not in err


def test_sigterm_checkpoints_and_exits(case_file, tmp_path):
    out = tmp_path / "term"
    cmd = [
        sys.executable,
        "-m",
        "fem_dem.cli",
        "run",
        str(case_file),
        "--out",
        str(out),
        "--set",
        "time.t_end=10.0",
    ]
    proc = subprocess.Popen(
        cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    t0 = time.time()
    while not (out / "checkpoint" / "latest").exists() and time.time() - t0 < 120:
        time.sleep(0.01)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err
    assert "SIGTERM" in err and "--resume" in err and "Traceback" not in err
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "interrupted (SIGTERM)"
    step = int((out / "checkpoint" / "latest").read_text().split("_")[1])
    assert step == s["steps"] == len(rows(out))  # checkpointed where it stopped


def test_a_particle_leaving_through_the_inlet_stops_the_run(case_file, tmp_path, capsys):
    """Gravity along -x carries the disks out through the inlet (no wall for particles
    there): the run stops, says which particle, where and when, keeps its outputs and
    writes a final checkpoint."""
    out = tmp_path / "leave"
    code = main(
        [
            "run",
            str(case_file),
            "--out",
            str(out),
            "--set",
            "particles.gravity=[-9.81, 0]",
            "--set",
            "boundary.inlet.velocity=1e-4",
            "--set",
            "time.t_end=1.0",
        ]
    )
    err = capsys.readouterr().err
    assert code == 3, err
    assert "left the fluid through the inlet boundary (inlet) at x = 0 m" in err
    assert "at t = " in err and "Traceback" not in err
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "stopped" and "left the fluid" in s["message"]
    assert (out / "checkpoint" / "latest").exists() and len(rows(out)) == s["steps"]


def test_a_speed_above_the_limit_stops_the_run(case_file, tmp_path, capsys):
    out = tmp_path / "fast"
    code = main(["run", str(case_file), "--out", str(out), "--set", "time.speed_limit=0.01"])
    err = capsys.readouterr().err
    assert code == 3 and "above the speed limit 0.01 m/s (time.speed_limit)" in err, err


def test_injection_from_the_case(case_file, tmp_path):
    """An [injection] section (here from --set) injects its particles with the liquid's
    velocity from t_start; the time series counts them."""
    out = tmp_path / "inject"
    sets = [
        "injection.lo=[0.002, 0.002]",
        "injection.hi=[0.008, 0.008]",
        "injection.count=4",
        "injection.rate=500.0",
        "injection.t_start=0.01",
        "injection.diameter=5e-4",
        "injection.density=2500.0",
        "time.t_end=0.03",
    ]
    assert (
        main(["run", str(case_file), "--out", str(out), *sum([["--set", s] for s in sets], [])])
        == 0
    )
    rs = rows(out)
    injected = [int(r["injected"]) for r in rs]
    assert injected[0] == 0 and injected[-1] == 4 and int(rs[-1]["particles"]) == 10
    s = json.loads((out / "summary.json").read_text())
    assert s["case"]["injection"]["enabled"] and s["case"]["injection"]["count"] == 4


def test_a_gmsh_file_case(tmp_path):
    """A .msh file with physical groups: its boundary names are the tags; the filter
    band comes from [filter]; the run goes."""
    import gmsh

    from meshes import geometries

    gmsh.initialize(interruptible=False)
    gmsh.option.setNumber("General.Terminal", 0)
    geometries.filter_channel(
        length_up=0.02, length_down=0.01, height=0.01, h_filter=1e-3, h_coarse=2e-3, fine_width=3e-3
    )
    gmsh.write(str(tmp_path / "chan.msh"))
    gmsh.finalize()
    text = "\n".join(
        [
            '[mesh]\nkind = "gmsh"\nfile = "chan.msh"',
            '[boundary]\ninlet = { type = "inlet", velocity = 0.02 }',
            'wall = "wall"\noutlet = "outlet"',
            "[filter]\nx = 0.02\nthickness = 5e-4",
            "[time]\ndt = 1e-3\nt_end = 0.005",
        ]
    )
    (tmp_path / "case.toml").write_text(text)
    assert main(["check", str(tmp_path / "case.toml")]) == 0
    bad = text.replace('wall = "wall"', 'walls = "wall"')
    (tmp_path / "bad.toml").write_text(bad)
    assert main(["check", str(tmp_path / "bad.toml")]) == 2
    assert main(["run", str(tmp_path / "case.toml"), "--out", str(tmp_path / "out")]) == 0
    rs = rows(tmp_path / "out")
    assert len(rs) == 5 and 0 < float(rs[-1]["dp_filter"]) <= float(rs[-1]["dp_inlet_outlet"])


@pytest.mark.mpi
@pytest.mark.skipif(MPI.COMM_WORLD.size < 2, reason="needs mpirun -n 2")
def test_two_ranks_run_the_case_like_one(mpi_tmp_path):
    """Under mpirun -n 2 the case runs, writes its outputs once, and its pressure drop
    and particles agree with a serial run (rank 0, COMM_SELF) to 1e-8 relative; no
    collisions in 10 steps."""
    from fem_dem.runner import Run

    comm = MPI.COMM_WORLD
    p = mpi_tmp_path / "channel.toml"
    if comm.rank == 0:
        p.write_text(CASE)
    comm.barrier()
    assert (
        main(["run", str(p), "--out", str(mpi_tmp_path / "two"), "--set", "time.t_end=0.02"]) == 0
    )

    def check():  # on rank 0 (a failure there fails every rank: no hang)
        case, problems = cs.load(p, ["time.t_end=0.02"])
        assert not problems
        assert Run(case, mpi_tmp_path / "one", comm=MPI.COMM_SELF, quiet=True).execute() == 0
        two, one = rows(mpi_tmp_path / "two"), rows(mpi_tmp_path / "one")
        assert len(two) == len(one) == 10
        for a, b in zip(two, one, strict=True):
            for k in ("dp_inlet_outlet", "kinetic_energy", "max_fluid_speed"):
                assert float(a[k]) == pytest.approx(float(b[k]), rel=1e-8)
        np.testing.assert_allclose(
            final_particles(mpi_tmp_path / "two"),
            final_particles(mpi_tmp_path / "one"),
            rtol=1e-8,
            atol=1e-14,
        )
        s = json.loads((mpi_tmp_path / "two" / "summary.json").read_text())
        assert s["ranks"] == 2

    on_rank0(check, comm)


@pytest.mark.mpi
@pytest.mark.skipif(MPI.COMM_WORLD.size < 2, reason="needs mpirun -n 2")
def test_a_run_resumes_on_another_number_of_ranks(mpi_tmp_path):
    """Started serially (rank 0, COMM_SELF) and resumed under mpirun -n 2, or started on
    2 ranks and resumed serially, the case gives the uninterrupted serial run's rows and
    particles to 1e-8 relative (no collisions in its 10 steps)."""
    from fem_dem.runner import Run

    comm = MPI.COMM_WORLD
    p = mpi_tmp_path / "channel.toml"
    if comm.rank == 0:
        p.write_text(CASE)
    comm.barrier()
    half, full = (cs.load(p, [f"time.t_end={t}"])[0] for t in (0.01, 0.02))
    one, one_two, two_one = (mpi_tmp_path / n for n in ("one", "one_two", "two_one"))

    def serial_runs():
        assert Run(full, one, comm=MPI.COMM_SELF, quiet=True).execute() == 0
        assert Run(half, one_two, comm=MPI.COMM_SELF, quiet=True).execute() == 0

    on_rank0(serial_runs, comm)
    resume = ["--resume", "--set", "time.t_end=0.02"]
    assert main(["run", str(p), "--out", str(one_two), *resume]) == 0
    assert main(["run", str(p), "--out", str(two_one), "--set", "time.t_end=0.01"]) == 0

    def check():  # on rank 0 (a failure there fails every rank: no hang)
        assert Run(full, two_one, comm=MPI.COMM_SELF, resume=True, quiet=True).execute() == 0
        ref = rows(one)
        assert len(ref) == 10
        for out in (one_two, two_one):
            assert "resumed at t = 0.010 s (step 5)" in (out / "run.log").read_text()
            rs = rows(out)
            assert len(rs) == 10
            for a, b in zip(rs, ref, strict=True):
                assert a["t"] == b["t"]
                for k in ("dp_inlet_outlet", "kinetic_energy", "max_fluid_speed"):
                    assert float(a[k]) == pytest.approx(float(b[k]), rel=1e-8)
            np.testing.assert_allclose(
                final_particles(out), final_particles(one), rtol=1e-8, atol=1e-14
            )

    on_rank0(check, comm)


def test_a_contact_solver_at_its_cap_is_reported(case_file, tmp_path, monkeypatch):
    """Touching disks and a non-smooth solver capped at one iteration: after CAP_STEPS
    capped steps in a row the log says so, with the fix; the run goes on."""
    from fem_dem import runner

    monkeypatch.setattr(runner, "CAP_STEPS", 3)
    out = tmp_path / "capped"
    sets = ["contacts.max_iterations=1", "particles.jitter=0", "particles.spacing=1.0"]
    sets.append("time.t_end=0.012")
    args = ["run", str(case_file), "--out", str(out)]
    assert main(args + [a for x in sets for a in ("--set", x)]) == 0
    log = (out / "run.log").read_text()
    assert "contact solver ended at its cap of 1 iterations in each of the last 3 steps" in log


def test_a_vans_case_runs(case_file, tmp_path):
    """coupling.unresolved_sink = "vans": the run builds the volume-averaged fluid and
    finishes; the particles fall (the drag and weight act) and none is resolved."""
    out = tmp_path / "vans"
    sets = ['coupling.unresolved_sink="vans"', "coupling.smoothing_length=1.2e-3"]
    sets.append("time.t_end=0.02")
    args = ["run", str(case_file), "--out", str(out)]
    assert main(args + [a for x in sets for a in ("--set", x)]) == 0
    last = rows(out)[-1]
    assert int(last["particles"]) == 6 and float(last["max_particle_speed"]) > 0


def test_a_vans_case_with_particles_injected_later(tmp_path):
    """coupling.method = "vans" on the small filter case, whose beads come from t = 0.02 s:
    the first steps have no particle at all (the spread sinks are empty), then the
    injected beads move with the liquid. The case as run says both method and sink."""
    out = tmp_path / "vans_inj"
    sets = ['coupling.method="vans"', "coupling.smoothing_length=3e-3", 'fluid.scheme="coupled"']
    sets.append("time.t_end=0.04")
    args = ["run", str(ROOT / "demos/cases/filter_small.toml"), "--out", str(out)]
    assert main(args + [a for x in sets for a in ("--set", x)]) == 0
    series = rows(out)
    assert int(series[0]["particles"]) == 0 and int(series[-1]["injected"]) > 0
    assert float(series[-1]["max_particle_speed"]) > 0
    ran = (out / "case.toml").read_text()
    assert 'method = "vans"' in ran and 'unresolved_sink = "vans"' in ran


def test_a_projection_case_runs_like_the_coupled(case_file, tmp_path):
    """fluid.scheme = "projection": the first 20 ms of the case (the disks fall through
    the liquid, no contact yet) give the coupled scheme's particle paths to within 2 %
    of their displacement."""
    paths = {}
    for scheme in ("coupled", "projection"):
        out = tmp_path / scheme
        sets = [f'fluid.scheme="{scheme}"', "time.t_end=0.02"]
        args = ["run", str(case_file), "--out", str(out)]
        assert main(args + [a for x in sets for a in ("--set", x)]) == 0
        paths[scheme] = (particles_at(out, 0), particles_at(out, -1))
    (x0, xc), (_, xp) = paths["coupled"], paths["projection"]
    moved = np.linalg.norm(xc - x0, axis=1)
    gap = np.linalg.norm(xp - xc, axis=1)
    print("displacement", moved, "coupled - projection", gap)
    assert moved.min() > 1e-4 and np.all(gap < 0.02 * moved)


def particles_at(out: Path, k: int) -> np.ndarray:
    """Positions (N, 3) in the k-th .vtp of the particle collection."""
    return particle_arrays(out, k)["Points"].reshape(-1, 3)
