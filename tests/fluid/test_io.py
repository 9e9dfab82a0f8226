"""XDMF output: a written time series is read back (h5py) and holds the right values."""

from __future__ import annotations

import h5py
import numpy as np
import pytest
from mpi4py import MPI

from fem_dem.fluid import FluidSolver, Outlet, Wall
from fem_dem.io import FieldWriter, TimeSeries
from fem_dem.mesh import Tags, rectangle


def write_known_fields(path, comm):
    tm = rectangle(comm, (0, 0), (2, 1), (8, 4))
    s = FluidSolver(tm, {Tags.INLET: Outlet(), Tags.WALL: Wall(), Tags.OUTLET: Outlet()})
    with FieldWriter(s, path) as out:
        for t in (0.0, 0.5):
            u = s.solution.sub(0).collapse()
            u.interpolate(lambda x, t=t: np.vstack([x[0] + t, 2 * x[1]]))
            p = s.solution.sub(1).collapse()
            p.interpolate(lambda x, t=t: 3 * x[0] - x[1] + t)
            s.set_solution(u, p)
            s.chi.interpolate(lambda x: 0.25 * (x[0] > 1.0))
            out.write(t)
    return s


def check_file(h5path):
    with h5py.File(h5path, "r") as f:
        X = f["Mesh/mesh/geometry"][:]
        # dolfinx names the datasets by time with "." written as "_"
        time_of = lambda k: float(k.replace("_", "."))  # noqa: E731
        steps = sorted(f["Function/u"].keys(), key=time_of)
        assert [time_of(k) for k in steps] == [0.0, 0.5]
        for k in steps:
            t = time_of(k)
            u = f[f"Function/u/{k}"][:]
            p = f[f"Function/p/{k}"][:]
            np.testing.assert_allclose(u[:, 0], X[:, 0] + t, atol=1e-12)
            np.testing.assert_allclose(u[:, 1], 2 * X[:, 1], atol=1e-12)
            np.testing.assert_allclose(p.ravel(), 3 * X[:, 0] - X[:, 1] + t, atol=1e-12)
        chi = f[f"Function/chi_s/{steps[-1]}"][:].ravel()
        topo = f["Mesh/mesh/topology"][:]
        xc = X[topo].mean(axis=1)[:, 0]
        np.testing.assert_allclose(chi, 0.25 * (xc > 1.0), atol=1e-12)


def test_xdmf_read_back(tmp_path):
    write_known_fields(tmp_path / "fields.xdmf", MPI.COMM_WORLD)
    assert (tmp_path / "fields.xdmf").read_text().count("<Grid Name=") >= 2
    check_file(tmp_path / "fields.h5")


@pytest.mark.mpi
def test_xdmf_read_back_parallel(mpi_tmp_path):
    comm = MPI.COMM_WORLD
    write_known_fields(mpi_tmp_path / "fields.xdmf", comm)
    comm.barrier()
    if comm.rank == 0:
        check_file(mpi_tmp_path / "fields.h5")


def test_time_series_appends(tmp_path):
    ts = TimeSeries(tmp_path / "ts.csv", ["t", "dp"], MPI.COMM_WORLD)
    ts.write(t=0.0, dp=1.0)
    ts.close()
    ts = TimeSeries(tmp_path / "ts.csv", ["t", "dp"], MPI.COMM_WORLD, append=True)
    ts.write(t=0.1, dp=2.0)
    ts.close()
    assert (tmp_path / "ts.csv").read_text().splitlines() == ["t,dp", "0.0,1.0", "0.1,2.0"]
