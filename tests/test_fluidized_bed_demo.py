"""The fluidized-bed demo's own analysis (the runs themselves are a demo, minutes each):
the minimum fluidization velocity found from packed rows, and Ergun's."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("fluidized_bed", ROOT / "demos" / "fluidized_bed.py")
fb = importlib.util.module_from_spec(_spec)
sys.modules["fluidized_bed"] = fb
_spec.loader.exec_module(fb)


def test_measured_umf_is_where_the_packed_fit_meets_the_weight():
    """Packed rows on an exact Ergun-like curve a U + b U^2 give back its crossing of the
    weight; fluidized rows are not used; a fit with no inertia seen falls back to the
    viscous line; no packed row gives NaN."""
    a, b, w = 2.0e3, 4.0e4, 20.0
    u_mf = (-a + (a * a + 4 * b * w) ** 0.5) / (2 * b)

    def row(x, dp=None):
        u = x * fb.wen_yu_umf()
        return dict(u_over_umf=x, U=u, dp=a * u + b * u * u if dp is None else dp, weight=w)

    rows = [row(0.4), row(0.7), row(2.0, dp=w), row(3.0, dp=w)]
    assert fb.measured_umf(rows) == pytest.approx(u_mf, rel=1e-12)
    u1 = 0.5 * fb.wen_yu_umf()
    viscous = [row(0.3, dp=1e3 * 0.3 * fb.wen_yu_umf()), row(0.5, dp=1e3 * u1 * 0.9)]
    assert 0 < fb.measured_umf(viscous) < 1.0  # b < 0 fitted: the line through them
    assert fb.measured_umf([row(2.0, dp=w)]) != fb.measured_umf([row(2.0, dp=w)])  # NaN


def test_ergun_umf_balances_the_weight():
    """At Ergun's U_mf the Ergun pressure gradient equals the bed's buoyant weight per
    volume; Wen-Yu's (an Ergun-based correlation for eps_mf about 0.4) is near it."""
    eps = 0.42
    u = fb.ergun_umf(eps)
    grad = 150 * fb.MU * (1 - eps) ** 2 * u / (eps**3 * fb.D**2) + 1.75 * fb.RHO_F * (
        1 - eps
    ) * u * u / (eps**3 * fb.D)
    assert grad == pytest.approx((1 - eps) * (fb.RHO_P - fb.RHO_F) * fb.G, rel=1e-12)
    assert fb.wen_yu_umf() == pytest.approx(u, rel=0.5)
