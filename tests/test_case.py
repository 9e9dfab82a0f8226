"""Case files: the schema, ``fem-dem check`` on malformed cases (each problem named by
its key, exit code 2, no traceback), ``fem-dem defaults``, the shipped cases, overrides
and the fingerprint. Fast: nothing here builds a mesh or runs the fluid."""

from __future__ import annotations

import copy
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from fem_dem import case as cs
from fem_dem.cli import main

ROOT = Path(__file__).resolve().parents[1]

BASE = {
    "mesh": {"kind": "rectangle", "lo": [0.0, 0.0], "hi": [0.04, 0.01], "cells": [40, 10]},
    "boundary": {
        "inlet": {"type": "inlet", "velocity": 0.01, "profile": "parabolic"},
        "wall": {"type": "wall"},
        "outlet": {"type": "outlet"},
    },
    "fluid": {"density": 998.0, "viscosity": 1e-3},
    "particles": {
        "kind": "lattice",
        "count": 10,
        "diameter": 5e-4,
        "density": 2500.0,
        "lo": [0.002, 0.002],
        "hi": [0.012, 0.008],
    },
    "injection": {
        "enabled": True,
        "lo": [0.002, 0.002],
        "hi": [0.012, 0.008],
        "count": 5,
        "rate": 100.0,
        "t_start": 0.01,
        "diameter": 5e-4,
        "density": 2500.0,
    },
    "contacts": {"model": "nonsmooth", "material": [{"E": 1e7, "friction": 0.3}]},
    "filter": {"enabled": True, "x": 0.03, "thickness": 0.002},
    "time": {"dt": 2e-3, "t_end": 0.1},
}


def dump(d: dict) -> str:
    """TOML text of a case dict (tables, inline tables, arrays of tables)."""
    out = []
    for name, sec in d.items():
        if not isinstance(sec, dict):
            out.append(f"{name} = {cs.toml_repr(sec)}")
            continue
        out.append(f"[{name}]")
        tables = []
        for k, v in sec.items():
            if isinstance(v, list) and v and isinstance(v[0], dict):
                tables += [(k, t) for t in v]
            else:
                out.append(f"{k} = {cs.toml_repr(v)}")
        for k, t in tables:
            out.append(f"[[{name}.{k}]]")
            out += [f"{a} = {cs.toml_repr(b)}" for a, b in t.items()]
    return "\n".join(out) + "\n"


def write(tmp_path, d: dict | str, name="case.toml") -> Path:
    p = tmp_path / name
    p.write_text(d if isinstance(d, str) else dump(d))
    return p


def edited(**edits) -> dict:
    """BASE with ``section__key=value`` edits (value None deletes the key)."""
    d = copy.deepcopy(BASE)
    for k, v in edits.items():
        sec, key = k.split("__")
        if v is None:
            d[sec].pop(key, None)
        else:
            d.setdefault(sec, {})[key] = v
    return d


def run_check(capsys, path, *extra) -> tuple[int, str, str]:
    code = main(["check", str(path), *extra])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_base_case_passes_and_prints_its_numbers(tmp_path, capsys):
    code, out, err = run_check(capsys, write(tmp_path, BASE))
    assert code == 0, err
    for label in (
        "particles",
        "15 (10 at t = 0, 5 injected)",
        "channel Reynolds number",
        "Re_p",
        "d/h where they start",
        "unresolved",
        "CFL",
        "DEM step",
        "expected wall time",
    ):
        assert label in out, out


