"""Where fem-dem runs: inside ``tools/run``'s Debian 13 root (on an older Debian host)
only some of the host's folders are visible, and the root says which in
``FEM_DEM_SHARED`` (read-write: the checkout and /tmp) and ``FEM_DEM_MOUNTS``
(read-only extras). On a Debian 13 host neither is set and every path is the host's."""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["host_folders", "launched_rank", "launched_size", "not_on_host"]


def host_folders(writable: bool = False) -> list[Path] | None:
    """The host's folders visible here (only those shared read-write if ``writable``),
    or None when every path is the host's (not inside tools/run's root)."""
    shared = os.environ.get("FEM_DEM_SHARED")
    if not shared:
        return None
    names = shared.split(":")
    if not writable:
        names += os.environ.get("FEM_DEM_MOUNTS", "").split(":")
    return [Path(p) for p in names if p]


def not_on_host(path: Path, writable: bool = False) -> bool:
    """``path`` lies in none of the host's folders visible here (always False outside
    tools/run's root)."""
    folders = host_folders(writable)
    if folders is None:
        return False
    p = Path(os.path.abspath(path))  # '..' resolved: ../x may leave a shared folder
    return not any(p == f or f in p.parents for f in folders)


def launched_rank() -> int:
    """This process's rank as ``mpirun`` (Open MPI, MPICH) launched it, 0 without it:
    for commands that print once without importing MPI."""
    for name in ("OMPI_COMM_WORLD_RANK", "PMI_RANK", "PMIX_RANK"):
        if os.environ.get(name, "").isdigit():
            return int(os.environ[name])
    return 0


def launched_size() -> int:
    """The number of ranks ``mpirun`` launched, 1 without it."""
    for name in ("OMPI_COMM_WORLD_SIZE", "PMI_SIZE"):
        if os.environ.get(name, "").isdigit():
            return int(os.environ[name])
    return 1
