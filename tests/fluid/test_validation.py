"""Bad input to FluidSolver, its boundary conditions and FluidParameters is refused in
the constructor with a ValueError/TypeError that names it; a particle
outside the fluid mesh is named by ``fem_dem.checks``; no step is taken."""

from __future__ import annotations

import numpy as np
import pytest
from mpi4py import MPI

from fem_dem.checks import (
    ParticleOutsideFluid,
    check_particles_in_fluid,
    particles_outside_mesh,
)
from fem_dem.dem import ParticleState
from fem_dem.fluid import FluidParameters, FluidSolver, Inlet, Outlet, Wall
from fem_dem.mesh import Tags, rectangle

NAN, INF = float("nan"), float("inf")


@pytest.fixture(scope="module")
def tm():
    return rectangle(MPI.COMM_WORLD, (0, 0), (0.04, 0.01), (8, 2))


def full():
    return {Tags.INLET: Inlet(U=0.01), Tags.WALL: Wall(), Tags.OUTLET: Outlet()}


def without(tag):
    bcs = full()
    del bcs[tag]
    return bcs


BCS = {
    "walls left out": (without(Tags.WALL), ValueError, r"tag\(s\) 3 \(Tags.WALL\).*Wall\(\)"),
    "inlet left out": (without(Tags.INLET), ValueError, r"1 \(Tags.INLET\).*traction-free"),
    "outlet left out": (without(Tags.OUTLET), ValueError, r"2 \(Tags.OUTLET\)"),
    "a tag the mesh lacks": ({**full(), 99: Wall()}, ValueError, r"facet tags \[99\]"),
    "a string for a condition": ({**full(), Tags.WALL: "wall"}, TypeError, "tag 3"),
    "a list of conditions": ([Inlet(), Wall(), Outlet()], TypeError, "dict"),
}


@pytest.mark.parametrize("bcs, exc, match", BCS.values(), ids=BCS.keys())
def test_bad_boundary_conditions_are_refused(tm, bcs, exc, match):
    with pytest.raises(exc, match=match):
        FluidSolver(tm, bcs)


def test_an_untagged_boundary_is_refused():
    from dolfinx import mesh as dmesh

    t = rectangle(MPI.COMM_WORLD, (0, 0), (0.04, 0.01), (8, 2))
    ft = t.facet_tags
    keep = ft.values != Tags.OUTLET  # the outlet's facets lose their tag
    t.facet_tags = dmesh.meshtags(t.mesh, 1, ft.indices[keep], ft.values[keep])
    with pytest.raises(ValueError, match="carry no facet tag"):
        FluidSolver(t, without(Tags.OUTLET))


PARAMS = {
    "rho NaN": (dict(rho=NAN), ValueError, r"FluidParameters\.rho"),
    "rho 0": (dict(rho=0.0), ValueError, r"FluidParameters\.rho"),
    "mu < 0": (dict(mu=-1e-3), ValueError, r"FluidParameters\.mu"),
    "mu inf": (dict(mu=INF), ValueError, r"FluidParameters\.mu"),
    "K 0": (dict(K=0.0), ValueError, r"FluidParameters\.K"),
    "K_f NaN": (dict(K_f=NAN), ValueError, r"FluidParameters\.K_f"),
    "eta inf": (dict(eta=INF), ValueError, r"FluidParameters\.eta"),
    "eta 0": (dict(eta=0.0), ValueError, r"FluidParameters\.eta"),
    "body_force NaN": (dict(body_force=(0.0, NAN)), ValueError, r"FluidParameters\.body_force"),
    "body_force 3D in 2D": (
        dict(body_force=(0.0, 1.0, 0.0)),
        ValueError,
        r"FluidParameters\.body_force has 3",
    ),
    "stabilization 'yes'": (dict(stabilization="yes"), TypeError, "stabilization"),
}


@pytest.mark.parametrize("kw, exc, match", PARAMS.values(), ids=PARAMS.keys())
def test_bad_fluid_parameters_are_refused(tm, kw, exc, match):
    with pytest.raises(exc, match=match):
        FluidSolver(tm, full(), FluidParameters(**kw))


