"""The shipped filter-clogging cases (demos/filter_clogging, docs/method.md 7): the
clean filter against Darcy, a repeated run, 1 against 2 ranks, no bead through the
filter. Minutes each: marked slow (``make test-slow``); the study itself is
demos/filter_clogging/study.py."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from mpi4py import MPI

from fem_dem import case as cs
from fem_dem.run import Run

from .conftest import on_rank0
from .test_run import final_particles, physics, rows

CASES = Path(__file__).resolve().parents[1] / "demos" / "filter_clogging"
QUIET = ["output.snapshots=false", "output.fields=false"]


def run(name, out, sets, comm=MPI.COMM_WORLD):
    case, problems = cs.load(CASES / f"{name}.toml", QUIET + sets)
    assert not problems, problems
    assert Run(case, out, comm=comm, quiet=True).execute() == 0
    return json.loads((out / "summary.json").read_text())


@pytest.mark.slow
@pytest.mark.parametrize("name", ["brinkman_4ml", "vans_4ml"])
def test_clean_filter_is_darcy_on_the_case_meshes(name, tmp_path):
    """The liquid alone for 0.2 s: the filter's pressure drop within 1 % of Darcy's
    mu U t / K_f = 4425 Pa (the cross-sections 50 mm upstream and 2 mm behind)."""
    s = run(name, tmp_path, ["injection.enabled=false", "time.t_end=0.2"])
    dp = float(s["final"]["dp_filter"])
    print(f"{name}: clean filter {dp:.1f} Pa, Darcy 4425 Pa ({dp / 4425 - 1:+.3%})")
    assert dp == pytest.approx(4425.0, rel=1e-2)


@pytest.mark.slow
def test_same_case_and_seed_give_the_same_answer_and_no_bead_passes(tmp_path):
    """The VANS 4 mL case to 0.45 s (the beads arrive and deposit) twice: the same time
    series and particles bit for bit; every bead stays upstream of the filter face and
    none leaves through the outlet."""
    sets = ["time.t_end=0.45", "output.every=450"]
    a = run("vans_4ml", tmp_path / "a", sets)
    run("vans_4ml", tmp_path / "b", sets)
    assert physics(rows(tmp_path / "a")) == physics(rows(tmp_path / "b"))
    pa, pb = final_particles(tmp_path / "a"), final_particles(tmp_path / "b")
    assert np.array_equal(pa, pb)
    last = rows(tmp_path / "a")[-1]
    assert int(last["particles"]) == 41 and int(last["removed"]) == 0
    assert int(last["deposited"]) > 0
    x = pa[: 3 * 41].reshape(-1, 3)[:, 0]
    assert np.all(x + 1e-3 <= 0.15 + 1e-3 * 2e-3), "a bead is past the filter face"  # r = 1 mm
    assert a["status"] == "finished"


@pytest.mark.slow
def test_brinkman_deposit_share_is_most_of_its_darcy_bound(tmp_path):
    """The Brinkman 4 mL case to 0.7 s (the deposit at rest from about 0.6 s): the
    deposit's share of the pressure drop (mean over 0.6-0.7 s less the clean filter's)
    against its Darcy bound (fem_dem.run.darcy_column_bound: the deposit's penalty in strips
    of uniform flux, an upper bound by Darcy's minimum-dissipation principle). The
    share must not exceed the bound (up to the free liquid's own losses, which the
    clean value takes out), and must be most of it: the study's full runs give 0.82 to
    0.96. Below one half the liquid would be passing the particles' penalty, not going
    round the deposit's edges: a leak through the particles."""
    s = run("brinkman_4ml", tmp_path, ["time.t_end=0.7", "output.mean_window=0.1"])
    d = s["diagnostics"]
    ratio = d["dp_deposit"] / d["dp_deposit_darcy_bound"]
    print(f"share {d['dp_deposit']:.1f} Pa, Darcy bound {d['dp_deposit_darcy_bound']:.1f} Pa")
    assert d["dp_darcy_bound_clean"] == pytest.approx(4425.0, rel=1e-9)
    assert int(s["final"]["deposited"]) == 41
    assert 0.5 < ratio <= 1.0


@pytest.mark.slow
def test_vans_case_runs_past_the_outlet_backflow(tmp_path):
    """The VANS 4 mL case to 0.6 s: the deposit seals the filter's whole height from
    about 0.51 s, and the jets behind it reach the outlet. With the plain traction
    outlet (backflow 0) this run stopped at 0.532 s, the liquid at 56 m/s at the outlet;
    with the backflow stabilization (the default) it finishes with the deposit at rest
    and the liquid below three times the inflow speed."""
    s = run("vans_4ml", tmp_path, ["time.t_end=0.6", "output.every=600"])
    assert s["status"] == "finished"
    last = rows(tmp_path)[-1]
    assert float(last["max_fluid_speed"]) < 3 * 0.885
    assert int(last["deposited"]) == 41


@pytest.mark.slow
@pytest.mark.mpi
@pytest.mark.skipif(MPI.COMM_WORLD.size < 2, reason="needs mpirun -n 2")
def test_one_and_two_ranks_agree_on_a_short_case(mpi_tmp_path):
    """The Brinkman 4 mL case to 0.3 s (the beads in transit, unresolved, then entering
    the fine cells; no contact with the deposit yet): 2 ranks and 1 agree on the
    pressure drops and the particle positions to 1e-6 relative, the velocities to 1e-6 of
    the inflow speed (measured: 8e-9 m/s at most)."""
    sets = ["time.t_end=0.3", "output.every=300"]
    run("brinkman_4ml", mpi_tmp_path / "two", sets)

    def compare():
        run("brinkman_4ml", mpi_tmp_path / "one", sets, comm=MPI.COMM_SELF)
        two, one = rows(mpi_tmp_path / "two"), rows(mpi_tmp_path / "one")
        assert len(two) == len(one) == 300
        for a, b in zip(two, one, strict=True):
            for k in ("dp_filter", "dp_inlet_outlet", "kinetic_energy"):
                assert float(a[k]) == pytest.approx(float(b[k]), rel=1e-6, abs=1e-12), k
        pa, pb = final_particles(mpi_tmp_path / "two"), final_particles(mpi_tmp_path / "one")
        n = 3 * int(one[-1]["particles"])
        np.testing.assert_allclose(pa[:n], pb[:n], rtol=1e-6)  # positions
        # velocities: 1e-6 of the inflow speed (beads come to rest on the wall, where a
        # relative comparison of near-zero components would compare round-off)
        np.testing.assert_allclose(pa[n : 2 * n], pb[n : 2 * n], rtol=0, atol=1e-6 * 0.885)
        assert np.array_equal(pa[2 * n :], pb[2 * n :])  # ids

    on_rank0(compare)
