"""Build and run a case file (``fem-dem run``): mesh, fluid, particles, injection, the
coupled loop, outputs written as the run goes, checkpoints, resume, running checks.

Outputs, in the output folder (``--out``, default ``output/<case name>``):

- ``timeseries.csv``: one row per step (t, pressure drops, particle counts, kinetic
  energy, max particle and liquid speeds, contact-solver iterations, fluid assembly and
  solve times, step wall time), flushed at every row;
- ``fields.xdmf``: u, p, chi_s and solid_fraction over time (ParaView: open this file);
  each output step is its own ``fields/fields_NNNNNNNN.xdmf`` + ``.h5`` pair, closed once
  written, and ``fields.xdmf`` (rewritten atomically) collects them;
- ``particles.pvd``: the particles over time (ParaView: open this file), one
  ``particles/particles_NNNNNNNN.vtp`` per output step (positions, radius, diameter,
  velocity, angular velocity, id, type), each written atomically;
- ``snapshot_NNNNNNNN.png`` (``[output] snapshots``: liquid speed, pressure, solid
  fraction and particles; ``snapshot_every`` output steps) and
  ``timeseries.png`` (``[output] plots``, at the end);
- ``run.log`` (every line printed, warnings, and the traceback of an unexpected error),
  ``case.toml`` (the case as run, overrides applied, every key), ``summary.json``
  (status, final metrics, wall time, step counts, versions; at the end or the stop);
- ``checkpoint/``: ``Simulation.checkpoint`` every ``[output] checkpoint_every`` steps,
  at the end, at a stop and on SIGINT/SIGTERM; ``checkpoint/case.json`` holds the case's
  fingerprint, so that a resume into another case is refused.

Every file is complete on disk after each step or output step, so a run killed at any
moment (even with SIGKILL) leaves readable outputs; ``--resume`` continues from the
newest checkpoint that loads (the older one if the newest is damaged) and cuts the
outputs back to its time.

Exit codes: 0 finished, 2 a bad case or a refused resume (nothing run), 3 stopped by a
running check (a particle leaving the fluid other than through the outlet, a NaN, a
speed far above the case's scale), 130 / 143 interrupted by SIGINT / SIGTERM, 1 an
unexpected error. Collective: under ``mpirun`` every rank runs this; rank 0 writes.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import sys
import time
import traceback
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
from mpi4py import MPI

from fem_dem import case as cs
from fem_dem import environment
from fem_dem.checks import ParticleOutsideFluid
from fem_dem.coupling.simulation import checkpoint_loads
from fem_dem.dem.engine import StepTooLarge

__all__ = ["Run", "run_command"]

EXIT_OK, EXIT_ERROR, EXIT_CASE, EXIT_STOPPED = 0, 1, 2, 3
EXIT_SIGNAL = {signal.SIGINT: 130, signal.SIGTERM: 143}
CAP_STEPS = 50  # consecutive steps at the contact solver's cap before the run warns
SPEED_FACTOR = 20.0  # the automatic speed limit: this times the case's velocity scale
TOUCH = 0.02  # deposit: touching means a gap below this fraction of the smaller radius
END_TOL = 1e-6  # a run has reached t_end when t >= t_end - END_TOL * dt


class CaseError(Exception):
    """A case that cannot be run (reported without a traceback, exit code 2)."""


class Stop(Exception):
    """A running check failed: stop the run (exit code 3). ``finite``: the state is
    finite, worth a checkpoint."""

    def __init__(self, message: str, finite: bool = True):
        super().__init__(message)
        self.finite = finite


# ----------------------------------------------------------------------- building
def build_mesh(case: cs.Case, comm):
    """The TaggedMesh, {boundary tag name: facet tag}, and the filter's cell tag (or None)."""
    from dolfinx import mesh as dmesh

    from fem_dem import mesh as fm

    m, f = case.mesh, case.filter
    names = {"inlet": fm.Tags.INLET, "outlet": fm.Tags.OUTLET, "wall": fm.Tags.WALL}
    if m.kind == "rectangle":
        tm = fm.rectangle(comm, m.lo, m.hi, tuple(m.cells), diagonal=m.diagonal)
    elif m.kind == "box":
        tm = fm.box(comm, m.lo, m.hi, tuple(m.cells))
    elif m.kind == "filter_channel":
        tm = fm.filter_channel(
            comm,
            length_up=f.x,
            length_down=m.length - f.x - f.thickness,
            height=m.height,
            filter_thickness=f.thickness,
            h_filter=m.h_filter,
            h_coarse=m.h_coarse,
            fine_width=m.fine_width,
            fine_width_down=cs.fine_down(m),
            h_band=m.h_band or None,
        )
        return tm, names, (fm.Tags.FILTER if f.enabled else None)
    else:
        from dolfinx.io import gmshio

        info = cs.mesh_info(case)
        msh, _, facet_tags = gmshio.read_from_msh(str(case.resolve(m.file)), comm, 0, info.dim)
        msh.topology.create_connectivity(msh.topology.dim - 1, msh.topology.dim)
        tm = fm.TaggedMesh(msh, facet_tags, None)
        names = dict(info.tag_ids)
    if not f.enabled:
        return tm, names, None
    # the band x in [x, x + thickness]: the cells whose midpoint lies in it
    msh = tm.mesh
    tdim = msh.topology.dim
    n = msh.topology.index_map(tdim).size_local + msh.topology.index_map(tdim).num_ghosts
    cells = np.arange(n, dtype=np.int32)
    mid = dmesh.compute_midpoints(msh, tdim, cells)
    inside = (mid[:, 0] >= f.x) & (mid[:, 0] <= f.x + f.thickness)
    values = np.where(inside, fm.Tags.FILTER, fm.Tags.FLUID).astype(np.int32)
    tm = fm.TaggedMesh(msh, tm.facet_tags, dmesh.meshtags(msh, tdim, cells, values))
    return tm, names, fm.Tags.FILTER


def boundary_conditions(case: cs.Case, names: dict) -> dict:
    from fem_dem.fluid import Inlet, Outlet, Symmetry, Wall

    out = {}
    for tag, bc in case.boundary.items():
        if bc.type == "inlet":
            cond = Inlet(
                U=bc.velocity,
                profile=bc.profile,
                ramp_time=bc.ramp_time,
                exact_flow_rate=bc.exact_flow_rate,
            )
        elif bc.type == "outlet":
            cond = Outlet(backflow=bc.backflow)
        else:
            cond = {"wall": Wall, "symmetry": Symmetry}[bc.type]()
        out[names[tag]] = cond
    return out


def initial_particles(case: cs.Case):
    """The ParticleState at t = 0 (lattice, file or none)."""
    from fem_dem.dem import ParticleState

    p, dim = case.particles, case.dim
    if p.kind == "lattice":
        x = lattice(p, dim)
        d = np.full(len(x), p.diameter)
    elif p.kind == "file":
        rows, err = cs.read_particle_file(case)
        if err:
            raise CaseError(f"particles.file: {err}")
        x = np.zeros((len(rows), 3))
        x[:, :dim] = rows[:, :dim]
        d = rows[:, -1]
    else:
        x, d = np.zeros((0, 3)), np.zeros(0)
    return ParticleState(
        x=x,
        v=np.zeros_like(x),
        w=np.zeros_like(x),
        r=d / 2,
        rho=p.density,
        type=p.material,
        dim=dim,
    )


def lattice(p: cs.ParticlesSection, dim: int) -> np.ndarray:
    """``p.count`` centres on a jittered lattice of spacing ``p.spacing`` diameters in
    the box [lo, hi]: columns from lo up along the first axes, rows from the top (hi) of
    the last axis down, each centre shifted by up to ``p.jitter`` diameters, filled
    column by column (the order of demos/settling_box.py's cloud)."""
    rng = np.random.default_rng(p.seed)
    d, s = p.diameter, p.spacing
    lo, hi = np.asarray(p.lo, float), np.asarray(p.hi, float)
    _, per = cs.lattice_capacity(p, lo, hi)
    ntot = int(np.prod(per[:-1]))
    per = per.copy()
    per[-1] = max(1, math.ceil(p.count / max(ntot, 1)))
    idx = np.meshgrid(*[np.arange(k) for k in per], indexing="ij")
    m = int(np.prod(per))
    x = np.zeros((m, 3))
    for k in range(dim):
        i = idx[k].ravel()
        if k < dim - 1:
            x[:, k] = (lo[k] + d / 2) + i * s * d + p.jitter * d * rng.random(m)
        else:
            x[:, k] = (hi[k] - d / 2) - i * s * d - p.jitter * d * rng.random(m)
    return x[: p.count]


def _face_tags(case: cs.Case) -> list:
    """Built-in meshes: [(axis, side, tag name, coordinate)] of the box faces in the
    order of DEM.add_box (x lo, x hi, y lo, y hi, ...)."""
    info = cs.mesh_info(case)
    out = []
    for k in range(info.dim):
        for side, coord in (("lo", info.lo[k]), ("hi", info.hi[k])):
            tag = "wall" if k else ("inlet" if side == "lo" else "outlet")
            out.append((k, side, tag, float(coord)))
    return out


def build_dem(case: cs.Case, state, n_sub: int):
    from fem_dem.dem import DEM

    c = case.contacts
    soft = c.model != "nonsmooth"
    kw = dict(
        gravity=tuple(case.gravity),
        dt=case.time.dt / n_sub,
        contact="soft" if soft else "nonsmooth",
        model=c.model if soft else "hertz",
        rayleigh_fraction=c.rayleigh_fraction,
        omega=c.omega,
        tol=c.tol,
        max_iterations=c.max_iterations,
        rotation=c.rotation,
        law_2d=c.law_2d,
    )
    if c.model == "linear":
        kw["k_linear"] = c.k_linear
    dem = DEM(state, cs.materials(case), **kw)
    if case.mesh.kind != "gmsh":  # walls where the liquid has walls (symmetry too)
        dim = case.dim
        for k, side, tag, coord in _face_tags(case):
            if case.boundary[tag].type in ("wall", "symmetry"):
                p, n = np.zeros(dim), np.zeros(dim)
                p[k] = coord
                n[k] = 1.0 if side == "lo" else -1.0
                dem.add_wall(p, n)
    f = case.filter
    if f.enabled and f.face_wall:
        p, n = np.zeros(case.dim), np.zeros(case.dim)
        p[0], n[0] = f.x, -1.0
        dem.add_wall(p, n)
    return dem


