"""``fem-dem run`` on small real cases: the outputs, a run killed with SIGKILL and resumed
equals an uninterrupted one, a damaged newest checkpoint falls back to the older one,
a resume into another case is refused, SIGTERM checkpoints and exits, and the running
checks stop a run (a particle leaving through the inlet, a speed above the limit)."""

from __future__ import annotations

import csv
import json
import re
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
    assert s["t_start"] == 0.0
    assert s["final"]["particles"] == 6 and "dolfinx" in s["versions"]
    assert s["case"]["particles"]["count"] == 6
    # the steps' wall time by part: the fluid's and the DEM's parts there, and the parts
    # with what none covers ("other") add up to the steps' wall time
    parts = s["time_by_part"]
    assert {"fluid.assembly", "fluid.solve", "dem.contacts", "run.output", "other"} <= set(parts)
    assert abs(sum(v["share"] for v in parts.values()) - 1.0) < 1e-3
    steps_wall = sum(v["s"] for v in parts.values())
    assert 0 < steps_wall < s["wall_time_s"]
    assert all(abs(v["ms_per_step"] - 1e3 * v["s"] / 40) < 1e-3 for v in parts.values())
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
    # the resumed process's wall time is for its own steps: from the checkpoint on
    s = json.loads((out / "summary.json").read_text())
    at = re.search(r"resumed at t = ([0-9.]+) s", (out / "run.log").read_text()).group(1)
    assert s["t_start"] > 0 and f"{s['t_start']:.3f}" == at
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
    uninterrupted one, to the last digit (the checkpoint holds what the kept
    preconditioner was built from, and the resumed solver rebuilds it)."""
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


def ranks_and_one(mpi_tmp_path: Path, text: str, name: str, t_end: float, compare) -> None:
    """The case ``text`` (written as ``name``) run to ``t_end`` on this launch's ranks
    into ``two/``, and on rank 0 alone (COMM_SELF) into ``one/``, then
    ``compare(two_dir, one_dir)`` on rank 0 (a failure there fails every rank: no
    hang). Collective."""
    from fem_dem.run import Run

    comm = MPI.COMM_WORLD
    p = mpi_tmp_path / name
    if comm.rank == 0:
        p.write_text(text)
    comm.barrier()
    sets = [f"time.t_end={t_end}"]
    assert main(["run", str(p), "--out", str(mpi_tmp_path / "two"), "--set", *sets]) == 0

    def check():
        case, problems = cs.load(p, sets)
        assert not problems
        assert Run(case, mpi_tmp_path / "one", comm=MPI.COMM_SELF, quiet=True).execute() == 0
        compare(mpi_tmp_path / "two", mpi_tmp_path / "one")

    on_rank0(check, comm)


@pytest.mark.mpi
@pytest.mark.skipif(MPI.COMM_WORLD.size < 2, reason="needs mpirun -n 2")
def test_two_ranks_run_the_case_like_one(mpi_tmp_path):
    """Under mpirun -n 2 the case runs, writes its outputs once, and its pressure drop
    and particles agree with a serial run (rank 0, COMM_SELF) to 1e-8 relative; no
    collisions in 10 steps."""

    def compare(two_dir, one_dir):
        two, one = rows(two_dir), rows(one_dir)
        assert len(two) == len(one) == 10
        for a, b in zip(two, one, strict=True):
            for k in ("dp_inlet_outlet", "kinetic_energy", "max_fluid_speed"):
                assert float(a[k]) == pytest.approx(float(b[k]), rel=1e-8)
        np.testing.assert_allclose(
            final_particles(two_dir), final_particles(one_dir), rtol=1e-8, atol=1e-14
        )
        s = json.loads((two_dir / "summary.json").read_text())
        assert s["ranks"] == 2

    ranks_and_one(mpi_tmp_path, CASE, "channel.toml", 0.02, compare)


@pytest.mark.mpi
@pytest.mark.skipif(MPI.COMM_WORLD.size < 2, reason="needs mpirun -n 2")
def test_a_run_resumes_on_another_number_of_ranks(mpi_tmp_path):
    """Started serially (rank 0, COMM_SELF) and resumed under mpirun -n 2, or started on
    2 ranks and resumed serially, the case gives the uninterrupted serial run's rows and
    particles to 1e-8 relative (no collisions in its 10 steps)."""
    from fem_dem.run import Run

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
    from fem_dem.run import running_checks

    monkeypatch.setattr(running_checks, "CAP_STEPS", 3)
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


def test_a_projection_run_does_not_depend_on_when_it_was_checkpointed(tmp_path):
    """The projection scheme keeps its velocity preconditioner over steps; a checkpoint
    holds what that preconditioner was built from, and writing one changes nothing: the
    case checkpointed every 5 steps, and checkpointed every 7, stopped at step 23 (a
    checkpoint at an arbitrary step, as SIGINT writes) and resumed, give the same time
    series and particles to the last digit."""
    case_file = tmp_path / "projection.toml"
    case_file.write_text(CASE + '\n[fluid]\nscheme = "projection"\n')
    ref, out = tmp_path / "every5", tmp_path / "every7"
    assert main(["run", str(case_file), "--out", str(ref)]) == 0
    other = ["--set", "output.checkpoint_every=7"]
    stop = ["--set", "time.t_end=0.046"]
    assert main(["run", str(case_file), "--out", str(out), *other, *stop]) == 0
    assert (out / "checkpoint" / "latest").read_text() == "step_00000023"
    assert main(["run", str(case_file), "--out", str(out), "--resume", *other]) == 0
    assert "resumed at t = 0.046 s (step 23)" in (out / "run.log").read_text()
    assert physics(rows(out)) == physics(rows(ref))  # every row, to the last digit
    np.testing.assert_array_equal(final_particles(out), final_particles(ref))


# the channel of CASE with no particles, for the fluid's blow-ups
LIQUID = CASE[: CASE.index("[particles]")] + CASE[CASE.index("[contacts]") :].replace(
    '[contacts]\nmodel = "nonsmooth"\n', '[particles]\nkind = "none"\n'
)


def blow_up(path: Path, scheme: str, cause: str, monkeypatch) -> tuple[int, str]:
    """Run the LIQUID case to a blow-up of its fluid in ``path``/out (``cause``: "time
    step" or "nan", test_a_fluid_blow_up_stops_the_run). Returns the exit code and the
    message expected."""
    from fem_dem.coupling import Simulation

    case_file = path / "liquid.toml"
    if MPI.COMM_WORLD.rank == 0:
        case_file.write_text(LIQUID + f'\n[fluid]\nscheme = "{scheme}"\n')
    MPI.COMM_WORLD.barrier()
    sets = ["time.t_end=1.0"]
    if cause == "time step":
        sets += ["time.dt=0.05", "boundary.inlet.velocity=5.0", "time.cfl_max=1000"]
        why = "the projection scheme's velocity solve diverged in the step to t = 0.1 s"
    else:
        step = Simulation.step

        def poisoned(sim):
            fl = sim.fluid
            if fl.n_steps == 2:
                fl.set_solution(u=np.full(fl.velocity_values().size, np.nan))
            step(sim)

        monkeypatch.setattr(Simulation, "step", poisoned)
        why = {
            "projection": "a non-finite value in the projection scheme's velocity solve in "
            "the step to t = 0.006 s (KSP DIVERGED_NANORINF",
            "coupled": "a non-finite value in the fluid linear solve at t = 0.006",
        }[scheme]
    args = ["run", str(case_file), "--out", str(path / "out")]
    return main(args + [a for x in sets for a in ("--set", x)]), why


def stopped_without_checkpoint(out: Path, why: str) -> None:
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "stopped" and s["exit_code"] == 3
    assert why in s["message"] and "reduce time.dt" in s["message"]
    assert not (out / "checkpoint" / "latest").exists()


@pytest.mark.parametrize(
    "scheme, cause", [("projection", "time step"), ("projection", "nan"), ("coupled", "nan")]
)
def test_a_fluid_blow_up_stops_the_run(tmp_path, capsys, monkeypatch, scheme, cause):
    """A blow-up of the fluid ends the run through the divergence path, with either
    scheme: exit 3, status "stopped", the cause and "reduce time.dt", no checkpoint of
    the broken state. The projection scheme at 50 ms steps and 5 m/s in (CFL 250: its
    velocity solve diverges in the second step); a NaN put into the velocity through
    the solver's public API before the third step (in the projection scheme's velocity
    solve; in the coupled scheme's matrix, whose factorization fails)."""
    code, why = blow_up(tmp_path, scheme, cause, monkeypatch)
    err = capsys.readouterr().err
    assert code == 3, err
    assert why in err and "reduce time.dt" in err and "Traceback" not in err
    stopped_without_checkpoint(tmp_path / "out", why)


@pytest.mark.mpi
@pytest.mark.skipif(MPI.COMM_WORLD.size < 2, reason="needs mpirun -n 2")
@pytest.mark.parametrize("cause", ["time step", "nan"])
def test_a_projection_blow_up_stops_the_run_on_two_ranks(mpi_tmp_path, monkeypatch, cause):
    """test_a_fluid_blow_up_stops_the_run's projection runs under mpirun -n 2: every rank
    takes the divergence path (exit 3 on both, no hang)."""
    code, why = blow_up(mpi_tmp_path, "projection", cause, monkeypatch)
    assert MPI.COMM_WORLD.allgather(code) == [3, 3]
    on_rank0(lambda: stopped_without_checkpoint(mpi_tmp_path / "out", why))


# ------------------------------------------------------------------ signals, mpirun
# a step that runs for minutes: the non-smooth solver at a tolerance it cannot reach and a
# cap of 1e9 sweeps (fem-dem check refuses both; the Python API runs them), a checkpoint
# every step
SLOW = [
    "contacts.tol=1e-300",
    "contacts.max_iterations=1000000000",
    "particles.jitter=0",
    "particles.spacing=1.0",
    "output.checkpoint_every=1",
]
RUN_SLOW = (
    "import sys\n"
    "from fem_dem import case as cs\n"
    "from fem_dem.run import Run\n"
    "case, problems = cs.load(sys.argv[1], sys.argv[3:])\n"
    "assert not problems, problems\n"
    "sys.exit(Run(case, sys.argv[2], argv=sys.argv[3:]).execute())\n"
)


def start(cmd: list) -> subprocess.Popen:
    """``cmd`` in a session (and process group) of its own, as a terminal runs a job."""
    return subprocess.Popen(
        cmd,
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


def finish(proc: subprocess.Popen, timeout: float) -> str:
    """Wait for ``proc``; its stderr. Past ``timeout`` s its process group is killed and
    the test fails."""
    import os

    try:
        return proc.communicate(timeout=timeout)[1]
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        pytest.fail(f"still running {timeout} s after the signal")


def wait_for(ready, timeout: float = 120.0) -> None:
    t0 = time.time()
    while not ready():
        assert time.time() - t0 < timeout, "the run did not get there"
        time.sleep(0.01)


def latest(out: Path) -> str | None:
    f = out / "checkpoint" / "latest"
    return f.read_text().strip() if f.exists() else None


def mpirun_of_tools_run() -> str:
    """The mpirun on PATH, which must be tools/bin/mpirun (tools/run puts it first)."""
    import shutil

    mpirun = shutil.which("mpirun")
    if mpirun is None:
        pytest.skip("no mpirun")
    assert Path(mpirun).resolve() == ROOT / "tools" / "bin" / "mpirun", mpirun
    return mpirun


def test_mpirun_passes_sigterm_and_ctrl_c_on_to_the_ranks(case_file, tmp_path):
    """Open MPI's mpirun kills its ranks on SIGINT or SIGTERM (SIGTERM, SIGKILL 0.25 s
    later; it exits 1); tools/run's mpirun (tools/bin/mpirun) passes them on (as SIGUSR1 /
    SIGUSR2, which mpirun forwards). ``mpirun -n 2 fem-dem run`` sent SIGTERM, then
    resumed and sent a Ctrl-C (SIGINT to its process group, as a terminal sends it), ends
    its step each time with a checkpoint, says so at once and at the end, writes
    summary.json and exits 143, then 130; a last resume runs on to its end."""
    import os
    import shutil

    mpirun = mpirun_of_tools_run()
    out = tmp_path / "mpi"
    fem_dem = ["fem-dem"] if shutil.which("fem-dem") else [sys.executable, "-m", "fem_dem.cli"]
    cmd = [mpirun, "-n", "2", *fem_dem, "run", str(case_file), "--out", str(out)]
    for resume, sig, code in ((False, signal.SIGTERM, 143), (True, signal.SIGINT, 130)):
        before = latest(out)
        proc = start(cmd + ["--set", "time.t_end=10.0"] + (["--resume"] if resume else []))
        wait_for(lambda b=before: latest(out) not in (None, b))  # a step or more run
        if sig == signal.SIGTERM:
            proc.send_signal(sig)  # kill -TERM <mpirun>
        else:
            os.killpg(proc.pid, sig)  # Ctrl-C
        err = finish(proc, 60)
        name = sig.name
        assert proc.returncode == code, err
        assert f"fem-dem run: {name}: stopping at the end of this step" in err
        assert f"fem-dem run: {name} at t = " in err and "checkpoint written" in err
        log = (out / "run.log").read_text()
        assert f"{name}: stopping at the end of this step" in log
        assert f"{name} at t = " in log.splitlines()[-1]
        s = json.loads((out / "summary.json").read_text())
        assert s["status"] == f"interrupted ({name})" and s["exit_code"] == code
        assert s["ranks"] == 2
        step = int(latest(out).split("_")[1])
        assert step == s["steps"] == len(rows(out))  # checkpointed where it stopped
    t_end = f"time.t_end={(step + 2) * 2e-3:.6g}"
    proc = start(cmd + ["--resume", "--set", t_end])
    err = finish(proc, 60)
    assert proc.returncode == 0, err
    assert [int(r["step"]) for r in rows(out)] == list(range(1, step + 3))


def stopped_at_once(out: Path, err: str) -> None:
    """What a second SIGINT leaves: the message (stderr and run.log) naming the last
    checkpoint, summary.json "interrupted (SIGINT)" at the last step done, no checkpoint
    of a later step, the outputs written so far."""
    assert "fem-dem run: second SIGINT: stopped at once" in err, err
    assert "Traceback" not in err
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "interrupted (SIGINT)" and s["exit_code"] == 130
    done = len(rows(out))
    assert s["steps"] == done
    assert s["message"] in (out / "run.log").read_text() and s["message"] in err
    kept = latest(out)
    if done:  # a checkpoint every step
        assert kept == f"step_{done:08d}"
        assert f"the last checkpoint, {kept} (t = {s['t']:.6g} s), is kept" in s["message"]
    else:
        assert kept is None and "no checkpoint was written" in s["message"]
    steps = sorted(p.name for p in (out / "checkpoint").glob("step_*"))
    assert steps[-1:] == ([kept] if kept else [])  # none newer than the one kept
    assert (out / "particles.pvd").exists() and (out / "fields.xdmf").exists()


def test_a_second_sigint_stops_a_long_step_at_once(case_file, tmp_path):
    """A step that would run for minutes in the non-smooth solver (SLOW): the first
    SIGINT asks for the end of the step, a second stops the run within seconds (the
    solver returns to Python between chunks of sweeps): exit 130, the message names the
    checkpoint kept, summary.json says interrupted, no checkpoint of the unfinished step."""
    out = tmp_path / "slow"
    proc = start([sys.executable, "-c", RUN_SLOW, str(case_file), str(out), *SLOW])
    wait_for(lambda: (out / "particles.pvd").exists())  # the steps have begun
    time.sleep(1.0)  # into the long step (serially the second: the first takes 0.2 s)
    proc.send_signal(signal.SIGINT)
    time.sleep(0.5)
    t0 = time.time()
    proc.send_signal(signal.SIGINT)
    err = finish(proc, 30)
    print(f"exit {time.time() - t0:.2f} s after the second SIGINT")
    assert time.time() - t0 < 5.0
    assert proc.returncode == 130, err
    assert "fem-dem run: SIGINT: stopping at the end of this step" in err
    stopped_at_once(out, err)


def test_a_second_ctrl_c_stops_both_ranks_at_once(case_file, tmp_path):
    """The same under tools/run's ``mpirun -n 2``, with Ctrl-C (SIGINT to the job's
    process group): both ranks leave within seconds, mpirun exits 130."""
    import os

    mpirun = mpirun_of_tools_run()
    out = tmp_path / "slow2"
    cmd = [mpirun, "-n", "2", sys.executable, "-c", RUN_SLOW, str(case_file), str(out), *SLOW]
    proc = start(cmd)
    wait_for(lambda: (out / "particles.pvd").exists())
    time.sleep(1.0)
    os.killpg(proc.pid, signal.SIGINT)
    time.sleep(0.5)
    t0 = time.time()
    os.killpg(proc.pid, signal.SIGINT)
    err = finish(proc, 30)
    print(f"exit {time.time() - t0:.2f} s after the second Ctrl-C")
    assert time.time() - t0 < 10.0
    assert proc.returncode == 130, err
    stopped_at_once(out, err)


def test_a_particle_too_fast_for_the_contacts_stops_the_run(case_file, tmp_path, capsys):
    """A non-smooth DEM step that would carry a particle over more than 10 diameters is
    refused by the DEM; the run stops through its running checks (exit 3, the reason,
    no checkpoint of the half-done step), not through the catch-all (exit 1)."""
    from fem_dem.run import Run

    case, problems = cs.load(case_file, ["time.t_end=0.01"])
    assert not problems

    def fling(run, restored):  # 5 m/s: 10 mm per 2 ms step, 16.7 diameters
        run.sim.dem.state.v[:, 0] = 5.0

    out = tmp_path / "fast"
    assert Run(case, out, on_start=fling, quiet=True).execute() == 3
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "stopped" and "diameters in one DEM step" in s["message"]
    assert not (out / "checkpoint" / "latest").exists()


def test_sigint_at_an_arbitrary_step_and_resume_equal_the_uninterrupted_run(tmp_path):
    """SIGINT at step 17 (no checkpoint step: they come every 5) writes a checkpoint
    there and exits 130; the resumed run equals the uninterrupted one to the last digit,
    with the projection scheme's kept preconditioner too."""
    import os

    from fem_dem.run import Run

    case_file = tmp_path / "projection.toml"
    case_file.write_text(CASE + '\n[fluid]\nscheme = "projection"\n')
    ref, out = tmp_path / "ref", tmp_path / "interrupted"
    assert main(["run", str(case_file), "--out", str(ref)]) == 0
    case, problems = cs.load(case_file, [])
    assert not problems

    def interrupt(run, step, output):
        if step == 17:
            os.kill(os.getpid(), signal.SIGINT)

    assert Run(case, out, on_step=interrupt, quiet=True).execute() == 130
    assert (out / "checkpoint" / "latest").read_text() == "step_00000017"
    assert main(["run", str(case_file), "--out", str(out), "--resume"]) == 0
    assert physics(rows(out)) == physics(rows(ref))  # every row, to the last digit
    np.testing.assert_array_equal(final_particles(out), final_particles(ref))


def test_a_checkpoint_folder_without_latest_resumes_from_its_newest(reference, case_file, tmp_path):
    """``latest`` is written last; a folder that lost it (a crash between a checkpoint's
    files and its pointer, a copy without it) resumes from its newest checkpoint that
    loads, and ``latest`` names it again."""
    out = tmp_path / "no_latest"
    assert main(["run", str(case_file), "--out", str(out), "--set", "time.t_end=0.04"]) == 0
    (out / "checkpoint" / "latest").unlink()
    assert main(["run", str(case_file), "--out", str(out), "--resume"]) == 0
    assert "resumed at t = 0.040 s (step 20)" in (out / "run.log").read_text()
    assert physics(rows(out)) == physics(rows(reference))


@pytest.mark.parametrize("damage", ["deleted", "cut", "torn"])
def test_a_resume_over_a_damaged_time_series_says_what_is_missing(
    reference, case_file, tmp_path, damage
):
    """The time series is not part of the checkpoint: a resume after it was deleted,
    cut short or torn keeps its whole rows up to the checkpoint, and says which steps are
    missing (they are not recomputed) instead of going on silently."""
    out = tmp_path / damage
    assert main(["run", str(case_file), "--out", str(out), "--set", "time.t_end=0.04"]) == 0
    ts = out / "timeseries.csv"
    text = ts.read_text()
    if damage == "deleted":
        ts.unlink()
    elif damage == "cut":
        ts.write_text("".join(text.splitlines(keepends=True)[:11]))  # steps 1-10
    else:
        ts.write_text(text[: len(text) // 2])  # a row torn in the middle
    assert main(["run", str(case_file), "--out", str(out), "--resume"]) == 0
    log = (out / "run.log").read_text()
    assert "timeseries.csv lacks" in log
    got = rows(out)
    steps = [int(r["step"]) for r in got]
    assert steps == sorted(set(steps)) and steps[-1] == 40  # whole rows, in order, to the end
    ref = {r["step"]: r for r in physics(rows(reference))}
    assert all(r == ref[r["step"]] for r in physics(got))  # the rows there are the run's
