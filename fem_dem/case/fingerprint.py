"""A case's fingerprint: the keys a checkpoint depends on (a resume into another case
is refused)."""

from __future__ import annotations

import hashlib
import json

from fem_dem.case.schema import Case

# ------------------------------------------------------------------------ fingerprint
_NOT_STATE = {"time.t_end", "time.speed_limit", "time.cfl_max"}
# keys that a stored fingerprint may lack (a run fingerprinted by a version without
# them), each at the value that behaves as a case without the key: left out of the
# fingerprint at that value, so that such a run stays finished and resumable
_LATER_KEYS = {
    "coupling.vans_model": "A",
    "coupling.void_fraction_kernel": "ball",
    "mesh.depth": 0.0,
    "mesh.half_depth": False,
    "fluid.projection_graddiv": "auto",
    "coupling.forces": [],
    "coupling.added_mass_coefficient": 0.5,
    "coupling.history_window": 0.1,
    "contacts.engine": "numba",
}


def fingerprint_items(case: Case) -> dict:
    """The keys that define a run's state (everything but the end time, the running
    checks and the outputs), flattened to ``section.key: value``."""
    flat = {}

    def walk(prefix, v):
        if isinstance(v, dict):
            for k, x in v.items():
                walk(f"{prefix}.{k}" if prefix else k, x)
        elif isinstance(v, list) and v and isinstance(v[0], dict):
            for i, x in enumerate(v):
                walk(f"{prefix}.{i}", x)
        else:
            flat[prefix] = v

    d = case.to_dict()
    d.pop("output")
    walk("", d)
    for k in _NOT_STATE:
        flat.pop(k, None)
    for k, v in _LATER_KEYS.items():
        if flat.get(k) == v:
            del flat[k]
    if not case.heat.enabled:  # a later section: none of its keys without it
        flat = {k: v for k, v in flat.items() if not k.startswith("heat.")}
    if case.mesh.kind == "gmsh":  # the file's content, not only its name
        path = case.resolve(case.mesh.file)
        if path.is_file():
            flat["mesh.file_sha256"] = hashlib.sha256(path.read_bytes()).hexdigest()
    if case.particles.kind == "file":
        path = case.resolve(case.particles.file)
        if path.is_file():
            flat["particles.file_sha256"] = hashlib.sha256(path.read_bytes()).hexdigest()
    return flat


def fingerprint(case: Case) -> str:
    items = fingerprint_items(case)
    return hashlib.sha256(json.dumps(items, sort_keys=True).encode()).hexdigest()[:16]
