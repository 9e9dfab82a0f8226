"""A fixed bed of unresolved spheres (3D), in the Brinkman method's averaged sink and in
VANS: the bed's interior pressure gradient is Ergun's with the Gidaspow closure, and the
channel's momentum balances (demos/packed_bed.py is the full study, Re 0.1 to 100)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest
from mpi4py import MPI

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("packed_bed", ROOT / "demos" / "packed_bed.py")
bed = importlib.util.module_from_spec(_spec)
sys.modules["packed_bed"] = bed  # (its dataclass looks its module up)
_spec.loader.exec_module(bed)


def run(re, shape=None, **kw):
    return bed.bed_pressure_drop(re, shape or bed.lattice_bed(1), "gidaspow", MPI.COMM_WORLD, **kw)


@pytest.fixture(scope="module")
def random_bed():
    return bed.random_bed(1)


@pytest.mark.validation
@pytest.mark.parametrize(
    "method, model",
    [("vans", "A"), ("vans", "B"), ("brinkman", "A")],
    ids=["vans-A", "vans-B", "averaged"],
)
def test_random_bed_follows_ergun(random_bed, method, model):
    """A random packing (3648 spheres of 2 mm cut out of a settled bed of 100,000,
    porosity 0.406 by sampling), 12 d wide and 18 d deep, free-slip sides, with the
    exact-overlap void fraction on cells of 1.2 d (the P1 void fraction averages over a
    node's patch of cells): the interior pressure drop within 5 % of Ergun, and dp A =
    the particles' whole force to the sections' sampling (measured 1.4e-5).
    In VANS model A measured -3.5 % at Re = 0.1 (-3.5 % at Re = 1 in the demo); model B
    (the drag over alpha, -grad p in the liquid) -2.9 %. The Brinkman method's averaged
    sink (superficial velocity, the pressure fraction phi_u projected onto P1 as the
    closures' void fraction, the pressure-gradient force its adjoint) -2.9 % (-5.1 %
    with the raw cell-wise solid fraction as phi_u)."""
    assert random_bed.porosity == pytest.approx(0.406, abs=0.002)
    r = run(0.1, random_bed, method=method, kernel="overlap", vans_model=model)
    assert r["void"] == pytest.approx(random_bed.porosity, abs=0.01)
    assert r["dp_bulk"] == pytest.approx(r["ergun_bulk"], rel=0.05)
    assert r["dp"] * r["area"] == pytest.approx(r["force_x"], rel=1e-3)


@pytest.mark.validation
def test_vans_bed_interior_follows_ergun():
    """The same bed in VANS (the spread solid fraction as the fluid's void fraction, P1;
    the drag at the interstitial slip; -alpha grad p in the fluid): the interior within
    5 % of Ergun (measured -2.4 %); the momentum balance holds to the P1 projection of
    the void fraction's adjoint (measured 2e-5, the sections' sampling; a pressure-gradient
    force that is not the adjoint of the P1 projection misses it by 0.7 %)."""
    r = run(0.1, method="vans")
    assert r["dp_bulk"] == pytest.approx(r["ergun_bulk"], rel=0.05)
    assert r["dp"] * r["area"] == pytest.approx(r["force_x"], rel=1e-3)


@pytest.mark.validation
def test_vans_bed_by_the_projection_scheme_is_newtons():
    """The same bed in VANS stepped by the pressure-correction scheme to its steady
    state (11 steps): the interior pressure drop within 5 % of Ergun and within 1e-4 of
    the Newton solve's (measured 2.3e-5: the projection scheme's steady state is SUPG
    without grad-div), the momentum balance as tight (measured 1.2e-5)."""
    newton = run(0.1, method="vans")
    r = run(0.1, method="vans", scheme="projection", max_it=200)
    assert r["iterations"] < 200
    assert r["dp_bulk"] == pytest.approx(r["ergun_bulk"], rel=0.05)
    assert r["dp_bulk"] == pytest.approx(newton["dp_bulk"], rel=1e-4)
    assert r["dp"] * r["area"] == pytest.approx(r["force_x"], rel=1e-3)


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
