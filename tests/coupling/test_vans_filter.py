"""VANS at the filter (docs/method.md 3 and 7): the particles' smoothing ball stops at the
filter, and the filter's Darcy law holds on the superficial flux whatever the void
fraction there. On the VANS mesh of the 4 mL filter case."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from mpi4py import MPI

from fem_dem import case as cs
from fem_dem.dem import ParticleState
from fem_dem.run import Run

CASE = Path(__file__).resolve().parents[2] / "demos" / "filter_clogging" / "vans_4ml.toml"
R, XF, T = 1e-3, 0.15, 5e-4  # bead radius, filter face, filter thickness


def _case_run(tmp_path):
    case, problems = cs.load(CASE, ["injection.enabled=false", "output.snapshots=false"])
    assert not problems, problems
    run = Run(case, tmp_path, quiet=True)
    return case, run, run.build()


def _p1_coordinates(f):
    return f.function_space.tabulate_dof_coordinates()


def test_the_smoothing_ball_stops_at_the_filter(tmp_path):
    """A column of 10 disks against the filter face, spread over balls of 4 mm that
    reach 3 mm past the face: no particle volume in the filter or behind it (the void
    fraction is 1 at every node past the face), and all of it in front of it (the
    integral of 1 - alpha is the disks' area to round-off)."""
    case, run, sim = _case_run(tmp_path)
    n = 10
    x = np.stack([np.full(n, XF - R), R + 2 * R * np.arange(n)], axis=1)
    z = np.zeros((n, 2))
    sim.dem.add(
        ParticleState(x=x, v=z, w=np.zeros((n, 3)), r=np.full(n, R), rho=2500.0, type=0, dim=2)
    )
    sim.forces.prepare(sim.dem.state, None)
    fl = sim.fluid
    a = fl.alpha.x.array
    xy = _p1_coordinates(fl.alpha)
    past = xy[:, 0] > XF + 1e-9
    assert fl.comm.allreduce(int((a[past] < 1.0).sum())) == 0
    assert fl.comm.allreduce(int((a[~past] < 1.0).sum())) > 0
    import ufl
    from dolfinx import fem

    solid = fl.comm.allreduce(fem.assemble_scalar(fem.form((1.0 - fl.alpha) * ufl.dx)))
    assert solid == pytest.approx(n * np.pi * R**2, rel=1e-10)


def test_the_filter_is_darcy_on_the_superficial_flux_whatever_the_void_fraction(tmp_path):
    """The void fraction set to 0.7 everywhere (no particle): the Stokes flow's pressure
    drop across the filter is Darcy's mu U t / K_f = 4425 Pa on the superficial inflow U,
    as with alpha = 1 (the filter's force alpha^2 mu/K_f u against -alpha grad p; a
    plain mu/K_f u would give 1/alpha^2 = 2.04 times it)."""
    case, run, sim = _case_run(tmp_path)
    fl = sim.fluid
    lo, hi = run.probes["dp_filter"]
    drops = {}
    for alpha in (1.0, 0.7):
        fl.set_void_fraction(np.full_like(fl.alpha.x.array, alpha))
        fl.solution.x.array[:] = 0.0
        fl.solve_steady(convection=False)
        p = fl.p
        drops[alpha] = lo.mean(p) - hi.mean(p)
    print(drops)
    darcy = 1e-3 * 0.885 * T / 1e-10
    assert drops[1.0] == pytest.approx(darcy, rel=1e-2)
    assert drops[0.7] == pytest.approx(darcy, rel=1e-2)


@pytest.mark.mpi
@pytest.mark.skipif(MPI.COMM_WORLD.size < 2, reason="needs mpirun -n 2")
def test_the_smoothing_ball_stops_at_the_filter_on_two_ranks(mpi_tmp_path):
    """The same column of disks on 2 ranks: the balls cut at the filter on every rank
    (each rank holds part of each ball), the volume all in front of the filter."""
    test_the_smoothing_ball_stops_at_the_filter(mpi_tmp_path)
