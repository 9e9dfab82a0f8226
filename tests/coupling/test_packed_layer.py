"""A packed layer of disks resists the flow alike whether its particles are resolved or
not, when the unresolved ones' sink is averaged over a ball of radius 2 d
(``unresolved_sink = "averaged"``); point forces do not (demos/packed_layer.py is the
full study)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest
from mpi4py import MPI

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("packed_layer", ROOT / "demos" / "packed_layer.py")
layer = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(layer)


@pytest.fixture(scope="module")
def positions():
    return layer.settled_layer()


@pytest.mark.validation
def test_unresolved_layer_resists_like_the_resolved_one(positions):
    """Gidaspow (Ergun), ball radius 2 d, at d/h = 1 and 2: within 10 % of the resolved
    layer at d/h = 4 (measured -7.2 % and -2.2 %), and no jump at the resolved threshold
    (d/h = 2 unresolved against 3 resolved: measured 1.4 %); the layer holds the
    liquid's pressure drop, dp H = the particles' whole force (free-slip sides, uniform
    flow; measured to 4e-7); point forces at d/h = 2 give less than a tenth (their
    resistance saturates)."""
    comm = MPI.COMM_WORLD
    runs = [
        layer.layer_pressure_drop(r, "gidaspow", positions, comm, 2 * layer.D, "averaged")
        for r in (1.0, 2.0)
    ]
    resolved = {r: layer.layer_pressure_drop(r, "gidaspow", positions, comm) for r in (3.0, 4.0)}
    assert resolved[4.0]["resolved"] == 1.0 and runs[1]["resolved"] == 0.0
    for run in runs:
        assert run["dp"] == pytest.approx(resolved[4.0]["dp"], rel=0.1)
        assert run["dp"] * layer.H == pytest.approx(run["force_x"], rel=1e-5)
    assert runs[1]["dp"] == pytest.approx(resolved[3.0]["dp"], rel=0.05)
    point = layer.layer_pressure_drop(2.0, "gidaspow", positions, comm)["dp"]
    assert 0 < point < 0.1 * runs[1]["dp"]
