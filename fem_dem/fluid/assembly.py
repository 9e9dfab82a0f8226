"""The assembly both transient schemes share: a matrix with the exchange's matrix added
on its cells, and right-hand sides with the exchange's, lifted by the Dirichlet values.
Collective.

The lifting ``b -= A g`` (``g`` the Dirichlet values, zero elsewhere) is a product with
the assembled matrix before its constrained rows and columns are made identity
(``assemble_matrix``'s ``lift``), not dolfinx's ``apply_lifting``, which runs the form's
kernel again on every cell that touches a Dirichlet dof: with the SUPG velocity form of
the projection scheme on a 3D duct (walls all round) that was 0.32 s per component and
step at 276k dofs, the product is 2 ms. The two agree to round-off.
"""

from __future__ import annotations

import numpy as np
from dolfinx.fem import petsc as fpetsc
from petsc4py import PETSc

__all__ = [
    "assemble_matrix",
    "assemble_rhs",
    "assemble_unconstrained",
    "constrain",
    "constrained_rows",
    "lift",
]


def assemble_matrix(A, a, bcs, extra=None, lift_rhs=()) -> None:
    """``a`` (+ ``extra``, the exchange's form on its cells, or None) into ``A``, with
    identity rows and columns on the ``bcs`` dofs. Each ``(b, bcs_b)`` of ``lift_rhs``
    (right-hand sides assembled by ``assemble_rhs``, Dirichlet conditions on the same
    dofs as ``bcs``) is lifted first: ``b -= A g``, then ``b = g`` on those dofs."""
    assemble_unconstrained(A, a, extra)
    constrain(A, bcs, lift_rhs)


def assemble_unconstrained(A, a, extra=None) -> None:
    """``a`` (+ ``extra``) into ``A``, no constraints."""
    A.zeroEntries()
    fpetsc.assemble_matrix(A, a)
    if extra is not None:
        fpetsc.assemble_matrix(A, extra)
    A.assemble()


def constrain(A, bcs, lift_rhs=()) -> None:
    """The right-hand sides of ``lift_rhs`` lifted by the assembled, unconstrained ``A``
    (``lift``), then ``A``'s rows and columns of the ``bcs`` dofs identity."""
    for b, bcs_b in lift_rhs:
        lift(b, A, bcs_b)
    A.zeroRowsColumnsLocal(constrained_rows(bcs), diag=1.0)


def assemble_rhs(b, L, extra=None) -> None:
    """``b = L`` (+ ``extra``), its ghost contributions summed into their owners; the
    Dirichlet rows come from ``lift`` (or ``assemble_matrix``'s ``lift_rhs``)."""
    with b.localForm() as loc:
        loc.set(0.0)
    fpetsc.assemble_vector(b, L)
    if extra is not None:
        fpetsc.assemble_vector(b, extra)
    b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)


def lift(b, A, bcs) -> None:
    """``b -= A g`` with ``g`` the values of ``bcs`` (zero off their dofs), then ``b = g``
    on the constrained rows; ``A`` without the constraints (before ``assemble_matrix``
    makes them identity). Nothing to do without ``bcs``."""
    if not bcs:
        return
    g = b.duplicate()
    g.set(0.0)
    fpetsc.set_bc(g, bcs)
    Ag = b.duplicate()
    A.mult(g, Ag)
    b.axpy(-1.0, Ag)
    fpetsc.set_bc(b, bcs)
    g.destroy()
    Ag.destroy()


def constrained_rows(bcs) -> np.ndarray:
    """The owned local dof indices (unrolled by the block size) of ``bcs``, each once."""
    rows = []
    for bc in bcs:
        dofs, n_owned = bc.dof_indices()
        rows.append(dofs[:n_owned])
    if not rows:
        return np.zeros(0, dtype=np.int32)
    return np.unique(np.concatenate(rows)).astype(np.int32)