MALFORMED = {
    "unknown key, with the nearest name": (
        edited(fluid__viscosty=1e-3),
        ["fluid.viscosty: unknown key", "did you mean 'viscosity'"],
    ),
    "unknown section": (
        {**BASE, "fluidd": {"density": 1.0}},
        ["fluidd: unknown section", "did you mean 'fluid'"],
    ),
    "wrong type": (edited(time__dt="fast"), ["time.dt: must be a number", '"fast"']),
    "integer expected": (
        edited(mesh__cells=[40.5, 10]),
        ["mesh.cells: must be a list of integers"],
    ),
    "boolean expected": (
        edited(fluid__stabilization="yes"),
        ["fluid.stabilization: must be true or false"],
    ),
    "NaN": (edited(fluid__density=float("nan")), ["fluid.density: must be finite, got nan"]),
    "inf": (edited(time__t_end=float("inf")), ["time.t_end: must be finite, got inf"]),
    "NaN in a vector": (edited(mesh__hi=[0.04, float("nan")]), ["mesh.hi: must be finite"]),
    "negative viscosity": (edited(fluid__viscosity=-1e-3), ["fluid.viscosity: must be > 0 (Pa s)"]),
    "negative density": (edited(fluid__density=-998.0), ["fluid.density: must be > 0 (kg/m^3)"]),
    "negative dt": (edited(time__dt=-1e-3), ["time.dt: must be > 0 (s)"]),
    "t_end zero": (edited(time__t_end=0.0), ["time.t_end: must be > 0 (s)"]),
    "t_end below dt": (edited(time__t_end=1e-3), ["time.t_end: (0.001 s) must exceed time.dt"]),
    "lo above hi (particles)": (
        edited(particles__lo=[0.012, 0.002], particles__hi=[0.002, 0.008]),
        ["particles.hi: must be above particles.lo", "axis 0"],
    ),
    "lo above hi (injection)": (
        edited(injection__lo=[0.002, 0.009], injection__hi=[0.012, 0.008]),
        ["injection.hi: must be above injection.lo", "axis 1"],
    ),
    "lo above hi (mesh)": (edited(mesh__lo=[0.05, 0.0]), ["mesh.hi: must be above mesh.lo"]),
    "filter outside the channel": (
        edited(filter__x=0.05),
        ["filter.x: the band", "outside the channel"],
    ),
    "filter thinner than a cell": (
        edited(filter__thickness=1e-4),
        ["filter.thickness", "thinner than a cell"],
    ),
    "injection region outside the fluid": (
        edited(injection__hi=[0.012, 0.02]),
        ["injection.lo: the injection region", "outside the fluid"],
    ),
    "injection region overlapping the filter": (
        edited(injection__hi=[0.031, 0.008]),
        ["injection.hi: the injection region", "overlaps the filter band"],
    ),
    "particles do not fit the injection region": (
        edited(injection__diameter=8e-3),
        ["injection.diameter: particles of 0.008 m do not fit the injection region"],
    ),
    "injection batch does not fit": (
        edited(injection__rate=1e6),
        ["injection.rate", "particles per step"],
    ),
    "lattice count does not fit its region": (
        edited(particles__count=5000),
        ["particles.count: 5000 particles of 0.0005 m do not fit the region", "at most"],
    ),
    "initial particles outside the fluid": (
        edited(particles__lo=[-0.01, 0.002]),
        ["particles.lo: the region", "outside the fluid"],
    ),
    "dt above the Rayleigh limit, soft contacts": (
        {**edited(), "contacts": {"model": "hertz", "substeps": 1}},
        ["contacts.substeps: the DEM step", "Rayleigh time", "substeps >="],
    ),
    "CFL too large": (
        edited(time__dt=0.5, time__t_end=5.0),
        ["time.dt: CFL =", "above time.cfl_max", "use dt <="],
    ),
    "missing boundary condition for a tag": (
        {**BASE, "boundary": {"inlet": BASE["boundary"]["inlet"], "wall": {"type": "wall"}}},
        ["boundary.outlet: the mesh's boundary tag 'outlet' has no condition", 'type = "wall"'],
    ),
    "unknown boundary tag": (
        {**BASE, "boundary": {**BASE["boundary"], "outlett": {"type": "outlet"}}},
        ["boundary.outlett: the mesh has no boundary tag", "did you mean 'outlet'"],
    ),
    "unknown boundary type": (
        {**BASE, "boundary": {**BASE["boundary"], "wall": {"type": "wal"}}},
        ["boundary.wall.type: must be one of", "did you mean 'wall'"],
    ),
    "inlet key on a wall": (
        {**BASE, "boundary": {**BASE["boundary"], "wall": {"type": "wall", "velocity": 1.0}}},
        ["boundary.wall.velocity: only an inlet takes velocity"],
    ),
    "inlet with no inflow": (
        {**BASE, "boundary": {**BASE["boundary"], "inlet": {"type": "inlet", "velocity": 0.0}}},
        ["boundary.inlet.velocity: must be > 0 (m/s)", "no inflow: a wall"],
    ),
    "inlet without velocity": (
        {**BASE, "boundary": {**BASE["boundary"], "inlet": {"type": "inlet"}}},
        ["boundary.inlet.velocity: an inlet needs its velocity"],
    ),
    "unknown drag law": (
        {**BASE, "coupling": {"drag_law": "stokes-ish"}},
        ["coupling.drag_law: unknown drag law 'stokes-ish'", "schiller-naumann"],
    ),
    "material with NaN friction": (
        {**BASE, "contacts": {"model": "nonsmooth", "material": [{"friction": float("nan")}]}},
        ["contacts.material.0.friction: must be finite, got nan"],
    ),
    "material with restitution above 1": (
        {**BASE, "contacts": {"model": "nonsmooth", "material": [{"restitution": 1.5}]}},
        ["contacts.material.0.restitution: must be <= 1"],
    ),
    "negative material type": (
        edited(particles__material=-1),
        ["particles.material: must be >= 0"],
    ),
    "material type without a material": (
        edited(injection__material=3),
        ["injection.material: is 3 but there are 1 [[contacts.material]]"],
    ),
    "vector of the wrong dimension": (
        edited(particles__gravity=[0.0, 0.0, -9.81]),
        ["particles.gravity: has 3 components but the mesh is 2D"],
    ),
    "key of another mesh kind": (
        edited(mesh__h_filter=1e-3),
        ["mesh.h_filter: does not apply to mesh.kind = 'rectangle'", "remove it"],
    ),
    "linear contacts without stiffness": (
        {**BASE, "contacts": {"model": "linear"}},
        ["contacts.k_linear: the linear model needs k_linear > 0"],
    ),
    "coupling smoothing with the penalty sink": (
        {**BASE, "coupling": {"unresolved_sink": "penalty", "smoothing_length": 1e-3}},
        ["coupling.smoothing_length: coupling.smoothing_length needs unresolved_sink"],
    ),
    "VANS model B in a Brinkman case": (
        {**BASE, "coupling": {"vans_model": "B"}},
        ["coupling.vans_model: is 'B' but the case is not VANS", "coupling.method = 'vans'"],
    ),
    "unknown void fraction kernel": (
        {**BASE, "coupling": {"void_fraction_kernel": "cloud"}},
        ["coupling.void_fraction_kernel", "cloud"],
    ),
    "void fraction kernel without the averaged sink": (
        {**BASE, "coupling": {"void_fraction_kernel": "overlap"}},
        ["coupling", "needs unresolved_sink='averaged' or 'vans'"],
    ),
    "a ball radius with the overlap kernel": (
        {
            **BASE,
            "coupling": {
                "method": "vans",
                "void_fraction_kernel": "overlap",
                "smoothing_length": 2e-3,
            },
        },
        ["coupling", "smoothing_length is the radius of the averaging ball", "remove it"],
    ),
    "VANS with a ball of radius 0": (
        {**BASE, "coupling": {"method": "vans"}},
        ["give its radius smoothing_length > 0", "void_fraction_kernel='centre' or 'overlap'"],
    ),
    "an unknown force": (
        {**BASE, "coupling": {"forces": ["lift"]}},
        ["coupling.forces: names 'lift', not one of", "saffman_mei"],
    ),
    "forces not a list": (
        {**BASE, "coupling": {"forces": "magnus"}},
        ["coupling.forces: must be a list of names"],
    ),
    "the added mass with point forces at d/h 2": (
        {
            **BASE,
            "mesh": {**BASE["mesh"], "cells": [160, 40]},
            "coupling": {"forces": ["virtual_mass", "basset"]},
        },
        ["coupling.forces: virtual_mass reads the liquid's acceleration", "d/h = 2"],
    ),
    "injection diameter spread of 100 %": (
        edited(injection__diameter_spread=1.0),
        ["injection.diameter_spread: must be < 1"],
    ),
    "injection after the end": (
        edited(injection__t_start=0.2),
        ["injection.t_start: (0.2 s) is not before time.t_end"],
    ),
    "gmsh file missing": (
        {**BASE, "mesh": {"kind": "gmsh", "file": "nowhere.msh"}},
        ["mesh.file: no such mesh file", "nowhere.msh"],
    ),
}


