"""The 3D filter-clogging case (demos/filter_clogging/3d, docs/filter-clogging.md): the
invariants of a run of the VANS case, on a coarser mesh with fewer beads so that it
deposits within a minute or two: every bead deposited or accounted for, the beads'
volume all in the void fraction, the liquid's mass balance, the clean filter's Darcy
value, the third law of the exchange. Marked slow (``make test-slow``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import ufl
from dolfinx import fem
from mpi4py import MPI

from fem_dem import case as cs
from fem_dem.run import Run, deposit_metrics
from fem_dem.tags import Tags

from .test_run import rows

CASES = Path(__file__).resolve().parents[1] / "demos" / "filter_clogging" / "3d"
XF, R = 0.15, 1e-3  # the filter face, the beads' radius
COUNT = 120
# the case on cells of 5 mm at the filter (2.5 d), 10 mm upstream; 120 beads within
# 0.1 s from 0.2 s; to 0.8 s, when they are at rest on the filter
REDUCED = [
    "mesh.h_filter=0.005",
    "mesh.h_band=0.0025",
    "mesh.h_coarse=0.01",
    f"injection.count={COUNT}",
    f"injection.rate={10.0 * COUNT!r}",
    "time.t_end=0.8",
    "output.every=25",
    "output.checkpoint_every=0",
    "output.snapshots=false",
    "output.fields=false",
]


def _integral(comm, expr, dx) -> float:
    return comm.allreduce(fem.assemble_scalar(fem.form(expr * dx)), op=MPI.SUM)


@pytest.fixture(scope="module")
def reduced_run(tmp_path_factory):
    """The reduced 3D VANS case run to its end: (run, its time series' rows)."""
    out = tmp_path_factory.mktemp("vans3d")
    case, problems = cs.load(CASES / "vans_4ml.toml", REDUCED)
    assert not problems, problems
    run = Run(case, out, quiet=True)
    assert run.execute() == 0
    return run, rows(out)


@pytest.mark.slow
def test_every_bead_is_deposited_or_accounted_for(reduced_run):
    """In every row the beads in the channel and those removed at the outlet are the
    beads injected; at the end all 120 are in the channel, deposited, none past the
    filter face."""
    run, rs = reduced_run
    for r in rs:
        assert int(r["particles"]) + int(r["removed"]) == int(r["injected"])
    last = rs[-1]
    assert int(last["injected"]) == COUNT and int(last["removed"]) == 0
    s = run.sim.dem.state
    assert s.n == COUNT
    assert deposit_metrics(run.case, run.sim.dem, porosity=False)["deposited"] == COUNT
    assert np.all(s.x[:, 0] + s.r <= XF + 1e-3 * R), "a bead is past the filter face"


@pytest.mark.slow
def test_the_void_fraction_holds_the_beads_volume_and_the_liquid_is_conserved(reduced_run):
    """The void fraction's solid, int (1 - alpha) dx, is the beads' volume to round-off
    (the ball kernel's weights are scaled at the walls and the filter so that every
    bead's volume stays inside); with the deposit at rest the liquid's mass balance
    holds: the superficial flux alpha u.n out through the outlet is the inflow's."""
    run, _ = reduced_run
    fl, s = run.sim.fluid, run.sim.dem.state
    dx = ufl.Measure("dx", fl.mesh, metadata={"quadrature_degree": 4})
    solid = _integral(fl.comm, 1.0 - fl.alpha, dx)
    print(f"solid in the void fraction {solid:.9e} m^3, beads {s.volume.sum():.9e} m^3")
    assert solid == pytest.approx(s.volume.sum(), rel=1e-9)
    u = ufl.split(fl.solution)[0]
    n = ufl.FacetNormal(fl.mesh)
    ds = ufl.Measure("ds", fl.mesh, subdomain_data=fl.tmesh.facet_tags)
    q_in = -_integral(fl.comm, fl.alpha * ufl.dot(u, n), ds(Tags.INLET))
    q_out = _integral(fl.comm, fl.alpha * ufl.dot(u, n), ds(Tags.OUTLET))
    print(f"inflow {q_in:.9e} m^3/s, outflow {q_out:.9e} m^3/s ({q_out / q_in - 1:+.2e})")
    assert q_in == pytest.approx(0.885 * 0.04 * 0.0314, rel=1e-9)
    assert q_out == pytest.approx(q_in, rel=1e-3)


@pytest.mark.slow
def test_the_clean_filter_is_darcy_in_3d(reduced_run):
    """Before the first bead (0.2 s), the filter's pressure drop within 1.5 % of Darcy's
    mu U t / K_f = 4425 Pa (the case's own mesh: 4462 Pa, +0.8 %)."""
    run, rs = reduced_run
    clean = [float(r["dp_filter"]) for r in rs if int(r["injected"]) == 0][-1]
    print(f"clean filter {clean:.1f} Pa, Darcy 4425 Pa ({clean / 4425 - 1:+.3%})")
    assert clean == pytest.approx(4425.0, rel=1.5e-2)


@pytest.mark.slow
def test_the_exchange_keeps_the_third_law(reduced_run):
    """At the deposit's end state: the beads' hydrodynamic forces (drag and
    pressure-gradient force) sum to the fluid's sink, the exchange R u - M plus the
    reaction (1 - alpha) grad p of model A, to round-off."""
    run, _ = reduced_run
    sim = run.sim
    fl, s = sim.fluid, sim.dem.state
    sink = sim.forces.prepare(s)
    F, _, rep = sim.forces.compute(s, sink)
    assert not rep.resolved.any()
    u, p = ufl.split(fl.solution)
    ex = fl.exchange
    dx = ufl.Measure("dx", fl.mesh, metadata={"quadrature_degree": ex.degree})
    f = ex.resistance * u - ex.momentum - (1 - fl.alpha) * ufl.grad(p)
    sink_F = np.array([_integral(fl.comm, f[k], dx) for k in range(3)])
    print(f"particles {F.sum(axis=0)} N, fluid's sink {sink_F} N")
    np.testing.assert_allclose(F.sum(axis=0), sink_F, rtol=0, atol=1e-10 * np.abs(F).sum())
