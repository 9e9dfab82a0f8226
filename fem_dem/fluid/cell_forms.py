"""Forms over a set of cells that changes from step to step, compiled once.

The exchange terms of the unresolved sinks are integrated over the cells that hold
particles (``FluidSolver.exchange_cells``), which change every step. ``fem.form``
would process the UFL form again for each new set (a few milliseconds per form, every
step); ``CellForms`` processes and compiles each form once, and ``on(cells)`` makes
the dolfinx forms for a set of cells from the compiled code, the coefficients and
the constants it kept: the same kernels on the same cells, so the same numbers.
"""

from __future__ import annotations

import numpy as np
import ufl
from dolfinx import fem

from fem_dem import kernels

__all__ = ["CellForms", "SUBDOMAIN"]

SUBDOMAIN = 1  # the subdomain id of the forms' cell integrals


class CellForms:
    """UFL forms whose integrals are all ``dx(SUBDOMAIN)`` of one mesh, to be
    assembled on a changing set of cells (``on``).

    Args:
        forms: UFL forms (None for an absent one) whose measure carries placeholder
            subdomain data ``[(SUBDOMAIN, cells)]`` (any cells: ``on`` replaces them).
    """

    def __init__(self, forms: list):
        self._parts = []
        for F in forms:
            if F is None or F.empty():
                self._parts.append(None)
                continue
            if any(
                i.integral_type() != "cell" or i.subdomain_id() != SUBDOMAIN for i in F.integrals()
            ):
                raise ValueError(f"CellForms takes cell integrals dx({SUBDOMAIN}) only")
            template = kernels.form(F)  # processes and compiles (the code is cached)
            ufcx = template.ufcx_form
            coefficients = F.coefficients()
            self._parts.append(
                (
                    template,
                    [arg.ufl_function_space()._cpp_object for arg in F.arguments()],
                    [
                        coefficients[ufcx.original_coefficient_positions[i]]._cpp_object
                        for i in range(ufcx.num_coefficients)
                    ],
                    [c._cpp_object for c in F.constants()],
                )
            )
        self._mesh = next(p[0].mesh for p in self._parts if p is not None)  # C++ mesh

    def on(self, cells: np.ndarray) -> list:
        """The dolfinx forms integrated over ``cells`` (local cell indices, sorted, no
        repeats), in the order given (None where a form was absent). Local."""
        cells = np.ascontiguousarray(cells, dtype=np.int32)
        subdomains = {fem.IntegralType.cell: [(SUBDOMAIN, cells)]}
        out = []
        for part in self._parts:
            if part is None:
                out.append(None)
                continue
            template, spaces, coefficients, constants = part
            module = template.module
            cpp = type(template._cpp_object)(
                module.ffi.cast("uintptr_t", module.ffi.addressof(template.ufcx_form)),
                spaces,
                coefficients,
                constants,
                subdomains,
                {},
                self._mesh,
            )
            out.append(fem.Form(cpp, template.ufcx_form, template.code, module))
        return out


def cell_measure(mesh, degree: int | None = None, cells=None) -> ufl.Measure:
    """``dx(SUBDOMAIN)`` of ``mesh`` on ``cells`` (None: placeholder cells, for
    ``CellForms``), at quadrature ``degree`` (None: UFL's estimate, as ``ufl.dx``'s)."""
    cells = np.zeros(0, dtype=np.int32) if cells is None else cells
    return ufl.Measure(
        "dx",
        domain=mesh,
        subdomain_data=[(SUBDOMAIN, cells)],
        metadata={} if degree is None else {"quadrature_degree": degree},
    )(SUBDOMAIN)