@pytest.mark.parametrize("name", list(MALFORMED))
def test_malformed_case_names_the_key(tmp_path, capsys, name):
    d, expected = MALFORMED[name]
    code, out, err = run_check(capsys, write(tmp_path, d))
    assert code == 2, (out, err)
    assert "Traceback" not in err
    for text in expected:
        assert text in err, err


def test_every_problem_is_reported_at_once(tmp_path, capsys):
    d = edited(fluid__viscosity=-1.0, time__dt="x", fluid__colour="red")
    d["coupling"] = {"drag_law": "nope"}
    code, _, err = run_check(capsys, write(tmp_path, d))
    assert code == 2
    assert "4 problems" in err
    for key in ("fluid.viscosity", "time.dt", "fluid.colour", "coupling.drag_law"):
        assert f"  {key}: " in err


def test_malformed_toml_syntax(tmp_path, capsys):
    p = write(tmp_path, "[fluid]\ndensity = = 998\n")
    code, _, err = run_check(capsys, p)
    assert code == 2 and "not valid TOML" in err and "line 2" in err


def test_missing_case_file(tmp_path, capsys):
    code, _, err = run_check(capsys, tmp_path / "nope.toml")
    assert code == 2 and "no such case file" in err and "fem-dem defaults" in err


@pytest.mark.parametrize(
    ("override", "expected"),
    [
        ("time.dt", "--set time.dt: expected section.key=value"),
        ("time.dtt=1e-3", "time.dtt: unknown key; did you mean 'dt'?"),
        ("time.dt=abc", 'time.dt: must be a number (s), got "abc"'),
        ("tme.dt=1e-3", "tme: unknown section (in --set); did you mean 'time'?"),
        ("time.dt=[1,", "is not a TOML value"),
        ("fluid.viscosity=-2", "fluid.viscosity: must be > 0"),
    ],
)
def test_bad_set_override(tmp_path, capsys, override, expected):
    code, _, err = run_check(capsys, write(tmp_path, BASE), "--set", override)
    assert code == 2 and expected in err, err
    assert "Traceback" not in err


