"""fem-dem's forms and expressions, compiled with the flags of ``jit_options``.

dolfinx compiles the C kernels FFCx generates with ``-O2``. The kernels of a fluid step
(the SUPG velocity form above all: P2 on tetrahedra, 15 quadrature points) run about
1.6x faster with ``-O3 -march=native``, which lets GCC vectorise them for the machine's
own instruction set (measured on the 3D duct of ``demos/bench_fluid.py``: the velocity
matrix 1.37 -> 0.82 s at 276k dofs). Code built for one CPU may not run on another, so
the flags also carry a macro naming this CPU's features: FFCx's cache key includes the
flags, so machines of different CPUs that share a home directory (and its
``~/.cache/fenics``) never load each other's kernels.

``FEM_DEM_JIT_FLAGS`` (space-separated compiler flags) replaces the flags, for example
``FEM_DEM_JIT_FLAGS="-O2 -g0"`` for dolfinx's own. Values differ from dolfinx's default
flags only at round-off (fused multiply-adds): a run is reproducible on one machine
with one setting.
"""

from __future__ import annotations

import functools
import hashlib
import os
import platform

__all__ = ["expression", "form", "jit_options"]

DEFAULT_FLAGS = ("-O3", "-march=native", "-g0")


def _cpu_signature() -> str:
    """A short hash of this CPU's model and feature flags (``/proc/cpuinfo``; elsewhere
    the machine's architecture)."""
    text = platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            lines = [line for line in f if line.split(":")[0].strip() in ("model name", "flags")]
        text += "".join(sorted(set(lines)))
    except OSError:
        pass
    return hashlib.sha1(text.encode()).hexdigest()[:12]


@functools.lru_cache(maxsize=1)
def jit_options() -> dict:
    """The JIT options of fem-dem's forms: ``FEM_DEM_JIT_FLAGS`` or ``DEFAULT_FLAGS``,
    the CPU's signature as a macro when ``-march=native`` is among them, and the wait
    for a compilation another process runs."""
    env = os.environ.get("FEM_DEM_JIT_FLAGS")
    flags = list(DEFAULT_FLAGS) if env is None else env.split()
    if "-march=native" in flags:
        flags.append(f"-DFEM_DEM_CPU={_cpu_signature()}")
    # a process that finds another compiling the same form waits for it up to
    # ``timeout`` seconds (dolfinx's 10 s is short for -O3 on the largest forms)
    return {"cffi_extra_compile_args": flags, "timeout": 120}


def form(f, **kwargs):
    """``dolfinx.fem.form`` with fem-dem's ``jit_options``."""
    from dolfinx import fem

    return fem.form(f, jit_options=jit_options(), **kwargs)


def expression(e, points, **kwargs):
    """``dolfinx.fem.Expression`` with fem-dem's ``jit_options``."""
    from dolfinx import fem

    return fem.Expression(e, points, jit_options=jit_options(), **kwargs)
