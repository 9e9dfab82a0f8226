"""Drag laws against independent scalar evaluations and the Stokes limit."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fem_dem.coupling.drag import (
    cd_dallavalle,
    cd_schiller_naumann,
    di_felice_force,
    drag_force,
    gidaspow_beta,
)


@pytest.mark.parametrize("Re", [0.1, 10.0, 500.0, 2000.0])
def test_single_particle_laws(Re):
    sn = 24 / Re * (1 + 0.15 * math.pow(Re, 0.687)) if Re < 1000 else 0.44
    dv = (0.63 + 4.8 / math.sqrt(Re)) ** 2
    assert float(cd_schiller_naumann(Re)) == pytest.approx(sn, rel=1e-14)
    assert float(cd_dallavalle(Re)) == pytest.approx(dv, rel=1e-14)


def test_stokes_limit_and_2d_equivalence():
    mu, rho_f, d, v = 1e-3, 998.0, 2e-3, 1e-6  # Re = 2e-6
    F = drag_force(np.array([[v, 0.0, 0.0]]), np.array([d / 2]), rho_f, mu, dim=3)
    assert F[0, 0] == pytest.approx(-3 * math.pi * mu * d * v, rel=1e-4)
    # a disk of unit depth holds (pi r^2)/(4/3 pi r^3) beads: its drag per unit volume
    # equals the sphere's, so both settle alike
    F2 = drag_force(np.array([[v, 0.0, 0.0]]), np.array([d / 2]), rho_f, mu, dim=2)
    vol2, vol3 = math.pi * (d / 2) ** 2, 4 / 3 * math.pi * (d / 2) ** 3
    assert F2[0, 0] / vol2 == pytest.approx(F[0, 0] / vol3, rel=1e-12)


def test_dense_closures_independent_points():
    mu, rho_f, d = 1e-3, 998.0, 2e-3
    for alpha, w in ((0.45, 0.05), (0.9, 0.2)):
        Re = alpha * rho_f * w * d / mu
        xi = 3.7 - 0.65 * math.exp(-((1.5 - math.log10(Re)) ** 2) / 2)
        cd = (0.63 + 4.8 / math.sqrt(Re)) ** 2
        f = 0.5 * cd * rho_f * math.pi * (d / 2) ** 2 * w * w * alpha ** (2 - xi)
        got = di_felice_force(
            np.array([[w, 0, 0]]), np.array([alpha]), np.array([d / 2]), rho_f, mu
        )
        assert got[0, 0] == pytest.approx(f, rel=1e-13)
        if alpha < 0.8:
            beta = (
                150 * (1 - alpha) ** 2 * mu / (alpha * d * d) + 1.75 * (1 - alpha) * rho_f * w / d
            )
        else:
            Res = rho_f * w * d / mu
            cdw = 24 / (alpha * Res) * (1 + 0.15 * (alpha * Res) ** 0.687)
            beta = 0.75 * cdw * alpha * (1 - alpha) * rho_f * w / d * alpha**-2.65
        assert float(gidaspow_beta(alpha, w, d, rho_f, mu)) == pytest.approx(beta, rel=1e-13)


def test_unknown_law_is_named():
    with pytest.raises(ValueError, match="stokes"):
        drag_force(np.zeros((1, 3)), np.ones(1), 1.0, 1.0, 3, law="stokes")
