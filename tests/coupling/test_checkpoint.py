"""A coupled run stopped and resumed from its checkpoint continues as if it had not
stopped (non-smooth and soft contacts, resolved and unresolved particles, removal at
the outlet), serially and on 2 ranks; a checkpoint written on 1 rank restores on 2 and
one written on 2 on 1; bad restores are refused with a reason."""

from __future__ import annotations

import json
import shutil
import tempfile

import numpy as np
import pytest
from mpi4py import MPI

from fem_dem.coupling import Simulation
from fem_dem.dem import DEM, Material, ParticleState, rayleigh_time
from fem_dem.fluid import FluidParameters, FluidSolver, Inlet, Outlet, Wall
from fem_dem.mesh import Tags, rectangle

DT = 2e-3


def make(comm, contact, hi=(0.04, 0.01), cells=(40, 10), scheme="coupled", coupling=None):
    tm = rectangle(comm, (0, 0), hi, cells)
    bcs = {Tags.INLET: Inlet(U=0.05, profile="parabolic"), Tags.WALL: Wall(), Tags.OUTLET: Outlet()}
    fl = FluidSolver(tm, bcs, FluidParameters(rho=998.0, mu=1e-3, K=1e-8, scheme=scheme))
    # two resolved disks (d/h = 2.1) and three unresolved ones, one near the outlet
    x = [[0.005, 0.004, 0], [0.01, 0.0062, 0], [0.015, 0.003, 0], [0.02, 0.005, 0]]
    x.append([0.0385, 0.005, 0])
    r = np.array([1.5e-3, 1.5e-3, 2.5e-4, 2.5e-4, 2.5e-4])
    st = ParticleState(x=x, v=np.zeros((5, 3)), w=np.zeros((5, 3)), r=r, rho=2500.0, type=0, dim=2)
    mat = Material(E=1e6)
    n_sub = (
        1
        if contact == "nonsmooth"
        else int(np.ceil(DT / (0.2 * rayleigh_time(2.5e-4, 2500.0, mat))))
    )
    dem = DEM(st, [mat], gravity=(0, -9.81, 0), dt=DT / n_sub, contact=contact)
    dem.add_box((0, 0), (0.04, 0.01))
    return Simulation(fl, dem, dt=DT, n_sub=n_sub, outlet_x=0.039, coupling=coupling)


def snapshot(sim):
    s = sim.dem.state
    return s.x.copy(), s.v.copy(), s.w.copy(), sim.fluid.solution.x.array.copy(), sim.removed


def resume_matches(comm, contact, tmp, rtol=1e-12, coupling=None):
    ref = make(comm, contact, coupling=coupling)
    for _ in range(12):
        ref.step()
    a = snapshot(ref)
    first = make(comm, contact, coupling=coupling)
    first.run(6 * DT, checkpoint_every=3, checkpoint_dir=tmp)
    again = make(comm, contact, coupling=coupling)  # a new process sets the case up alike
    assert again.restore(tmp) == pytest.approx(6 * DT)
    for _ in range(6):
        again.step()
    b = snapshot(again)
    assert a[4] == b[4] == 1  # the disk near the outlet left (before the checkpoint)
    for u, v in zip(a[:4], b[:4], strict=False):
        np.testing.assert_allclose(u, v, rtol=rtol, atol=rtol * 1e-3)


@pytest.mark.parametrize("contact", ["nonsmooth", "soft"])
def test_resume_continues_exactly(tmp_path, contact):
    resume_matches(MPI.COMM_SELF, contact, tmp_path)


def test_resume_continues_the_history_force_exactly(tmp_path):
    """With the lift, the added mass and the history force on the unresolved disks: the
    history (and the reaction the liquid is owed) goes through the checkpoint, and the
    resumed run continues as the one that did not stop; a run without them differs."""
    from fem_dem.coupling.parameters import CouplingParameters

    forces = ("saffman_mei", "magnus", "virtual_mass", "basset")
    c = CouplingParameters(forces=forces, history_window=5 * DT)
    resume_matches(MPI.COMM_SELF, "nonsmooth", tmp_path, coupling=c)
    with_f, without = make(MPI.COMM_SELF, "nonsmooth", coupling=c), make(MPI.COMM_SELF, "nonsmooth")
    for _ in range(6):
        with_f.step()
        without.step()
    assert not np.allclose(snapshot(with_f)[1], snapshot(without)[1], rtol=1e-6, atol=0)


def test_bad_restores_are_refused(tmp_path):
    sim = make(MPI.COMM_SELF, "nonsmooth")
    with pytest.raises(FileNotFoundError, match="no checkpoint"):
        sim.restore(tmp_path)
    sim.step()
    sim.checkpoint(tmp_path)
    other = make(MPI.COMM_SELF, "nonsmooth")
    other.dem.add_wall((0.04, 0), (-1, 0))  # one wall more (a wall through particles is refused)
    with pytest.raises(ValueError, match="walls"):
        other.restore(tmp_path)
    with pytest.raises(ValueError, match="checkpoint_dir"):
        sim.run(1.0, checkpoint_every=2)


