"""How unresolved particles act on the fluid and the fluid on them: one class per
method (``unresolved_sink``), each behind the protocol of ``base.UnresolvedSink``.

The registry below names each method's class (imported on first use: the case checker
reads the names without dolfinx). A new method is one new file with its class and one
line here.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass

__all__ = ["REGISTRY", "SinkEntry", "describe", "sink_class"]


@dataclass(frozen=True)
class SinkEntry:
    """A registered method: where its class lives, what it is in a few words (the case
    reference shows it), and whether it needs the volume-averaged fluid
    (``fem_dem.fluid.VANSSolver``) instead of the Brinkman one."""

    where: str  # "module:Class"
    summary: str
    volume_averaged: bool = False


REGISTRY: dict[str, SinkEntry] = {
    "drag": SinkEntry("fem_dem.coupling.sinks.point:PointForces", "point forces"),
    "penalty": SinkEntry("fem_dem.coupling.sinks.penalty:Penalty", "in chi_s as if resolved"),
    "averaged": SinkEntry(
        "fem_dem.coupling.sinks.averaged:Averaged", "dense regions: spread over a ball"
    ),
    "vans": SinkEntry(
        "fem_dem.coupling.sinks.averaged:VolumeAveraged",
        "the volume-averaged fluid and coupling",
        volume_averaged=True,
    ),
    "one_way": SinkEntry("fem_dem.coupling.sinks.one_way:OneWay", "no reaction on the fluid"),
}


def describe() -> str:
    """The methods in a line: ``name (summary), ...``."""
    return ", ".join(f"{name} ({e.summary})" for name, e in REGISTRY.items())


def sink_class(name: str):
    """The class of the method ``name`` (a key of ``REGISTRY``)."""
    if name not in REGISTRY:
        raise ValueError(f"unknown unresolved sink {name!r}: one of {tuple(REGISTRY)}")
    module, cls = REGISTRY[name].where.split(":")
    return getattr(importlib.import_module(module), cls)
