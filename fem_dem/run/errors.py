"""How a run ends: exit codes, a refused case (CaseError), a running check's stop (Stop), and the
running checks' thresholds."""

from __future__ import annotations

import signal

EXIT_OK, EXIT_ERROR, EXIT_CASE, EXIT_STOPPED = 0, 1, 2, 3
EXIT_SIGNAL = {signal.SIGINT: 130, signal.SIGTERM: 143}
CAP_STEPS = 50  # consecutive steps at the contact solver's cap before the run warns
SPEED_FACTOR = 20.0  # the automatic speed limit: this times the case's velocity scale
TOUCH = 0.02  # deposit: touching means a gap below this fraction of the smaller radius


class CaseError(Exception):
    """A case that cannot be run (reported without a traceback, exit code 2)."""


class Stop(Exception):
    """A running check failed: stop the run (exit code 3). ``finite``: the state is
    finite, worth a checkpoint."""

    def __init__(self, message: str, finite: bool = True):
        super().__init__(message)
        self.finite = finite
