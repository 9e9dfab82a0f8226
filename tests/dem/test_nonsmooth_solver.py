"""The non-smooth contact solver's chunks (a signal handler runs during a long solve, the
result is that of a single loop to the bit) and its iteration statistics (constant
memory over a run)."""

from __future__ import annotations

import signal
import time
import warnings

import numpy as np
import pytest

from fem_dem.dem import DEM, Material, ParticleState
from fem_dem.dem import nonsmooth as ns

R, RHO = 1e-3, 2500.0


def column_dem(n=20, tol=1e-6, max_iterations=1000):
    """``n`` spheres stacked on a floor (touching), non-smooth contacts, gravity -z."""
    x = np.zeros((n, 3))
    x[:, 2] = R + np.arange(n) * 2.0 * R
    s = ParticleState(x=x, v=np.zeros_like(x), w=np.zeros_like(x), r=np.full(n, R), rho=RHO, type=0)
    dem = DEM(
        s,
        [Material()],
        gravity=(0, 0, -9.81),
        dt=1e-3,
        contact="nonsmooth",
        tol=tol,
        max_iterations=max_iterations,
    )
    dem.add_wall((0, 0, 0), (0, 0, 1))
    return dem


class Alarm(Exception):
    pass


def test_a_signal_handler_runs_during_a_long_contact_solve():
    """A tolerance the solver cannot reach (1e-300 d) and a cap of 3e7 sweeps make one
    step of a 20-sphere column take about 15 s in numba, which never runs a Python
    signal handler; the solver returns to Python between chunks, so a handler raising
    0.2 s into the step stops it within a chunk (CHUNK_SECONDS), not at its end."""
    dem = column_dem(tol=1e-300)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the cap warning
        dem.step(1)  # the kernels compiled (or loaded); 1000 sweeps
    dem.max_iterations = 3 * 10**7

    def alarm(signum, frame):
        raise Alarm

    old = signal.signal(signal.SIGALRM, alarm)
    try:
        t0 = time.perf_counter()
        signal.setitimer(signal.ITIMER_REAL, 0.2)
        with pytest.raises(Alarm):
            dem.step(1)
        elapsed = time.perf_counter() - t0
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
    print(f"the handler ran {elapsed:.3f} s into the step")
    assert elapsed < 2.0


def test_chunks_give_the_single_loop_result_to_the_bit(monkeypatch):
    """A sphere dropped onto the column, 60 steps: one sweep per chunk and one chunk per
    solve give the same positions, velocities and iteration counts, bit for bit."""
    results = []
    for first, seconds in ((1, 0.0), (10**9, 1e9)):
        monkeypatch.setattr(ns, "FIRST_CHUNK", first)
        monkeypatch.setattr(ns, "CHUNK_SECONDS", seconds)
        dem = column_dem(n=6)
        dem.state.x[-1, 2] += 0.5 * R  # the top one falls onto the others
        its = []
        for _ in range(60):
            dem.step(1)
            its.append(dem.last_nonsmooth)
        results.append((dem.state.x.copy(), dem.state.v.copy(), its))
    (x1, v1, it1), (x2, v2, it2) = results
    assert max(i for i, _ in it1) > 1  # several sweeps, so several chunks in the first
    np.testing.assert_array_equal(x1, x2)
    np.testing.assert_array_equal(v1, v2)
    assert it1 == it2


def test_the_iteration_statistics_do_not_grow_with_the_run():
    """Timings.nonsmooth_iterations holds a count, sum, max and last (not one entry per
    step): the same four numbers after 5 and 300 steps, matching the iterations each
    step reported."""
    dem = column_dem(n=6)
    dem.state.x[-1, 2] += 0.5 * R
    its = []
    for k in range(300):
        dem.step(1)
        its.append(dem.last_nonsmooth[0])
        if k == 4:
            early = dict(vars(dem.timings.nonsmooth_iterations))
    from fem_dem.dem.engine import RunningStats

    st = dem.timings.nonsmooth_iterations
    assert isinstance(st, RunningStats)
    assert set(vars(st)) == set(early) == {"count", "sum", "max", "last"}
    assert all(isinstance(v, int | float) for v in vars(st).values())
    assert early == {"count": 5, "sum": sum(its[:5]), "max": max(its[:5]), "last": its[4]}
    assert (st.count, st.sum, st.max, st.last) == (300, sum(its), max(its), its[-1])
    assert st.mean == pytest.approx(np.mean(its))
