"""A case as TOML text (``case_to_toml``; ``fem-dem defaults`` with every key explained)."""

from __future__ import annotations

import dataclasses

from fem_dem.case.loading import toml_repr
from fem_dem.case.schema import SECTIONS, Case, MaterialSection, bc_dict, key_applies

# ------------------------------------------------------------------------ writing
_SECTION_DOCS = {
    "boundary": "Boundary conditions, one per boundary tag of the mesh (built-in meshes: "
    "inlet at x = min, outlet at x = max, wall elsewhere; a gmsh file: its physical "
    "group names). Types: inlet (velocity m/s along +x, profile uniform|parabolic, "
    "ramp_time s, exact_flow_rate), wall (no slip; also a wall for the particles on "
    "built-in meshes), outlet (traction free; particles leave through it), symmetry "
    "(free slip, axis-aligned).",
}


def case_to_toml(case: Case, comments: bool = False) -> str:
    """The case as TOML text. ``comments``: every key's meaning and unit above it, and the
    keys that do not apply to the chosen kinds as comments (``fem-dem defaults``)."""
    lines = []
    if comments:
        lines += [
            "# fem-dem case file: every key with its default and meaning.",
            "# Check it with `fem-dem check CASE`, run it with `fem-dem run CASE`.",
            "# Units SI. Keys marked (for ...) apply only to that kind.",
            "",
        ]
    for name, cls in SECTIONS.items():
        sec = getattr(case, name)
        if comments:
            doc = _SECTION_DOCS.get(name) or (cls.__doc__ or "").strip()
            lines += _wrap(doc)
        lines.append(f"[{name}]")
        if name == "boundary":
            for tag, bc in sec.items():
                lines.append(f"{tag} = {toml_repr(bc_dict(bc))}")
            lines.append("")
            continue
        for f in dataclasses.fields(sec):
            if name == "contacts" and f.name == "material":
                continue
            value = getattr(sec, f.name)
            if name == "particles" and f.name == "gravity":
                value = [float(x) for x in case.gravity[: case.dim]]
            applies = key_applies(sec, f.name)
            if not applies and not comments:
                continue
            if comments:
                unit = f" ({f.metadata['unit']})" if f.metadata.get("unit") else ""
                only = ""
                if not applies:
                    only = f" (for {', '.join(f.metadata['applies'])})"
                lines += _wrap(f"{f.metadata['doc']}{unit}{only}")
            lines.append(("" if applies else "# ") + f"{f.name} = {toml_repr(value)}")
        if name == "contacts":
            for mat in sec.material:
                lines.append("")
                if comments:
                    lines += _wrap((MaterialSection.__doc__ or "").strip())
                lines.append("[[contacts.material]]")
                for f in dataclasses.fields(mat):
                    if comments:
                        unit = f" ({f.metadata['unit']})" if f.metadata.get("unit") else ""
                        lines += _wrap(f"{f.metadata['doc']}{unit}")
                    lines.append(f"{f.name} = {toml_repr(getattr(mat, f.name))}")
        lines.append("")
    return "\n".join(lines)


def _wrap(text: str, width: int = 88) -> list[str]:
    import textwrap

    return ["# " + ln for ln in textwrap.wrap(text, width - 2)]
