"""``fem-dem run`` never loses a result: an output folder that holds an earlier run is
refused unless ``--overwrite`` (and then emptied only once the new run is set up), a
resume of a finished run changes nothing, a folder that cannot be written is refused
before anything is deleted, and a signal during set-up exits cleanly."""

from __future__ import annotations

import hashlib
import json
import os
import signal
from contextlib import contextmanager
from pathlib import Path

import pytest

from fem_dem import run as runner
from fem_dem.cli import main
from fem_dem.run import lifecycle

from .test_run import CASE


@contextmanager
def sigint_during_set_up():
    """A SIGINT to this process while the run builds its mesh (during set-up)."""
    real = lifecycle.build_mesh

    def interrupted(*args):
        os.kill(os.getpid(), signal.SIGINT)
        return real(*args)

    lifecycle.build_mesh = interrupted
    try:
        yield
    finally:
        lifecycle.build_mesh = real


# the channel case of test_run, 4 steps of 2 ms, a checkpoint every 2
SHORT = CASE.replace("t_end = 0.08", "t_end = 0.008").replace(
    "checkpoint_every = 5", "checkpoint_every = 2"
)


@pytest.fixture(scope="module")
def case_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("case") / "channel.toml"
    p.write_text(SHORT)
    return p


def contents(out: Path) -> dict:
    """Every file under ``out`` and the hash of its bytes."""
    return {
        str(p.relative_to(out)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(out.rglob("*"))
        if p.is_file()
    }


@pytest.fixture(scope="module")
def finished(case_file, tmp_path_factory):
    """A finished run's folder and its files' hashes."""
    out = tmp_path_factory.mktemp("finished")
    assert main(["run", str(case_file), "--out", str(out)]) == 0
    return out, contents(out)


def test_a_folder_with_an_earlier_run_is_refused(finished, case_file, capsys):
    out, before = finished
    assert main(["run", str(case_file), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "holds the outputs of an earlier run" in err and "--overwrite" in err
    assert contents(out) == before


def test_resuming_a_finished_run_changes_nothing(finished, case_file, capsys):
    out, before = finished
    for extra in ([], ["--set", "time.t_end=0.004"]):
        assert main(["run", str(case_file), "--out", str(out), "--resume", *extra]) == 0
        said = capsys.readouterr().out
        assert "nothing to do" in said and "time.t_end" in said
        assert contents(out) == before


def test_a_finished_run_resumed_to_a_later_end_continues(finished, case_file, tmp_path):
    out, _ = finished
    copy = tmp_path / "copy"
    copy.mkdir()
    for p in out.rglob("*"):
        if p.is_file():
            (copy / p.relative_to(out)).parent.mkdir(parents=True, exist_ok=True)
            (copy / p.relative_to(out)).write_bytes(p.read_bytes())
    later = ["--set", "time.t_end=0.012"]
    assert main(["run", str(case_file), "--out", str(copy), "--resume", *later]) == 0
    s = json.loads((copy / "summary.json").read_text())
    assert s["status"] == "finished" and s["t"] == pytest.approx(0.012) and s["steps"] == 6
    assert s["final"]["particles"] == 6 and s["final"]["t"] == pytest.approx(0.012)


def test_overwrite_replaces_the_earlier_run_once_set_up(finished, case_file, tmp_path):
    out, _ = finished
    copy = tmp_path / "copy"
    copy.mkdir()
    (copy / "run.log").write_text("an earlier run\n")
    (copy / "notes.txt").write_text("the user's own file\n")
    (copy / "snapshot_00000099.png").write_bytes(b"old")
    # interrupted during set-up (the mesh being built): nothing is touched
    with sigint_during_set_up():  # the mesh being built
        code = main(["run", str(case_file), "--out", str(copy), "--overwrite"])
    assert code == 130
    assert (copy / "run.log").read_text() == "an earlier run\n"
    assert (copy / "snapshot_00000099.png").exists()
    # set up: the earlier run's files go, the user's own stay
    assert main(["run", str(case_file), "--out", str(copy), "--overwrite"]) == 0
    assert not (copy / "snapshot_00000099.png").exists()
    assert (copy / "notes.txt").read_text() == "the user's own file\n"
    log = (copy / "run.log").read_text()
    assert "an earlier run" not in log and log.startswith("fem-dem run")
    assert json.loads((copy / "summary.json").read_text())["status"] == "finished"


def test_resume_and_overwrite_together_are_refused(case_file, tmp_path, capsys):
    assert main(["run", str(case_file), "--out", str(tmp_path), "--resume", "--overwrite"]) == 2
    assert "give one of them" in capsys.readouterr().err


def test_a_folder_that_cannot_be_written_is_refused_before_anything_goes(
    finished, case_file, tmp_path, capsys, monkeypatch
):
    out, _ = finished
    copy = tmp_path / "copy"
    copy.mkdir()
    (copy / "timeseries.csv").write_text("t\n0\n")
    (copy / "checkpoint").write_text("not a folder")
    assert main(["run", str(case_file), "--out", str(copy), "--overwrite"]) == 2
    assert "is a file where the run writes a folder" in capsys.readouterr().err
    assert (copy / "timeseries.csv").read_text() == "t\n0\n"
    # an output 'folder' that is a file; one that cannot be made
    assert main(["run", str(case_file), "--out", str(copy / "timeseries.csv")]) == 2
    assert "is a file, not a folder" in capsys.readouterr().err
    monkeypatch.setenv("FEM_DEM_SHARED", "")  # as on a Debian 13 host
    assert main(["run", str(case_file), "--out", "/proc/fem-dem-test"]) == 2
    err = capsys.readouterr().err
    assert "cannot write in /proc/fem-dem-test" in err
    assert "run.log" not in err


def test_an_output_folder_the_host_cannot_see_is_refused(case_file, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("FEM_DEM_SHARED", f"{tmp_path / 'checkout'}:/tmp")
    target = Path("/var/tmp/fem-dem-test-out")
    assert main(["run", str(case_file), "--out", str(target)]) == 2
    assert "only" in capsys.readouterr().err and not target.exists()
    assert runner.outside_checkout(tmp_path / "checkout" / "output" / "x") is None
    # '..' leaves the shared folder however it is written
    monkeypatch.setenv("FEM_DEM_SHARED", str(tmp_path / "checkout"))
    assert runner.outside_checkout(tmp_path / "checkout" / ".." / "x") is not None


def test_a_damaged_case_json_refuses_the_resume_with_a_message(finished, tmp_path, capsys):
    out, _ = finished
    copy = tmp_path / "copy"
    for p in out.rglob("*"):
        if p.is_file():
            (copy / p.relative_to(out)).parent.mkdir(parents=True, exist_ok=True)
            (copy / p.relative_to(out)).write_bytes(p.read_bytes())
    (copy / "checkpoint" / "case.json").write_text("{")
    case = copy / "case.toml"
    later = ["--set", "time.t_end=0.012"]
    assert main(["run", str(case), "--out", str(copy), "--resume", *later]) == 2
    err = capsys.readouterr().err
    assert "case.json is damaged" in err and "Traceback" not in err


def test_the_internal_folder_of_another_run_is_refused_as_out(finished, case_file, capsys):
    out, before = finished
    assert main(["run", str(case_file), "--out", str(out / "checkpoint")]) == 2
    assert "is the checkpoint/ folder of the run in" in capsys.readouterr().err
    assert contents(out) == before


def test_a_file_named_like_an_output_folder_is_named_first(case_file, tmp_path, capsys):
    (tmp_path / "checkpoint").write_text("not mine")
    assert main(["run", str(case_file), "--out", str(tmp_path)]) == 2
    assert "is a file where the run writes a folder" in capsys.readouterr().err


def test_a_refused_or_interrupted_fresh_run_leaves_no_folder(case_file, tmp_path, capsys):
    target = tmp_path / "new" / "run"
    with sigint_during_set_up():
        assert main(["run", str(case_file), "--out", str(target)]) == 130
    assert not (tmp_path / "new").exists()


def test_a_finished_run_resumed_with_an_end_its_checks_refuse_does_nothing(finished, capsys):
    """A shorter t_end that a check refuses (here: not a whole number of steps; an
    injection that would start after it) on a resume of a finished run: still nothing
    to do, exit 0, nothing changed."""
    out, before = finished
    case = out / "case.toml"
    shorter = ["--set", "time.t_end=0.003"]
    assert main(["run", str(case), "--out", str(out), "--resume", *shorter]) == 0
    assert "nothing to do" in capsys.readouterr().out
    assert contents(out) == before