def build_injectors(case: cs.Case) -> list:
    inj = case.injection
    if not inj.enabled:
        return []
    from fem_dem.coupling.injection import Injector

    return [Injector(cs.injection_parameters(inj))]


# ----------------------------------------------------------------------- diagnostics
class SectionProbe:
    """Mean of the pressure over the cross-section x = x0 (a line of 201 points in 2D, a
    41 x 41 grid in 3D, inside the bounding box); the cells are found once. Collective."""

    def __init__(self, fluid, x0: float, lo, hi):
        from fem_dem.fluid.probes import owned_cells

        msh = fluid.mesh
        dim = msh.geometry.dim
        eps = 1e-9 * (np.asarray(hi) - np.asarray(lo))
        axes = [
            np.linspace(lo[k] + eps[k], hi[k] - eps[k], 201 if dim == 2 else 41)
            for k in range(1, dim)
        ]
        grid = np.meshgrid(*axes, indexing="ij")
        pts = np.zeros((grid[0].size, 3))
        pts[:, 0] = x0
        for k in range(1, dim):
            pts[:, k] = grid[k - 1].ravel()
        cells = owned_cells(msh, pts)
        self.pts, self.cells, self.found = pts, cells, cells >= 0
        self.comm = msh.comm
        self.dim = dim
        self.axis = axes[0]

    def mean(self, p) -> float:
        from fem_dem.fluid.probes import gather_from_owners

        vals = np.zeros((len(self.pts), 1))
        if self.found.any():
            vals[self.found] = p.eval(self.pts[self.found], self.cells[self.found]).reshape(-1, 1)
        v = gather_from_owners(vals, self.found, self.comm)[:, 0]
        if self.dim == 2 and np.isfinite(v).all():
            return float(np.trapezoid(v, self.axis) / (self.axis[-1] - self.axis[0]))
        return float(np.nanmean(v)) if np.isfinite(v).any() else math.nan


def deposited(case: cs.Case, dem) -> np.ndarray:
    """The deposited particles (a mask): at rest (below ``filter.deposit_speed``) and
    touching the filter face or another deposited particle (docs/method.md 7)."""
    s = dem.state
    f = case.filter
    if s.n == 0:
        return np.zeros(0, bool)
    slow = np.linalg.norm(s.v, axis=1) < f.deposit_speed
    dep = slow & (f.x - (s.x[:, 0] + s.r) < TOUCH * s.r)
    pi, pj = dem.neighbour_pairs()
    if len(pi):
        gap = np.linalg.norm(s.x[pj] - s.x[pi], axis=1) - s.r[pi] - s.r[pj]
        touch = gap < TOUCH * np.minimum(s.r[pi], s.r[pj])
        pi, pj = pi[touch], pj[touch]
        for _ in range(s.n):
            new = dep.copy()
            new[pj[dep[pi]]] = True
            new[pi[dep[pj]]] = True
            new &= slow
            if (new == dep).all():
                break
            dep = new
    return dep


DEPOSIT_COLUMNS = (
    "deposited",
    "deposit_x",
    "deposit_y",
    "deposit_porosity",
    "deposit_porosity_3d",
)


def deposit_region(x, r, x_face: float, y_lo: float, y_hi: float, cells_per_radius: int = 16):
    """The area (m^2) of the region a 2D deposit occupies, and its porosity.

    The region is the disks closed (morphologically) by a disk of their mean radius,
    with the channel walls (``y = y_lo``, ``y = y_hi``) and the filter face
    (``x = x_face``) counted as solid: it fills the pores between touching disks and
    between the disks and the walls or the face, not the open liquid around the deposit
    (a probe disk of that radius can reach no point of it from the liquid). Computed on
    a raster of ``cells_per_radius`` pixels per smallest radius with two Euclidean
    distance transforms. The porosity is one minus the disks' exact area over the
    region's."""
    from scipy.ndimage import distance_transform_edt

    rho = float(r.mean())
    h = float(r.min()) / cells_per_radius
    m = 3.0 * rho
    x0 = float((x[:, 0] - r).min()) - m
    x1 = x_face + m
    y0 = max(float((x[:, 1] - r).min()) - m, y_lo - m)
    y1 = min(float((x[:, 1] + r).max()) + m, y_hi + m)
    gx = x0 + h * (np.arange(int(np.ceil((x1 - x0) / h))) + 0.5)
    gy = y0 + h * (np.arange(int(np.ceil((y1 - y0) / h))) + 0.5)
    X, Y = np.meshgrid(gx, gy, indexing="ij")
    channel = (Y >= y_lo) & (Y <= y_hi) & (X <= x_face)
    solid = ~channel
    for (cx, cy), rr in zip(x[:, :2], r, strict=True):
        i0, i1 = np.searchsorted(gx, [cx - rr, cx + rr])
        j0, j1 = np.searchsorted(gy, [cy - rr, cy + rr])
        sub = (X[i0:i1, j0:j1] - cx) ** 2 + (Y[i0:i1, j0:j1] - cy) ** 2 <= rr * rr
        solid[i0:i1, j0:j1] |= sub
    dilated = distance_transform_edt(~solid) * h <= rho
    closed = distance_transform_edt(dilated) * h > rho
    area = float((closed & channel).sum()) * h * h
    return area, 1.0 - np.pi * float((r**2).sum()) / area


def deposit_metrics(case: cs.Case, dem, porosity: bool = True) -> dict:
    """The deposit's count and shape (docs/method.md 7).

    ``deposit_x``: from the filter face to the farthest deposited particle surface
    upstream (m); ``deposit_y``: the deposit's extent across the channel (the highest
    surface minus the lowest, along y); in 2D, when ``porosity``, the
    ``deposit_porosity`` in the region the deposit occupies (``deposit_region``) and
    ``deposit_porosity_3d``, its 3D equivalent (Hoomans et al., drag.void_fraction_3d).
    Blank ("") where there is no deposit (or no porosity asked for)."""
    s = dem.state
    dep = deposited(case, dem)
    out = dict.fromkeys(DEPOSIT_COLUMNS, "")
    out["deposited"] = int(dep.sum())
    if not dep.any():
        return out
    x, r = s.x[dep], s.r[dep]
    out["deposit_x"] = float(case.filter.x - (x[:, 0] - r).min())
    out["deposit_y"] = float((x[:, 1] + r).max() - (x[:, 1] - r).min())
    if porosity and s.dim == 2:
        from fem_dem.coupling.drag import void_fraction_3d

        info = cs.mesh_info(case)
        _, eps = deposit_region(x, r, case.filter.x, float(info.lo[1]), float(info.hi[1]))
        out["deposit_porosity"] = eps
        out["deposit_porosity_3d"] = float(void_fraction_3d(min(max(eps, 0.0), 1.0)))
    return out


