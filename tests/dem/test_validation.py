"""Bad input to ParticleState, Material and DEM is refused where the object is made,
with a ValueError/TypeError that names the field; nothing is stepped."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from fem_dem.dem import DEM, Material, ParticleState

R, RHO = 1e-3, 2500.0
NAN, INF = float("nan"), float("inf")


def ps(**kw):
    d = dict(x=[[0, 0, 0], [3 * R, 0, 0]], v=np.zeros((2, 3)), w=np.zeros((2, 3)), r=[R, R])
    d.update(rho=RHO, type=0)
    d.update(kw)
    return ParticleState(**d)


def dem(state=None, mats=None, **kw):
    d = dict(gravity=(0, 0, -9.81), dt=1e-6)
    d.update(kw)
    return DEM(state if state is not None else ps(), mats or [Material()], **d)


STATE = {
    "radius NaN": (dict(r=[R, NAN]), ValueError, r"ParticleState\.r: particle 1"),
    "radius < 0": (dict(r=[R, -R]), ValueError, r"ParticleState\.r"),
    "radius 0": (dict(r=[0.0, R]), ValueError, r"ParticleState\.r: particle 0"),
    "radius inf": (dict(r=[R, INF]), ValueError, r"ParticleState\.r"),
    "radii (N, 1)": (dict(r=[[R], [R]]), ValueError, r"ParticleState\.r \(radii\)"),
    "position NaN": (dict(x=[[0, 0, 0], [NAN, 0, 0]]), ValueError, r"ParticleState\.x: particle 1"),
    "position inf": (dict(x=[[INF, 0, 0], [0, 0, 0]]), ValueError, r"ParticleState\.x"),
    "velocity NaN": (dict(v=[[0, 0, 0], [0, NAN, 0]]), ValueError, r"ParticleState\.v: particle 1"),
    "angular velocity NaN": (dict(w=[[0, 0, NAN], [0, 0, 0]]), ValueError, r"ParticleState\.w"),
    "density 0": (dict(rho=0.0), ValueError, r"ParticleState\.rho"),
    "density < 0": (dict(rho=[RHO, -1.0]), ValueError, r"ParticleState\.rho: particle 1"),
    "density NaN": (dict(rho=[RHO, NAN]), ValueError, r"ParticleState\.rho"),
    "type -1": (dict(type=-1), ValueError, r"ParticleState\.type"),
    "type 1.5": (dict(type=1.5), ValueError, r"ParticleState\.type"),
    "x (N, 2) in 3D": (dict(x=[[0, 0], [3 * R, 0]]), ValueError, r"ParticleState\.x.*dim=2"),
    "x (N, 4)": (dict(x=np.zeros((2, 4))), ValueError, r"ParticleState\.x"),
    "len(x) != len(r)": (dict(x=np.zeros((3, 3))), ValueError, r"ParticleState\.x.*N = 2"),
    "len(v) != len(r)": (dict(v=np.zeros((1, 3))), ValueError, r"ParticleState\.v"),
    "len(rho) != len(r)": (dict(rho=[RHO] * 3), ValueError, r"ParticleState\.rho"),
    "len(type) != len(r)": (dict(type=[0, 0, 0]), ValueError, r"ParticleState\.type"),
    "dim 4": (dict(dim=4), ValueError, r"ParticleState\.dim"),
    "dim '3'": (dict(dim="3"), ValueError, r"ParticleState\.dim"),
    "2D with z != 0": (dict(dim=2, x=[[0, 0, 1e-3], [3 * R, 0, 0]]), ValueError, "z = 0"),
    "ids repeated": (dict(id=[4, 4]), ValueError, r"ParticleState\.id"),
    "f_ext shape": (dict(f_ext=np.zeros((3, 3))), ValueError, r"ParticleState\.f_ext"),
    "x not numbers": (dict(x=[["a", 0, 0], [0, 0, 0]]), TypeError, r"ParticleState\.x"),
}


@pytest.mark.parametrize("kw, exc, match", STATE.values(), ids=STATE.keys())
def test_bad_particle_state_is_refused(kw, exc, match):
    with pytest.raises(exc, match=match):
        ps(**kw)


MATERIAL = {
    "E NaN": (dict(E=NAN), r"Material\.E"),
    "E < 0": (dict(E=-1.0), r"Material\.E"),
    "E inf": (dict(E=INF), r"Material\.E"),
    "nu 0.5": (dict(nu=0.5), r"Material\.nu"),
    "nu < 0": (dict(nu=-0.1), r"Material\.nu"),
    "nu NaN": (dict(nu=NAN), r"Material\.nu"),
    "restitution 0": (dict(restitution=0.0), r"Material\.restitution"),
    "restitution 1.5": (dict(restitution=1.5), r"Material\.restitution"),
    "restitution NaN": (dict(restitution=NAN), r"Material\.restitution"),
    "friction NaN": (dict(friction=NAN), r"Material\.friction"),
    "friction < 0": (dict(friction=-0.1), r"Material\.friction"),
    "rolling friction NaN": (dict(rolling_friction=NAN), r"Material\.rolling_friction"),
}


@pytest.mark.parametrize("kw, match", MATERIAL.values(), ids=MATERIAL.keys())
def test_bad_material_is_refused_when_made(kw, match):
    with pytest.raises(ValueError, match=match):
        Material(**kw)


def test_material_not_a_number_is_a_type_error():
    with pytest.raises(TypeError, match=r"Material\.E"):
        Material(E="1e7")


DEM_ARGS = {
    "dt 0": (dict(dt=0.0), ValueError, "dt"),
    "dt NaN": (dict(dt=NAN), ValueError, "dt"),
    "dt < 0": (dict(dt=-1e-6), ValueError, "dt"),
    "gravity NaN": (dict(gravity=(0, 0, NAN)), ValueError, "gravity"),
    "gravity 4 components": (dict(gravity=(0, 0, -9.81, 0)), ValueError, "gravity"),
    "gravity a scalar": (dict(gravity=-9.81), ValueError, "gravity"),
    "contact unknown": (dict(contact="hard"), ValueError, "contact"),
    "model unknown": (dict(model="hooke"), ValueError, "model"),
    "linear without k": (dict(model="linear"), ValueError, "k_linear"),
    "skin < 0": (dict(skin=-1e-4), ValueError, "skin"),
    "skin NaN": (dict(skin=NAN), ValueError, "skin"),
    "fluid_density NaN": (dict(fluid_density=NAN), ValueError, "fluid_density"),
    "rayleigh_fraction 0": (dict(rayleigh_fraction=0.0), ValueError, "rayleigh_fraction"),
    "omega 2": (dict(contact="nonsmooth", omega=2.0), ValueError, "omega"),
    "tol < 0": (dict(contact="nonsmooth", tol=-1.0), ValueError, "tol"),
    "max_iterations 0": (dict(contact="nonsmooth", max_iterations=0), ValueError, "max_iterations"),
    "materials a dict": (dict(mats=[{"E": 1e7}]), TypeError, r"materials\[0\]"),
    "wall material a class": (dict(wall_material=Material), TypeError, "wall_material"),
    "pair friction NaN": (
        dict(pair_overrides={(0, "wall"): {"friction": NAN}}),
        ValueError,
        "pair override.*friction",
    ),
    "type beyond the materials": (dict(state=ps(type=1)), ValueError, "materials"),
    "state not a ParticleState": (dict(state={"x": []}), TypeError, "ParticleState"),
}


@pytest.mark.parametrize("kw, exc, match", DEM_ARGS.values(), ids=DEM_ARGS.keys())
def test_bad_dem_argument_is_refused(kw, exc, match):
    with pytest.raises(exc, match=match):
        dem(**kw)


@pytest.mark.parametrize("contact", ["soft", "nonsmooth"])
def test_overlapping_particles_are_refused_naming_the_pair(contact):
    x = [[0, 0, 0], [2 * R, 0, 0], [3.2 * R, 0, 0]]  # 1 and 2 overlap by 0.8 R
    s = ps(x=x, v=np.zeros((3, 3)), w=np.zeros((3, 3)), r=[R] * 3)
    with pytest.raises(ValueError, match=r"particles 1 and 2 .*overlap_tolerance"):
        dem(s, contact=contact, dt=1e-4 if contact == "nonsmooth" else 1e-6)


def test_small_overlaps_of_a_settled_bed_are_accepted():
    s = ps(x=[[0, 0, 0], [1.97 * R, 0, 0]])  # 3 % of the radius, as in demos/beds
    dem(s)
    with pytest.raises(ValueError, match="overlap"):
        dem(s, overlap_tolerance=0.01)


WALLS = {
    "box lo > hi": (lambda d: d.add_box((0.01,) * 3, (-0.01,) * 3), r"add_box: lo.*lo\[0\]"),
    "box lo == hi": (lambda d: d.add_box((-0.01, 0, -0.01), (0.01, 0, 0.01)), r"lo\[1\]"),
    "box NaN": (lambda d: d.add_box((-0.01, NAN, -0.01), (0.01,) * 3), "add_box lo"),
    "box 2 components in 3D": (lambda d: d.add_box((-0.01,) * 2, (0.01,) * 3), "add_box lo"),
    "wall normal zero": (lambda d: d.add_wall((0, 0, -0.01), (0, 0, 0)), "wall normal"),
    "wall normal NaN": (lambda d: d.add_wall((0, 0, -0.01), (0, 0, NAN)), "wall normal"),
    "wall point NaN": (lambda d: d.add_wall((0, 0, NAN), (0, 0, 1)), "wall point"),
    "wall 4 components": (lambda d: d.add_wall((0, 0, 0, 0), (0, 0, 1, 0)), "wall point"),
    "particle beyond a wall": (
        lambda d: d.add_wall((0.002, 0, 0), (-1, 0, 0)),
        r"particle 1 \(id 1\).*centre lies",
    ),
    "particle half into a wall": (
        lambda d: d.add_wall((0.0035, 0, 0), (-1, 0, 0)),
        r"particle 1 .*penetrates it by 0.5",
    ),
    "particle outside the box": (
        lambda d: d.add_box((-0.01,) * 3, (0.002, 0.01, 0.01)),
        r"box face x = hi.*particle 1",
    ),
}


@pytest.mark.parametrize("make, match", WALLS.values(), ids=WALLS.keys())
def test_bad_walls_are_refused_and_nothing_is_added(make, match):
    d = dem()
    with pytest.raises(ValueError, match=match):
        make(d)
    assert len(d.wall_p) == 0  # a refused box adds none of its faces


def test_2d_wall_normal_out_of_plane_is_refused():
    s = ps(dim=2)
    d = dem(s, gravity=(0, -9.81, 0))
    with pytest.raises(ValueError, match="in 2D"):
        d.add_wall((0, 0, -0.01), (0, 0, 1))


def test_soft_step_far_above_the_rayleigh_time_is_refused_naming_the_sub_steps():
    with pytest.raises(ValueError, match=r"12 Rayleigh times.*n_sub"):
        dem(mats=[Material(E=1e9)], dt=12 * 8.5554e-6)
    with pytest.warns(UserWarning, match="Rayleigh"):  # the marginal range still warns
        dem(mats=[Material(E=1e9)], dt=0.5 * 8.5554e-6)


def test_injecting_particles_that_need_a_smaller_step_is_refused_before_adding():
    d = dem(contact="soft", dt=2e-6)  # 0.2 of the Rayleigh time of r = 1 mm (E = 1e7)
    tiny = ParticleState(
        x=[[0.0, 0.01, 0]], v=[[0, 0, 0]], w=[[0, 0, 0]], r=[1e-5], rho=RHO, type=0
    )
    with pytest.raises(ValueError, match="Rayleigh times"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            d.add(tiny)
    assert d.state.n == 2


def test_step_count_and_external_force_shape_are_checked():
    d = dem()
    with pytest.raises(ValueError, match="step"):
        d.step(-1)
    with pytest.raises(ValueError, match=r"set_external: force"):
        d.set_external(np.zeros((3, 3)), np.zeros((2, 3)))


def test_a_restore_into_other_particles_is_refused():
    a = dem()
    a.step(3)
    saved = a.state_dict()
    same = dem()
    same.load_state_dict(saved)  # the same start: continues
    assert same.t == a.t
    other = dem(ps(x=[[0, 0, 0], [4 * R, 0, 0]]))
    with pytest.raises(ValueError, match="started from other particles"):
        other.load_state_dict(saved)
