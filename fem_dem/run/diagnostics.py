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


def darcy_column_bound(fluid, case: cs.Case, columns: int = 80) -> dict:
    """An upper bound on the Darcy part of the pressure drop between the filter's two
    sections, from the resistance field as it stands: ``sigma = chi^eta mu/K + mu/K_f +
    beta`` (the Brinkman penalty, the filter's Darcy term, the unresolved particles' drag
    coefficient; on the superficial flux: in VANS the particles' terms times the cell
    mean of ``1/alpha^2``, model A, or ``1/alpha``, model B; with the averaged sink the
    drag times that of ``1/(1 - phi)``), the channel between the sections cut into
    ``columns`` strips along x, each carrying a uniform flux ``U_j`` along x, with a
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

    In 2D the strips are horizontal (cut along y). In 3D they are slabs through the
    whole channel, cut once along y (horizontal slabs over the depth) and once along z
    (vertical slabs over the height); each is a bound, and the lower is returned. Each
    cell's share of a strip is exact (``_measure_below``).

    Returns ``{"dp_bound", "dp_bound_clean", "dp_deposit_bound"}`` (Pa), the same on
    every rank; {} on other cells than affine triangles or tetrahedra, without a filter
    or without one uniform inlet, or if a rank failed to compute its part. Collective."""
    from dolfinx.mesh import CellType

    f = case.filter
    msh = fluid.mesh
    inlets = [b for b in case.boundary.values() if b.type == "inlet"]
    if not f.enabled or len(inlets) != 1 or inlets[0].profile != "uniform":
        return {}
    simplex = {2: CellType.triangle, 3: CellType.tetrahedron}.get(msh.geometry.dim)
    if msh.topology.cell_type != simplex or msh.geometry.cmap.degree != 1:
        return {}
    axes = (1,) if msh.geometry.dim == 2 else (1, 2)
    try:
        loc, edges = _strip_resistances(fluid, case, columns, axes)
        ok = bool(np.all(np.isfinite(loc)))
    except Exception:  # every rank learns it below: no rank is left in the Allreduce
        loc, edges, ok = np.zeros((len(axes), 2, columns)), None, False
    if not fluid.comm.allreduce(ok, op=MPI.LAND):
        return {}
    tot = np.empty_like(loc)
    fluid.comm.Allreduce(loc, tot, op=MPI.SUM)
    U = float(inlets[0].velocity)
    info = cs.mesh_info(case)
    width = [float(info.hi[a] - info.lo[a]) for a in axes]
    best = None
    for a, e in enumerate(edges):
        dy = np.diff(e)
        H = float(e[-1] - e[0])
        # in 3D a slab's cross-section is dy times the channel's other transverse width
        w = float(np.prod(width)) / H
        out = {}
        for key, s_int in (("dp_bound", tot[a, 0]), ("dp_bound_clean", tot[a, 1])):
            r = s_int / (dy * w)  # the strip's mean of int sigma dx (Pa s / m)
            # a strip without resistance carries the flow at no cost: the bound is 0
            out[key] = float(U * H / np.sum(dy / r)) if np.all(r > 0) else 0.0
        if best is None or out["dp_bound"] < best["dp_bound"]:
            best = out
    best["dp_deposit_bound"] = best["dp_bound"] - best["dp_bound_clean"]
    return best


