"""The assembly both transient schemes share: a matrix with the exchange's matrix added
on its cells, and a right-hand side with the exchange's, each lifted by the Dirichlet
values. Collective."""

from __future__ import annotations

from dolfinx.fem import petsc as fpetsc
from petsc4py import PETSc

__all__ = ["assemble_matrix", "assemble_rhs"]


def assemble_matrix(A, a, bcs, extra=None) -> None:
    """``a`` (+ ``extra``, the exchange's form on its cells, or None) into ``A``, with
    identity rows and columns on the ``bcs`` dofs."""
    A.zeroEntries()
    fpetsc.assemble_matrix(A, a, bcs=bcs)
    if extra is not None:  # adds; bc rows/cols skipped, their diagonal re-inserted
        A.assemblyBegin(PETSc.Mat.AssemblyType.FLUSH)  # the diagonal was inserted
        A.assemblyEnd(PETSc.Mat.AssemblyType.FLUSH)
        fpetsc.assemble_matrix(A, extra, bcs=bcs, diagonal=1.0)
    A.assemble()


def assemble_rhs(b, L, a=None, bcs=(), extra=None, extra_a=None) -> None:
    """b = L (+ extra), lifted by the Dirichlet values of ``bcs`` through ``a`` (and
    ``extra_a``), with the values set in the constrained rows (no bcs: plain)."""
    with b.localForm() as loc:
        loc.set(0.0)
    fpetsc.assemble_vector(b, L)
    if bcs:
        fpetsc.apply_lifting(b, [a], bcs=[bcs])
    if extra is not None:
        fpetsc.assemble_vector(b, extra)
        fpetsc.apply_lifting(b, [extra_a], bcs=[bcs])
    b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
    if bcs:
        fpetsc.set_bc(b, bcs)
