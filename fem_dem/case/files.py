"""The case's paths: a file that is missing, a folder, unreadable, or hidden from
tools/run's root, named with the fix."""

from __future__ import annotations

from pathlib import Path

from fem_dem import environment


def _outside_checkout(path: Path) -> str:
    """A hint for a path that does not exist here: under tools/run's Debian 13 root, a
    path outside the host's folders shared with it may exist on the host only. ""
    elsewhere."""
    if not environment.not_on_host(path):
        return ""
    shared = " and ".join(map(str, environment.host_folders()))
    return (
        f"; under tools/run only {shared} of the host are visible (it runs in a Debian 13 "
        "root), so copy the file into the checkout and give that path (or add its folder to "
        "FEM_DEM_MOUNTS, mounted read-only)"
    )


def _from_checkout(path: Path) -> str:
    """A hint for a relative path given on the command line that does not exist: under
    tools/run's root commands run from the checkout, not from the folder tools/run was
    called in. "" elsewhere, or for an absolute path."""
    if path.is_absolute() or environment.host_folders() is None:
        return ""
    return (
        f"; tools/run runs commands from the checkout ({Path.cwd()}), so a relative path "
        "starts there, not in the folder you called it from: give the path from the "
        "checkout (e.g. demos/cases/filter_small.toml) or an absolute one"
    )


def file_problem(path: Path, what: str, fix: str, from_cwd: bool = False) -> str | None:
    """None if ``path`` is a readable file; else what is wrong with it and ``fix``.
    ``from_cwd``: the path was given on the command line (relative to the working
    directory, not to a case file)."""
    if path.is_dir():
        return f"{str(path)!r} is a directory, not a {what}: {fix}"
    if not path.exists():
        hint = _outside_checkout(path) or (_from_checkout(path) if from_cwd else "")
        return f"no such {what} {str(path)!r}: {fix}{hint}"
    try:
        with open(path, "rb"):
            pass
    except OSError as e:
        return (
            f"cannot read the {what} {str(path)!r} ({e.strerror or e}): make it readable "
            f"(its permissions) or {fix}"
        )
    return None