def _measure_below(h: np.ndarray, c: float) -> np.ndarray:
    """The fraction of each simplex (triangle or tetrahedron; its vertices' heights
    ``h`` (n, 3 or 4), sorted along each row) below the plane (line) height = c, exact:
    the fraction is affine-invariant, so it is that of the reference simplex with the
    same vertex heights, cut into simplices whose volumes are products of the edge
    fractions (no division by a difference of heights that can vanish)."""
    n, nv = h.shape
    k = (h <= c).sum(axis=1)  # the vertices below
    out = np.where(k == nv, 1.0, 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        # one vertex below: the simplex at it, scaled along its edges
        t = (c - h[:, :1]) / (h[:, 1:] - h[:, :1])
        out = np.where(k == 1, np.prod(t, axis=1), out)
        # one vertex above: all but the simplex at it
        u = (h[:, -1:] - c) / (h[:, -1:] - h[:, :-1])
        out = np.where(k == nv - 1, 1.0 - np.prod(u, axis=1), out)
        if nv == 4:  # two below, two above: a prism, three tetrahedra
            out = np.where(k == 2, _prism_fraction(h, c), out)
    return out


def _prism_fraction(h: np.ndarray, c: float) -> np.ndarray:
    """The reference tetrahedron's fraction below height c with vertices 0 and 1 below,
    2 and 3 above (``_measure_below``): the prism with the triangles (v0, p02, p03) and
    (v1, p12, p13) (p_ij where the edge ij crosses the plane) as three tetrahedra."""
    v = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])

    def cut(i, j):  # (n, 3): where edge ij crosses height c
        s = np.clip((c - h[:, i]) / (h[:, j] - h[:, i]), 0.0, 1.0)
        return v[i] + s[:, None] * (v[j] - v[i])

    a, b, cc = np.broadcast_to(v[0], (len(h), 3)), cut(0, 2), cut(0, 3)
    a1, b1, c1 = np.broadcast_to(v[1], (len(h), 3)), cut(1, 2), cut(1, 3)

    def vol6(p, q, r, s):  # six times the tetrahedron's volume
        return np.abs(np.einsum("ij,ij->i", q - p, np.cross(r - p, s - p)))

    # the reference tetrahedron's volume is 1/6: the fraction is the sum of 6 V
    return vol6(a, b, cc, a1) + vol6(b, cc, a1, b1) + vol6(cc, a1, b1, c1)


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


def _strip_resistances(fluid, case: cs.Case, columns: int, axes=(1,)):
    """Each strip's ``int sigma dx`` summed over this rank's cells between the two
    sections (with and without the particles' terms), for strips cut along each of
    ``axes``: (len(axes), 2, columns), and each cut's strip edges."""
    from dolfinx.mesh import entities_to_geometry

    f = case.filter
    msh = fluid.mesh
    info = cs.mesh_info(case)
    x0, x1 = f.x - f.probe_distance, f.x + f.thickness + cs.behind(f)
    tdim = msh.topology.dim
    n = msh.topology.index_map(tdim).size_local
    g = entities_to_geometry(msh, tdim, np.arange(n, dtype=np.int32))
    pts = msh.geometry.x[g][:, :, :tdim]  # (n, tdim + 1, tdim): affine simplices
    size = np.abs(np.linalg.det(pts[:, 1:] - pts[:, :1])) / (2.0 if tdim == 2 else 6.0)
    xm = pts[:, :, 0].mean(axis=1)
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
    loc, all_edges = [], []
    for ax in axes:
        edges = np.linspace(float(info.lo[ax]), float(info.hi[ax]), columns + 1)
        hs = np.sort(pts[between][:, :, ax], axis=1)
        s_b = size[between]
        below = np.array([_measure_below(hs, c) * s_b for c in edges])  # (columns + 1, cells)
        strip = np.diff(below, axis=0)  # each cell's area (volume) in each strip
        loc.append([strip @ sig[between], strip @ sig_f[between]])
        all_edges.append(edges)
    return np.array(loc), all_edges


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


def diagnostics_of(case: cs.Case, names: dict | None = None) -> list:
    """The diagnostics plug-ins a case's run carries (``names``: the boundary names'
    facet tags, for the heat's outflow)."""
    out = [FilterDiagnostics(case)] if case.filter.enabled else []
    if case.heat.enabled:
        from fem_dem.run.heat_report import HeatDiagnostics

        outlet = [t for t, bc in case.boundary.items() if bc.type == "outlet"]
        tag = (names or {}).get(outlet[0]) if outlet else None
        out.append(HeatDiagnostics(case, tag))
    return out
