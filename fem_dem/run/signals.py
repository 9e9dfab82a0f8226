"""Stopping a run on a signal, serially and under mpirun (whose Open MPI 5 cannot
forward SIGINT or SIGTERM: tools/bin/mpirun sends SIGUSR1 / SIGUSR2 instead)."""

from __future__ import annotations

import json
import os
import shutil
import signal
import time
from pathlib import Path

from fem_dem.run.errors import (
    EXIT_ERROR,
    EXIT_SIGNAL,
)
from fem_dem.run.folder import (
    SetupInterrupted,
    kept_checkpoint,
)
from fem_dem.run.outputs import (
    atomic_write,
    series_summary,
)

# ----------------------------------------------------------------------- signals
# Open MPI 5's mpirun (PRRTE 3.0) cannot forward SIGINT or SIGTERM: on either it kills its
# ranks (SIGCONT, 0.25 s later SIGTERM, 0.25 s later SIGKILL; no parameter sets the
# delays) and exits 1, too soon for a step to end. It forwards SIGUSR1 and SIGUSR2 to
# every rank; tools/bin/mpirun (the mpirun of tools/run) turns SIGINT / SIGTERM into
# those, and a run takes them as SIGINT / SIGTERM.
FORWARDED = {signal.SIGUSR1: signal.SIGINT, signal.SIGUSR2: signal.SIGTERM}
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, *FORWARDED)
# a run stopping at once (a second signal): how long (s) a rank waits for the others
# before it aborts the job (a rank may be held in a collective the others have left)
EXIT_GRACE = 5.0


# the processes that start MPI ranks (Open MPI 5 and 4): a SIGINT / SIGTERM that reaches
# a rank they started, rather than SIGUSR1 / SIGUSR2, is most likely their abort of the
# job, SIGKILL a fraction of a second later
MPI_LAUNCHERS = ("prterun", "prted", "mpirun", "mpiexec", "orterun", "orted")


class StopNow(KeyboardInterrupt):
    """A second SIGINT / SIGTERM (or SIGUSR1 / SIGUSR2) during a run, or one from an
    mpirun that is killing the ranks (``killed``): stop at once."""

    def __init__(self, signum: int, killed: bool = False):
        super().__init__(signum)
        self.signum, self.killed = signum, killed


def started_by_mpi_launcher() -> bool:
    """Whether this process's parent is mpirun (or its daemon), ``MPI_LAUNCHERS``."""
    try:
        return Path(f"/proc/{os.getppid()}/comm").read_text().strip() in MPI_LAUNCHERS
    except OSError:
        return False


def interrupt_setup_forwarded(signum, frame):
    """SIGUSR1 / SIGUSR2 during set-up: what SIGINT / SIGTERM do there."""
    raise SetupInterrupted(FORWARDED[signum])


def drop_unfinished_checkpoints(ck: Path) -> None:
    """Remove the checkpoint folders newer than the one ``ck/latest`` names (all of them
    if there is none): ``latest`` moves only once a checkpoint is complete, so those are
    a write that was cut short."""
    kept = kept_checkpoint(ck)
    for sub in ck.glob("step_*"):
        if kept is None or sub.name > kept[0]:
            shutil.rmtree(sub, ignore_errors=True)


def write_raw(path: Path | None, text: str) -> None:
    """Append ``text`` to stderr and to the file ``path`` (if given) with plain
    ``os.write`` calls: safe in a signal handler, which may run inside a write to the same
    stream (a buffered stream would raise a reentrant-call error)."""
    data = text.encode()
    fds = [2]
    try:
        if path is not None:
            fds.append(os.open(path, os.O_WRONLY | os.O_APPEND))
    except OSError:
        pass
    for fd in fds:
        try:
            os.write(fd, data)
        except OSError:  # a closed stderr (mpirun gone): the file still gets it
            pass
    for fd in fds[1:]:
        os.close(fd)


