"""Packages that import their parts on first use (PEP 562): a light part (the parameters
the case checker reads) then does not pull in dolfinx, PETSc or numba."""

from __future__ import annotations

import importlib

__all__ = ["exports"]


def exports(namespace: dict, where: dict[str, str]):
    """``__getattr__`` and ``__dir__`` for a package whose public names ``where`` maps to
    the modules that define them; ``namespace``: the package's ``globals()``."""

    def __getattr__(name: str):
        if name not in where:
            raise AttributeError(f"module {namespace['__name__']!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(where[name]), name)
        namespace[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted(set(namespace) | set(where))

    return __getattr__, __dir__
