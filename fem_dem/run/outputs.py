"""A run's outputs: particles (VTP/PVD), the fields' XDMF collection, snapshots, plots,
the time series' summary, versions, memory."""

from __future__ import annotations

import math
import os
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from fem_dem import case as cs
from fem_dem import kernels


# ----------------------------------------------------------------------- writers
def write_vtp(path: Path, state, extra: dict | None = None) -> None:
    """The particles as VTK PolyData (ASCII), written to a temporary file and renamed;
    ``extra``: more per-particle scalars by name (the temperature)."""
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
        + "".join(arr(k, v) for k, v in (extra or {}).items())
        + "</PointData>\n<Points>\n"
        + arr("Points", state.x, comps=3)
        + "</Points>\n<Verts>\n"
        + arr("connectivity", np.arange(n), "Int64")
        + arr("offsets", np.arange(1, n + 1), "Int64")
        + "</Verts>\n</Piece>\n</PolyData>\n</VTKFile>\n"
    )
    atomic_write(path, txt)


def atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def write_pvd(path: Path, entries: list) -> None:
    """A ParaView collection of (t, relative file) entries."""
    rows = "".join(
        f'    <DataSet timestep="{t!r}" group="" part="0" file="{f}"/>\n' for t, f in entries
    )
    atomic_write(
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
    atomic_write(out / "fields.xdmf", '<?xml version="1.0"?>\n' + ET.tostring(root, "unicode"))


def snapshot(sim, path: Path, comm, face_x: float | None = None) -> None:
    """Liquid speed, pressure, and the solid fraction with the particles (disks in 2D),
    in three panels, off-screen (pyvista); in 3D the mid-depth slice and the filter
    face at ``face_x`` (``_snapshot_3d``). Collective: every rank sends its owned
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
        f.interpolate(kernels.expression(expr, DG0.element.interpolation_points()))
        vals.append(f.x.array[:n].copy())
    vals.append(fl.solid_fraction.x.array[:n].copy())
    heat = getattr(sim, "heat", None)
    if heat is not None:  # the liquid's temperature, cell means
        vals.append(heat.liquid.cell_means())
    topo, types, geo = plot.vtk_mesh(msh, tdim, np.arange(n, dtype=np.int32))
    parts = comm.gather((topo, types, geo, vals), root=0)
    if comm.rank != 0:
        return
    import pyvista

    grids = []
    names = ("speed", "pressure", "solid_fraction") + (("temperature",) if heat else ())
    for topo, types, geo, v in parts:
        g = pyvista.UnstructuredGrid(topo, types, geo)
        for name, a in zip(names, v, strict=True):
            g.cell_data[name] = a
        grids.append(g)
    grid = grids[0].merge(grids[1:]) if len(grids) > 1 else grids[0]
    s = sim.dem.state
    if tdim == 3:
        _snapshot_3d(sim, grid, s, path, face_x)
        return
    lo, hi = grid.bounds[0::2], grid.bounds[1::2]
    aspect = (hi[1] - lo[1]) / max(hi[0] - lo[0], 1e-300)
    w = 1000
    # panels a little flatter than the domain: it fills 80 % of the width, the bar the right
    hpanel = int(min(max(w * aspect * 0.8, 120), 600))
    panels = [
        ("speed", "viridis", None, "liquid speed (m/s)"),
        ("pressure", "coolwarm", None, "pressure (Pa)"),
        ("solid_fraction", "Blues", (0, 1), "solid fraction"),
    ]
    Tp = None
    if heat is not None:  # the liquid's and the particles' temperatures, each its scale
        Tp = heat.particles.temperatures(s)
        T = grid.cell_data["temperature"]
        clim = (T.min(), T.max()) if T.max() > T.min() else (T.min() - 0.5, T.min() + 0.5)
        tp_lim = (Tp.min(), Tp.max()) if s.n else (0.0, 1.0)
        tp_lim = tp_lim if tp_lim[1] > tp_lim[0] else (tp_lim[0] - 0.5, tp_lim[0] + 0.5)
        panels.append(("temperature", "coolwarm", clim, "liquid T (K)"))
    pl = pyvista.Plotter(
        off_screen=True, shape=(len(panels), 1), window_size=(w, len(panels) * hpanel)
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
                title=title,
                vertical=True,
                position_x=0.91,
                width=0.06,
                height=0.8,
                **({"fmt": "%.2f"} if name == "temperature" else {}),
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
            if name == "temperature":  # each disk in its own temperature, its own bar
                discs.cell_data["particle T (K)"] = np.repeat(Tp, discs.n_cells // s.n)
                pl.add_mesh(
                    discs,
                    scalars="particle T (K)",
                    cmap="viridis",
                    clim=tp_lim,
                    scalar_bar_args=dict(
                        vertical=True, position_x=0.01, width=0.06, height=0.8, fmt="%.2f"
                    ),
                )
            else:
                pl.add_mesh(discs, color="orange" if k == 2 else "white")
        pl.view_xy()
        pl.camera.tight(padding=0.02, adjust_render_window=False)
        if k == 0:
            pl.add_text(f"t = {sim.t:.3f} s, N = {s.n}", font_size=10)
    pl.screenshot(str(path))
    pl.close()


def _snapshot_3d(sim, grid, s, path: Path, face_x: float | None) -> None:
    """The 3D snapshot (rank 0): the liquid speed and the pressure on the mid-depth
    slice, the beads as spheres coloured by their speed over the first, and the filter
    face (``x = face_x``; without a filter the mid-length section) seen from upstream,
    the beads within 50 mm of it coloured by their distance (where the deposit covers
    it)."""
    import pyvista

    lo, hi = np.array(grid.bounds[0::2]), np.array(grid.bounds[1::2])
    mid = 0.5 * (lo + hi)
    cut = grid.slice(normal="z", origin=(mid[0], mid[1], mid[2]))
    beads = None
    if s.n:
        cloud = pyvista.PolyData(np.asarray(s.x[:, :3], dtype=float))
        cloud["speed"] = np.linalg.norm(s.v, axis=1)
        cloud["diameter"] = 2.0 * s.r
        sphere = pyvista.Sphere(radius=0.5, theta_resolution=10, phi_resolution=10)
        beads = cloud.glyph(geom=sphere, scale="diameter", orient=False)
    w = 1000
    aspect = (hi[1] - lo[1]) / max(hi[0] - lo[0], 1e-300)
    hpanel = int(min(max(w * aspect * 0.8, 160), 600))
    pl = pyvista.Plotter(off_screen=True, shape=(3, 1), window_size=(w, 3 * hpanel))
    bar = dict(vertical=True, position_x=0.91, width=0.06, height=0.8)
    pl.subplot(0, 0)
    pl.add_mesh(
        cut, scalars="speed", cmap="viridis", scalar_bar_args=dict(bar, title="liquid speed (m/s)")
    )
    if beads is not None:
        pl.add_mesh(
            beads,
            scalars="speed",
            cmap="plasma",
            scalar_bar_args=dict(bar, title="bead speed (m/s)", position_x=0.02),
        )
    pl.view_xy()
    pl.camera.tight(padding=0.02, adjust_render_window=False)
    pl.add_text(f"t = {sim.t:.3f} s, N = {s.n}; mid-depth slice", font_size=10)
    pl.subplot(1, 0)
    pl.add_mesh(
        cut.copy(),
        scalars="pressure",
        cmap="coolwarm",
        scalar_bar_args=dict(bar, title="pressure (Pa)"),
    )
    pl.view_xy()
    pl.camera.tight(padding=0.02, adjust_render_window=False)
    pl.subplot(2, 0)
    case_x = face_x if face_x is not None else mid[0]
    # just upstream of the face (a slice on the band's own facets can come out empty)
    face = grid.slice(normal="x", origin=(case_x - 1e-4, mid[1], mid[2]))
    pl.add_mesh(face, color="lightgrey")
    if beads is not None:
        near = (s.x[:, 0] > case_x - 0.05) & (s.x[:, 0] <= case_x)
        if np.any(near):
            front = pyvista.PolyData(np.asarray(s.x[near, :3], dtype=float))
            front["distance to the face (mm)"] = 1e3 * (case_x - s.x[near, 0])
            front["diameter"] = 2.0 * s.r[near]
            front = front.glyph(
                geom=pyvista.Sphere(radius=0.5, theta_resolution=10, phi_resolution=10),
                scale="diameter",
                orient=False,
            )
            pl.add_mesh(
                front,
                scalars="distance to the face (mm)",
                cmap="cividis",
                scalar_bar_args=dict(bar, title="distance to the face (mm)"),
            )
    pl.view_yz(negative=True)  # from upstream (-x), looking downstream at the face
    pl.reset_camera()  # (camera.tight loses a flat slice seen edge-on in its bounds)
    pl.camera.zoom(1.6)
    pl.add_text("the filter face from upstream", font_size=10)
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
    units = ["Pa", "count", "J (per m in 2D)", "m/s"]
    temps = [
        c for c in ("T_liquid_min", "T_liquid_max", "T_outflow", "T_particles_mean") if c in names
    ]
    if temps:  # with [heat]
        panels.append(temps)
        units.append("K")
    fig, axes = plt.subplots(len(panels), 1, figsize=(7, 9 + 2 * bool(temps)), sharex=True)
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
        max_biot = None  # with [heat]: over the whole series (a resumed run's too)
        for r in reader:
            t = num(r["t"])
            t0 = t if t0 is None else t0
            t1 = t
            if "max_biot" in r and np.isfinite(num(r["max_biot"])):
                max_biot = max(num(r["max_biot"]), max_biot or 0.0)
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
    if max_biot is not None:
        from fem_dem.run.heat_report import biot_summary

        out.update(biot_summary(max_biot))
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
            # the deposit's share: only from means after the last injection (before it,
            # the window holds the clean filter and the deposit still building up)
            t_last = inj.t_start + (inj.count - 1) / inj.rate if inj.enabled else -math.inf
            if means.get("dp_filter") is not None and t1 - window >= t_last - 1e-9 * dt:
                out["dp_deposit"] = means["dp_filter"] - clean[1]
            elif means.get("dp_filter") is not None:
                out["dp_deposit_note"] = (
                    f"no deposit share: the means' window (the last {window:g} s of "
                    f"{t1:.6g} s) reaches back into the injection (until {t_last:.6g} s); "
                    + (
                        f"set output.mean_window below {t1 - t_last:.6g} s"
                        if t1 > t_last
                        else "the run ended before the last particle was injected: run it "
                        f"past {t_last:.6g} s (time.t_end)"
                    )
                )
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
