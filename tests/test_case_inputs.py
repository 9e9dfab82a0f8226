"""Bad inputs to ``fem-dem check`` / ``run``, edge cases and their neighbours: each
refused before anything is computed, with a problem that names it and the fix (exit
code 2, no traceback). Fast: nothing here builds a mesh or runs a step."""

from __future__ import annotations

import copy
import glob
from pathlib import Path

import numpy as np
import pytest

from fem_dem import case as cs
from fem_dem.cli import main

from .test_case import BASE, ROOT, edited, run_check, write


def refused(capsys, path, *texts, extra=()) -> str:
    code, out, err = run_check(capsys, path, *extra)
    assert code == 2, (out, err)
    assert "Traceback" not in err
    for t in texts:
        assert t in err, err
    return err


# ---------------------------------------------------------------- 1. empty case files
@pytest.mark.parametrize(
    ("text", "what"),
    [
        ("", "is empty"),
        ("# a case, one day\n\n   \n# nothing yet\n", "is empty"),
        ("[mesh]\n[fluid]\n", "sets no key"),
        ("[filter]\n[injection]\n", "sets no key"),  # what would be the whole default case
    ],
)
def test_an_empty_case_file_is_refused(tmp_path, capsys, text, what):
    p = write(tmp_path, text)
    refused(capsys, p, f"the case file {what}", "fem-dem defaults > case.toml")
    # with --set too: the file itself sets nothing
    refused(capsys, p, "the case file", extra=("--set", "time.t_end=0.01"))
    # and run refuses it before anything is set up
    out = tmp_path / "out"
    assert main(["run", str(p), "--out", str(out)]) == 2
    assert "the case file" in capsys.readouterr().err
    assert not out.exists()


def test_a_case_that_sets_a_few_keys_is_fine(tmp_path, capsys):
    p = write(tmp_path, "[time]\ndt = 2e-4\nt_end = 0.01\n")
    code, out, err = run_check(capsys, p)
    assert code == 0, err
    assert "expected wall time" in out


# ---------------------------------------------------------------- 2. particle files
def file_case(tmp_path, csv: str | None, **particles) -> Path:
    d = copy.deepcopy(BASE)
    d["particles"] = {"kind": "file", "file": "particles.csv", "density": 2500.0, **particles}
    if csv is not None:
        (tmp_path / "particles.csv").write_text(csv)
    return write(tmp_path, d)


def test_a_particle_file_without_a_header_is_refused(tmp_path, capsys):
    p = file_case(tmp_path, "0.004,0.005,0.0005\n0.006,0.005,0.0005\n")
    refused(capsys, p, "particles.file:", "has no header line", "add the line x,y,diameter")


@pytest.mark.parametrize(
    ("header", "expected"),
    [
        ("a,b,c", ["unknown column(s) 'a', 'b', 'c'", "x,y,diameter"]),
        ("x,y,diameter,colour", ["unknown column(s) 'colour'"]),
        ("x,y", ["has no diameter column"]),
        ("x,diameter,z", ["has a z column but the mesh is 2D"]),
        ("x,diameter", ["has no y column"]),
        ("x,x,diameter", ["column(s) x given more than once"]),
        ("x,y,diameter,radius", ["gives both a diameter and a radius"]),
    ],
)
def test_a_particle_file_header_names_known_columns(tmp_path, capsys, header, expected):
    n = len(header.split(","))
    row = ",".join(["0.005"] * (n - 1) + ["0.0005"])
    refused(capsys, file_case(tmp_path, f"{header}\n{row}\n"), "particles.file:", *expected)


@pytest.mark.parametrize(
    ("csv", "rows"),
    [
        # every row is a particle (the first one too), columns by name in any order
        (
            "x,y,diameter\n0.004,0.005,5e-4\n0.006,0.006,6e-4\n",
            [[0.004, 0.005, 5e-4], [0.006, 0.006, 6e-4]],
        ),
        ("y,x,diameter\n0.005,0.004,5e-4\n", [[0.004, 0.005, 5e-4]]),
        ("# bed\n\n X , Y , D \n0.004,0.005,5e-4\n", [[0.004, 0.005, 5e-4]]),
        ("radius,x,y\n2.5e-4,0.004,0.005\n", [[0.004, 0.005, 5e-4]]),
        ("\ufeffx,y,diameter\r\n0.004,0.005,5e-4\r\n", [[0.004, 0.005, 5e-4]]),  # BOM, CRLF
    ],
)
def test_a_particle_file_is_read_by_its_header(tmp_path, capsys, csv, rows):
    p = file_case(tmp_path, csv)
    case, problems = cs.load(p)
    assert not problems
    got, err = cs.read_particle_file(case)
    assert err is None
    np.testing.assert_allclose(got, rows)
    code, out, err = run_check(capsys, p)
    assert code == 0, err
    assert f"{len(rows)} at t = 0" in out