SOLVER = {
    "degree 1": (dict(degree=1), ValueError, "degree"),
    "linear_solver unknown": (dict(linear_solver="lu"), ValueError, "linear_solver"),
    "params not FluidParameters": (dict(params={"rho": 1.0}), TypeError, "FluidParameters"),
    "filter_tag on a mesh without cell tags": (dict(filter_tag=11), ValueError, "cell tags"),
}


@pytest.mark.parametrize("kw, exc, match", SOLVER.values(), ids=SOLVER.keys())
def test_bad_solver_arguments_are_refused(tm, kw, exc, match):
    with pytest.raises(exc, match=match):
        FluidSolver(tm, full(), **kw)


def test_tmesh_must_be_a_tagged_mesh(tm):
    with pytest.raises(TypeError, match="TaggedMesh"):
        FluidSolver(tm.mesh, full())


INLET = {
    "U NaN": (dict(U=NAN), ValueError, "Inlet U"),
    "U a string": (dict(U="1"), TypeError, "Inlet U"),
    "ramp_time NaN": (dict(ramp_time=NAN), ValueError, "Inlet ramp_time"),
    "ramp_time < 0": (dict(ramp_time=-1.0), ValueError, "Inlet ramp_time"),
    "profile unknown": (dict(profile="flat"), ValueError, "Inlet profile"),
}


@pytest.mark.parametrize("kw, exc, match", INLET.values(), ids=INLET.keys())
def test_bad_inlet_is_refused(kw, exc, match):
    with pytest.raises(exc, match=match):
        Inlet(**kw)


def disks(x, v=None):
    x = np.atleast_2d(np.asarray(x, float))
    n = len(x)
    return ParticleState(
        x=x,
        v=np.zeros((n, 3)) if v is None else v,
        w=np.zeros((n, 3)),
        r=[2.5e-4] * n,
        rho=2500.0,
        type=0,
        dim=2,
    )


def test_particles_outside_the_mesh_are_found(tm):
    x = [[0.02, 0.005, 0], [0.05, 0.005, 0], [0.02, -0.001, 0], [0.04, 0.01, 0]]
    assert particles_outside_mesh(tm.mesh, np.array(x)).tolist() == [1, 2]


def test_a_particle_outside_at_the_start_is_named(tm):
    with pytest.raises(ParticleOutsideFluid, match=r"particle 1 \(id 1\) at \(0.05, 0.005\) m"):
        check_particles_in_fluid(tm.mesh, disks([[0.02, 0.005, 0], [0.05, 0.005, 0]]))
    check_particles_in_fluid(tm.mesh, disks([[0.02, 0.005, 0]]))  # inside: no error


def test_a_particle_that_left_is_named_with_the_time(tm):
    s = disks([[0.02, -0.0014, 0]], v=[[0, -0.5, 0]])
    with pytest.raises(ParticleOutsideFluid, match=r"left the fluid mesh at t = 0.006 s") as e:
        check_particles_in_fluid(tm.mesh, s, t=0.006)
    assert e.value.index == 0 and e.value.t == 0.006
    assert isinstance(e.value, ValueError)


def test_past_the_outlet_is_not_an_error(tm):
    check_particles_in_fluid(tm.mesh, disks([[0.041, 0.005, 0]]), t=0.1, outlet_x=0.04)


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"dt": 0.0}, "dt must be positive"),
        ({"dt": float("nan")}, "dt must be positive"),
        ({"dt": 1e-3, "rtol": -1.0}, "rtol must be positive"),
        ({"dt": 1e-3, "max_steps": 0}, "max_steps must be a positive integer"),
        ({"dt": 1e-3, "max_steps": 2.5}, "max_steps must be a positive integer"),
    ],
)
def test_bad_march_to_steady_arguments_are_refused(tm, kw, match):
    s = FluidSolver(tm, full(), FluidParameters())
    with pytest.raises(ValueError, match=match):
        s.march_to_steady(**kw)
    assert s.t == 0.0  # refused before any step


def test_march_to_steady_names_a_state_not_reached(tm):
    """Two steps from rest into a 0.01 m/s inflow are no steady state: the error says the
    last change and what to do."""
    s = FluidSolver(tm, full(), FluidParameters(scheme="projection"))
    with pytest.raises(RuntimeError, match="no steady state in 2 steps.*lower dt or raise"):
        s.march_to_steady(1e-3, max_steps=2)