class SignalStops:
    """``Run``'s answers to signals: the first stops at the end of the step with a
    checkpoint, a second at once (``StopNow``), a third exits."""

    def _on_signal(self, signum, frame) -> None:
        """SIGINT or SIGTERM, or SIGUSR1 / SIGUSR2 (what mpirun forwards in their stead,
        ``FORWARDED``). The first: the run stops at the end of the step with a checkpoint
        (``_steps``), and rank 0 says so at once. A second, during the steps: StopNow, the
        run stops at once (``_stop_now``). One more while it stops: exit at once with the
        signal's exit code, nothing more written. A SIGINT / SIGTERM itself in a rank that
        mpirun started is mpirun killing the job (SIGKILL follows within 0.25 s): the
        run stops at once, to leave its summary."""
        sig = FORWARDED.get(signum, signum)
        if self._stopping_now:
            os._exit(EXIT_SIGNAL.get(sig, EXIT_ERROR))
        killed = self._under_launcher and signum not in FORWARDED
        if killed and self._running:
            self._signal = self._signal or sig
            self._stopping_now = True
            raise StopNow(sig, killed=True)
        if not self._signal:
            self._signal = sig
            if self.rank0:
                name = signal.Signals(sig).name
                k = kept_checkpoint(self.out / "checkpoint")
                kept = f"the last checkpoint, {k[0]} at t = {k[1]:.6g} s" if k else "no checkpoint"
                write_raw(
                    self.out / "run.log" if self._logf is not None else None,
                    f"fem-dem run: {name}: stopping at the end of this step with a checkpoint; "
                    f"{name} again stops at once, keeping the outputs so far and {kept}\n",
                )
            return
        if self._running:
            self._stopping_now = True
            raise StopNow(sig)

    def _stop_now(self, e: StopNow, t_wall0: float) -> int:
        """After a second signal: the run stops where it is, the step under way neither
        finished nor saved (an unfinished checkpoint write removed, the last complete
        checkpoint kept), the outputs written so far kept; rank 0 writes summary.json and
        the message at once. Under MPI the ranks then wait for each other, ``EXIT_GRACE``
        s at most (on a communicator of their own: a rank may be held in a collective the
        others have left); if one does not come, the job is aborted (MPI_Abort with the
        exit code), after a rank other than 0 has written the summary if rank 0 has not."""
        name = signal.Signals(e.signum).name
        code = EXIT_SIGNAL.get(e.signum, EXIT_ERROR)
        row = self.last_row
        last = f"step {row['step']} (t = {row['t']:.6g} s)" if row else "none"
        k = kept_checkpoint(self.out / "checkpoint")
        if k is None:
            kept = "no checkpoint was written: run it again without --resume"
        else:
            kept = f"the last checkpoint, {k[0]} (t = {k[1]:.6g} s), is kept: "
            kept += "continue with --resume"
        why = (
            f"{name} from mpirun, which kills its ranks 0.5 s after it gets SIGINT or SIGTERM "
            "(it cannot pass them on; tools/run's mpirun, tools/bin/mpirun, does)"
            if e.killed
            else f"second {name}"
        )
        self.status = f"interrupted ({name})"
        self.message = (
            f"{why}: stopped at once, the step under way lost; the last step done is {last}, "
            f"its outputs and those before are kept; {kept}"
        )
        if self.rank0:
            self._stop_record(code, t_wall0)
            self.log(f"fem-dem run: {self.message}", err=True)
        if self._all_ranks_here():
            return code
        if not self.rank0 and not self._stop_recorded():  # rank 0 is held elsewhere
            self._stop_record(code, t_wall0)
            write_raw(self.out / "run.log", f"fem-dem run: {self.message}\n")
        self.comm.Abort(code)
        return code

    def _stop_record(self, code: int, t_wall0: float) -> None:
        """``_stop_now``'s summary.json (no collective, no plot), the time series closed
        and an unfinished checkpoint write removed."""
        row = self.last_row
        if getattr(self, "series", None) is not None:
            self.series.close()
        drop_unfinished_checkpoints(self.out / "checkpoint")
        diag = {}
        try:
            diag = series_summary(self.out / "timeseries.csv", self.case)
        except Exception:  # the summary is written whatever happens
            pass
        # the last step done
        t, steps = row.get("t", self._start[0]), row.get("step", self._start[1])
        final = {k: v for k, v in row.items() if v != ""}
        summary = self.summary(code, t_wall0, t, steps, final, diag)
        atomic_write(self.out / "summary.json", json.dumps(summary, indent=1, default=str))

    def _stop_recorded(self) -> bool:
        """Whether summary.json holds this stop (rank 0 wrote it)."""
        try:
            s = json.loads((self.out / "summary.json").read_text())
        except (OSError, ValueError):
            return False
        return s.get("status") == self.status and s.get("message") == self.message

    def _all_ranks_here(self) -> bool:
        """Every rank in ``_stop_now`` within ``EXIT_GRACE`` s (True serially)."""
        if self._exit_comm is None:
            return True
        req = self._exit_comm.Ibarrier()
        t0 = time.monotonic()
        while not req.Test():
            if time.monotonic() - t0 > EXIT_GRACE:
                return False
            time.sleep(0.005)
        return True