@pytest.mark.parametrize(
    ("csv", "expected"),
    [
        ("x,y,diameter\n", ["has the header but no particles"]),
        ("", ["is empty", "x,y,diameter"]),
        ("x,y,diameter\n0.004,0.005,5e-4\n0.006,0.005\n", ["line 3: 2 values but the header"]),
        ("x,y,diameter\n0.004,0.005,5e-4\n0.006,zero,5e-4\n", ["line 3: not a number"]),
        ("x,y,diameter\n0.004,0.005,nan\n", ["line 2: a value is not finite"]),
        ("x,y,radius\n0.004,0.005,-1e-4\n", ["line 2: the radius is -0.0001", "> 0"]),
    ],
)
def test_bad_rows_of_a_particle_file_name_their_line(tmp_path, capsys, csv, expected):
    refused(capsys, file_case(tmp_path, csv), "particles.file:", *expected)


# -------------------------------------------------- 3. regions behind the filter's wall
BEHIND = {"lo": [0.033, 0.002], "hi": [0.039, 0.008]}  # the filter: x in [0.03, 0.032]


def test_an_injection_region_behind_the_filter_face_wall_is_refused(tmp_path, capsys):
    d = edited(injection__lo=BEHIND["lo"], injection__hi=BEHIND["hi"])
    refused(
        capsys,
        write(tmp_path, d),
        "injection.lo: the injection region [0.033, 0.002] - [0.039, 0.008] m lies behind the "
        "filter's particle wall",
        "Move the region upstream, x from lo to at most 0.03 m",
        "filter.face_wall = false",
    )
    # without the face wall the particles may start there (they pass the band)
    d["filter"]["face_wall"] = False
    code, _, err = run_check(capsys, write(tmp_path, d))
    assert code == 0, err


def test_a_lattice_behind_the_filter_face_wall_is_refused(tmp_path, capsys):
    d = edited(particles__lo=BEHIND["lo"], particles__hi=BEHIND["hi"])
    refused(capsys, write(tmp_path, d), "particles.lo: the region", "lies behind the filter's")


def test_file_particles_behind_the_filter_face_wall_are_refused(tmp_path, capsys):
    csv = "x,y,diameter\n0.004,0.005,5e-4\n0.0299,0.005,5e-4\n0.035,0.005,5e-4\n"
    refused(
        capsys,
        file_case(tmp_path, csv),
        "2 particle(s)",
        "are not upstream of the filter's particle wall",
        "line(s) 3, 4",
    )


def test_the_injection_warning_says_a_wall_leaves_no_room():
    from fem_dem.coupling.injection import InjectionParameters, Injector
    from fem_dem.dem import DEM, Material, ParticleState

    z = np.zeros((0, 3))
    dem = DEM(
        ParticleState(x=z, v=z, w=z, r=[], rho=2500.0, type=0, dim=2),
        [Material(E=1e6)],
        gravity=(0, -9.81, 0),
        dt=1e-3,
        contact="nonsmooth",
    )
    dem.add_wall((0.03, 0.0), (-1.0, 0.0))  # a filter's face wall
    kw = dict(count=12, rate=1e3, diameter=5e-4, density=2500.0, velocity=(0.0, 0.0))
    inj = Injector(InjectionParameters(lo=(0.033, 0.002), hi=(0.039, 0.008), **kw))
    with pytest.warns(UserWarning, match=r"lies behind the DEM wall through \[0.03, 0.0\] with "):
        assert inj.inject_dem(dem, 1.0) == 0
    # against it: the region ends within a radius of the wall
    inj = Injector(InjectionParameters(lo=(0.0298, 0.002), hi=(0.0305, 0.008), **kw))
    with pytest.warns(UserWarning, match=r"lies against \(within a radius of\) the DEM wall"):
        assert inj.inject_dem(dem, 1.0) == 0
    # a region in front of it that particles fill: the plain "full" warning, no wall named
    inj = Injector(InjectionParameters(lo=(0.02, 0.002), hi=(0.021, 0.003), **kw))
    with pytest.warns(UserWarning, match=r"is full at t = 1 s"):
        assert 1 <= inj.inject_dem(dem, 1.0) < 12


