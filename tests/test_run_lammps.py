"""``fem-dem run`` with ``contacts.engine = "lammps"`` (docs/method.md 5d): a 3D case runs
like the numba engine's, a run resumed from a checkpoint equals the uninterrupted one,
2 ranks equal 1, and what the LAMMPS engine does not carry is refused by the check."""

from __future__ import annotations

import numpy as np
import pytest

from fem_dem import case as cs
from fem_dem.cli import main
from fem_dem.dem.lammps_engine import lammps_available

from .test_run import final_particles, physics, ranks_and_one, rows

pytestmark = pytest.mark.skipif(not lammps_available(), reason="python3-lammps not installed")

# a 3D channel 20 x 10 x 10 mm, uniform inflow, 8 glass spheres of 1 mm settling near
# the inlet (unresolved, d/h 0.29), soft Hertz-Mindlin contacts (E = 1e5 Pa: 24 DEM steps
# per fluid step); 20 steps of 2 ms
CASE = """
[mesh]
kind = "box"
lo = [0.0, 0.0, 0.0]
hi = [0.02, 0.01, 0.01]
cells = [10, 5, 5]

[boundary]
inlet = { type = "inlet", velocity = 0.02 }
wall = { type = "wall" }
outlet = { type = "outlet" }

[particles]
kind = "lattice"
count = 8
diameter = 1e-3
density = 2500.0
lo = [0.002, 0.004, 0.003]
hi = [0.006, 0.009, 0.007]
gravity = [0.0, -9.81, 0.0]

[contacts]
model = "hertz"
engine = "lammps"

[[contacts.material]]
E = 1e5

[time]
dt = 2e-3
t_end = 0.04

[output]
every = 5
checkpoint_every = 5
plots = false
"""
KEYS = ("dp_inlet_outlet", "kinetic_energy", "max_fluid_speed")


@pytest.fixture(scope="module")
def case_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("case") / "channel3d.toml"
    p.write_text(CASE)
    return p


@pytest.fixture(scope="module")
def reference(case_file, tmp_path_factory):
    out = tmp_path_factory.mktemp("lammps")
    assert main(["run", str(case_file), "--out", str(out)]) == 0
    return out


def test_the_case_runs_like_the_numba_engine(reference, case_file, tmp_path):
    """The same case with the numba engine: the particles within 1e-6 of their diameter
    and the rows within 1e-6 (the engines differ by O(delta/d) in the spins' contact
    velocity and by LAMMPS's set-up force at each of the 20 DEM calls, docs/method.md 5d)."""
    out = tmp_path / "numba"
    assert main(["run", str(case_file), "--out", str(out), "--set", "contacts.engine=numba"]) == 0
    a, b = rows(reference), rows(out)
    assert len(a) == len(b) == 20
    for ra, rb in zip(a, b, strict=True):
        for k in KEYS:
            assert float(ra[k]) == pytest.approx(float(rb[k]), rel=1e-6, abs=1e-12)
    pa, pb = final_particles(reference), final_particles(out)
    n = len(pa) // 7
    assert np.abs(pa[: 3 * n] - pb[: 3 * n]).max() < 1e-6 * 1e-3  # positions
    assert np.array_equal(pa[6 * n :], pb[6 * n :])  # ids


def test_a_resumed_run_equals_the_uninterrupted_one(reference, case_file, tmp_path):
    """Stopped at t = 0.02 s and resumed to 0.04 s: every row and the particles equal the
    uninterrupted run's to the last digit (LAMMPS's restart file in the checkpoint)."""
    out = tmp_path / "halves"
    assert main(["run", str(case_file), "--out", str(out), "--set", "time.t_end=0.02"]) == 0
    assert main(["run", str(case_file), "--out", str(out), "--resume"]) == 0
    assert "resumed at t = 0.020 s" in (out / "run.log").read_text()
    assert physics(rows(out)) == physics(rows(reference))
    np.testing.assert_array_equal(final_particles(out), final_particles(reference))


@pytest.mark.parametrize(
    "sets,match",
    [
        (["contacts.model=nonsmooth"], "non-smooth contacts are the numba engine's only"),
        (['coupling.forces=["virtual_mass"]'], "added mass"),
    ],
)
def test_what_the_lammps_engine_does_not_carry_is_refused(case_file, sets, match):
    case, problems = cs.load(case_file, sets)
    problems += cs.check(case)
    assert any(q.key == "contacts.engine" and match in q.message for q in problems), problems


def test_a_2d_case_on_lammps_is_refused(tmp_path):
    from .test_run import CASE as CASE_2D

    p = tmp_path / "c2.toml"
    p.write_text(CASE_2D.replace('model = "nonsmooth"', 'model = "hertz"\nengine = "lammps"'))
    case, problems = cs.load(p)
    problems += cs.check(case)
    assert any(q.key == "contacts.engine" and "bead-row" in q.message for q in problems)


@pytest.mark.mpi
def test_two_ranks_run_the_case_like_one(mpi_tmp_path):
    """Under mpirun -n 2 (fluid and particles decomposed) the rows and particles agree
    with a serial run (rank 0, COMM_SELF) to 1e-8 relative."""

    def compare(two_dir, one_dir):
        two, one = rows(two_dir), rows(one_dir)
        assert len(two) == len(one) == 10
        for a, b in zip(two, one, strict=True):
            for k in KEYS:
                assert float(a[k]) == pytest.approx(float(b[k]), rel=1e-8)
        np.testing.assert_allclose(
            final_particles(two_dir), final_particles(one_dir), rtol=1e-8, atol=1e-14
        )

    ranks_and_one(mpi_tmp_path, CASE, "channel3d.toml", 0.02, compare)


def test_check_warns_of_the_gathering_direct_solver_on_a_large_3d_mesh(case_file):
    """A 3D case with the coupled scheme above 1e5 dofs: ``fem-dem check`` warns that
    MUMPS gathers it onto one rank and names the projection scheme; below, no warning."""
    case, _ = cs.load(case_file)
    assert "warning" not in dict(cs.derived(case))
    big, _ = cs.load(case_file, ["mesh.cells=[40, 20, 20]", "fluid.scheme=coupled"])
    w = dict(cs.derived(big))["warning"]
    assert "MUMPS gathered onto one rank" in w and "fluid.scheme = 'projection'" in w
    proj, _ = cs.load(case_file, ["mesh.cells=[40, 20, 20]", "fluid.scheme=projection"])
    assert "warning" not in dict(cs.derived(proj))
