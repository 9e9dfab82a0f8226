"""A run's output folder: whether it may be used, what an earlier run left in it, and
its checkpoints."""

from __future__ import annotations

import json
import os
from pathlib import Path

from fem_dem import case as cs
from fem_dem import environment
from fem_dem.constants import reached
from fem_dem.run.errors import CaseError


# ----------------------------------------------------------------------- checkpoints
def restore_newest_valid(sim, directory: Path) -> float:
    """``Simulation.restore``: the newest checkpoint in ``directory`` whose files all load
    (a damaged newest one skipped, with a warning); none that loads is a refused resume
    (CaseError). Collective."""
    try:
        return sim.restore(directory)
    except (ValueError, FileNotFoundError) as e:
        raise CaseError(f"--resume: {e}") from None


# ----------------------------------------------------------------------- the folder
# what a run writes in its output folder (files and folders, glob patterns)
RUN_OUTPUTS = (
    "checkpoint",
    "fields",
    "particles",
    "fields.xdmf",
    "particles.pvd",
    "timeseries.csv",
    "timeseries.png",
    "summary.json",
    "case.toml",
    "run.log",
    "snapshot_*.png",
)


class SetupInterrupted(BaseException):
    """SIGINT or SIGTERM while the run is being set up."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


def interrupt_setup(signum, frame):
    raise SetupInterrupted(signum)


class NothingToDo(Exception):
    """A resume whose checkpoint is at or past t_end already: nothing is run or written
    (exit code 0)."""


def earlier_outputs(out: Path) -> list[Path]:
    """The outputs of an earlier run in the folder ``out`` (none if it does not exist)."""
    if not out.is_dir():
        return []
    return sorted(p for pattern in RUN_OUTPUTS for p in out.glob(pattern))


def fresh_folder_problem(out: Path, overwrite: bool) -> str | None:
    """Why a fresh run cannot write into ``out`` (a message naming the fix), or None.
    Tries a file in it (and in its folders there); deletes nothing and leaves nothing:
    a folder made for the try is removed again (the run makes it once set up)."""
    if out.exists() and not out.is_dir():
        return f"--out {out} is a file, not a folder: choose another --out"
    if out.name in ("checkpoint", "fields", "particles") and earlier_outputs(out.parent):
        return (
            f"--out {out} is the {out.name}/ folder of the run in {out.parent}: choose a "
            "folder of its own"
        )
    for name in ("checkpoint", "fields", "particles"):
        if (out / name).exists() and not (out / name).is_dir():
            return f"{out / name} is a file where the run writes a folder: move it away"
    earlier = earlier_outputs(out)
    if earlier and not overwrite:
        names = ", ".join(p.name for p in earlier[:5]) + (", ..." if len(earlier) > 5 else "")
        return (
            f"{out} holds the outputs of an earlier run ({names}); nothing was changed. "
            "Continue that run with --resume, choose another --out, or pass --overwrite to "
            "replace them"
        )
    made = [p for p in (out, *out.parents) if not p.exists()]  # what the try would make
    try:
        for folder in (out, out / "checkpoint", out / "fields", out / "particles"):
            if folder != out and not folder.exists():
                continue
            try:
                folder.mkdir(parents=True, exist_ok=True)
                probe = folder / f".fem-dem-write-test-{os.getpid()}"
                probe.write_text("")
                probe.unlink()
            except OSError as e:
                return f"cannot write in {folder} ({e.strerror}): choose another --out"
    finally:
        for p in made:  # innermost first
            try:
                p.rmdir()
            except OSError:
                pass
    return None


def outside_checkout(out: Path) -> str | None:
    """Under ``tools/run``'s Debian 13 root only the checkout and /tmp are the host's: an
    output folder elsewhere would be written inside the root, out of the user's sight.
    The message saying so, or None (on the host itself, or in a shared folder)."""
    if not environment.not_on_host(out, writable=True):
        return None
    shared = " and ".join(map(str, environment.host_folders(writable=True)))
    return (
        f"--out {out}: under tools/run only {shared} are shared with the host; a folder "
        "elsewhere would be written inside the Debian 13 root, not where you look for it. "
        "Give a folder inside the checkout (for example output/NAME)"
    )


def kept_checkpoint(ck: Path) -> tuple[str, float, int] | None:
    """The complete checkpoint ``ck/latest`` names: (folder name, t, step), or None."""
    try:
        name = (ck / "latest").read_text().strip()
        meta = json.loads((ck / name / "meta.json").read_text())
        return name, float(meta["t"]), int(meta["steps"])
    except (OSError, ValueError, KeyError):
        return None


def nothing_to_do(case: cs.Case, out: Path) -> str | None:
    """The message of a resume with nothing to do: the checkpoint in ``out`` belongs to
    this case and is at or past its t_end; None otherwise (also when the folder or its
    case.json cannot tell)."""
    ck = Path(out) / "checkpoint"
    try:
        stored = json.loads((ck / "case.json").read_text())["fingerprint"]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    kept = kept_checkpoint(ck)
    t_end, dt = case.time.t_end, case.time.dt
    if stored != cs.fingerprint(case) or kept is None or not reached(kept[1], t_end, dt):
        return None
    _, t, step = kept
    return (
        f"nothing to do: the run in {out} is at t = {t:.6g} s (step {step}), at or past "
        f"time.t_end = {t_end:g} s; its outputs are left as they are. To continue it, "
        f"resume with a later end (--resume --set time.t_end=T, T > {t:.6g})"
    )