def _area_below(ys: np.ndarray, area: np.ndarray, c: float) -> np.ndarray:
    """The area of each triangle (vertex heights ``ys`` (n, 3), areas ``area``) below
    the line y = c: exact (piecewise quadratic in c)."""
    y0, y1, y2 = np.sort(ys, axis=1).T
    out = np.where(c >= y2, area, 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        lower = area * (c - y0) ** 2 / ((y2 - y0) * (y1 - y0))
        upper = area - area * (y2 - c) ** 2 / ((y2 - y0) * (y2 - y1))
    out = np.where((c > y0) & (c <= y1) & (y1 > y0), lower, out)
    return np.where((c > y1) & (c < y2), upper, out)


def _cell_means(fluid, expr, n: int) -> np.ndarray:
    """The exact mean of the UFL scalar ``expr`` over each owned cell (n,), in the cells'
    order. Collective (the forms are compiled on every rank)."""
    import ufl
    from dolfinx import fem

    V0 = fluid.chi.function_space
    v = ufl.TestFunction(V0)
    num = fem.assemble_vector(fem.form(expr * v * ufl.dx)).array
    vol = fem.assemble_vector(fem.form(v * ufl.dx)).array
    dofs = V0.dofmap.list[:n, 0]
    return num[dofs] / vol[dofs]


def _strip_resistances(fluid, case: cs.Case, columns: int):
    """Each strip's ``int sigma dx`` summed over this rank's cells between the two
    sections (with and without the particles' terms), and the strip edges."""
    from dolfinx.mesh import entities_to_geometry

    f = case.filter
    msh = fluid.mesh
    info = cs.mesh_info(case)
    y_lo, y_hi = float(info.lo[1]), float(info.hi[1])
    x0, x1 = f.x - f.probe_distance, f.x + f.thickness + cs.behind(f)
    tdim = msh.topology.dim
    n = msh.topology.index_map(tdim).size_local
    g = entities_to_geometry(msh, tdim, np.arange(n, dtype=np.int32))
    xy = msh.geometry.x[g][:, :, :2]  # (n, 3, 2): affine triangles (the caller checks)
    area = 0.5 * np.abs(
        (xy[:, 1, 0] - xy[:, 0, 0]) * (xy[:, 2, 1] - xy[:, 0, 1])
        - (xy[:, 2, 0] - xy[:, 0, 0]) * (xy[:, 1, 1] - xy[:, 0, 1])
    )
    xm = xy[:, :, 0].mean(axis=1)
    between = (xm > x0) & (xm < x1)
    p = fluid.params

    def cellwise(fn):  # a DG0 Function's value in each owned cell
        return fn.x.array[fn.function_space.dofmap.list[:n, 0]]

    sig_f = cellwise(fluid.filter_indicator) * p.mu / p.K_f
    # the penalty, and the unresolved particles' drag beta_h u (its cell mean, frozen at
    # this state: the steady flow solves the linear problem with it)
    sig_p = np.clip(cellwise(fluid.chi), 0.0, 1.0) ** p.eta * p.mu / p.K
    sig_x = cellwise(fluid.exchange_resistance)
    alpha = getattr(fluid, "alpha", None)
    if alpha is not None:
        # VANS: on the interstitial velocity u = q / alpha and against alpha grad p
        # (model A; grad p in model B), so on the flux q divided by alpha^2 (alpha); the
        # filter's law holds on q already (VANSSolver)
        w = _cell_means(fluid, 1.0 / alpha**2 if fluid.model == "A" else 1.0 / alpha, n)
        sig_p, sig_x = sig_p * w, sig_x * w
    elif fluid.exchange is not None and getattr(fluid, "pressure_fraction", None) is not None:
        # the averaged sink's (1 - phi) grad p: the drag on the flux over 1 - phi
        sig_x = sig_x * _cell_means(fluid, 1.0 / (1.0 - fluid.pressure_fraction), n)
    sig = sig_f + sig_p + sig_x
    edges = np.linspace(y_lo, y_hi, columns + 1)
    ys, a = xy[between][:, :, 1], area[between]
    below = np.array([_area_below(ys, a, c) for c in edges])  # (columns + 1, cells)
    strip = np.diff(below, axis=0)  # each cell's area in each strip
    return np.stack([strip @ sig[between], strip @ sig_f[between]]), edges


def darcy_column_bound(fluid, case: cs.Case, columns: int = 80) -> dict:
    """An upper bound on the Darcy part of the pressure drop between the filter's two
    sections, from the resistance field as it stands: ``sigma = chi^eta mu/K + mu/K_f +
    beta`` (the Brinkman penalty, the filter's Darcy term, the unresolved particles' drag
    coefficient; on the superficial flux: in VANS the particles' terms times the cell
    mean of ``1/alpha^2``, model A, or ``1/alpha``, model B; with the averaged sink the
    drag times that of ``1/(1 - phi)``), the channel between the sections cut into
    ``columns`` horizontal strips, each carrying a uniform flux ``U_j`` along x, with a
    common pressure drop and the inflow's total flux (docs/method.md 7).

    The Darcy flow through a resistance field dissipates the least of all
    divergence-free fields with its flux; strips of uniform flux are such fields, and
    the best of them gives ``dp = U H / sum_j (dy_j / r_j)``, ``r_j`` the strip's mean of
    ``int sigma dx`` (0 if a strip has no resistance at all). For a uniform filter it is
    Darcy's law exactly; the deposit's bound is the difference with and without the
    particles' terms. The liquid going round or between the particles is what the real
    flow does better than the strips; the free liquid's own viscous and inertial losses
    the bound ignores (the clean filter's value takes them out, as far as the deposit
    does not change them).

    Returns ``{"dp_bound", "dp_bound_clean", "dp_deposit_bound"}`` (Pa), the same on
    every rank; {} in 3D, on other cells than affine triangles, without a filter or
    without one uniform inlet, or if a rank failed to compute its part. Collective."""
    from dolfinx.mesh import CellType

    f = case.filter
    msh = fluid.mesh
    inlets = [b for b in case.boundary.values() if b.type == "inlet"]
    if msh.geometry.dim != 2 or not f.enabled or len(inlets) != 1:
        return {}
    if inlets[0].profile != "uniform":
        return {}
    if msh.topology.cell_type != CellType.triangle or msh.geometry.cmap.degree != 1:
        return {}
    try:
        loc, edges = _strip_resistances(fluid, case, columns)
        ok = bool(np.all(np.isfinite(loc)))
    except Exception:  # every rank learns it below: no rank is left in the Allreduce
        loc, edges, ok = np.zeros((2, columns)), None, False
    if not fluid.comm.allreduce(ok, op=MPI.LAND):
        return {}
    tot = np.empty_like(loc)
    fluid.comm.Allreduce(loc, tot, op=MPI.SUM)
    dy = np.diff(edges)
    H = float(edges[-1] - edges[0])
    U = float(inlets[0].velocity)
    out = {}
    for key, s_int in (("dp_bound", tot[0]), ("dp_bound_clean", tot[1])):
        r = s_int / dy  # the strip's mean of int sigma dx (Pa s / m)
        # a strip without resistance carries the flow at no cost: the bound is 0
        out[key] = float(U * H / np.sum(dy / r)) if np.all(r > 0) else 0.0
    out["dp_deposit_bound"] = out["dp_bound"] - out["dp_bound_clean"]
    return out


# ----------------------------------------------------------------------- writers
def write_vtp(path: Path, state) -> None:
    """The particles as VTK PolyData (ASCII), written to a temporary file and renamed."""
    n = state.n

    def arr(name, a, kind="Float64", comps=1):
        a = np.asarray(a).reshape(n, -1) if n else np.zeros((0, comps))
        body = "\n".join(
            " ".join(repr(float(x)) if kind == "Float64" else str(int(x)) for x in row) for row in a
        )
        nc = f' NumberOfComponents="{comps}"' if comps > 1 else ""
        return f'<DataArray type="{kind}" Name="{name}"{nc} format="ascii">\n{body}\n</DataArray>\n'

    txt = (
        '<?xml version="1.0"?>\n<VTKFile type="PolyData" version="1.0" '
        'byte_order="LittleEndian" header_type="UInt64">\n<PolyData>\n'
        f'<Piece NumberOfPoints="{n}" NumberOfVerts="{n}" NumberOfLines="0" '
        'NumberOfStrips="0" NumberOfPolys="0">\n'
        '<PointData Scalars="radius" Vectors="velocity">\n'
        + arr("radius", state.r)
        + arr("diameter", 2 * state.r)
        + arr("velocity", state.v, comps=3)
        + arr("angular_velocity", state.w, comps=3)
        + arr("id", state.id, "Int64")
        + arr("type", state.type, "Int32")
        + "</PointData>\n<Points>\n"
        + arr("Points", state.x, comps=3)
        + "</Points>\n<Verts>\n"
        + arr("connectivity", np.arange(n), "Int64")
        + arr("offsets", np.arange(1, n + 1), "Int64")
        + "</Verts>\n</Piece>\n</PolyData>\n</VTKFile>\n"
    )
    _atomic_write(path, txt)


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def write_pvd(path: Path, entries: list) -> None:
    """A ParaView collection of (t, relative file) entries."""
    rows = "".join(
        f'    <DataSet timestep="{t!r}" group="" part="0" file="{f}"/>\n' for t, f in entries
    )
    _atomic_write(
        path,
        '<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1" '
        f'byte_order="LittleEndian">\n  <Collection>\n{rows}  </Collection>\n</VTKFile>\n',
    )


def read_pvd(path: Path) -> list:
    if not path.exists():
        return []
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError:
        return []
    return [(float(d.get("timestep")), d.get("file")) for d in root.iter("DataSet")]


def _field_grid(out: Path, rel: str):
    """The grid of one per-step XDMF file (its mesh, time and attributes, paths relative
    to ``out``) for the collection, or None if it does not parse."""
    try:
        root = ET.parse(out / rel).getroot()
    except (ET.ParseError, FileNotFoundError):
        return None
    domain = root.find("Domain")
    mesh = domain.find("Grid[@GridType='Uniform']")
    prefix = str(Path(rel).parent) + "/"
    g = ET.Element("Grid", Name="mesh", GridType="Uniform")
    for child in mesh:
        if child.tag in ("Topology", "Geometry"):
            g.append(child)
    time_value = None
    for coll in domain.findall("Grid[@GridType='Collection']"):
        for sub in coll.findall("Grid"):
            tv = sub.find("Time")
            if tv is not None:
                time_value = tv.get("Value")
            for a in sub.findall("Attribute"):
                g.append(a)
    if time_value is None:
        return None
    g.insert(0, ET.Element("Time", Value=time_value))
    for item in g.iter("DataItem"):
        item.text = prefix + item.text.strip()
    return g


def write_fields_collection(out: Path, files: list, cache: dict | None = None) -> None:
    """``fields.xdmf``: one temporal collection of the per-step XDMF files' grids.
    ``cache`` ({file: grid}) keeps the grids parsed before, so that a run's outputs parse
    each file once."""
    xi = "https://www.w3.org/2001/XInclude"
    cache = {} if cache is None else cache
    grids = []
    for rel in files:
        if cache.get(rel) is None:
            cache[rel] = _field_grid(out, rel)
        if cache[rel] is not None:
            grids.append(cache[rel])
    root = ET.Element("Xdmf", Version="3.0")
    root.set("xmlns:xi", xi)
    domain = ET.SubElement(root, "Domain")
    coll = ET.SubElement(
        domain, "Grid", Name="fields", GridType="Collection", CollectionType="Temporal"
    )
    coll.extend(grids)
    ET.indent(root)
    _atomic_write(out / "fields.xdmf", '<?xml version="1.0"?>\n' + ET.tostring(root, "unicode"))


def snapshot(sim, path: Path, comm) -> None:
    """Liquid speed, pressure, and the solid fraction with the particles (disks in 2D),
    in three panels, off-screen (pyvista). Collective: every rank sends its owned
    cells' values (cell means) to rank 0, which draws them."""
    import ufl
    from dolfinx import fem, plot

    fl = sim.fluid
    msh = fl.mesh
    tdim = msh.topology.dim
    n = msh.topology.index_map(tdim).size_local
    DG0 = fem.functionspace(msh, ("DG", 0))
    vals = []
    for expr in (ufl.sqrt(ufl.dot(fl.u, fl.u)), fl.solution.sub(1)):
        f = fem.Function(DG0)
        f.interpolate(fem.Expression(expr, DG0.element.interpolation_points()))
        vals.append(f.x.array[:n].copy())
    vals.append(fl.solid_fraction.x.array[:n].copy())
    topo, types, geo = plot.vtk_mesh(msh, tdim, np.arange(n, dtype=np.int32))
    parts = comm.gather((topo, types, geo, vals), root=0)
    if comm.rank != 0:
        return
    import pyvista

    grids = []
    for topo, types, geo, v in parts:
        g = pyvista.UnstructuredGrid(topo, types, geo)
        for name, a in zip(("speed", "pressure", "solid_fraction"), v, strict=True):
            g.cell_data[name] = a
        grids.append(g)
    grid = grids[0].merge(grids[1:]) if len(grids) > 1 else grids[0]
    s = sim.dem.state
    lo, hi = grid.bounds[0::2], grid.bounds[1::2]
    aspect = (hi[1] - lo[1]) / max(hi[0] - lo[0], 1e-300)
    w = 1000
    # panels a little flatter than the domain: it fills 80 % of the width, the bar the right
    hpanel = int(min(max(w * aspect * 0.8, 120), 600))
    pl = pyvista.Plotter(off_screen=True, shape=(3, 1), window_size=(w, 3 * hpanel))
    panels = (
        ("speed", "viridis", None, "liquid speed (m/s)"),
        ("pressure", "coolwarm", None, "pressure (Pa)"),
        ("solid_fraction", "Blues", (0, 1), "solid fraction"),
    )
    for k, (name, cmap, clim, title) in enumerate(panels):
        pl.subplot(k, 0)
        pl.add_mesh(
            grid.copy(),
            scalars=name,
            cmap=cmap,
            clim=clim,
            show_edges=False,
            scalar_bar_args=dict(
                title=title, vertical=True, position_x=0.91, width=0.06, height=0.8
            ),
        )
        if s.dim == 2 and s.n:
            discs = pyvista.merge(
                [
                    pyvista.Disc(
                        center=(s.x[i, 0], s.x[i, 1], 1e-5), inner=0, outer=s.r[i], c_res=24
                    )
                    for i in range(s.n)
                ]
            )
            pl.add_mesh(discs, color="orange" if k == 2 else "white")
        pl.view_xy()
        pl.camera.tight(padding=0.02, adjust_render_window=False)
        if k == 0:
            pl.add_text(f"t = {sim.t:.3f} s, N = {s.n}", font_size=10)
    pl.screenshot(str(path))
    pl.close()


def plot_timeseries(csv_path: Path, png: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = np.genfromtxt(csv_path, delimiter=",", names=True)
    if data.size < 2:
        return
    names = data.dtype.names
    panels = [
        [c for c in names if c.startswith("dp_")],
        [c for c in ("particles", "deposited", "removed") if c in names],
        ["kinetic_energy"],
        ["max_particle_speed", "max_fluid_speed"],
    ]
    fig, axes = plt.subplots(len(panels), 1, figsize=(7, 9), sharex=True)
    units = ["Pa", "count", "J (per m in 2D)", "m/s"]
    for ax, cols, unit in zip(axes, panels, units, strict=True):
        for c in cols:
            ax.plot(data["t"], data[c], label=c)
        ax.set_ylabel(unit)
        ax.legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("t (s)")
    fig.tight_layout()
    fig.savefig(png, dpi=100)
    plt.close(fig)


def series_summary(csv_path: Path, case: cs.Case) -> dict:
    """The time series condensed for ``summary.json``: the means over the last
    ``output.mean_window`` seconds (the whole run if shorter) of the pressure drops and
    the deposit's metrics; with a filter, the clean filter's pressure drop (the last
    row before the first injection, the liquid alone), Darcy's ``mu U t / K_f`` for it,
    the clean channel's own loss between the sections (their difference), and the
    deposit's share of the pressure drop (the mean minus the clean value). Reads the
    file twice, row by row: its memory is the window's, however long the run."""
    import csv

    def num(v):
        try:
            return float(v)
        except (TypeError, ValueError):
            return math.nan

    dt, window = case.time.dt, case.output.mean_window
    f, inj = case.filter, case.injection
    t_clean = inj.t_start if inj.enabled else math.inf
    with open(csv_path, newline="") as fh:  # the first and last times, the clean row
        reader = csv.DictReader(fh)
        columns = reader.fieldnames or []
        t0 = t1 = None
        clean = None  # (t, dp_filter) of the last row of the liquid alone
        for r in reader:
            t = num(r["t"])
            t0 = t if t0 is None else t0
            t1 = t
            if "dp_filter" in r and t <= t_clean + 1e-9 * dt and num(r["particles"]) == 0:
                clean = (t, num(r["dp_filter"]))
    if t0 is None:
        return {}
    averaged = [c for c in columns if c.startswith("dp_") or c.startswith("deposit")]
    window_values = {c: [] for c in averaged}
    with open(csv_path, newline="") as fh:  # the last window's values
        for r in csv.DictReader(fh):
            if num(r["t"]) >= t1 - window + 1e-9 * dt:
                for c in averaged:
                    window_values[c].append(num(r[c]))
    means = {}
    for c in averaged:
        v = np.array(window_values[c])
        v = v[np.isfinite(v)]
        means[c] = float(v.mean()) if len(v) else None
    out = {"mean_window_s": float(min(window, t1 - t0 + dt)), "means": means}
    if f.enabled and "dp_filter" in columns:
        inlets = [b for b in case.boundary.values() if b.type == "inlet"]
        if inlets and inlets[0].profile == "uniform":
            out["dp_darcy"] = (
                case.fluid.viscosity * inlets[0].velocity * f.thickness / (f.permeability)
            )
        if clean is not None:
            out["dp_filter_clean"] = clean[1]
            out["dp_filter_clean_t"] = float(clean[0])
            if "dp_darcy" in out:
                out["dp_channel_loss"] = clean[1] - out["dp_darcy"]
            if means.get("dp_filter") is not None:
                out["dp_deposit"] = means["dp_filter"] - clean[1]
    return out


def versions() -> dict:
    import dolfinx
    import numba
    from petsc4py import PETSc

    import fem_dem

    return {
        "fem-dem": fem_dem.__version__,
        "dolfinx": dolfinx.__version__,
        "petsc": ".".join(map(str, PETSc.Sys.getVersion())),
        "numba": numba.__version__,
        "numpy": np.__version__,
        "mpi4py": __import__("mpi4py").__version__,
        "python": sys.version.split()[0],
    }


def memory_mb() -> tuple[float, float]:
    """This process's resident memory now and at its peak, in MB (Linux)."""
    import resource

    try:
        now = int(Path("/proc/self/statm").read_text().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        now = 0
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    return now / 1e6, peak / 1e6


# ----------------------------------------------------------------------- checkpoints
def restore_newest_valid(sim, directory: Path, log) -> float:
    """Restore the newest checkpoint in ``directory`` whose files all load; a damaged
    newest one is skipped (and ``latest`` pointed at the one restored). Collective."""
    comm = sim.fluid.comm
    root = Path(directory)
    subs = sorted(root.glob("step_*"), reverse=True)
    latest = (root / "latest").read_text().strip() if (root / "latest").exists() else None
    if latest in [s.name for s in subs]:  # the one 'latest' names first
        subs.sort(key=lambda s: s.name != latest)
    for sub in subs:
        if checkpoint_loads(sub, comm):
            if sub.name != latest:
                log(
                    f"checkpoint {latest or '(none)'} is damaged or incomplete: resuming from "
                    f"{sub.name}"
                )
                comm.barrier()
                if comm.rank == 0:
                    _atomic_write(root / "latest", sub.name)
                comm.barrier()
            return sim.restore(root)
        log(f"checkpoint {sub.name} does not load (damaged or incomplete); trying an older one")
    raise CaseError(f"--resume: no checkpoint in {root} loads (none written, or all damaged)")


# ----------------------------------------------------------------------- the folder
# what a run writes in its output folder (files and folders, glob patterns)
RUN_OUTPUTS = (
    "checkpoint",
    "fields",
    "particles",
    "fields.xdmf",
    "particles.pvd",
    "timeseries.csv",
    "timeseries.png",
    "summary.json",
    "case.toml",
    "run.log",
    "snapshot_*.png",
)


class SetupInterrupted(BaseException):
    """SIGINT or SIGTERM while the run is being set up."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


def _interrupt_setup(signum, frame):
    raise SetupInterrupted(signum)


class NothingToDo(Exception):
    """A resume whose checkpoint is at or past t_end already: nothing is run or written
    (exit code 0)."""


def earlier_outputs(out: Path) -> list[Path]:
    """The outputs of an earlier run in the folder ``out`` (none if it does not exist)."""
    if not out.is_dir():
        return []
    return sorted(p for pattern in RUN_OUTPUTS for p in out.glob(pattern))


def fresh_folder_problem(out: Path, overwrite: bool) -> str | None:
    """Why a fresh run cannot write into ``out`` (a message naming the fix), or None.
    Creates ``out`` if missing and tries a file in it; deletes nothing."""
    if out.exists() and not out.is_dir():
        return f"--out {out} is a file, not a folder: choose another --out"
    earlier = earlier_outputs(out)
    if earlier and not overwrite:
        names = ", ".join(p.name for p in earlier[:5]) + (", ..." if len(earlier) > 5 else "")
        return (
            f"{out} holds the outputs of an earlier run ({names}); nothing was changed. "
            "Continue that run with --resume, choose another --out, or pass --overwrite to "
            "replace them"
        )
    for name in ("checkpoint", "fields", "particles"):
        if (out / name).exists() and not (out / name).is_dir():
            return f"{out / name} is a file where the run writes a folder: move it away"
    for folder in (out, out / "checkpoint", out / "fields", out / "particles"):
        if folder != out and not folder.exists():
            continue
        try:
            folder.mkdir(parents=True, exist_ok=True)
            probe = folder / f".fem-dem-write-test-{os.getpid()}"
            probe.write_text("")
            probe.unlink()
        except OSError as e:
            return f"cannot write in {folder} ({e.strerror}): choose another --out"
    return None


def outside_checkout(out: Path) -> str | None:
    """Under ``tools/run``'s Debian 13 root only the checkout and /tmp are the host's: an
    output folder elsewhere would be written inside the root, out of the user's sight.
    The message saying so, or None (on the host itself, or in a shared folder)."""
    if not environment.not_on_host(out, writable=True):
        return None
    shared = " and ".join(map(str, environment.host_folders(writable=True)))
    return (
        f"--out {out}: under tools/run only {shared} are shared with the host; a folder "
        "elsewhere would be written inside the Debian 13 root, not where you look for it. "
        "Give a folder inside the checkout (for example output/NAME)"
    )


def checkpoint_time(ck: Path) -> tuple[float | None, int | None]:
    """The time and step of the checkpoint ``ck/latest`` names (None, None if unreadable)."""
    try:
        name = (ck / "latest").read_text().strip()
        meta = json.loads((ck / name / "meta.json").read_text())
        return float(meta["t"]), int(meta["steps"])
    except (OSError, ValueError, KeyError):
        return None, None


# ----------------------------------------------------------------------- signals
# Open MPI 5's mpirun (PRRTE 3.0) cannot forward SIGINT or SIGTERM: on either it kills its
# ranks (SIGCONT, 0.25 s later SIGTERM, 0.25 s later SIGKILL; no parameter sets the
# delays) and exits 1, too soon for a step to end. It forwards SIGUSR1 and SIGUSR2 to
# every rank; tools/bin/mpirun (the mpirun of tools/run) turns SIGINT / SIGTERM into
# those, and a run takes them as SIGINT / SIGTERM.
FORWARDED = {signal.SIGUSR1: signal.SIGINT, signal.SIGUSR2: signal.SIGTERM}
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, *FORWARDED)
# a run stopping at once (a second signal): how long (s) a rank waits for the others
# before it aborts the job (a rank may be held in a collective the others have left)
EXIT_GRACE = 5.0


# the processes that start MPI ranks (Open MPI 5 and 4): a SIGINT / SIGTERM that reaches
# a rank they started, rather than SIGUSR1 / SIGUSR2, is most likely their abort of the
# job, SIGKILL a fraction of a second later
MPI_LAUNCHERS = ("prterun", "prted", "mpirun", "mpiexec", "orterun", "orted")


class StopNow(KeyboardInterrupt):
    """A second SIGINT / SIGTERM (or SIGUSR1 / SIGUSR2) during a run, or one from an
    mpirun that is killing the ranks (``killed``): stop at once."""

    def __init__(self, signum: int, killed: bool = False):
        super().__init__(signum)
        self.signum, self.killed = signum, killed


def started_by_mpi_launcher() -> bool:
    """Whether this process's parent is mpirun (or its daemon), ``MPI_LAUNCHERS``."""
    try:
        return Path(f"/proc/{os.getppid()}/comm").read_text().strip() in MPI_LAUNCHERS
    except OSError:
        return False


def _interrupt_setup_forwarded(signum, frame):
    """SIGUSR1 / SIGUSR2 during set-up: what SIGINT / SIGTERM do there."""
    raise SetupInterrupted(FORWARDED[signum])


def kept_checkpoint(ck: Path) -> tuple[str, float, int] | None:
    """The complete checkpoint ``ck/latest`` names: (folder name, t, step), or None."""
    try:
        name = (ck / "latest").read_text().strip()
        meta = json.loads((ck / name / "meta.json").read_text())
        return name, float(meta["t"]), int(meta["steps"])
    except (OSError, ValueError, KeyError):
        return None


def drop_unfinished_checkpoints(ck: Path) -> None:
    """Remove the checkpoint folders newer than the one ``ck/latest`` names (all of them
    if there is none): ``latest`` moves only once a checkpoint is complete, so those are
    a write that was cut short."""
    kept = kept_checkpoint(ck)
    for sub in ck.glob("step_*"):
        if kept is None or sub.name > kept[0]:
            shutil.rmtree(sub, ignore_errors=True)


def _write_raw(path: Path | None, text: str) -> None:
    """Append ``text`` to stderr and to the file ``path`` (if given) with plain
    ``os.write`` calls: safe in a signal handler, which may run inside a write to the same
    stream (a buffered stream would raise a reentrant-call error)."""
    data = text.encode()
    fds = [2]
    try:
        if path is not None:
            fds.append(os.open(path, os.O_WRONLY | os.O_APPEND))
    except OSError:
        pass
    for fd in fds:
        try:
            os.write(fd, data)
        except OSError:  # a closed stderr (mpirun gone): the file still gets it
            pass
    for fd in fds[1:]:
        os.close(fd)


# ----------------------------------------------------------------------- the run
class Run:
    """One run of a case into an output folder.

    Args:
        case: a loaded, checked ``Case``.
        out: the output folder.
        resume: continue from its checkpoint (the same case, t_end may differ).
        on_start: ``on_start(run, restored_time or None)`` once the simulation is set up.
        on_step: ``on_step(run, step, output)`` after every step (``output``: this step
            wrote the fields and particles).
        argv: the command line, for the log and summary.
        quiet: print only errors (the log file gets everything).
        overwrite: a fresh run may replace an earlier run's outputs in ``out`` (removed
            once the new run is set up); without it such a folder is refused.
    """

    def __init__(
        self,
        case,
        out,
        comm=MPI.COMM_WORLD,
        resume=False,
        on_start=None,
        on_step=None,
        argv=None,
        quiet=False,
        overwrite=False,
    ):
        self.case, self.out, self.comm = case, Path(out), comm
        self.overwrite = overwrite
        self._started = False  # the output folder has been taken over by this run
        self._pending: list[str] = []  # log lines from before run.log is opened
        self.resume, self.on_start, self.on_step = resume, on_start, on_step
        self.argv = argv or []
        self.quiet = quiet
        self.rank0 = comm.rank == 0
        self._signal = 0
        self._logf = None
        self.sim = None
        self.status, self.message = "running", ""
        self.rows = 0
        self.last_row: dict = {}

    # --------------------------------------------------------------- logging
    def log(self, msg: str, err: bool = False) -> None:
        if not self.rank0:
            return
        if not self.quiet or err:
            print(msg, file=sys.stderr if err else sys.stdout, flush=True)
        if self._logf is None:
            self._pending.append(msg)
            return
        if self._pending:
            self._logf.write("".join(m + "\n" for m in self._pending))
            self._pending.clear()
        self._logf.write(msg + "\n")
        self._logf.flush()

    def _showwarning(self, message, category, filename, lineno, file=None, line=None):
        self.log(f"warning: {message}", err=True)

    # --------------------------------------------------------------- set-up
    def _check_folder(self) -> None:
        """Decide, before anything is built or written, whether the run may use its output
        folder: a resume needs a checkpoint of this case; a fresh run needs a folder that
        holds no earlier run's outputs (unless ``overwrite``) and that can be written.
        Nothing is deleted here. Raises CaseError (every rank) or NothingToDo."""
        out = self.out
        ck = out / "checkpoint"
        if self.rank0:
            error = outside_checkout(out)
            if error is None and self.resume:
                error = self._resume_problem(ck)
            elif error is None:
                error = fresh_folder_problem(out, self.overwrite)
        else:
            error = None
        error = self.comm.bcast(error, root=0)
        if isinstance(error, NothingToDo):
            raise error
        if error is not None:
            raise CaseError(error)

    def _resume_problem(self, ck: Path):
        """What stops a resume from ``ck`` (a message), a NothingToDo when the checkpoint
        is at or past t_end already, or None."""
        if ck.exists() and not ck.is_dir():
            return f"--resume: {ck} is not a folder; nothing to resume from"
        if not (ck / "latest").exists() and not list(ck.glob("step_*")):
            return f"--resume: no checkpoint in {ck}; run without --resume first"
        stored = json.loads((ck / "case.json").read_text()) if (ck / "case.json").exists() else None
        if stored is None:
            return f"--resume: {ck} has no case.json: it was not written by fem-dem run"
        now = cs.fingerprint_items(self.case)
        if stored["fingerprint"] != cs.fingerprint(self.case):
            was = stored["items"]
            r = cs.toml_repr
            diff = [
                f"{k}: {r(was.get(k, '(none)'))} -> {r(now.get(k, '(none)'))}"
                for k in sorted(set(was) | set(now))
                if was.get(k) != now.get(k)
            ]
            return (
                f"--resume: the checkpoint in {ck} belongs to another case; it differs in "
                + "; ".join(diff)
                + ". Resume with the case it was written by (only time.t_end, the running "
                "checks and [output] may change), or start afresh without --resume"
            )
        t, step = checkpoint_time(ck)
        t_end, dt = self.case.time.t_end, self.case.time.dt
        if t is not None and t >= t_end - END_TOL * dt:
            return NothingToDo(
                f"nothing to do: the run in {self.out} is at t = {t:.6g} s (step {step}), "
                f"at or past time.t_end = {t_end:g} s; its outputs are left as they are. To "
                f"continue it, resume with a later end (--resume --set time.t_end=T, T > {t:.6g})"
            )
        return None

    def _start_folder(self) -> None:
        """Once the run is set up: the earlier run's outputs removed (only with
        ``overwrite``), the checkpoint folder and the case's fingerprint written."""
        out = self.out
        ck = out / "checkpoint"
        if self.rank0:
            if self.overwrite:
                for p in earlier_outputs(out):
                    if p.is_dir():
                        shutil.rmtree(p)
                    else:
                        p.unlink()
            ck.mkdir(parents=True)
            _atomic_write(
                ck / "case.json",
                json.dumps(
                    {
                        "fingerprint": cs.fingerprint(self.case),
                        "items": cs.fingerprint_items(self.case),
                    },
                    indent=1,
                ),
            )
        self.comm.barrier()

    def build(self):
        from fem_dem.coupling import Simulation
        from fem_dem.fluid import FluidSolver, VANSSolver

        case = self.case
        tm, names, filter_tag = build_mesh(case, self.comm)
        # the VANS coupling needs the volume-averaged fluid
        vans = case.coupling.unresolved_sink == "vans"
        fluid = (VANSSolver if vans else FluidSolver)(
            tm,
            boundary_conditions(case, names),
            cs.fluid_parameters(case),
            filter_tag=filter_tag,
            linear_solver=case.fluid.linear_solver,
            **({"model": case.coupling.vans_model} if vans else {}),
        )
        self.n_sub = cs.substeps(case)
        from fem_dem.checks import check_particles_in_fluid

        try:  # what the case checker cannot see: overlaps, walls, holes of the mesh
            state = initial_particles(case)
            dem = build_dem(case, state, self.n_sub)
            check_particles_in_fluid(fluid.mesh, state)
        except ValueError as e:
            raise CaseError(f"particles: {e}") from None
        info = cs.mesh_info(case)
        outlet_x = None
        if any(b.type == "outlet" for b in case.boundary.values()):
            if case.mesh.kind == "gmsh" or case.boundary["outlet"].type == "outlet":
                outlet_x = float(info.hi[0])
        self.outlet_x = outlet_x
        kw = {}
        injectors = build_injectors(case)
        if injectors:
            kw["injectors"] = injectors
        self.sim = Simulation(
            fluid,
            dem,
            case.time.dt,
            n_sub=self.n_sub,
            coupling=cs.coupling_parameters(case),
            outlet_x=outlet_x,
            **kw,
        )
        self.injectors = injectors
        self.info = info
        lo, hi = info.lo, info.hi
        self.probes = {
            "dp_inlet_outlet": (
                SectionProbe(fluid, lo[0] + 1e-9 * (hi[0] - lo[0]), lo, hi),
                SectionProbe(fluid, hi[0] - 1e-9 * (hi[0] - lo[0]), lo, hi),
            )
        }
        f = case.filter
        if f.enabled:
            self.probes = {
                "dp_filter": (
                    SectionProbe(fluid, f.x - f.probe_distance, lo, hi),
                    SectionProbe(fluid, f.x + f.thickness + cs.behind(f), lo, hi),
                ),
                **self.probes,
            }
        scale, _ = cs.velocity_scale(case)
        self.speed_limit = case.time.speed_limit or SPEED_FACTOR * scale
        self._capped = 0  # consecutive steps at the contact solver's cap
        self.scale = scale
        return self.sim

    # --------------------------------------------------------------- outputs
    def columns(self) -> list:
        cols = ["t", "step", *self.probes, "particles", "injected", "removed"]
        if self.case.filter.enabled:
            cols += DEPOSIT_COLUMNS if self.case.dim == 2 else DEPOSIT_COLUMNS[:3]
        cols += [
            "kinetic_energy",
            "max_particle_speed",
            "max_fluid_speed",
            "contact_iterations",
            "fluid_assembly_s",
            "fluid_solve_s",
            "step_wall_s",
        ]
        return cols

    def row(self, wall: float, output: bool = True) -> dict:
        """One time-series row; the deposit's porosity (a raster computation) only on
        ``output`` steps."""
        sim, s = self.sim, self.sim.dem.state
        p = sim.fluid.p
        r = {"t": sim.t, "step": sim.fluid.n_steps}
        for name, (a, b) in self.probes.items():
            r[name] = a.mean(p) - b.mean(p)
        r["particles"] = s.n
        r["injected"] = sum(i.placed for i in self.injectors)
        r["removed"] = sim.removed
        if self.case.filter.enabled:
            dm = deposit_metrics(self.case, sim.dem, porosity=output)
            r.update({k: dm[k] for k in self.series.columns if k in dm})
        r["kinetic_energy"] = s.kinetic_energy()
        r["max_particle_speed"] = float(np.linalg.norm(s.v, axis=1).max(initial=0.0))
        u = sim.fluid.velocity_values()
        local = float(np.sqrt((u**2).sum(axis=1)).max(initial=0.0))
        r["max_fluid_speed"] = self.comm.allreduce(
            local if np.isfinite(local) else np.inf, op=MPI.MAX
        )
        r["contact_iterations"] = (
            sim.dem.last_nonsmooth[0] if self.case.contacts.model == "nonsmooth" else ""
        )
        si = sim.last_fluid_step  # the fluid's assembly and solve times
        r["fluid_assembly_s"] = si.t_assemble if si else ""
        r["fluid_solve_s"] = si.t_solve if si else ""
        r["step_wall_s"] = wall
        return r

    def write_output(self, step: int, final: bool = False) -> None:
        from fem_dem.io import FieldWriter

        o, out, sim = self.case.output, self.out, self.sim
        t = sim.t
        if o.fields:
            rel = f"fields/fields_{step:08d}.xdmf"
            with FieldWriter(sim.fluid, out / rel) as fw:
                fw.write(t)
            if self.rank0:
                self.field_files = [f for f in self.field_files if f != rel] + [rel]
                self._grids.pop(rel, None)  # written again (a resumed step): parse it anew
                write_fields_collection(out, self.field_files, self._grids)
        if self.rank0 and o.particles:
            rel = f"particles/particles_{step:08d}.vtp"
            (out / "particles").mkdir(exist_ok=True)
            write_vtp(out / rel, sim.dem.state)
            self.pvd = [e for e in self.pvd if e[1] != rel] + [(t, rel)]
            write_pvd(out / "particles.pvd", self.pvd)
        if o.snapshots and (final or step % (o.every * o.snapshot_every) == 0):
            ok = 1
            try:
                snapshot(sim, out / f"snapshot_{step:08d}.png", self.comm)
            except Exception as e:  # no display, no pyvista: the run goes on
                self.log(f"warning: no snapshot ({e})", err=True)
                ok = 0
            if not self.comm.allreduce(ok, op=MPI.MIN):
                o.snapshots = False
        self.comm.barrier()

    def _cut_outputs(self, t: float) -> None:
        """After a restore at time t: drop what the interrupted run wrote after t."""
        out, tol = self.out, 1e-9 * self.case.time.dt
        if self.rank0:
            ts = out / "timeseries.csv"
            if ts.exists():
                lines = ts.read_text().splitlines(keepends=True)
                keep = []
                for ln in lines[1:]:
                    try:
                        if float(ln.split(",")[0]) <= t + tol and ln.endswith("\n"):
                            keep.append(ln)
                    except ValueError:
                        break  # a torn last line
                _atomic_write(ts, (lines[0] if lines else "") + "".join(keep))
            self.pvd = [(tt, f) for tt, f in read_pvd(out / "particles.pvd") if tt <= t + tol]
            write_pvd(out / "particles.pvd", self.pvd)
            for f in (out / "particles").glob("*.vtp"):
                if f"particles/{f.name}" not in [e[1] for e in self.pvd]:
                    f.unlink()
            steps = round(t / self.case.time.dt)
            self.field_files = []
            for f in sorted((out / "fields").glob("fields_*.xdmf")):
                if int(f.stem.split("_")[1]) <= steps:
                    self.field_files.append(f"fields/{f.name}")
                else:
                    f.unlink()
                    f.with_suffix(".h5").unlink(missing_ok=True)
            write_fields_collection(out, self.field_files, self._grids)
            for f in out.glob("snapshot_*.png"):
                if int(f.stem.split("_")[1]) > steps:
                    f.unlink()
        self.comm.barrier()

    # --------------------------------------------------------------- checks
    def _check_contact_cap(self, t) -> None:
        """Warn (once, in the log) when the non-smooth contact solver has ended at its
        iteration cap for CAP_STEPS steps in a row: its contacts are then not resolved
        (overlaps, energy). The same on every rank (the DEM is replicated)."""
        dem = self.sim.dem
        if dem.contact != "nonsmooth":
            return
        it, res = dem.last_nonsmooth
        capped = it >= dem.max_iterations and res > 0
        self._capped = self._capped + 1 if capped else 0
        if self._capped == CAP_STEPS:
            self.log(
                f"warning: the non-smooth contact solver ended at its cap of "
                f"{dem.max_iterations} iterations in each of the last {CAP_STEPS} steps (t = "
                f"{t:.6g} s): raise contacts.max_iterations or omega, or reduce time.dt",
                err=True,
            )

    def check_state(self) -> None:
        """Raise Stop if a particle left the fluid other than through the outlet, a value
        is not finite, or a speed exceeds the limit. Collective (same verdict everywhere)."""
        s, t = self.sim.dem.state, self.sim.t
        if s.n:
            bad = ~(np.isfinite(s.x).all(axis=1) & np.isfinite(s.v).all(axis=1))
            if bad.any():
                k = int(np.flatnonzero(bad)[0])
                raise Stop(
                    f"particle {int(s.id[k])} has a non-finite position or velocity at "
                    f"t = {t:.6g} s (x = {s.x[k].tolist()}, v = {s.v[k].tolist()})"
                )
            self._check_left(s, t)  # a particle in a hole of the mesh: Simulation.step
            sp = np.linalg.norm(s.v, axis=1)
            k = int(np.argmax(sp))
            if sp[k] > self.speed_limit:
                raise Stop(
                    f"particle {int(s.id[k])} moves at {sp[k]:.3g} m/s at t = {t:.6g} s, at "
                    f"{_fmt_x(s.x[k], s.dim)}: above the speed limit {self.speed_limit:.3g} m/s "
                    f"({self._limit_text()}); reduce time.dt, check the contacts and forces, or "
                    "raise time.speed_limit"
                )
        self._check_contact_cap(t)
        u = self.sim.fluid.velocity_values()
        sp = np.sqrt((u**2).sum(axis=1)) if len(u) else np.zeros(1)
        sp = np.where(np.isfinite(sp), sp, np.inf)
        k = int(np.argmax(sp))
        vmax = self.comm.allreduce(float(sp[k]), op=MPI.MAX)
        if vmax > self.speed_limit:
            x = self.sim.fluid.V.tabulate_dof_coordinates()[k] if len(u) else np.zeros(3)
            who = self.comm.allreduce(
                self.comm.rank if sp[k] == vmax else self.comm.size, op=MPI.MIN
            )
            x = self.comm.bcast(x, root=min(who, self.comm.size - 1))
            what = "is not finite" if not np.isfinite(vmax) else f"reaches {vmax:.3g} m/s"
            raise Stop(
                f"the liquid's velocity {what} at t = {t:.6g} s, at "
                f"{_fmt_x(x, self.case.dim)}: above the speed limit "
                f"{self.speed_limit:.3g} m/s ({self._limit_text()}); reduce time.dt "
                "(CFL) or check the boundary conditions"
            )

    def _limit_text(self) -> str:
        if self.case.time.speed_limit:
            return "time.speed_limit"
        return f"{SPEED_FACTOR:g} x the case's velocity scale {self.scale:.3g} m/s"

    def _check_left(self, s, t) -> None:
        info = self.info
        d = s.dim
        x = s.x[:, :d]
        below, above = x < info.lo, x > info.hi
        if self.outlet_x is not None:
            above[:, 0] = False  # those leave through the outlet (removed)
        f = self.case.filter
        through = np.zeros(s.n, bool)
        if f.enabled and f.face_wall:
            through = x[:, 0] > f.x + f.thickness
        out = below.any(axis=1) | above.any(axis=1) | through
        if not out.any():
            return
        k = int(np.flatnonzero(out)[0])
        if through[k] and not (below[k].any() or above[k].any()):
            where = (
                f"through the filter (x = {x[k, 0]:.4g} m past its back {f.x + f.thickness:g} m)"
            )
        else:
            ax = int(np.flatnonzero(below[k] | above[k])[0])
            side = "lo" if below[k, ax] else "hi"
            name = "xyz"[ax]
            bound = info.lo[ax] if side == "lo" else info.hi[ax]
            face = ""
            if self.case.mesh.kind != "gmsh":
                tag = "wall" if ax else ("inlet" if side == "lo" else "outlet")
                face = f" the {tag} boundary ({self.case.boundary[tag].type}) at"
            where = f"through{face} {name} = {bound:g} m ({name} = {x[k, ax]:.4g} m)"
        raise Stop(
            f"particle {int(s.id[k])} left the fluid {where} at t = {t:.6g} s, at "
            f"{_fmt_x(s.x[k], d)}, velocity {_fmt_x(s.v[k], d, 'm/s')}; only the outlet lets "
            "particles out: check the walls, the time step (a particle may jump a wall in one "
            "step) and the forces"
        )

    # --------------------------------------------------------------- the loop
    def execute(self) -> int:
        """Set up, run to t_end, write everything. Returns the exit code.

        Nothing in the output folder changes before the run is set up (mesh, fluid,
        particles built): a refused case, an error or a signal during set-up leaves an
        earlier run's outputs as they were."""
        t_wall0 = time.perf_counter()
        old_handlers = {}
        old_show = warnings.showwarning
        code = EXIT_ERROR
        for sig in STOP_SIGNALS:  # during set-up: stop at once
            setup = _interrupt_setup_forwarded if sig in FORWARDED else _interrupt_setup
            old_handlers[sig] = signal.signal(sig, setup)
        try:
            self._check_folder()
            if self.resume and self.rank0:
                self._logf = open(self.out / "run.log", "a")
            warnings.showwarning = self._showwarning
            self.log(f"fem-dem run {' '.join(self.argv)}".rstrip())
            self.log(f"case {self.case.path} -> {self.out} ({self.comm.size} rank(s))")
            self.build()
            if not self.resume:
                self._start_folder()
                if self.rank0:
                    self._logf = open(self.out / "run.log", "a")
            self._started = True
            self.memory_setup = memory_mb()[0]
            if self.rank0:
                _atomic_write(
                    self.out / "case.toml",
                    f"# the case as run: {self.case.path}"
                    + (f" with {' '.join(self.argv)}" if self.argv else "")
                    + "\n"
                    + cs.case_to_toml(self.case),
                )
            self.field_files, self.pvd = [], []
            self._grids: dict = {}  # the parsed grids of fields.xdmf
            restored = None
            if self.resume:
                restored = restore_newest_valid(self.sim, self.out / "checkpoint", self.log)
                self._cut_outputs(restored)
                self.log(f"resumed at t = {restored:.3f} s (step {self.sim.fluid.n_steps})")
            self._running = self._stopping_now = False  # _on_signal's state
            self._under_launcher = started_by_mpi_launcher()
            if self._logf is not None and getattr(self, "_pending", None):
                # run.log up to date before _on_signal appends to it with os.write
                self._logf.write("".join(m + "\n" for m in self._pending))
                self._logf.flush()
                self._pending.clear()
            self._exit_comm = self.comm.Dup() if self.comm.size > 1 else None  # _stop_now's
            for sig in STOP_SIGNALS:
                signal.signal(sig, self._on_signal)
            code = self._loop(restored, t_wall0)
        except NothingToDo as e:
            self.log(f"fem-dem run: {e}")
            self.status, self.message = "nothing to do", str(e)
            return EXIT_OK
        except CaseError as e:
            self.log(f"fem-dem run: {e}", err=True)
            self.status, self.message = "refused", str(e)
            return EXIT_CASE
        except SetupInterrupted as e:
            name = signal.Signals(e.signum).name
            kept = (
                "the outputs written so far are kept"
                if self._started
                else "nothing was written and the output folder is as it was"
            )
            self.status, self.message = f"interrupted ({name})", f"{name} during set-up: {kept}"
            self.log(f"fem-dem run: {self.message}", err=True)
            return EXIT_SIGNAL.get(e.signum, EXIT_ERROR)
        except Exception as e:  # unexpected: one line on stderr, the traceback in run.log
            self.status, self.message = "error", f"{type(e).__name__}: {e}"
            where = f"traceback in {self.out / 'run.log'}" if self._logf else "traceback below"
            self.log(f"fem-dem run: error: {type(e).__name__}: {e} ({where})", err=True)
            if self._logf is not None:
                self._logf.write(traceback.format_exc())
            elif self.rank0:
                traceback.print_exc()
            code = EXIT_ERROR
            if self.sim is not None and self._started:
                self._finish(code, t_wall0, checkpoint=False)
        finally:
            for sig, h in old_handlers.items():
                signal.signal(sig, h)
            warnings.showwarning = old_show
            if self._logf is not None:
                self._logf.close()
                self._logf = None
        return code

    def _on_signal(self, signum, frame) -> None:
        """SIGINT or SIGTERM, or SIGUSR1 / SIGUSR2 (what mpirun forwards in their stead,
        ``FORWARDED``). The first: the run stops at the end of the step with a checkpoint
        (``_steps``), and rank 0 says so at once. A second, during the steps: StopNow, the
        run stops at once (``_stop_now``). One more while it stops: exit at once with the
        signal's exit code, nothing more written. A SIGINT / SIGTERM itself in a rank that
        mpirun started is mpirun killing the job (SIGKILL follows within 0.25 s): the
        run stops at once, to leave its summary."""
        sig = FORWARDED.get(signum, signum)
        if self._stopping_now:
            os._exit(EXIT_SIGNAL.get(sig, EXIT_ERROR))
        killed = self._under_launcher and signum not in FORWARDED
        if killed and self._running:
            self._signal = self._signal or sig
            self._stopping_now = True
            raise StopNow(sig, killed=True)
        if not self._signal:
            self._signal = sig
            if self.rank0:
                name = signal.Signals(sig).name
                k = kept_checkpoint(self.out / "checkpoint")
                kept = f"the last checkpoint, {k[0]} at t = {k[1]:.6g} s" if k else "no checkpoint"
                _write_raw(
                    self.out / "run.log" if self._logf is not None else None,
                    f"fem-dem run: {name}: stopping at the end of this step with a checkpoint; "
                    f"{name} again stops at once, keeping the outputs so far and {kept}\n",
                )
            return
        if self._running:
            self._stopping_now = True
            raise StopNow(sig)

    def _loop(self, restored, t_wall0) -> int:
        """The steps (``_steps``); after a second signal, the stop at once (``_stop_now``)."""
        self._running = True
        self._start = (self.sim.t, self.sim.fluid.n_steps)  # _stop_now's, before a step
        try:
            return self._steps(restored, t_wall0)
        except StopNow as e:
            return self._stop_now(e, t_wall0)
        finally:
            self._running = False

    def _stop_now(self, e: StopNow, t_wall0: float) -> int:
        """After a second signal: the run stops where it is, the step under way neither
        finished nor saved (an unfinished checkpoint write removed, the last complete
        checkpoint kept), the outputs written so far kept; rank 0 writes summary.json and
        the message at once. Under MPI the ranks then wait for each other, ``EXIT_GRACE``
        s at most (on a communicator of their own: a rank may be held in a collective the
        others have left); if one does not come, the job is aborted (MPI_Abort with the
        exit code), after a rank other than 0 has written the summary if rank 0 has not."""
        name = signal.Signals(e.signum).name
        code = EXIT_SIGNAL.get(e.signum, EXIT_ERROR)
        row = self.last_row
        last = f"step {row['step']} (t = {row['t']:.6g} s)" if row else "none"
        k = kept_checkpoint(self.out / "checkpoint")
        if k is None:
            kept = "no checkpoint was written: run it again without --resume"
        else:
            kept = f"the last checkpoint, {k[0]} (t = {k[1]:.6g} s), is kept: "
            kept += "continue with --resume"
        why = (
            f"{name} from mpirun, which kills its ranks 0.5 s after it gets SIGINT or SIGTERM "
            "(it cannot pass them on; tools/run's mpirun, tools/bin/mpirun, does)"
            if e.killed
            else f"second {name}"
        )
        self.status = f"interrupted ({name})"
        self.message = (
            f"{why}: stopped at once, the step under way lost; the last step done is {last}, "
            f"its outputs and those before are kept; {kept}"
        )
        if self.rank0:
            self._stop_record(code, t_wall0)
            self.log(f"fem-dem run: {self.message}", err=True)
        if self._all_ranks_here():
            return code
        if not self.rank0 and not self._stop_recorded():  # rank 0 is held elsewhere
            self._stop_record(code, t_wall0)
            _write_raw(self.out / "run.log", f"fem-dem run: {self.message}\n")
        self.comm.Abort(code)
        return code

    def _stop_record(self, code: int, t_wall0: float) -> None:
        """``_stop_now``'s summary.json (no collective, no plot), the time series closed
        and an unfinished checkpoint write removed."""
        sim, row = self.sim, self.last_row
        if getattr(self, "series", None) is not None:
            self.series.close()
        drop_unfinished_checkpoints(self.out / "checkpoint")
        diag = {}
        try:
            diag = series_summary(self.out / "timeseries.csv", self.case)
        except Exception:  # the summary is written whatever happens
            pass
        summary = {
            "status": self.status,
            "exit_code": code,
            "message": self.message,
            "case_file": str(self.case.path),
            "command": self.argv,
            "fingerprint": cs.fingerprint(self.case),
            "t": row.get("t", self._start[0]),  # the last step done
            "steps": row.get("step", self._start[1]),
            "dem_steps": sim.dem.timings.steps,
            "contact_retries": sim.dem.timings.contact_retries,
            "substeps": self.n_sub,
            "ranks": self.comm.size,
            "wall_time_s": time.perf_counter() - t_wall0,
            "dofs": sim.fluid.num_dofs,
            "final": {k: v for k, v in row.items() if v != ""},
            "diagnostics": diag,
            "versions": versions(),
            "case": self.case.to_dict(),
        }
        _atomic_write(self.out / "summary.json", json.dumps(summary, indent=1, default=str))

    def _stop_recorded(self) -> bool:
        """Whether summary.json holds this stop (rank 0 wrote it)."""
        try:
            s = json.loads((self.out / "summary.json").read_text())
        except (OSError, ValueError):
            return False
        return s.get("status") == self.status and s.get("message") == self.message

    def _all_ranks_here(self) -> bool:
        """Every rank in ``_stop_now`` within ``EXIT_GRACE`` s (True serially)."""
        if self._exit_comm is None:
            return True
        req = self._exit_comm.Ibarrier()
        t0 = time.monotonic()
        while not req.Test():
            if time.monotonic() - t0 > EXIT_GRACE:
                return False
            time.sleep(0.005)
        return True

    def _steps(self, restored, t_wall0) -> int:
        from fem_dem.io import TimeSeries

        case, sim, comm = self.case, self.sim, self.comm
        o = case.output
        t_end, dt = case.time.t_end, case.time.dt
        series = TimeSeries(
            self.out / "timeseries.csv", self.columns(), comm, append=restored is not None
        )
        self.series = series
        if self.on_start is not None:
            self.on_start(self, restored)
        if restored is None:
            self.write_output(0)
        step = sim.fluid.n_steps
        first_step = step
        t_loop0 = time.perf_counter()
        last_progress = t_loop0
        code, ckpt = EXIT_OK, True
        self.status = "finished"
        try:
            while sim.t < t_end - 1e-6 * dt:
                t0 = time.perf_counter()
                nan, left, too_far = 0, None, None
                try:
                    sim.step()
                except FloatingPointError as e:
                    nan, self.message = 1, str(e)
                except ParticleOutsideFluid as e:  # the step is complete: report it below
                    left = e
                except StepTooLarge as e:  # every rank's DEM refuses alike; half a step
                    too_far = e
                step += 1
                # the end: t reaches t_end up to the round-off of adding dt step by step
                done = sim.t >= t_end - 1e-6 * dt
                output = step % o.every == 0 or done
                row = self.row(time.perf_counter() - t0, output=output)
                series.write(**row)
                self.last_row = row
                if comm.allreduce(nan, op=MPI.MAX):
                    raise Stop(
                        (self.message or f"a non-finite value at t = {sim.t:.6g} s")
                        + "; reduce time.dt or check the boundary conditions",
                        finite=False,
                    )
                if too_far is not None:
                    raise Stop(str(too_far), finite=False)
                self.check_state()  # names the boundary the particle left through
                if left is not None:
                    raise Stop(str(left))
                if output:
                    self.write_output(step, final=done)
                if o.checkpoint_every and step % o.checkpoint_every == 0 and not done:
                    sim.checkpoint(self.out / "checkpoint")
                if self.on_step is not None:
                    self.on_step(self, step, output)
                now = time.perf_counter()
                if now - last_progress >= o.progress_every or output or done:
                    last_progress = now
                    rate = (now - t_loop0) / max(step - first_step, 1)
                    eta = rate * max(0, math.ceil((t_end - sim.t) / dt - 1e-9))
                    self.log(self._progress(row, eta))
                sig = comm.allreduce(self._signal, op=MPI.MAX)
                if sig and not done:
                    name = signal.Signals(sig).name
                    self.status = f"interrupted ({name})"
                    self.message = (
                        f"{name} at t = {sim.t:.6g} s (step {step}): checkpoint "
                        "written; continue with --resume"
                    )
                    code = EXIT_SIGNAL.get(sig, EXIT_ERROR)
                    self.write_output(step)
                    break
        except Stop as e:
            self.status, self.message = "stopped", str(e)
            code, ckpt = EXIT_STOPPED, e.finite
            self.log(f"fem-dem run: stopped: {e}", err=True)
            try:
                if ckpt:
                    self.write_output(step)
            except Exception as e2:  # keep what is there
                self.log(f"warning: no output of the stopped state ({e2})", err=True)
        self._finish(code, t_wall0, checkpoint=ckpt)
        if code == EXIT_OK:
            self.log(f"finished: t = {sim.t:.6g} s, {step} steps; outputs in {self.out}")
        elif code != EXIT_STOPPED:
            self.log(f"fem-dem run: {self.message}", err=True)
        return code

    def _progress(self, row, eta) -> str:
        t_end = self.case.time.t_end
        dps = [f"{k[3:]} {row[k]:.4g} Pa" for k in self.probes]
        return (
            f"t = {row['t']:.4f} / {t_end:g} s ({row['t'] / t_end:4.0%}), step {row['step']}, "
            f"{row['particles']} particles, dp {', '.join(dps)}, max speed "
            f"{row['max_particle_speed']:.3g} m/s, ETA {_fmt_eta(eta)}"
        )

    def _finish(self, code: int, t_wall0: float, checkpoint: bool = True) -> None:
        sim = self.sim
        if checkpoint:
            sim.checkpoint(self.out / "checkpoint")
        if getattr(self, "series", None) is not None:
            self.series.close()
        now, peak = memory_mb()
        memory = {  # the largest rank's, MB
            "after_setup": self.comm.allreduce(getattr(self, "memory_setup", 0.0), op=MPI.MAX),
            "end": self.comm.allreduce(now, op=MPI.MAX),
            "peak": self.comm.allreduce(peak, op=MPI.MAX),
        }
        bound = {}
        if checkpoint and self.case.filter.enabled:  # not after a failure: the state may
            bound = darcy_column_bound(sim.fluid, self.case)  # be broken; collective
        if self.rank0:
            if self.case.output.plots and (self.out / "timeseries.csv").exists():
                try:
                    plot_timeseries(self.out / "timeseries.csv", self.out / "timeseries.png")
                except Exception as e:  # a plot is a bonus
                    self.log(f"warning: no plot ({e})", err=True)
            final = {k: v for k, v in self.last_row.items() if v != ""}
            diag = {}
            if (self.out / "timeseries.csv").exists():
                try:
                    diag = series_summary(self.out / "timeseries.csv", self.case)
                except Exception as e:  # the summary is written whatever happens
                    self.log(f"warning: no diagnostics in the summary ({e})", err=True)
            if bound:
                diag["dp_darcy_bound_clean"] = bound["dp_bound_clean"]
                diag["dp_deposit_darcy_bound"] = bound["dp_deposit_bound"]
            summary = {
                "status": self.status,
                "exit_code": code,
                "message": self.message,
                "case_file": str(self.case.path),
                "command": self.argv,
                "fingerprint": cs.fingerprint(self.case),
                "t": sim.t,
                "steps": sim.fluid.n_steps,
                "dem_steps": sim.dem.timings.steps,
                "contact_retries": sim.dem.timings.contact_retries,
                "substeps": self.n_sub,
                "ranks": self.comm.size,
                "wall_time_s": time.perf_counter() - t_wall0,
                "dofs": sim.fluid.num_dofs,
                "memory_mb": memory,
                "final": final,
                "diagnostics": diag,
                "versions": versions(),
                "case": self.case.to_dict(),
            }
            _atomic_write(self.out / "summary.json", json.dumps(summary, indent=1, default=str))
            try:  # a report, not a result: never let it fail the run
                for line in summary_lines(summary, self.out):
                    self.log(line)
            except Exception as e:
                self.log(f"warning: no summary report ({e})", err=True)
        self.comm.barrier()


def summary_lines(summary: dict, out: Path) -> list[str]:
    """The end-of-run report: pressure drops, the deposit, wall time, and the outputs."""
    d, f = summary.get("diagnostics", {}), summary.get("final", {})
    m = d.get("means", {})
    w = d.get("mean_window_s", 0.0)
    lines = [f"summary (means over the last {w:.3g} s of {summary['t']:.4g} s):"]

    def fmt(v, scale=1.0, unit="", digits=4):
        return "-" if v is None else f"{v * scale:.{digits}g}{unit}"

    if "dp_filter" in m:
        txt = f"  pressure drop, filter + deposit  {fmt(m['dp_filter'], unit=' Pa')}"
        if "dp_filter_clean" in d:
            txt += f" (clean filter {fmt(d['dp_filter_clean'], unit=' Pa')}"
            if "dp_darcy" in d:
                txt += f", Darcy {fmt(d['dp_darcy'], unit=' Pa')}"
            if d.get("dp_deposit") is not None:
                txt += f"; the deposit's share {fmt(d['dp_deposit'], unit=' Pa')}"
                if d["dp_filter_clean"]:
                    txt += f", {d['dp_deposit'] / d['dp_filter_clean']:+.2%}"
            txt += ")"
        lines.append(txt)
    if d.get("dp_deposit_darcy_bound") is not None:
        b = d["dp_deposit_darcy_bound"]
        ratio = (
            f" (the share is {d['dp_deposit'] / b:.2f} of it)"
            if d.get("dp_deposit") and b > 0
            else ""
        )
        lines.append(
            f"  the deposit's Darcy bound        {fmt(b, unit=' Pa')}{ratio}: its "
            "resistance in strips of uniform flux"
        )
    if "dp_inlet_outlet" in m:
        lines.append(f"  pressure drop, inlet - outlet    {fmt(m['dp_inlet_outlet'], unit=' Pa')}")
    if "deposited" in f:
        lines.append(
            f"  deposit (at the end)             {f.get('deposited')} of {f.get('particles')} "
            f"particles deposited, x spread {fmt(f.get('deposit_x'), 1e3, ' mm', 3)}, "
            f"y spread {fmt(f.get('deposit_y'), 1e3, ' mm', 3)}, porosity "
            f"{fmt(f.get('deposit_porosity'), digits=3)} (3D equivalent "
            f"{fmt(f.get('deposit_porosity_3d'), digits=3)})"
        )
    wall, t = summary["wall_time_s"], summary["t"]
    per = f", {wall / t:.4g} s per simulated second" if t > 0 else ""
    lines.append(
        f"  wall time                        {wall:.4g} s on {summary['ranks']} rank(s){per}"
    )
    mem = summary.get("memory_mb")
    if mem:
        lines.append(
            f"  memory (largest rank)            {mem['after_setup']:.0f} MB after set-up, "
            f"{mem['end']:.0f} MB at the end, {mem['peak']:.0f} MB peak"
        )
    lines.append(f"outputs in {out}:")
    for name, what in (
        ("timeseries.csv", "one row per step: pressure drops, deposit, counts, speeds, timings"),
        ("timeseries.png", "its plots"),
        ("summary.json", "this summary, the case as run, versions"),
        ("fields.xdmf", "u, p, chi_s, solid_fraction over time (open in ParaView)"),
        ("particles.pvd", "the particles over time (ParaView: Glyph, sphere, scale by diameter)"),
        ("snapshot_*.png", "liquid speed, pressure, particles at the output times"),
    ):
        if any(out.glob(name)):
            lines.append(f"  {name:<16} {what}")
    return lines


def _fmt_x(x, dim, unit="m") -> str:
    return "(" + ", ".join(f"{v:.4g}" for v in np.asarray(x)[:dim]) + f") {unit}"


def _fmt_eta(s: float) -> str:
    s = int(round(s))
    if s < 60:
        return f"{s} s"
    if s < 3600:
        return f"{s // 60} min {s % 60:02d} s"
    return f"{s // 3600} h {(s % 3600) // 60:02d} min"


# ----------------------------------------------------------------------- the command
def run_command(args, on_start=None, on_step=None) -> int:
    """``fem-dem run CASE [--out DIR] [--set ...] [--resume | --overwrite]``."""
    case, problems = cs.load_checked(args.case, args.set)
    if problems:
        return EXIT_CASE
    out = Path(args.out) if args.out else Path("output") / case.name
    argv = [str(args.case)] + (["--out", str(args.out)] if args.out else [])
    if args.resume and args.overwrite:
        if MPI.COMM_WORLD.rank == 0:
            print(
                "fem-dem run: --resume continues the run in the output folder and --overwrite "
                "replaces it: give one of them",
                file=sys.stderr,
            )
        return EXIT_CASE
    argv += [f"--set {s}" for s in args.set] + (["--resume"] if args.resume else [])
    argv += ["--overwrite"] if args.overwrite else []
    run = Run(
        case,
        out,
        resume=args.resume,
        on_start=on_start,
        on_step=on_step,
        argv=argv,
        overwrite=args.overwrite,
    )
    return run.execute()