def test_a_damaged_newest_checkpoint_falls_back_to_the_older(tmp_path):
    """The newest checkpoint truncated (a crash while a disk filled up): restore warns
    and continues from the older one, exactly as a restore of that one would; both
    damaged: a clear error, not a zip error."""
    sim = make(MPI.COMM_SELF, "nonsmooth")
    sim.step()
    sim.checkpoint(tmp_path)
    sim.step()
    newest = sim.checkpoint(tmp_path)
    older = sorted(tmp_path.glob("step_*"))[0]
    data = (newest / "fluid.npz").read_bytes()
    (newest / "fluid.npz").write_bytes(data[: len(data) // 2])
    again = make(MPI.COMM_SELF, "nonsmooth")
    with pytest.warns(UserWarning, match=f"restoring {older.name}"):
        t = again.restore(tmp_path)
    assert t == pytest.approx(DT) and again.fluid.n_steps == 1
    (older / "particles.npz").write_bytes(b"not a zip file")
    with pytest.raises(ValueError, match="no checkpoint .* loads"):
        make(MPI.COMM_SELF, "nonsmooth").restore(tmp_path)


def test_restore_into_another_mesh_is_refused(tmp_path):
    sim = make(MPI.COMM_SELF, "nonsmooth")
    sim.step()
    sim.checkpoint(tmp_path)
    for hi, cells, why in [
        ((0.04, 0.01), (40, 12), "dofs"),  # finer
        ((0.04, 0.012), (40, 10), "mesh has other cells"),  # as many cells, elsewhere
    ]:
        with pytest.raises(ValueError, match=why):
            make(MPI.COMM_SELF, "nonsmooth", hi, cells).restore(tmp_path)


def test_per_rank_checkpoints_still_restore(tmp_path):
    """A checkpoint in the per-rank format (no fluid.npz: one fluid_rank{r}.npz of that
    rank's dof arrays per rank, as earlier versions wrote) restores on the number of ranks
    that wrote it, exactly, and is refused on another, naming it."""
    ref = make(MPI.COMM_SELF, "nonsmooth")
    sub = ref.checkpoint(tmp_path / "ck")
    state = ref.fluid.state_dict()
    keep = [k for k in state if k.startswith("fluid_w") or np.ndim(state[k]) == 0]
    np.savez(sub / "fluid_rank0.npz", **{k: state[k] for k in keep})
    (sub / "fluid.npz").unlink()
    for _ in range(3):
        ref.step()
    again = make(MPI.COMM_SELF, "nonsmooth")
    again.restore(tmp_path / "ck")
    for _ in range(3):
        again.step()
    for u, v in zip(snapshot(ref), snapshot(again), strict=True):
        np.testing.assert_array_equal(u, v)
    meta = json.loads((sub / "meta.json").read_text())
    (sub / "meta.json").write_text(json.dumps({**meta, "ranks": 2}))
    with pytest.raises(ValueError, match="mpirun -n 2"):
        make(MPI.COMM_SELF, "nonsmooth").restore(tmp_path / "ck")


@pytest.mark.mpi
@pytest.mark.skipif(MPI.COMM_WORLD.size < 2, reason="needs mpirun -n 2")
def test_resume_on_two_ranks():
    comm = MPI.COMM_WORLD
    # one folder for both ranks (each rank's pytest has its own tmp_path)
    path = comm.bcast(tempfile.mkdtemp(prefix="fem-dem-ckpt-") if comm.rank == 0 else None)
    try:
        # Serially the resumed run equals the uninterrupted one to the bit (1e-12 above).
        # On 2 ranks it does in nearly every run, but 1 run in 40 of the MPI suite
        # differed after 12 steps by 2e-6 relative in the positions (4e-8 m), cause not
        # yet found (README "Reproducibility"): compare to 1e-5, which a wrong restore
        # (another rank's dofs, a lost particle, a missing history) exceeds by far.
        resume_matches(comm, "nonsmooth", path, rtol=1e-5)
    finally:
        comm.barrier()
        if comm.rank == 0:
            shutil.rmtree(path, ignore_errors=True)


def projection_run_ignores_its_checkpoints(comm, path):
    """The projection scheme keeps its velocity preconditioner over steps: a run
    checkpointed every 4 steps, and one checkpointed every 3, stopped at step 7 (a
    checkpoint at an arbitrary step, as a signal writes) and resumed from there, take
    the same 12 steps to the last bit (the fluid, the particles, the outlet count)."""
    ref = make(comm, "nonsmooth", scheme="projection")
    ref.run(12 * DT, checkpoint_every=4, checkpoint_dir=f"{path}/ref")
    first = make(comm, "nonsmooth", scheme="projection")
    first.run(7 * DT, checkpoint_every=3, checkpoint_dir=f"{path}/other")
    again = make(comm, "nonsmooth", scheme="projection")
    assert again.restore(f"{path}/other") == pytest.approx(7 * DT)
    # the resumed solver rebuilds the written one's preconditioner (not a fresh one)
    assert again.fluid.state_dict()["fluid_pc_fresh_its"] > 0
    again.run(12 * DT, checkpoint_every=5, checkpoint_dir=f"{path}/other")
    assert ref.fluid.n_steps == again.fluid.n_steps == 12
    for u, v in zip(snapshot(ref), snapshot(again), strict=True):
        np.testing.assert_array_equal(u, v)


def test_projection_run_does_not_depend_on_its_checkpoints(tmp_path):
    projection_run_ignores_its_checkpoints(MPI.COMM_SELF, tmp_path)


@pytest.mark.mpi
@pytest.mark.skipif(MPI.COMM_WORLD.size < 2, reason="needs mpirun -n 2")
def test_projection_run_does_not_depend_on_its_checkpoints_on_two_ranks():
    comm = MPI.COMM_WORLD
    path = comm.bcast(tempfile.mkdtemp(prefix="fem-dem-ckpt-") if comm.rank == 0 else None)
    try:
        projection_run_ignores_its_checkpoints(comm, path)
    finally:
        comm.barrier()
        if comm.rank == 0:
            shutil.rmtree(path, ignore_errors=True)


def fields(sim):
    """Velocity and pressure at the dof points (owned dofs of all ranks, in the order of
    the points) and the points, on rank 0 (None on the others). Collective."""
    fl, comm = sim.fluid, sim.fluid.comm
    out = []
    for f, space in ((fl.u, fl.V), (fl.p, fl.Q)):
        n, bs = space.dofmap.index_map.size_local, space.dofmap.index_map_bs
        x = space.tabulate_dof_coordinates()[:n]
        parts = comm.gather((x, f.x.array[: n * bs].reshape(n, bs)), root=0)
        if comm.rank == 0:
            x = np.concatenate([a for a, _ in parts])
            v = np.concatenate([b for _, b in parts])
            order = np.lexsort(np.round(x, 12).T[::-1])  # the points are 0.5 mm apart
            out += [x[order], v[order]]
    return out if comm.rank == 0 else None


def assert_same_state(a, b):
    """fields() and dem.state_dict() of two simulations: the points to round-off, the
    values and the particles bitwise."""
    (fa, da), (fb, db) = a, b
    for k in (0, 2):  # the dof points, tabulated on each partition
        np.testing.assert_allclose(fa[k], fb[k], rtol=0, atol=1e-15)
    for k in (1, 3):
        np.testing.assert_array_equal(fa[k], fb[k])
    assert da.keys() == db.keys()
    for k in da:
        np.testing.assert_array_equal(da[k], db[k], err_msg=k)


def assert_close(a, b, rtol=1e-8):
    """Positions, velocities, fluid velocity and pressure of continuation()s: 2 ranks vs
    1 differ by ~1e-14 relative after 3 steps."""
    for u, v in zip(a, b, strict=True):
        np.testing.assert_allclose(u, v, rtol=rtol, atol=rtol * np.abs(u).max())


def continuation(sim, steps):
    for _ in range(steps):
        sim.step()
    s, f = sim.dem.state, fields(sim)
    return (s.x.copy(), s.v.copy(), f[1], f[3]) if f is not None else None


@pytest.mark.mpi
@pytest.mark.skipif(MPI.COMM_WORLD.size < 2, reason="needs mpirun -n 2")
def test_restore_on_another_number_of_ranks():
    """A checkpoint written serially restores on 2 ranks, one written on 2 ranks
    serially: right after the restore the fluid at every dof point and the particles
    are bitwise the written ones; a short continuation agrees with the writer's (to
    round-off amplified by the solvers and the non-smooth contacts)."""
    comm = MPI.COMM_WORLD
    path = comm.bcast(tempfile.mkdtemp(prefix="fem-dem-ckpt-") if comm.rank == 0 else None)
    K = 3
    try:
        # 1 -> 2: rank 0 alone writes (and continues), then both ranks restore
        if comm.rank == 0:
            one = make(MPI.COMM_SELF, "nonsmooth")
            one.run(3 * DT, checkpoint_every=3, checkpoint_dir=f"{path}/one")
            written = fields(one), one.dem.state_dict()
            one_cont = continuation(one, K)
        comm.barrier()
        two = make(comm, "nonsmooth")
        assert two.restore(f"{path}/one") == pytest.approx(3 * DT)
        assert two.fluid.n_steps == 3
        restored = fields(two), two.dem.state_dict()
        if comm.rank == 0:
            assert_same_state(written, restored)
        two_cont = continuation(two, K)
        if comm.rank == 0:
            assert_close(one_cont, two_cont)
        # 2 -> 1: both ranks write (and continue), then rank 0 alone restores
        two.checkpoint(f"{path}/two")
        written = fields(two), two.dem.state_dict()
        two_cont = continuation(two, K)
        if comm.rank == 0:
            one = make(MPI.COMM_SELF, "nonsmooth")
            assert one.restore(f"{path}/two") == pytest.approx((3 + K) * DT)
            assert_same_state(written, (fields(one), one.dem.state_dict()))
            one_cont = continuation(one, K)
            assert_close(one_cont, two_cont)
    finally:
        comm.barrier()
        if comm.rank == 0:
            shutil.rmtree(path, ignore_errors=True)
