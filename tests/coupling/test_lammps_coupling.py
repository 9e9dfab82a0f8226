"""Coupled runs with the LAMMPS DEM engine (``LammpsDEM``, docs/method.md 5d): the same
physics as with the numba engine, on 1 and 2 ranks."""

from __future__ import annotations

import numpy as np
import pytest
from mpi4py import MPI

from fem_dem.dem.lammps_engine import lammps_available
from tests.coupling.test_vans_coupling import settle_vans

pytestmark = pytest.mark.skipif(not lammps_available(), reason="python3-lammps not installed")


@pytest.mark.validation
def test_vans_settling_on_lammps_reaches_the_terminal_velocity():
    """3D, VANS: as with the numba engine, within 2 % of the drag law's terminal velocity
    after 8 response times and 1 % of its ODE from 4 on; the two engines' speeds agree
    to 1e-9 with the numba engine's velocity Verlet (the particle touches nothing: both
    integrate the same held force)."""
    t, v, v_ode, vt, amin = settle_vans(3, engine="lammps")
    _, v_numba, *_ = settle_vans(3, contact="soft")
    assert v[-1] == pytest.approx(vt, rel=0.02)
    np.testing.assert_allclose(v[len(v) // 2 :], v_ode[len(v) // 2 :], rtol=0.01)
    np.testing.assert_allclose(v, v_numba, rtol=1e-9)
    assert amin < 1.0


@pytest.mark.mpi
def test_vans_settling_on_lammps_two_ranks_equal_one():
    """The same on the two ranks of COMM_WORLD (fluid and LAMMPS decomposed) against one
    process: the speeds within the fluid solvers' tolerance (1e-8)."""
    comm = MPI.COMM_WORLD
    _, v2, *_ = settle_vans(3, engine="lammps", comm=comm)
    _, v1, *_ = settle_vans(3, engine="lammps", comm=MPI.COMM_SELF)
    np.testing.assert_allclose(v2, v1, rtol=1e-8)
