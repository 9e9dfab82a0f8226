"""Long studies (make test-slow): deeper 3D MMS, DFG 2D-1 to 0.1 %, non-smooth bed."""

from __future__ import annotations

import numpy as np
import pytest

from fem_dem.cases.dfg import run_dfg

from .test_mms import assert_rates, steady_errors


@pytest.mark.slow
@pytest.mark.mms
def test_steady_rates_3d_deeper():
    Ns = [4, 8, 12]
    E = np.array([steady_errors(3, N, True) for N in Ns])
    assert_rates(Ns, E, (2.8, 1.8, 1.8))


@pytest.mark.slow
@pytest.mark.validation
def test_dfg_all_three_within_0p1_percent():
    r = run_dfg(h_cylinder=0.0025, h_max=0.02)
    e = r.errors()
    print("DFG 2D-1 errors", e, "dofs", r.dofs)
    assert max(e.values()) < 1e-3
