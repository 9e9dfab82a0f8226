"""Where a coupled step's wall time goes: seconds accumulated per named part.

``Simulation.step`` times its parts into its ``profile`` (injection, particles -> mesh,
the fluid's assembly and solve, forces, the DEM's neighbour lists, contacts and
integration, the outlet and checks), ``fem-dem run`` adds what happens between steps
(output, checkpoints, the time series, the running checks), and ``summary.json``
reports them (``time_by_part``) with what no part covers (``other``: Python between
the parts). Light module; the timer costs about a microsecond per part.
"""

from __future__ import annotations

import time
from collections import defaultdict
from contextlib import contextmanager

__all__ = ["StepProfile"]


class StepProfile:
    """Seconds per part, accumulated over steps (``part``, ``add``)."""

    def __init__(self):
        self.seconds: dict[str, float] = defaultdict(float)

    @contextmanager
    def part(self, name: str):
        """Time the block as part ``name``."""
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[name] += time.perf_counter() - t0

    def add(self, name: str, seconds: float) -> None:
        self.seconds[name] += seconds

    def snapshot(self) -> dict[str, float]:
        """The seconds per part so far (a copy)."""
        return dict(self.seconds)

    def report(self, total: float, steps: int, since: dict | None = None) -> dict:
        """``{part: {"s", "ms_per_step", "share"}}`` of the parts since ``since`` (a
        ``snapshot``; None: from the start), largest first, and ``other``: ``total``
        (the wall time of those steps) minus the parts."""
        since = since or {}
        parts = {k: v - since.get(k, 0.0) for k, v in self.seconds.items()}
        parts = {k: v for k, v in parts.items() if v > 0}
        parts["other"] = max(total - sum(parts.values()), 0.0)
        steps = max(steps, 1)
        return {
            k: {
                "s": round(v, 6),
                "ms_per_step": round(1e3 * v / steps, 4),
                "share": round(v / total, 4) if total > 0 else 0.0,
            }
            for k, v in sorted(parts.items(), key=lambda kv: -kv[1])
        }
