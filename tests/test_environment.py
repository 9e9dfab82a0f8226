"""The environment's own tools: ``tools/bin/with-display`` (tools/run puts it in front
of every command) gives the command a display and its standard input, passes SIGTERM
sent to it on to the command and exits with the command's status."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

WITH_DISPLAY = Path(__file__).resolve().parents[1] / "tools" / "bin" / "with-display"

CHILD = (
    "import os, signal, sys, time\n"
    "signal.signal(signal.SIGTERM, lambda *a: sys.exit(42))\n"
    "print(os.environ['DISPLAY'], flush=True)\n"
    "time.sleep(60)\n"
)


@pytest.mark.skipif(
    not any((Path(d) / "Xvfb").exists() for d in os.environ.get("PATH", "").split(":")),
    reason="no Xvfb",
)
def test_with_display_passes_sigterm_on_and_keeps_the_exit_status():
    p = subprocess.Popen(
        [str(WITH_DISPLAY), sys.executable, "-c", CHILD], stdout=subprocess.PIPE, text=True
    )
    display = p.stdout.readline().strip()
    assert display.startswith(":")
    p.send_signal(signal.SIGTERM)  # to the wrapper alone, as kill PID or timeout send it
    assert p.wait(timeout=20) == 42  # the command got it and its status came back
    n = display[1:]
    assert not Path(f"/tmp/.X{n}-lock").exists()  # its Xvfb stopped


def test_with_display_keeps_the_commands_stdin():
    """``tools/run python3 - <<EOF``, ``tools/run bash``: the command reads tools/run's
    standard input (a command put in the background would read /dev/null)."""
    r = subprocess.run(
        [str(WITH_DISPLAY), sys.executable, "-c", "import sys; print(sys.stdin.read())"],
        input="from the pipe",
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert r.returncode == 0 and r.stdout.strip() == "from the pipe"


def test_with_display_starts_the_command_with_sigint_at_its_default():
    """A Ctrl-C must reach the command and what it starts: a shell's background job
    would start with SIGINT ignored, and a shell it runs (tools/bin/mpirun) could then
    not trap it."""
    probe = "import signal; print(signal.getsignal(signal.SIGINT) is signal.default_int_handler)"
    r = subprocess.run(
        [str(WITH_DISPLAY), sys.executable, "-c", probe], capture_output=True, text=True
    )
    assert r.returncode == 0 and r.stdout.strip() == "True"
