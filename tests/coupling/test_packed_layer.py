"""A packed layer of unresolved disks resists the flow as its dense closure says, on
any mesh, when the particles' sink is averaged over a ball (``unresolved_sink =
"averaged"``); point forces do not (demos/packed_layer.py is the full study)."""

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
def test_averaged_layer_is_mesh_independent(positions):
    """Gidaspow at d/h = 1 and 2: the same pressure drop within 8 % (measured 5 %); the
    layer holds the liquid's pressure drop, dp H = the particles' whole force (drag and
    pressure-gradient force; free-slip sides, uniform flow); the point forces' layer,
    at d/h = 2, resists less than a tenth as much (their resistance saturates)."""
    comm = MPI.COMM_WORLD
    runs = [
        layer.layer_pressure_drop(r, "gidaspow", positions, comm, layer.D, "averaged")
        for r in (1.0, 2.0)
    ]
    assert runs[1]["dp"] == pytest.approx(runs[0]["dp"], rel=0.08)
    for run in runs:
        assert run["dp"] * layer.H == pytest.approx(run["force_x"], rel=1e-5)  # 4e-7
    point = layer.layer_pressure_drop(2.0, "gidaspow", positions, comm)["dp"]
    assert 0 < point < 0.1 * runs[1]["dp"]
