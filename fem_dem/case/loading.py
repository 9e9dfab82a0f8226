"""Reading a case file: TOML, overrides (``--set``), conversion of each value against
the schema, and the problems of the file itself (``load``, ``from_dict``)."""

from __future__ import annotations

import dataclasses
import difflib
import json
import math
import tomllib
from pathlib import Path

from fem_dem.case.files import file_problem
from fem_dem.case.schema import (
    BC_TYPES,
    INLET_ONLY,
    SECTIONS,
    BoundaryCondition,
    Case,
    ContactsSection,
    MaterialSection,
    Problem,
    bc_dict,
    default_boundary,
    key_applies,
)


# ------------------------------------------------------------------------ loading
def _kind_name(kind: str) -> str:
    return {
        "float": "a number",
        "int": "an integer",
        "bool": "true or false",
        "str": "a string",
        "vec": "a list of numbers, one per axis",
        "ivec": "a list of integers, one per axis",
        "vel": '"fluid" or a list of numbers, one per axis',
        "strs": "a list of names (strings)",
    }[kind]


def toml_repr(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(toml_repr(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {toml_repr(x)}" for k, x in v.items()) + " }"
    return json.dumps(str(v))


def _is_num(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _convert(key: str, value, meta: dict, problems: list) -> object:
    """The value of one key, type-checked and bounds-checked (problems appended)."""
    kind = meta["kind"]
    bad = None
    if kind == "float":
        if not _is_num(value):
            bad = f"must be {_kind_name(kind)}{_unit(meta)}, got {toml_repr(value)}"
        else:
            value = float(value)
    elif kind == "int":
        if not (isinstance(value, int) and not isinstance(value, bool)):
            bad = f"must be {_kind_name(kind)}, got {toml_repr(value)}"
    elif kind == "bool":
        if not isinstance(value, bool):
            bad = f"must be true or false, got {toml_repr(value)}"
    elif kind == "str":
        if not isinstance(value, str):
            bad = f"must be a string (in quotes), got {toml_repr(value)}"
    elif kind == "strs":
        if not (isinstance(value, list) and all(isinstance(x, str) for x in value)):
            bad = f"must be {_kind_name(kind)}, got {toml_repr(value)}"
        elif "choices" in meta and any(x not in meta["choices"] for x in value):
            x = next(x for x in value if x not in meta["choices"])
            near = difflib.get_close_matches(x, list(meta["choices"]), 1)
            hint = f" (did you mean {near[0]!r}?)" if near else ""
            bad = f"names {x!r}, not one of {list(meta['choices'])}{hint}"
        elif len(set(value)) != len(value):
            bad = f"names an entry twice: {toml_repr(value)}"
    elif kind in ("vec", "ivec", "vel"):
        if kind == "vel" and isinstance(value, str):
            if value != "fluid":
                bad = f'must be "fluid" or a list of numbers, got {toml_repr(value)}'
        elif not (isinstance(value, list) and value):
            bad = f"must be {_kind_name(kind)}{_unit(meta)}, got {toml_repr(value)}"
        elif kind == "ivec" and not all(
            isinstance(x, int) and not isinstance(x, bool) for x in value
        ):
            bad = f"must be a list of integers, got {toml_repr(value)}"
        elif not all(_is_num(x) for x in value):
            bad = f"must be a list of numbers{_unit(meta)}, got {toml_repr(value)}"
        elif kind != "ivec":
            value = [float(x) for x in value]
    if bad is None and kind != "strs":
        nums = [value] if _is_num(value) else value if isinstance(value, list) else []
        if any(not math.isfinite(x) for x in nums):
            bad = f"must be finite, got {toml_repr(value)}: give a number"
    if bad is None and kind != "strs" and "choices" in meta and value not in meta["choices"]:
        near = difflib.get_close_matches(str(value), [str(c) for c in meta["choices"]], 1)
        hint = f" (did you mean {near[0]!r}?)" if near else ""
        bad = f"must be one of {list(meta['choices'])}, got {toml_repr(value)}{hint}"
    if bad is None and kind != "strs":
        nums = [value] if _is_num(value) else value if isinstance(value, list) else []
        for x in nums:
            if "gt" in meta and not x > meta["gt"]:
                bad = f"must be > {meta['gt']}{_unit(meta)}, got {toml_repr(value)}"
            elif "ge" in meta and not x >= meta["ge"]:
                bad = f"must be >= {meta['ge']}{_unit(meta)}, got {toml_repr(value)}"
            elif "lt" in meta and not x < meta["lt"]:
                bad = f"must be < {meta['lt']}{_unit(meta)}, got {toml_repr(value)}"
            elif "le" in meta and not x <= meta["le"]:
                bad = f"must be <= {meta['le']}{_unit(meta)}, got {toml_repr(value)}"
            if bad:
                break
        if kind == "ivec" and bad is None and any(x < 1 for x in value):
            bad = f"must be integers >= 1, got {toml_repr(value)}"
    if bad is not None:
        problems.append(Problem(key, f"{bad} ({meta['doc']})"))
        return None
    return value


def _unit(meta) -> str:
    return f" ({meta['unit']})" if meta.get("unit") else ""


def _unknown(key: str, valid, what: str = "key") -> Problem:
    prefix, _, name = key.rpartition(".")
    near = difflib.get_close_matches(name, list(valid), 1, 0.6)
    hint = f"did you mean '{near[0]}'? " if near else ""
    refers = (f"{prefix}.{near[0]}" if prefix else near[0]) if near else ""
    return Problem(key, f"unknown {what}; {hint}valid: {', '.join(valid)}", refers)


def _fill(cls, raw, prefix: str, problems: list, given: set, skip=()):
    """An instance of the section dataclass ``cls`` from the table ``raw``."""
    if not isinstance(raw, dict):
        problems.append(Problem(prefix, f"must be a table ([{prefix}]), got {toml_repr(raw)}"))
        return cls()
    fields = {f.name: f for f in dataclasses.fields(cls)}
    values = {}
    for k, v in raw.items():
        key = f"{prefix}.{k}"
        if k in skip:
            continue
        if k not in fields:
            problems.append(_unknown(key, list(fields)))
            continue
        got = _convert(key, v, fields[k].metadata, problems)
        if got is not None:
            values[k] = got
            given.add(key)
    return cls(**values)


def _set_override(raw: dict, text: str, problems: list) -> None:
    """Apply ``section.key=value`` (value in TOML syntax, or a bare word) to ``raw``."""
    key, eq, value = text.partition("=")
    key = key.strip()
    parts = key.split(".")
    if not eq or len(parts) < 2 or not all(parts):
        problems.append(
            Problem(
                f"--set {text}",
                "expected section.key=value, e.g. --set time.t_end=0.5 or "
                "--set boundary.inlet.velocity=0.1",
            )
        )
        return
    try:
        v = tomllib.loads(f"v = {value.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        if value.strip() and all(c.isalnum() or c in "-_./" for c in value.strip()):
            v = value.strip()  # a bare word: a string
        else:
            problems.append(
                Problem(
                    f"--set {text}",
                    f"{value.strip()!r} is not a TOML value; write numbers as 1e-3, strings "
                    'as "text", lists as [1, 2], booleans as true/false',
                )
            )
            return
    if parts[0] not in SECTIONS:
        problems.append(_unknown(parts[0], list(SECTIONS), "section (in --set)"))
        return
    d = raw
    for i, p in enumerate(parts[:-1]):
        if isinstance(d, list):
            if not (p.isdigit() and int(p) < len(d)):
                problems.append(Problem(f"--set {key}", f"no entry {p} in {'.'.join(parts[:i])}"))
                return
            d = d[int(p)]
            continue
        nxt = parts[i + 1]
        if p not in d and nxt.isdigit():  # an array of tables the file does not give:
            d[p] = [{} for _ in range(int(nxt) + 1)]  # entries of defaults up to the index
        d = d.setdefault(p, {})
        if not isinstance(d, dict | list):
            problems.append(Problem(f"--set {key}", f"{'.'.join(parts[: i + 1])} is not a table"))
            return
    if isinstance(d, list):
        problems.append(Problem(f"--set {key}", "give the entry's key after its index"))
        return
    d[parts[-1]] = v


def load(path, overrides=()) -> tuple[Case | None, list[Problem]]:
    """Read a case file (and ``section.key=value`` overrides). Returns the case (None if
    the file cannot be read at all, or sets no key) and the problems of its keys and
    values; the cross-section checks are ``check(case)``. A UTF-8 byte-order mark at its
    start is skipped."""
    path = Path(path)
    fix = "give the path of a .toml case file (`fem-dem defaults > case.toml` writes one)"
    if path.is_dir():
        tomls = sorted(q.name for q in path.glob("*.toml"))[:3]
        if tomls:
            fix = f"give one of its case files ({', '.join(tomls)}, ...)"
    err = file_problem(path, "case file", fix, from_cwd=True)
    if err is not None:
        return None, [Problem(str(path), err)]
    try:
        text = path.read_text(encoding="utf-8-sig")  # -sig: without a byte-order mark
    except (OSError, UnicodeDecodeError) as e:
        return None, [Problem(str(path), f"cannot read the case file ({e})")]
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        return None, [
            Problem(
                str(path),
                f"not valid TOML: {e}; fix the syntax there (key = value, strings in quotes, "
                "[section] headers)",
            )
        ]
    if not _count_keys(raw):
        what = "is empty" if not raw else "sets no key (only empty [section] headers)"
        return None, [
            Problem(
                str(path),
                f"the case file {what}: refused, as every key would take its default, the "
                "whole filter-clogging case of docs/method.md 7 (hours). Write your case's "
                "keys into it: start from `fem-dem defaults > case.toml` (every key "
                "explained) or a shipped case such as demos/cases/filter_small.toml",
            )
        ]
    return from_dict(raw, path, overrides)


def _count_keys(raw) -> int:
    """The keys (leaf values) of a parsed TOML table, in its tables and arrays of tables."""
    if isinstance(raw, dict):
        return sum(_count_keys(v) if isinstance(v, dict | list) else 1 for v in raw.values())
    if isinstance(raw, list) and raw and all(isinstance(v, dict) for v in raw):
        return sum(_count_keys(v) for v in raw)
    return 1


def from_dict(raw: dict, path=None, overrides=()) -> tuple[Case, list[Problem]]:
    """A case from parsed TOML (``load`` without the file)."""
    problems: list[Problem] = []
    raw = json.loads(json.dumps(raw, default=str))  # a deep copy (overrides write into it)
    if "boundary" not in raw:
        raw["boundary"] = {t: bc_dict(bc) for t, bc in default_boundary().items()}
    for text in overrides:
        _set_override(raw, text, problems)
    given: set = set()
    case = Case(path=Path(path) if path is not None else None, given=given)
    for name, value in raw.items():
        if name not in SECTIONS:
            problems.append(_unknown(name, list(SECTIONS), "section"))
            continue
        if name == "boundary":
            case.boundary = _load_boundary(value, problems, given)
        elif name == "contacts":
            sec = _fill(ContactsSection, value, name, problems, given, skip=("material",))
            mats = value.get("material", None) if isinstance(value, dict) else None
            if mats is not None:
                if isinstance(mats, dict):
                    mats = [mats]
                if not (isinstance(mats, list) and mats and all(isinstance(m, dict) for m in mats)):
                    problems.append(
                        Problem("contacts.material", "must be [[contacts.material]] tables")
                    )
                else:
                    sec.material = [
                        _fill(MaterialSection, m, f"contacts.material.{i}", problems, given)
                        for i, m in enumerate(mats)
                    ]
            case.contacts = sec
        else:
            setattr(case, name, _fill(SECTIONS[name], value, name, problems, given))
    _resolve_method(case, given, problems)
    # a filter, an injection or heat only where the case has its section
    for name in ("filter", "injection", "heat"):
        if name not in raw:
            getattr(case, name).enabled = False
    if isinstance(raw.get("heat"), dict) and "enabled" not in raw["heat"]:
        case.heat.enabled = True  # a [heat] section turns heat on
    for p in problems:  # refused values: their defaults stand in, check() skips them
        case.refused.add(p.key.removeprefix("--set ").partition("=")[0].strip())
        if p.refers:
            case.refused.add(p.refers)
    # keys given that do not apply to the chosen kind (not judged by a refused kind)
    for name in ("mesh", "particles"):
        sec = getattr(case, name)
        if any(p.key == f"{name}.kind" for p in problems):
            continue
        for f in dataclasses.fields(sec):
            if f"{name}.{f.name}" in given and not key_applies(sec, f.name):
                problems.append(
                    Problem(
                        f"{name}.{f.name}",
                        f"does not apply to {name}.kind = {sec.kind!r} (it is for "
                        f"{', '.join(f.metadata['applies'])}): remove it",
                    )
                )
    return case, problems


def _resolve_method(case: Case, given: set, problems: list) -> None:
    """``coupling.method`` and ``coupling.unresolved_sink`` agree: "vans" sets the sink
    (a sink "vans" alone sets the method); a contradiction is a problem."""
    c = case.coupling
    if c.vans_model != "A" and c.method != "vans" and c.unresolved_sink != "vans":
        problems.append(
            Problem(
                "coupling.vans_model",
                f"is {c.vans_model!r} but the case is not VANS (coupling.method = "
                f"{c.method!r}): set coupling.method = 'vans' or remove the key",
            )
        )
    if c.method == "vans":
        if "coupling.unresolved_sink" in given and c.unresolved_sink != "vans":
            problems.append(
                Problem(
                    "coupling.unresolved_sink",
                    f"is {c.unresolved_sink!r} but coupling.method = 'vans' treats every "
                    "particle as unresolved in the volume-averaged fluid: remove the key "
                    "(or set it to 'vans')",
                )
            )
        c.unresolved_sink = "vans"
    elif c.unresolved_sink == "vans":
        if "coupling.method" in given:
            problems.append(
                Problem(
                    "coupling.method",
                    "is 'brinkman' but coupling.unresolved_sink = 'vans' needs the "
                    "volume-averaged fluid: set coupling.method = 'vans'",
                )
            )
        c.method = "vans"


def _load_boundary(value, problems, given) -> dict:
    if not isinstance(value, dict) or not value:
        problems.append(
            Problem("boundary", 'must be a table of tag = { type = "wall" | "inlet" | ... }')
        )
        return default_boundary()
    out = {}
    for tag, bc in value.items():
        key = f"boundary.{tag}"
        if isinstance(bc, str):  # wall = "wall"
            bc = {"type": bc}
        if not isinstance(bc, dict):
            problems.append(Problem(key, f'must be {{ type = "wall" }} or similar, got {bc!r}'))
            continue
        if "type" not in bc:
            problems.append(Problem(key, f"needs a type: one of {list(BC_TYPES)}"))
            continue
        cond = _fill(BoundaryCondition, bc, key, problems, given)
        if cond.type != "inlet":
            for k in bc:
                if k in INLET_ONLY:
                    problems.append(
                        Problem(f"{key}.{k}", f"only an inlet takes {k}; this is a {cond.type}")
                    )
        elif "velocity" not in bc:
            problems.append(Problem(f"{key}.velocity", "an inlet needs its velocity (m/s)"))
        if cond.type != "outlet" and "backflow" in bc:
            problems.append(
                Problem(f"{key}.backflow", f"only an outlet takes backflow; this is a {cond.type}")
            )
        out[tag] = cond
    return out
