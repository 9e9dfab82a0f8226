"""A fixed bed of unresolved spheres (3D), in the Brinkman method's averaged sink and in
VANS: the bed's interior pressure gradient is Ergun's with the Gidaspow closure, and the
channel's momentum balances (demos/packed_bed.py is the full study, Re 0.1 to 100)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest
from mpi4py import MPI

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("packed_bed", ROOT / "demos" / "packed_bed.py")
bed = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bed)


def run(re, **kw):
    return bed.bed_pressure_drop(re, 1, "gidaspow", MPI.COMM_WORLD, **kw)


@pytest.mark.validation
def test_vans_bed_interior_follows_ergun():
    """The same bed in VANS (the spread solid fraction as the fluid's void fraction, P1;
    the drag at the interstitial slip; -alpha grad p in the fluid): the interior within
    5 % of Ergun (measured -2.4 %); the momentum balance holds to the P1 projection of
    the void fraction (measured 0.7 %: the fluid's alpha is not exactly one minus the
    particles' spread volume)."""
    r = run(0.1, method="vans")
    assert r["dp_bulk"] == pytest.approx(r["ergun_bulk"], rel=0.05)
    assert r["dp"] * r["area"] == pytest.approx(r["force_x"], rel=0.02)


@pytest.mark.validation
def test_bed_interior_follows_ergun():
    """Re = 0.1, one mesh cube per lattice spacing (d/h = 0.57; each cube holds one
    sphere's volume, so the void fraction the particles see is the bed's, 0.502):
    the interior pressure drop within 5 % of Ergun (measured -2.5 %; -2.6 % at Re = 10,
    -3.5 % at Re = 100 in the demo), the whole bed's lower (its end layers' balls reach
    out of the bed: measured -12 %); dp A = the particles' whole force (free-slip
    sides: no wall friction), measured to 3e-5."""
    r = run(0.1)
    assert r["void"] == pytest.approx(0.5, abs=0.005)
    assert r["dp_bulk"] == pytest.approx(r["ergun_bulk"], rel=0.05)
    assert 0.8 * r["ergun"] < r["dp"] < r["ergun"]
    assert r["dp"] * r["area"] == pytest.approx(r["force_x"], rel=1e-4)
