"""Resolved regime: the DFG 2D-1 cylinder as a penalized particle approaches the
body-fitted drag as the mesh is refined with the penalty permeability."""

from __future__ import annotations

import pytest

from fem_dem.cases.penalized_cylinder import run_penalized_cylinder


@pytest.mark.validation
def test_penalized_cylinder_drag_converges():
    coarse = run_penalized_cylinder(K=1e-6, ny=21)
    fine = run_penalized_cylinder(K=1e-6, ny=41)
    print(
        f"c_D: h = {coarse.h:.4f}: {coarse.c_D:.4f} ({coarse.error:.2%}); "
        f"h = {fine.h:.4f}: {fine.c_D:.4f} ({fine.error:.2%})"
    )
    assert fine.error < coarse.error / 5
    assert fine.error < 0.01
