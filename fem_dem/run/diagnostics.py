"""The filter case's diagnostics: pressure drops across sections, the deposit (which
particles, its spread and porosity) and its Darcy bound."""

from __future__ import annotations

import numpy as np
from mpi4py import MPI

from fem_dem import case as cs
from fem_dem import kernels
from fem_dem.run.errors import TOUCH


# ----------------------------------------------------------------------- diagnostics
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
# the 3D case's: the true porosity, the covered share of the filter face and the
# deposit's extent along z (across the depth)
DEPOSIT_COLUMNS_3D = (
    "deposited",
    "deposit_x",
    "deposit_y",
    "deposit_z",
    "deposit_porosity",
    "face_coverage",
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
    return closed_region(x[:, :2], r, x_face, [y_lo], [y_hi], cells_per_radius)


def closed_region(x, r, x_face: float, lo, hi, cells_per_radius: int):
    """``deposit_region`` in 2D or 3D (``x`` of shape (n, dim)): the measure (m^2 or
    m^3) of the particles closed by a ball of their mean radius, with the walls
    ``lo[k] <= x[k + 1] <= hi[k]`` and the face ``x[0] = x_face`` solid, and its
    porosity (one minus the particles' exact area or volume over it). In 3D a symmetry
    plane among the walls counts as a wall (the pores against it filled)."""
    from scipy.ndimage import distance_transform_edt

    dim = x.shape[1]
    rho = float(r.mean())
    h = float(r.min()) / cells_per_radius
    m = 3.0 * rho
    spans = [(float((x[:, 0] - r).min()) - m, x_face + m)]
    for k in range(1, dim):
        spans.append(
            (
                max(float((x[:, k] - r).min()) - m, lo[k - 1] - m),
                min(float((x[:, k] + r).max()) + m, hi[k - 1] + m),
            )
        )
    axes = [a0 + h * (np.arange(int(np.ceil((a1 - a0) / h))) + 0.5) for a0, a1 in spans]
    grid = np.meshgrid(*axes, indexing="ij", sparse=True)
    channel = grid[0] <= x_face
    for k in range(1, dim):
        channel = channel & (grid[k] >= lo[k - 1]) & (grid[k] <= hi[k - 1])
    solid = ~channel
    for c, rr in zip(x, r, strict=True):
        box = tuple(slice(*np.searchsorted(axes[k], [c[k] - rr, c[k] + rr])) for k in range(dim))
        d2 = sum(
            (grid[k][tuple(b if j == k else slice(None) for j, b in enumerate(box))] - c[k]) ** 2
            for k in range(dim)
        )
        solid[box] |= d2 <= rr * rr
    dilated = distance_transform_edt(~solid) * h <= rho
    closed = distance_transform_edt(dilated) * h > rho
    measure = float((closed & channel).sum()) * h**dim
    del solid, dilated, closed, channel
    release_freed_memory()  # the 3D raster's ~1 GB, kept by the C heap otherwise
    particles = np.pi * float((r**2).sum()) if dim == 2 else 4.0 / 3.0 * np.pi * float((r**3).sum())
    return measure, 1.0 - particles / measure


def release_freed_memory() -> None:
    """Hand the memory freed by large temporaries back to the system (glibc's
    ``malloc_trim``; elsewhere nothing): the distance transforms of a 3D raster free
    about 1 GB that the C heap otherwise keeps for the rest of the run."""
    import ctypes

    trim = getattr(ctypes.CDLL(None), "malloc_trim", None)  # the process's own C library
    if trim is not None:
        trim(0)


def face_coverage(x, r, lo, hi, pixels_per_radius: int = 16) -> float:
    """The share of the filter face (``lo <= (y, z) <= hi``) the deposit's shadow
    along x covers: each particle's disk of radius ``r`` about its ``(y, z)``, on a
    raster of ``pixels_per_radius`` pixels per smallest radius."""
    h = float(r.min()) / pixels_per_radius
    gy = lo[0] + h * (np.arange(int(np.ceil((hi[0] - lo[0]) / h))) + 0.5)
    gz = lo[1] + h * (np.arange(int(np.ceil((hi[1] - lo[1]) / h))) + 0.5)
    Y, Z = np.meshgrid(gy, gz, indexing="ij", sparse=True)
    covered = np.zeros((len(gy), len(gz)), dtype=bool)
    for (cy, cz), rr in zip(x[:, 1:3], r, strict=True):
        i = slice(*np.searchsorted(gy, [cy - rr, cy + rr]))
        j = slice(*np.searchsorted(gz, [cz - rr, cz + rr]))
        covered[i, j] |= (Y[i] - cy) ** 2 + (Z[:, j] - cz) ** 2 <= rr * rr
    return float(covered.mean())


def deposit_metrics(case: cs.Case, dem, porosity: bool = True) -> dict:
    """The deposit's count and shape (docs/method.md 7).

    ``deposit_x``: from the filter face to the farthest deposited particle surface
    upstream (m); ``deposit_y``: the deposit's extent across the channel (the highest
    surface minus the lowest, along y); in 2D, when ``porosity``, the
    ``deposit_porosity`` in the region the deposit occupies (``deposit_region``) and
    ``deposit_porosity_3d``, its 3D equivalent (Hoomans et al., drag.void_fraction_3d);
    in 3D ``deposit_z`` (its extent along z, across the depth), the true
    ``deposit_porosity`` (``closed_region`` of the spheres, 6 voxels per radius, on
    ``porosity`` rows) and the ``face_coverage`` (``face_coverage``, on those rows too).
    Blank ("") where there is no deposit (or no porosity asked for)."""
    s = dem.state
    dep = deposited(case, dem)
    out = dict.fromkeys(DEPOSIT_COLUMNS if s.dim == 2 else DEPOSIT_COLUMNS_3D, "")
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
    if s.dim == 3:
        info = cs.mesh_info(case)
        lo, hi = [float(v) for v in info.lo[1:]], [float(v) for v in info.hi[1:]]
        out["deposit_z"] = float((x[:, 2] + r).max() - (x[:, 2] - r).min())
        if porosity:  # rasters: on output rows only
            out["face_coverage"] = face_coverage(x, r, lo, hi)
            out["deposit_porosity"] = closed_region(x, r, case.filter.x, lo, hi, 6)[1]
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
    num = fem.assemble_vector(kernels.form(expr * v * ufl.dx)).array
    vol = fem.assemble_vector(kernels.form(v * ufl.dx)).array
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
    alpha = fluid.alpha
    if alpha is not None:
        # VANS: on the interstitial velocity u = q / alpha and against alpha grad p
        # (model A; grad p in model B), so on the flux q divided by alpha^2 (alpha); the
        # filter's law holds on q already (VANSSolver)
        w = _cell_means(fluid, 1.0 / alpha**2 if fluid.model == "A" else 1.0 / alpha, n)
        sig_p, sig_x = sig_p * w, sig_x * w
    elif fluid.exchange is not None and fluid.pressure_fraction is not None:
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


# ----------------------------------------------------------------------- the plug-in
class FilterDiagnostics:
    """The filter case's diagnostics as a plug-in of the generic run (``Run`` calls
    ``sections``, ``columns``, ``values`` and ``summary`` of each plug-in it has): the
    pressure drop across filter and deposit, the deposit (count, spread, porosity) in
    every row, and at the end the deposit's Darcy bound."""

    def __init__(self, case: cs.Case):
        self.case = case

    def sections(self, fluid, lo, hi) -> dict:
        """Pressure drops: name -> (upstream, downstream) ``SectionProbe``."""
        from fem_dem.fluid.probes import SectionProbe

        f = self.case.filter
        return {
            "dp_filter": (
                SectionProbe(fluid.mesh, f.x - f.probe_distance, lo, hi),
                SectionProbe(fluid.mesh, f.x + f.thickness + cs.behind(f), lo, hi),
            )
        }

    def columns(self) -> list:
        """The time series' columns of the deposit (2D: with the 3D equivalent of its
        porosity; 3D: its extent across the depth and the face's covered share)."""
        return list(DEPOSIT_COLUMNS if self.case.dim == 2 else DEPOSIT_COLUMNS_3D)

    def values(self, sim, output: bool) -> dict:
        """This step's deposit (its porosity, a raster computation, on ``output`` steps)."""
        dm = deposit_metrics(self.case, sim.dem, porosity=output)
        return {k: dm[k] for k in self.columns() if k in dm}

    def summary(self, sim) -> dict:
        """The summary's diagnostics at the end: the clean filter's and the deposit's
        Darcy bounds, none where ``darcy_column_bound`` has none (a parabolic inflow
        ...). Collective."""
        bound = darcy_column_bound(sim.fluid, self.case)
        if not bound:
            return {}
        return {
            "dp_darcy_bound_clean": bound["dp_bound_clean"],
            "dp_deposit_darcy_bound": bound["dp_deposit_bound"],
        }


def diagnostics_of(case: cs.Case) -> list:
    """The diagnostics plug-ins a case's run carries."""
    return [FilterDiagnostics(case)] if case.filter.enabled else []