# ------------------------------------------------------------ 4. a byte-order mark
def test_a_case_file_with_a_utf8_bom_is_read(tmp_path, capsys):
    p = tmp_path / "case.toml"
    text = Path(write(tmp_path, BASE)).read_text()
    p.write_bytes(b"\xef\xbb\xbf" + text.encode())
    code, out, err = run_check(capsys, p)
    assert code == 0, err
    case, problems = cs.load(p)
    assert not problems and case.mesh.kind == "rectangle"


# ------------------------------------------------------------ 5. case paths
def test_a_missing_case_outside_the_checkout_names_tools_run(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("FEM_DEM_SHARED", str(ROOT))  # inside tools/run's root
    monkeypatch.delenv("FEM_DEM_MOUNTS", raising=False)
    refused(
        capsys,
        tmp_path / "nope.toml",
        "no such case file",
        f"under tools/run only {ROOT} of the host are visible",
        "copy the file into the checkout",
    )
    monkeypatch.setenv("FEM_DEM_SHARED", "")  # on the host: every path is the host's
    err = refused(capsys, tmp_path / "nope.toml", "no such case file")
    assert "tools/run" not in err


def test_a_missing_case_inside_the_checkout_says_only_that(capsys):
    err = refused(capsys, ROOT / "no_such_case_here.toml", "no such case file", "fem-dem defaults")
    assert "tools/run" not in err


def test_a_case_path_that_is_a_directory(tmp_path, capsys):
    (tmp_path / "cases").mkdir()
    write(tmp_path / "cases", BASE, "a.toml")
    refused(
        capsys,
        tmp_path / "cases",
        "is a directory, not a case file",
        "give one of its case files (a.toml",
    )


# ------------------------------------------------------------ 6. path keys
def test_a_gmsh_mesh_file_that_is_a_directory(tmp_path, capsys):
    (tmp_path / "mesh.msh").mkdir()
    d = {**BASE, "mesh": {"kind": "gmsh", "file": "mesh.msh"}}
    err = refused(capsys, write(tmp_path, d), "mesh.file:", "is a directory, not a mesh file")
    assert "physical groups" not in err


def test_a_particle_file_that_is_a_directory_or_missing(tmp_path, capsys):
    p = file_case(tmp_path, None)
    refused(capsys, p, "particles.file: no such particle file", "fix particles.file")
    (tmp_path / "particles.csv").mkdir()
    refused(capsys, p, "particles.file:", "is a directory, not a particle file")


def test_a_missing_path_key_outside_the_checkout_names_tools_run(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("FEM_DEM_SHARED", f"{ROOT}:/tmp")
    d = {**BASE, "mesh": {"kind": "gmsh", "file": "/root/elsewhere/mesh.msh"}}
    refused(capsys, write(tmp_path, d), "mesh.file: no such mesh file", "under tools/run only")


# ------------------------------------------------------------ 7. overlapping particles
def test_overlapping_particles_of_a_file_are_found_by_check(tmp_path, capsys):
    csv = (
        "x,y,diameter\n"
        "0.004,0.005,5e-4\n"
        "0.0044,0.005,5e-4\n"  # overlaps line 2 by 0.4 of the radius
        "0.010,0.005,5e-4\n"
        "0.01049,0.005,5e-4\n"  # touches line 4 (overlap 0.04: accepted, like the DEM)
        "0.0005,0.007,5e-4\n"
        "0.0007,0.007,5e-4\n"  # overlaps line 6
    )
    err = refused(
        capsys,
        file_case(tmp_path, csv),
        "particles.file: 2 pair(s) of particles",
        "overlap by more than 0.05 of the smaller radius",
        "lines 2 and 3 (overlap 0.4); lines 6 and 7 (overlap 1.2)",
        "Move them apart in the file",
    )
    assert "overlap_tolerance" not in err


# ------------------------------------------------------------ 8. the CFL estimate
# dt = 0.02 s: CFL 1.4 (settling 0.07 m/s) on the case's 1 mm cells, 0.7 on 2 mm ones,
# 3.5 on the default cells: above the limit 1, or not, depending on the value refused
BIG_DT = dict(time__dt=0.02, time__t_end=0.2)


@pytest.mark.parametrize(
    ("d", "problem"),
    [
        (edited(mesh__cells=[20.5, 5], **BIG_DT), "mesh.cells: must be a list of integers"),
        (
            {**BASE, "boundary": {**BASE["boundary"], "inlet": {"type": "inlet", "velocity": -1}}},
            "boundary.inlet.velocity: must be > 0",
        ),
        (edited(time__cfl_max=-1.0, **BIG_DT), "time.cfl_max: must be > 0"),
        (
            edited(fluid__viscosty=1e-3, fluid__viscosity=None, **BIG_DT),
            "fluid.viscosty: unknown key",
        ),
    ],
)
def test_no_cfl_estimate_from_a_refused_value(tmp_path, capsys, d, problem):
    err = refused(capsys, write(tmp_path, d), problem)
    assert "time.dt: CFL" not in err
    assert "1 problem:" in err


def test_the_cfl_problem_is_listed_with_the_others(tmp_path, capsys):
    d = edited(time__dt=0.5, time__t_end=5.0, injection__material=3)
    refused(capsys, write(tmp_path, d), "2 problems", "injection.material: is 3", "time.dt: CFL =")


@pytest.mark.parametrize(
    ("d", "problem", "spurious"),
    [
        # the default diameter (2 mm) standing in would not fit the lattice's region
        (edited(particles__diameter=-5e-4), "particles.diameter: must be > 0", "particles.count"),
        # the default dt standing in would not divide t_end
        (edited(time__dt="x", time__t_end=0.0501), "time.dt: must be a number", "time.t_end"),
        # the keys of the default kind (filter_channel) standing in
        (edited(mesh__kind="rectangl"), "mesh.kind: must be one of", "does not apply"),
        # the default lattice region standing in would reach outside this channel
        (edited(particles__hi="up"), "particles.hi: must be a list", "reaches outside"),
        # the default injection region standing in would overlap this filter
        (edited(injection__hi="up"), "injection.hi: must be a list", "overlaps the filter"),
    ],
)
def test_no_check_judges_a_default_standing_in_for_a_refused_value(
    tmp_path, capsys, d, problem, spurious
):
    err = refused(capsys, write(tmp_path, d), problem)
    assert spurious not in err
    assert "1 problem:" in err


# ------------------------------------------------------------ 9. t_end and dt
def test_t_end_must_be_a_whole_number_of_steps(tmp_path, capsys):
    refused(
        capsys,
        write(tmp_path, edited(time__dt=0.007, time__t_end=0.05)),
        "time.t_end: (0.05 s) is not a whole number of steps of time.dt = 0.007 s",
        "the run would go on to 0.056 s",
        "Use t_end = 0.049 or 0.056",
    )
    refused(
        capsys,
        write(tmp_path, BASE),
        "time.t_end",
        "Use t_end = 0.1 or 0.102",
        extra=("--set", "time.t_end=0.1015"),
    )


@pytest.mark.parametrize(("dt", "t_end"), [(1e-3 / 3, 0.1), (0.1 / 7, 1.0), (2e-3, 0.1)])
def test_t_end_a_whole_number_of_steps_to_round_off(tmp_path, capsys, dt, t_end):
    code, _, err = run_check(capsys, write(tmp_path, edited(time__dt=dt, time__t_end=t_end)))
    assert "time.t_end" not in err


def shipped():
    """Every case file in demos/ with the overrides the Makefile and tests give it."""
    files = sorted(glob.glob(str(ROOT / "demos" / "**" / "*.toml"), recursive=True))
    out = [(Path(f), []) for f in files]
    fc = ROOT / "demos" / "filter_clogging"
    out += [(fc / "brinkman_4ml.toml", ["time.t_end=1.0"])]  # make demo
    out += [(fc / "brinkman_4ml.toml", ["injection.enabled=false", "time.t_end=0.2"])]
    out += [(fc / "brinkman_4ml.toml", [f"time.t_end={t}"]) for t in (0.45, 0.7)]
    out += [(fc / "vans_4ml.toml", [f"time.t_end={t}"]) for t in (0.3, 0.6)]
    h = 1e-3 / 3  # the finest mesh of the mesh study (study.py)
    sets = [f"mesh.h_filter={h!r}", f"time.dt={2 * h!r}", "time.t_end=1.5"]
    out += [(fc / "brinkman_4ml.toml", sets)]
    out += [(ROOT / "demos" / "cases" / "settling_box.toml", ["contacts.model=hertz"])]
    return out


@pytest.mark.parametrize(
    ("path", "sets"),
    [pytest.param(f, s, id=" ".join([str(f.relative_to(ROOT)), *s])) for f, s in shipped()],
)
def test_shipped_cases_pass_the_new_checks(path, sets):
    case, problems = cs.load(path, sets)
    assert not problems
    problems = cs.check(case)
    assert not problems, [str(p) for p in problems]


# ------------------------------------------------------------ 10. the contact solver
def test_a_contact_tolerance_beyond_double_precision_is_refused(tmp_path, capsys):
    base = {**BASE, "contacts": {**BASE["contacts"]}}
    for tol in (1e-300, 1e-12):
        base["contacts"]["tol"] = tol
        refused(
            capsys,
            write(tmp_path, base),
            "contacts.tol:",
            "double precision",
            "machine epsilon",
            "Use tol >= 1.8e-12",
        )
    base["contacts"]["tol"] = 1e-10  # reachable: positions up to 0.04 m, d = 0.5 mm
    code, _, err = run_check(capsys, write(tmp_path, base))
    assert code == 0, err


def test_an_iteration_cap_that_makes_a_step_take_minutes_is_refused(tmp_path, capsys):
    base = {**BASE, "contacts": {**BASE["contacts"], "max_iterations": 10**9}}
    refused(
        capsys,
        write(tmp_path, base),
        "contacts.max_iterations: (1000000000)",
        "x 15 particles",
        "Use max_iterations <= 66666666",
    )
    base["contacts"]["max_iterations"] = 10**6  # 1.5e7 particle-sweeps: seconds at worst
    code, _, err = run_check(capsys, write(tmp_path, base))
    assert code == 0, err


def test_soft_sub_steps_that_make_a_step_take_minutes_are_refused(tmp_path, capsys):
    d = {**BASE, "contacts": {"model": "hertz", "substeps": 10**8}}
    refused(capsys, write(tmp_path, d), "contacts.substeps: soft contacts take 100000000 DEM")
    d = {**BASE, "contacts": {"model": "hertz", "rayleigh_fraction": 1e-9}}
    refused(capsys, write(tmp_path, d), "contacts.rayleigh_fraction: soft contacts take")


# ------------------------------------------------------------ 11. a second probe
CASES = ROOT / "demos" / "cases"
SMALL = CASES / "filter_small.toml"
SETTLING = CASES / "settling_box.toml"


def test_a_mesh_beyond_the_machine_memory_is_refused(capsys):
    # millimetres typed as metres: a 30 m x 12 m channel at 0.5-2 mm cells, 1.4e9 dofs
    err = refused(
        capsys,
        SMALL,
        "mesh.length: the mesh would not fit this machine's memory",
        "1354387500 dofs",
        "MemTotal",
        "a 30 x 12 m channel",
        "lengths in millimetres typed as metres",
        extra=("--set", "mesh.length=30", "--set", "mesh.height=12"),
    )
    assert "expected wall time" not in err
    refused(
        capsys,
        SETTLING,
        "mesh.cells: the mesh would not fit",
        "7200000000 dofs",
        "cells far too small",
        extra=("--set", "mesh.cells=[20000,40000]", "--set", "time.dt=5e-6"),
    )


def test_the_memory_bound_is_the_machine_memory(tmp_path, capsys, monkeypatch):
    from fem_dem.case import checks

    p = write(tmp_path, BASE)  # 3600 dofs: 7 MB + 250 MB for the libraries
    monkeypatch.setattr(checks, "machine_memory", lambda: 2e8)
    refused(capsys, p, "mesh.cells: the mesh would not fit", "the machine has 200 MB")
    monkeypatch.setattr(checks, "machine_memory", lambda: 3e8)
    assert run_check(capsys, p)[0] == 0
    monkeypatch.setattr(checks, "machine_memory", lambda: None)  # unknown: no bound
    assert run_check(capsys, p)[0] == 0


def test_long_wall_times_read_in_days_and_years():
    assert cs.estimates.fmt_time(90) == "90 s"
    assert cs.estimates.fmt_time(3 * 3600) == "3.0 h"
    assert cs.estimates.fmt_time(3 * 86400) == "3.0 days"
    assert cs.estimates.fmt_time(43380.7 * 3600) == "4.95 years"


def test_an_inlet_without_an_outlet_is_refused(tmp_path, capsys):
    bc = BASE["boundary"]
    d = {**BASE, "boundary": {**bc, "outlet": {"type": "wall"}}}
    refused(
        capsys,
        write(tmp_path, d),
        "boundary: liquid comes in through boundary.inlet (type inlet) and no boundary is "
        "an outlet (the others: boundary.wall (wall), boundary.outlet (wall))",
        "has nowhere to go",
        'outlet = { type = "outlet" }',
    )
    # an inlet on the outlet's side: its inflow rescaled to come in, against the other
    d = {**BASE, "boundary": {**bc, "outlet": {"type": "inlet", "velocity": 0.01}}}
    refused(capsys, write(tmp_path, d), "pushes along -x against boundary.inlet's inflow")
    # an inlet on the built-in mesh's sides, parallel to the inflow: nothing comes in
    d = {**BASE, "boundary": {**bc, "wall": {"type": "inlet", "velocity": 0.01}}}
    refused(capsys, write(tmp_path, d), "boundary.wall: is an inlet", "parallel to the inflow")
    # a closed box without inflow is fine (the settling box)
    d = {**BASE, "boundary": {t: {"type": "wall"} for t in bc}}
    assert run_check(capsys, write(tmp_path, d))[0] == 0


def test_a_filter_channel_without_a_filter_section_is_refused(tmp_path, capsys):
    import tomllib

    from .test_case import dump

    d = tomllib.loads(SMALL.read_text())
    del d["filter"]
    d["injection"]["enabled"] = False
    err = refused(
        capsys,
        write(tmp_path, dump(d)),
        "mesh.kind: the filter_channel mesh is built around the [filter] band",
        "the case has no [filter]: the band falls back to the default x = 0.15 m",
        "outside the 0.03 m channel",
        "Add a [filter] section with x inside the channel",
        'mesh.kind = "rectangle"',
    )
    assert "1 problem:" in err
    d["filter"] = {"enabled": False, "x": 0.022, "thickness": 5e-4}  # a plain band: fine
    assert run_check(capsys, write(tmp_path, dump(d)))[0] == 0


BUOYANT = [
    "particles.density=500.0",
    "particles.count=20",
    "particles.lo=[0.0005,0.0005]",
    "particles.hi=[0.0195,0.02]",
]


def test_buoyant_particles_count_their_rising_speed():
    case, problems = cs.load(SETTLING, BUOYANT)
    assert not problems and not cs.check(case)
    scale, parts = cs.velocity_scale(case)
    assert 0.05 < parts["rising"] == scale < 0.1  # 1 mm disks at 500 kg/m^3: 7 cm/s
    rows = dict(cs.derived(case))
    assert "rising speed 0.0713 m/s (lighter than the liquid)" in rows["initial particles"]
    assert "from rising 0.0713" in rows["CFL"]
    # as heavy as the liquid: no terminal speed
    case, _ = cs.load(SETTLING, [*BUOYANT[1:], "particles.density=998.0"])
    assert cs.velocity_scale(case)[1]["settling"] == 0.0


def test_the_rayleigh_fraction_is_bounded(capsys):
    refused(
        capsys,
        SETTLING,
        "contacts.rayleigh_fraction: must be <= 0.5, got 5.0",
        "blows up at 1",
        extra=("--set", "contacts.rayleigh_fraction=5.0"),
    )
    code, _, err = run_check(capsys, SETTLING, "--set", "contacts.rayleigh_fraction=0.5")
    assert code == 0, err


def test_an_injection_count_beyond_reach_is_not_reported_as_injected(capsys):
    from fem_dem.case.adapters import injection_parameters

    sets = ["injection.count=100", "injection.rate=10.0"]
    case, problems = cs.load(SMALL, sets)
    assert not problems and not cs.check(case)
    # what the injector places: those due at each step's start, t = k dt, k < steps
    params = injection_parameters(case.injection)
    steps = round(case.time.t_end / case.time.dt)
    due = max(params.due(k * case.time.dt) for k in range(steps))
    assert dict(cs.derived(case))["particles"].startswith("2 (0 at t = 0, 2 of 100 injected")
    assert due == 2 == cs.particle_count(case) == cs.estimates.injected_count(case)
    # a count of a billion: the 91 the rate brings in by t_end cost nothing
    code, out, err = run_check(capsys, SMALL, "--set", "injection.count=1000000000")
    assert code == 0, err
    assert "91 of 1000000000 injected by t_end" in out
    # none at all by t_end: refused
    refused(
        capsys,
        SMALL,
        "injection.rate: (1 particles/s) injects nothing by time.t_end",
        "t_start + 1/rate = 1.02 s",
        extra=("--set", "injection.rate=1.0"),
    )


def test_a_gmsh_file_without_a_cell_group_is_refused_once(tmp_path, capsys):
    import gmsh

    gmsh.initialize(interruptible=False)
    gmsh.option.setNumber("General.Terminal", 0)
    r = gmsh.model.occ.addRectangle(0, 0, 0, 0.02, 0.01)
    gmsh.model.occ.synchronize()
    for i, (_, c) in enumerate(gmsh.model.getBoundary([(2, r)], oriented=False)):
        name = ("wall", "outlet", "wall", "inlet")[i]
        gmsh.model.setPhysicalName(1, gmsh.model.addPhysicalGroup(1, [c]), f"{name}{i}")
    gmsh.option.setNumber("Mesh.MeshSizeMax", 2e-3)
    gmsh.model.mesh.generate(2)
    gmsh.write(str(tmp_path / "m.msh"))
    gmsh.finalize()
    d = {
        "mesh": {"kind": "gmsh", "file": "m.msh"},
        "boundary": {"inlet": {"type": "inlet", "velocity": 0.01}, "outlet": {"type": "outlet"}},
        "time": {"dt": 1e-3, "t_end": 0.003},
    }
    err = refused(
        capsys,
        write(tmp_path, d),
        "1 problem:",
        "mesh.file:",
        "has no physical group of dimension 2, the fluid's cells",
        "wall0 (dimension 1)",
        'Physical Surface("fluid")',
    )
    assert "boundary tag" not in err


def test_t_end_off_a_whole_step_count_by_little_prints_enough_digits(capsys):
    refused(
        capsys,
        SETTLING,
        "time.t_end: (0.6000000001 s) is not a whole number of steps",
        "(300.00000005 steps)",
        "Use t_end = 0.6 or 0.602 s",
        extra=("--set", "time.t_end=0.6000000001"),
    )


def test_a_smoothing_length_beyond_the_domain_is_refused(capsys):
    refused(
        capsys,
        SETTLING,
        "coupling.smoothing_length: (1 m) is larger than the domain's smallest extent "
        "(0.02 m, along x)",
        "usually 2 d = 0.002 m",
        extra=("--set", "coupling.smoothing_length=1.0"),
    )
    code, _, err = run_check(capsys, SETTLING, "--set", "coupling.smoothing_length=2e-3")
    assert code == 0, err


def test_a_missing_relative_case_path_under_tools_run_names_the_checkout(capsys, monkeypatch):
    monkeypatch.chdir(ROOT)
    monkeypatch.setenv("FEM_DEM_SHARED", f"{ROOT}:/tmp")
    err = refused(capsys, "cases/filter_small.toml", "no such case file")
    assert f"tools/run runs commands from the checkout ({ROOT})" in err
    assert "relative path starts there" in err
    monkeypatch.delenv("FEM_DEM_SHARED")  # not under tools/run: no such hint
    assert "tools/run" not in refused(capsys, "cases/filter_small.toml", "no such case file")


def test_set_reaches_an_entry_of_an_array_of_tables_the_file_does_not_give(tmp_path):
    """``--set contacts.material.0.E=1e8`` on a case without ``[[contacts.material]]``:
    that entry, of defaults, gets the value (not the problem "contacts.material.0.0:
    unknown key")."""
    path = tmp_path / "case.toml"
    path.write_text('[mesh]\nkind = "rectangle"\n')
    case, problems = cs.load(path, ["contacts.material.0.E=1e8"])
    assert not problems, problems
    assert case.contacts.material[0].E == 1e8
    assert case.contacts.material[0].nu == cs.MaterialSection().nu  # the rest: defaults
