"""The case-key reference page (``docs/case-reference.md``), generated from the case
schema in ``fem_dem.case``: every section, key, default, unit, allowed values and meaning.

    python3 -m fem_dem.case_reference            # print the page
    python3 -m fem_dem.case_reference --write    # write docs/case-reference.md

``tests/test_docs.py`` fails when the page in the repository is not the generated one.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

from fem_dem import case as cs

__all__ = ["markdown", "PAGE"]

PAGE = Path(__file__).resolve().parents[1] / "docs" / "case-reference.md"

_KINDS = {
    "float": "number",
    "int": "integer",
    "bool": "true / false",
    "str": "string",
    "vec": "numbers, one per axis",
    "ivec": "integers, one per axis",
    "vel": '"fluid" or numbers, one per axis',
    "strs": "list of names",
}


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, float):
        return f"{v:g}"
    return str(v)


def _rules(meta: dict) -> str:
    out = []
    if "choices" in meta:
        out.append(" / ".join(_value(c) for c in meta["choices"]))
    for rule, sign in (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<=")):
        if rule in meta:
            out.append(f"{sign} {_value(meta[rule])}")
    if "applies" in meta:
        out.append("for " + ", ".join(map(str, meta["applies"])))
    return "; ".join(out)


def _table(obj) -> list[str]:
    rows = [
        "| key | default | unit | values | meaning |",
        "|---|---|---|---|---|",
    ]
    for f in dataclasses.fields(obj):
        meta = dict(f.metadata)
        if "doc" not in meta:
            continue
        default = getattr(obj, f.name)
        values = _rules(meta) or _KINDS.get(meta.get("kind", ""), "")
        doc = meta["doc"].replace("|", "\\|")
        rows.append(
            f"| `{f.name}` | `{_value(default)}` | {meta.get('unit', '')} | {values} | {doc} |"
        )
    return rows


def markdown() -> str:
    """The whole reference page."""
    case = cs.default_case()
    out = [
        "# Case-file reference",
        "",
        "Generated from the schema in `fem_dem/case/schema.py` by "
        "`python3 -m fem_dem.case_reference --write` (`make docs`); do not edit by hand. "
        "`fem-dem defaults` prints the same keys as a complete, commented case file. "
        "Units SI; a key marked *for ...* applies only to those kinds.",
        "",
    ]
    for name, cls in cs.SECTIONS.items():
        out.append(f"## `[{name}]`")
        out.append("")
        if name == "boundary":
            bc = cs.BoundaryCondition()
            out += [
                "One condition per boundary tag of the mesh, `tag = { type = ..., ... }` "
                "(built-in meshes: `inlet` at x = min, `outlet` at x = max, `wall` "
                "elsewhere; a gmsh file: its physical group names). The default: "
                + ", ".join(
                    f"`{t} = {{ type = {_value(b.type)} }}`" for t, b in case.boundary.items()
                )
                + ". The keys of a condition:",
                "",
                *_table(bc),
                "",
            ]
            continue
        doc = " ".join((cls.__doc__ or "").split())
        if doc:
            out += [doc, ""]
        sec = getattr(case, name)
        out += _table(sec)
        out.append("")
        if name == "contacts":
            mats = sec.material
            out += [
                "### `[[contacts.material]]`",
                "",
                f"One table per material (the default case has {len(mats)}; particles and "
                "injections name one by its index):",
                "",
                *_table(mats[0]),
                "",
            ]
    return "\n".join(out).rstrip("\n") + "\n"


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    text = markdown()
    if "--write" in argv:
        PAGE.write_text(text)
        print(f"wrote {PAGE}")
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
