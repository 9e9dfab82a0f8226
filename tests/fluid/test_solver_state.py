"""A steady solve between transient steps leaves the time stepping as it was."""

from __future__ import annotations

import numpy as np
import pytest
from mpi4py import MPI

from fem_dem.fluid import FluidParameters, FluidSolver, Inlet, Outlet, Wall
from fem_dem.mesh import Tags, rectangle


def channel():
    tm = rectangle(MPI.COMM_WORLD, (0, 0), (0.04, 0.01), (24, 6))
    bcs = {
        Tags.INLET: Inlet(U=0.02, profile="parabolic"),
        Tags.WALL: Wall(),
        Tags.OUTLET: Outlet(),
    }
    return FluidSolver(tm, bcs, FluidParameters(rho=998.0, mu=1e-3))


def test_step_after_steady_solve_equals_clean_solver():
    """step -> solve_steady -> step gives what a solver that never ran the Newton solve
    gives from the same state (the steady solve must not leave its Newton residual in
    place of the step's right-hand side)."""
    a = channel()
    a.step(2e-3)
    a.solve_steady()
    state = a.state_dict()
    a.step(2e-3)
    b = channel()
    b.step(2e-3)
    b.load_state_dict(state)
    b.step(2e-3)
    np.testing.assert_allclose(a.solution.x.array, b.solution.x.array, rtol=0, atol=1e-14)
    # a step from the steady state under steady inflow stays there
    np.testing.assert_allclose(a.solution.x.array, state["fluid_w"], rtol=1e-8, atol=1e-8)


def blob_channel(comm, scheme):
    tm = rectangle(comm, (0, 0), (0.04, 0.01), (40, 10))
    bcs = {
        Tags.INLET: Inlet(U=0.2, profile="parabolic", ramp_time=0.01),
        Tags.WALL: Wall(),
        Tags.OUTLET: Outlet(),
    }
    return FluidSolver(tm, bcs, FluidParameters(rho=998.0, mu=1e-3, K=1e-8, scheme=scheme))


def move_blob(s, k):
    """A penalized disk of 2 mm radius at x = 5 + 1.5 k mm: chi changes every step."""
    x = s.chi.function_space.tabulate_dof_coordinates()
    d = np.hypot(x[:, 0] - (0.005 + 0.0015 * k), x[:, 1] - 0.005)
    s.set_solid(np.clip(1.0 - d / 2e-3, 0.0, 1.0))


def restored_steps_equal_kept_ones(comm, scheme):
    """A solver restored from ``state_dict`` at step 6 takes the next 6 steps as the one
    it was taken from, to the last bit: the coupled scheme's MUMPS analysis of step 1
    (the written solver's) and of step 7 (the restored one's) give the same
    factorizations; the projection scheme's restored solver rebuilds the velocity
    preconditioner the written one kept (with a fresh one: 8e-7 m/s apart)."""
    a, b = blob_channel(comm, scheme), blob_channel(comm, scheme)
    for k in range(6):
        move_blob(a, k)
        a.step(2e-3)
    b.load_state_dict(a.state_dict())
    for k in range(6, 12):
        for s in (a, b):
            move_blob(s, k)
            s.step(2e-3)
        np.testing.assert_array_equal(a.solution.x.array, b.solution.x.array, err_msg=f"{k}")
    if scheme == "projection":  # the kept preconditioner was in use
        assert a.pressure_correction.kept is not None and a.pressure_correction.iterations["u"] > 0


@pytest.mark.parametrize("scheme", ["coupled", "projection"])
def test_a_restored_solver_steps_as_the_written_one(scheme):
    restored_steps_equal_kept_ones(MPI.COMM_SELF, scheme)


@pytest.mark.mpi
@pytest.mark.skipif(MPI.COMM_WORLD.size < 2, reason="needs mpirun -n 2")
@pytest.mark.parametrize("scheme", ["coupled", "projection"])
def test_a_restored_solver_steps_as_the_written_one_on_two_ranks(scheme):
    restored_steps_equal_kept_ones(MPI.COMM_WORLD, scheme)
