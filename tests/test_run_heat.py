"""``fem-dem run`` with ``[heat]``: hot glass beads settling in a closed water box. The
energy of liquid and particles is kept to round-off step by step, a resumed run equals
the uninterrupted one to the last digit, 2 ranks equal 1, the fields and particle files
carry the temperatures, and ``fem-dem check`` refuses what heat does not carry."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fem_dem import case as cs
from fem_dem.cli import main

from .test_run import particle_arrays, physics, ranks_and_one, rows

# a closed 2D water box 20 x 40 mm at 293.15 K, 20 glass disks of 0.5 mm at 353.15 K
# settling (unresolved, d/h 0.18), non-smooth contacts; 50 steps of 2 ms
CASE = """
[mesh]
kind = "rectangle"
lo = [0.0, 0.0]
hi = [0.02, 0.04]
cells = [10, 20]

[boundary]
wall = { type = "wall" }
inlet = { type = "wall" }
outlet = { type = "wall" }

[particles]
kind = "lattice"
count = 20
diameter = 5e-4
density = 2500.0
lo = [0.002, 0.025]
hi = [0.018, 0.038]
gravity = [0.0, -9.81]

[injection]
enabled = false

[contacts]
model = "nonsmooth"

[filter]
enabled = false

[heat]
temperature = 293.15
particle_temperature = 353.15

[time]
dt = 2e-3
t_end = 0.1

[output]
every = 10
checkpoint_every = 10
plots = false
"""
RHO_CP = 998.0 * 4182.0
C_P = 2500.0 * np.pi * 2.5e-4**2 * 840.0  # a disk's heat capacity per unit depth


@pytest.fixture(scope="module")
def case_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("case") / "hot_beads.toml"
    p.write_text(CASE)
    return p


@pytest.fixture(scope="module")
def reference(case_file, tmp_path_factory):
    out = tmp_path_factory.mktemp("heat")
    assert main(["run", str(case_file), "--out", str(out)]) == 0
    return out


def column(rs, key):
    return np.array([float(r[key]) for r in rs])


@pytest.mark.validation
def test_the_energy_of_liquid_and_particles_is_kept_to_round_off(reference):
    """Step by step: the particles' energy changes by the heat they took, the liquid's
    BDF energy change (BDF1 first, then ``1.5 E^n+1 - 2 E^n + 0.5 E^n-1``) by minus
    that, to 1e-13 of the energy (measured 4e-15). The beads cool, the liquid warms."""
    rs = rows(reference)
    E, P, H = (column(rs, k) for k in ("energy_liquid_J", "energy_particles_J", "heat_exchanged_J"))
    E0, P0 = RHO_CP * 293.15 * 0.02 * 0.04, 20 * C_P * 353.15
    assert np.abs(P - P0 - H).max() < 1e-13 * P0
    Ef, Hf = np.concatenate([[E0], E]), np.concatenate([[0.0], H])
    dq = np.diff(Hf)
    bdf = np.concatenate([[Ef[1] - Ef[0]], 1.5 * Ef[2:] - 2 * Ef[1:-1] + 0.5 * Ef[:-2]])
    assert np.abs(bdf + dq).max() < 1e-13 * E0
    assert H[-1] < -0.5 * np.abs(dq).max()  # heat went into the liquid
    Tp = column(rs, "T_particles_mean")
    assert 293.15 < Tp[-1] < Tp[0] < 353.15
    assert column(rs, "T_liquid_max")[-1] > 293.15


def test_fields_particles_and_summary_carry_the_temperatures(reference):
    """``fields.xdmf`` has T, the particle files a temperature per particle, and the
    summary warns of the Biot number (0.5 mm glass in water: about 0.5)."""
    assert 'Name="T"' in (reference / "fields.xdmf").read_text()
    a = particle_arrays(reference, -1)
    assert len(a["temperature"]) == 20 and np.all(a["temperature"] < 353.15)
    s = json.loads((reference / "summary.json").read_text())
    assert s["diagnostics"]["max_biot"] > 0.1 and "biot_warning" in s["diagnostics"]


def test_a_resumed_run_equals_the_uninterrupted_one(reference, case_file, tmp_path):
    """Every row to the last digit, and the summary's largest Biot number is the whole
    run's (from the time series, not the resumed part's)."""
    out = tmp_path / "halves"
    assert main(["run", str(case_file), "--out", str(out), "--set", "time.t_end=0.04"]) == 0
    assert main(["run", str(case_file), "--out", str(out), "--resume"]) == 0
    assert physics(rows(out)) == physics(rows(reference))
    a, b = (json.loads((d / "summary.json").read_text())["diagnostics"] for d in (out, reference))
    assert a["max_biot"] == b["max_biot"] == max(column(rows(reference), "max_biot"))


@pytest.mark.parametrize(
    "sets,key,match",
    [
        (
            ['boundary.wall = { type = "wall", temperature = 300.0, heat_flux = 5.0 }'],
            "boundary.wall.heat_flux",
            "not both",
        ),
        (["coupling.resolved_ratio=0.1"], "heat.enabled", "resolved particles"),
        (["coupling.unresolved_sink=penalty"], "heat.enabled", "every particle is penalized"),
        (
            ['boundary.inlet = { type = "inlet", velocity = 0.01, heat_flux = 5.0 }'],
            "boundary.inlet.heat_flux",
            "not a heat flux",
        ),
    ],
)
def test_bad_heat_input_is_refused(case_file, sets, key, match):
    case, problems = cs.load(case_file, sets)
    problems += cs.check(case)
    assert any(q.key == key and match in q.message for q in problems), problems


def test_a_heat_condition_without_heat_is_refused(tmp_path):
    p = tmp_path / "c.toml"
    text = CASE.split("[heat]")[0] + CASE.split("particle_temperature = 353.15")[1]
    p.write_text(
        text.replace('wall = { type = "wall" }', 'wall = { type = "wall", heat_flux = 100.0 }')
    )
    case, problems = cs.load(p)
    problems += cs.check(case)
    assert any(
        q.key == "boundary.wall.heat_flux" and "without [heat]" in q.message for q in problems
    ), problems


@pytest.mark.mpi
def test_two_ranks_run_the_case_like_one(mpi_tmp_path):
    """Under mpirun -n 2 the temperatures and energies agree with a serial run (rank 0,
    COMM_SELF) to 1e-10 relative."""

    def compare(two_dir, one_dir):
        two, one = rows(two_dir), rows(one_dir)
        assert len(two) == len(one) == 20
        for k in ("T_liquid_max", "T_particles_mean", "energy_liquid_J", "heat_exchanged_J"):
            np.testing.assert_allclose(column(two, k), column(one, k), rtol=1e-10)

    ranks_and_one(mpi_tmp_path, CASE, "hot_beads.toml", 0.04, compare)


def test_check_prints_the_biot_number_and_warns_above_the_lumped_limit(case_file):
    """``fem-dem check``'s numbers: the particles' Biot number and thermal response at
    their settling slip, Ranz-Marshall's h (0.5 mm glass in water: Bi about 0.5, above
    0.1: warned), and no warning for a conductive particle (k_p = 100 W/(m K))."""
    case, _ = cs.load(case_file)
    line = dict(cs.derived(case))["  heat"]
    bi = float(line.split()[1].rstrip(","))
    assert 0.3 < bi < 1.0 and "lumped model overstates" in line
    case, _ = cs.load(case_file, ["heat.particle_conductivity=100"])
    line = dict(cs.derived(case))["  heat"]
    assert float(line.split()[1].rstrip(",")) == pytest.approx(bi / 100, rel=1e-12)
    assert "lumped" not in line
