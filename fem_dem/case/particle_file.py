"""The particle CSV of ``[particles] kind = "file"``: read by its header."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fem_dem.case.files import file_problem
from fem_dem.case.schema import Case

PARTICLE_COLUMNS = {
    "x": "x",
    "y": "y",
    "z": "z",
    "diameter": "d",
    "d": "d",
    "radius": "r",
    "r": "r",
}
_PARTICLE_FILE_CACHE: dict = {}


def particle_header(dim: int) -> str:
    """The header line a particle file of a ``dim``-D case starts with."""
    return "x,y,diameter" if dim == 2 else "x,y,z,diameter"


def read_particle_file(case: Case) -> tuple[np.ndarray, str | None]:
    """Rows (x, y[, z], diameter) of ``particles.file``; an error message or None.

    The file is a CSV whose first line (after blank lines and # comments) is a header
    naming the columns, in any order: x, y (and z in 3D), and diameter (or d) or radius
    (or r). Other or missing columns, a file without a header, and non-finite values
    or sizes <= 0 are refused with the line to fix."""
    rows, _, err = particle_file_rows(case)
    return rows, err


def particle_file_rows(case: Case) -> tuple[np.ndarray, np.ndarray, str | None]:
    """``read_particle_file`` and each row's line number in the file (from 1)."""
    dim = case.dim
    none = np.zeros((0, dim + 1)), np.zeros(0, int)
    p = case.particles
    if not p.file:
        return (
            *none,
            f"particles.kind = 'file' needs particles.file = \"particles.csv\", a CSV "
            f"with the header {particle_header(dim)}",
        )
    path = case.resolve(p.file)
    err = file_problem(path, "particle file", "fix particles.file (relative to the case file)")
    if err is not None:
        return *none, err
    st = path.stat()
    key = (str(path.resolve()), st.st_mtime_ns, st.st_size, dim)
    if key not in _PARTICLE_FILE_CACHE:
        _PARTICLE_FILE_CACHE.clear()  # one file at a time (a case has one)
        _PARTICLE_FILE_CACHE[key] = _parse_particle_file(path, dim)
    rows, lines, err = _PARTICLE_FILE_CACHE[key]
    return rows.copy(), lines, err


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _parse_particle_file(path: Path, dim: int) -> tuple[np.ndarray, np.ndarray, str | None]:
    none = np.zeros((0, dim + 1)), np.zeros(0, int)
    header = particle_header(dim)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as e:
        return *none, f"cannot read {str(path)!r} as a text (CSV) file ({e})"
    lines = [
        (i + 1, ln)
        for i, ln in enumerate(text.splitlines())
        if ln.strip() and not ln.lstrip().startswith("#")
    ]
    if not lines:
        return *none, (
            f"{str(path)!r} is empty: give the header line {header} and then one particle "
            "per line"
        )
    hno, htext = lines[0]
    names = [c.strip().strip("\"'").strip().lower() for c in htext.split(",")]
    if all(_is_number(c) for c in names):
        return *none, (
            f"{str(path)!r} has no header line (line {hno} is numbers: "
            f"{htext.strip()[:60]!r}): add the line {header} (the columns' names, in "
            "their order; radius instead of diameter if they are radii) as its first line"
        )
    unknown = [c for c in names if c not in PARTICLE_COLUMNS]
    if unknown:
        return *none, (
            f"{str(path)!r}, line {hno} (the header): unknown column(s) "
            f"{', '.join(repr(c) for c in unknown)}; the columns are x, y"
            f"{', z' if dim == 3 else ''} and diameter (or d) or radius (or r): rename "
            f"them (e.g. {header}) or remove those columns"
        )
    canon = [PARTICLE_COLUMNS[c] for c in names]
    twice = sorted({c for c in canon if canon.count(c) > 1})
    size = [c for c in ("d", "r") if c in canon]
    need = ["x", "y", "z"][:dim]
    missing = [c for c in need if c not in canon]
    fix = f"the header must name x, y{', z' if dim == 3 else ''} and diameter (e.g. {header})"
    bad = None
    if twice:
        bad = f"column(s) {', '.join(twice)} given more than once"
    elif dim == 2 and "z" in canon:
        bad = "has a z column but the mesh is 2D"
    elif missing:
        bad = f"has no {', '.join(missing)} column (the mesh is {dim}D)"
    elif len(size) != 1:
        bad = "gives both a diameter and a radius" if size else "has no diameter column"
    if bad:
        return *none, f"{str(path)!r}, line {hno} (the header {htext.strip()!r}): {bad}; {fix}"
    body = lines[1:]
    if not body:
        return *none, (
            f"{str(path)!r} has the header but no particles: add one line per particle "
            f"({header}), or set particles.kind = 'none'"
        )
    nos = np.array([no for no, _ in body], dtype=int)
    try:
        a = np.loadtxt([ln for _, ln in body], delimiter=",", ndmin=2, dtype=float)
        if a.shape[1] != len(names):
            raise ValueError
    except ValueError:  # find the line
        for no, ln in body:
            parts = ln.split(",")
            if len(parts) != len(names):
                return *none, (
                    f"{str(path)!r}, line {no}: {len(parts)} values but the header "
                    f"names {len(names)} columns ({htext.strip()}): fix the line"
                )
            if not all(_is_number(v) for v in parts):
                return *none, (
                    f"{str(path)!r}, line {no}: not a number in {ln.strip()[:60]!r}: "
                    "write plain numbers (e.g. 0.0125 or 1.25e-2), separated by commas"
                )
        return *none, f"cannot read {str(path)!r} as a CSV of numbers"
    col = {c: a[:, canon.index(c)] for c in canon}
    dd = col["d"] if "d" in col else 2.0 * col["r"]
    rows = np.column_stack([col[c] for c in need] + [dd])
    finite = np.isfinite(rows).all(axis=1)
    if not finite.all():
        k = int(np.flatnonzero(~finite)[0])
        return *none, (
            f"{str(path)!r}, line {nos[k]}: a value is not finite "
            f"({rows[k].tolist()}): give finite numbers"
        )
    if np.any(dd <= 0):
        k = int(np.flatnonzero(dd <= 0)[0])
        what = "diameter" if "d" in col else "radius"
        return *none, (
            f"{str(path)!r}, line {nos[k]}: the {what} is {a[k, canon.index(what[0])]:g}; "
            "sizes must be > 0 (m)"
        )
    return rows, nos, None