def test_overrides_apply(tmp_path):
    case, problems = cs.load(
        write(tmp_path, BASE),
        [
            "time.t_end=0.5",
            "boundary.inlet.velocity=0.02",
            "mesh.kind=rectangle",
            "contacts.material.0.friction=0.5",
        ],
    )
    assert not problems
    assert case.time.t_end == 0.5 and case.boundary["inlet"].velocity == 0.02
    assert case.contacts.material[0].friction == 0.5


def test_check_as_a_subprocess_has_no_traceback(tmp_path):
    p = write(tmp_path, edited(fluid__viscosity=float("nan")))
    r = subprocess.run(
        [sys.executable, "-m", "fem_dem.cli", "check", str(p)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        check=False,
    )
    assert r.returncode == 2 and "fluid.viscosity: must be finite" in r.stderr
    assert "Traceback" not in r.stderr


def test_defaults_print_a_complete_case_that_passes_check(tmp_path, capsys):
    assert main(["defaults"]) == 0
    text = capsys.readouterr().out
    for section in cs.SECTIONS:
        assert f"\n[{section}]\n" in text
    assert "[[contacts.material]]" in text
    # every key of every section is there, with its meaning above it
    for name, cls in cs.SECTIONS.items():
        if cls is None:
            continue
        for f in cls.__dataclass_fields__.values():
            if f.name != "material":
                assert f"{f.name} = " in text, (name, f.name)
    for f in cs.MaterialSection.__dataclass_fields__:
        assert f"{f} = " in text
    code, out, err = run_check(capsys, write(tmp_path, text))
    assert code == 0, err
    assert "expected wall time" in out
    # the defaults are the Python API's
    from fem_dem.coupling.parameters import CouplingParameters
    from fem_dem.dem import Material
    from fem_dem.fluid import FluidParameters

    d = tomllib.loads(text)
    assert d["fluid"]["density"] == FluidParameters.rho
    assert d["fluid"]["viscosity"] == FluidParameters.mu
    assert d["coupling"]["drag_law"] == CouplingParameters.drag_law
    assert d["contacts"]["material"][0]["E"] == Material.E


@pytest.mark.parametrize("name", ["settling_box", "filter_small"])
def test_shipped_cases_pass_check(capsys, name):
    code, out, err = run_check(capsys, ROOT / "demos" / "cases" / f"{name}.toml")
    assert code == 0, err


def test_case_as_run_round_trips(tmp_path):
    case, problems = cs.load(write(tmp_path, BASE))
    assert not problems
    again, problems = cs.load(write(tmp_path, cs.case_to_toml(case), "again.toml"))
    assert not problems
    assert again.to_dict() == case.to_dict()
    assert cs.fingerprint(again) == cs.fingerprint(case)


def test_fingerprint_names_what_defines_the_state(tmp_path):
    p = write(tmp_path, BASE)
    a, _ = cs.load(p)
    b, _ = cs.load(p, ["time.t_end=1.0", "output.every=7"])
    c, _ = cs.load(p, ["particles.count=11"])
    assert cs.fingerprint(a) == cs.fingerprint(b)  # a longer run of the same case
    assert cs.fingerprint(a) != cs.fingerprint(c)


def test_keys_added_later_leave_the_fingerprint_at_their_old_behaviour(tmp_path):
    """coupling.vans_model and coupling.void_fraction_kernel are missing from the
    fingerprints of runs made by a version without them: at the values that behave as a
    case without them (A, ball) a case keeps the fingerprint it has without them, so such
    runs stay finished and resumable; other values change it."""
    vans = {**BASE, "coupling": {"method": "vans", "smoothing_length": 2e-3}}
    p = write(tmp_path, vans)
    a, pa = cs.load(p)
    b, pb = cs.load(p, ["coupling.vans_model=A", "coupling.void_fraction_kernel=ball"])
    c, pc = cs.load(p, ["coupling.vans_model=B"])
    d, pd = cs.load(p, ["coupling.void_fraction_kernel=overlap"])
    assert not (pa or pb or pc or pd)
    assert "coupling.vans_model" not in cs.fingerprint_items(a)
    assert "coupling.void_fraction_kernel" not in cs.fingerprint_items(a)
    assert cs.fingerprint(a) == cs.fingerprint(b)
    assert len({cs.fingerprint(x) for x in (a, c, d)}) == 3


def test_lattice_capacity_matches_the_settling_box_demo():
    """The lattice fills the box of demos/cases/settling_box.toml (demos/settling_box.py):
    14 columns of 1 mm disks at 1.3 d in a 20 mm box, 15 rows for 200 disks in its upper
    half."""
    p = cs.ParticlesSection(kind="lattice", count=200, diameter=1e-3, spacing=1.3, jitter=0.2)
    cap, per = cs.lattice_capacity(p, [0.0005, 0.02], [0.0195, 0.0395])
    assert per[0] == 14 and per[1] >= 15 and cap >= 200
