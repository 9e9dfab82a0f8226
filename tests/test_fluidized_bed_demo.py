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


def test_measured_umf_inside_the_bed_uses_the_gradient_and_its_weight():
    """The interior U_mf reads the pressure gradient and the weight per volume, not the
    whole bed's pressure drop: rows whose gradient follows a U + b U^2 and whose whole
    pressure drop follows another curve give back the gradient's crossing of its weight
    (the mean over the packed rows, whose porosity differs a little from run to run)."""
    a, b = 3.0e5, 6.0e6

    def row(x, gw):
        u = x * fb.wen_yu_umf()
        return dict(
            u_over_umf=x, U=u, dp=7.0 * u, weight=1.0, grad=a * u + b * u * u, grad_weight=gw
        )

    rows = [row(0.4, 4.0e3), row(0.7, 4.2e3), row(3.0, 9.0e3)]  # the fluidized row unused
    w = 4.1e3  # the packed rows' mean
    expected = (-a + (a * a + 4 * b * w) ** 0.5) / (2 * b)
    assert fb.measured_umf(rows, "grad", "grad_weight") == pytest.approx(expected, rel=1e-12)
    assert fb.measured_umf(rows) == pytest.approx(1.0 / 7.0, rel=1e-12)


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


def test_slab_porosity_is_exact_for_cut_spheres():
    """A sphere inside the slab counts whole, one cut by a section through its centre
    counts half, one outside not at all (the exact caps)."""
    import numpy as np

    r = np.full(3, fb.D / 2)
    lo, hi = 5 * fb.D, 10 * fb.D
    x = np.array([[7 * fb.D, 5e-3, 5e-3], [lo, 2e-3, 2e-3], [20 * fb.D, 5e-3, 5e-3]])
    v = np.pi * fb.D**3 / 6
    expected = 1 - 1.5 * v / (fb.W**2 * (hi - lo))
    assert fb.slab_porosity(x, r, lo, hi) == pytest.approx(expected, rel=1e-12)


def test_core_porosity_samples_the_core_only():
    """Touching spheres on a lattice filling part of the core are sampled to their exact
    volume (within the sampling error); spheres against a wall, outside the core, are
    not; a bed too thin for a core slab gives NaN."""
    import numpy as np

    d = fb.D
    g = np.meshgrid(np.arange(3, 17) * d, np.arange(2.5, 8) * d, np.arange(2.5, 8) * d)
    core_balls = np.column_stack([a.ravel() for a in g])  # 14 x 6 x 6, inside the core
    wall = np.column_stack([np.arange(3, 17) * d, np.full(14, 0.5 * d), np.full(14, 5 * d)])
    top = np.tile([19.5 * d, 5 * d, 5 * d], (60, 1))  # markers of the top (radius 0)
    x = np.vstack([core_balls, wall, top])
    r = np.full(len(x), d / 2)
    r[-60:] = 0.0
    # the top is 20 d (95th percentile + d/2): the slab 2 d to 17 d, the core 6 d wide
    core = (17 * d - 2 * d) * (fb.W - 4 * d) ** 2
    expected = 1 - len(core_balls) * np.pi * d**3 / 6 / core
    assert expected == pytest.approx(0.511, abs=1e-3)
    assert fb.core_porosity(x, r) == pytest.approx(expected, abs=3e-3)
    assert np.isnan(fb.core_porosity(x[:2] * [0.1, 1, 1], r[:2]))


def test_ergun_profile_integrates_ergun_over_the_slabs():
    """One slab over the whole bed gives Ergun's at the bed's exact porosity; thinner
    slabs resolve the porosity's swing within each lattice layer (about 0.28 to 0.67),
    and Ergun's convex resistance makes their sum larger (the resolution effect the
    frozen-bed table shows at the bed's ends)."""
    import numpy as np

    from fem_dem.coupling.drag import ergun_coefficients

    d = fb.D
    g = np.meshgrid(np.arange(8) * d + d / 2, np.arange(10) * d + d / 2, np.arange(10) * d + d / 2)
    x = np.column_stack([a.ravel() for a in g])  # a cubic lattice, 8 layers of 10 x 10
    r = np.full(len(x), d / 2)
    U = 5e-3
    top = 8 * d
    eps = fb.slab_porosity(x, r, 0.0, top)
    assert eps == pytest.approx(1 - np.pi / 6, rel=1e-12)
    a, b = ergun_coefficients(eps, d, fb.MU, fb.RHO_F)
    assert fb.ergun_profile(x, r, U, top) == pytest.approx((a * U + b * U * U) * top, rel=1e-12)
    assert fb.ergun_profile(x, r, U, d / 4) > 1.05 * fb.ergun_profile(x, r, U, top)
