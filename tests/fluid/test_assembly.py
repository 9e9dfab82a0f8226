"""The shared assembly (fluid/assembly.py): the lifting as a product with the
unconstrained matrix gives dolfinx's lifted system (apply_lifting, the matrix assembled
with its bcs) to round-off, with an exchange form on a subset of cells and nonzero
Dirichlet values, serially and with ghosted Dirichlet dofs on 2 ranks."""

import numpy as np
import pytest
import ufl
from dolfinx import fem, mesh
from dolfinx.fem import petsc as fpetsc
from mpi4py import MPI
from petsc4py import PETSc

from fem_dem.fluid.assembly import assemble_matrix, assemble_rhs


def _problem():
    """A convection-diffusion-reaction form on P2 (nonsymmetric), an exchange-like
    reaction on a third of the cells, and x + 2y on the left and bottom sides."""
    msh = mesh.create_unit_square(MPI.COMM_WORLD, 12, 10)
    V = fem.functionspace(msh, ("Lagrange", 2))
    u, v = ufl.TrialFunction(V), ufl.TestFunction(V)
    x = ufl.SpatialCoordinate(msh)
    b = ufl.as_vector((1.0 + x[1], -0.5 * x[0]))
    a = (
        0.1 * ufl.inner(ufl.grad(u), ufl.grad(v)) + ufl.dot(b, ufl.grad(u)) * v + 3.0 * u * v
    ) * ufl.dx
    L = (1.0 + x[0] * x[1]) * v * ufl.dx
    tdim = msh.topology.dim
    n_own = msh.topology.index_map(tdim).size_local
    cells = np.arange(0, n_own, 3, dtype=np.int32)
    dxe = ufl.Measure("dx", domain=msh, subdomain_data=[(1, cells)])(1)
    extra_a = fem.form(7.0 * u * v * dxe)
    extra_L = fem.form(2.0 * v * dxe)
    msh.topology.create_connectivity(tdim - 1, tdim)
    facets = mesh.locate_entities_boundary(
        msh, tdim - 1, lambda x: np.isclose(x[0], 0.0) | np.isclose(x[1], 0.0)
    )
    g = fem.Function(V)
    g.interpolate(lambda x: x[0] + 2.0 * x[1] + 0.3)
    bcs = [fem.dirichletbc(g, fem.locate_dofs_topological(V, tdim - 1, facets))]
    return fem.form(a), fem.form(L), extra_a, extra_L, bcs


def _reference(a, L, extra_a, extra_L, bcs):
    """dolfinx's own: the matrix assembled with its bcs, apply_lifting and set_bc."""
    A = fpetsc.assemble_matrix(a, bcs=bcs)
    A.assemblyBegin(PETSc.Mat.AssemblyType.FLUSH)
    A.assemblyEnd(PETSc.Mat.AssemblyType.FLUSH)
    fpetsc.assemble_matrix(A, extra_a, bcs=bcs, diagonal=1.0)
    A.assemble()
    b = fpetsc.create_vector(L)
    with b.localForm() as loc:
        loc.set(0.0)
    fpetsc.assemble_vector(b, L)
    fpetsc.assemble_vector(b, extra_L)
    fpetsc.apply_lifting(b, [a], bcs=[bcs])
    fpetsc.apply_lifting(b, [extra_a], bcs=[bcs])
    b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
    fpetsc.set_bc(b, bcs)
    return A, b


@pytest.mark.mpi
def test_lifting_by_product_gives_dolfinx_lifted_system():
    a, L, extra_a, extra_L, bcs = _problem()
    A_ref, b_ref = _reference(a, L, extra_a, extra_L, bcs)
    A = fpetsc.create_matrix(a)
    b = fpetsc.create_vector(L)
    assemble_rhs(b, L, extra_L)
    assemble_matrix(A, a, bcs, extra_a, lift_rhs=[(b, bcs)])
    # the Dirichlet values do enter: the lifting is not negligible
    plain = fpetsc.create_vector(L)
    assemble_rhs(plain, L, extra_L)
    plain.axpy(-1.0, b_ref)
    assert plain.norm() > 0.1 * b_ref.norm()
    x_ref, x = A_ref.createVecRight(), A.createVecRight()
    for M, rhs, sol in ((A_ref, b_ref, x_ref), (A, b, x)):
        ksp = PETSc.KSP().create(MPI.COMM_WORLD)
        ksp.setOperators(M)
        ksp.setType("preonly")
        ksp.getPC().setType("lu")
        ksp.getPC().setFactorSolverType("mumps")
        ksp.solve(rhs, sol)
        ksp.destroy()
    A.axpy(-1.0, A_ref)
    b.axpy(-1.0, b_ref)
    assert A.norm() <= 1e-13 * A_ref.norm()
    assert b.norm() <= 1e-13 * b_ref.norm()
    # and the solution takes the Dirichlet values
    x.axpy(-1.0, x_ref)
    assert x.norm() <= 1e-12 * x_ref.norm()
