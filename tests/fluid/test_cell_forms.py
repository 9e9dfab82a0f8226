"""CellForms: forms compiled once and assembled on a changing set of cells give the
matrices and vectors of forms built afresh for each set, to the bit."""

import numpy as np
import pytest
import ufl
from dolfinx import fem, mesh
from dolfinx.fem import petsc as fpetsc
from mpi4py import MPI

from fem_dem.fluid.cell_forms import SUBDOMAIN, CellForms, cell_measure


def _forms(msh, dx):
    V = fem.functionspace(msh, ("Lagrange", 2, (2,)))
    beta = fem.Function(fem.functionspace(msh, ("DG", 2)))
    m = fem.Function(fem.functionspace(msh, ("DG", 1, (2,))))
    rng = np.random.default_rng(0)
    beta.x.array[:] = rng.random(beta.x.array.size)
    m.x.array[:] = rng.random(m.x.array.size)
    c = fem.Constant(msh, 0.7)
    u, v = ufl.TrialFunction(V), ufl.TestFunction(V)
    return c * beta * ufl.inner(u, v) * dx, ufl.inner(m, v) * dx


@pytest.mark.parametrize("n_cells", [0, 1, 17, 60])
def test_cell_forms_equal_forms_built_afresh(n_cells):
    msh = mesh.create_unit_square(MPI.COMM_WORLD, 6, 6)
    n_own = msh.topology.index_map(2).size_local
    cells = np.sort(
        np.random.default_rng(n_cells).choice(n_own, min(n_cells, n_own), replace=False)
    ).astype(np.int32)
    fresh = ufl.Measure(
        "dx", domain=msh, subdomain_data=[(SUBDOMAIN, cells)], metadata={"quadrature_degree": 8}
    )(SUBDOMAIN)
    a_ref, L_ref = (fem.form(f) for f in _forms(msh, fresh))
    # its own fields, filled from the same seed as the fresh forms'
    kept = CellForms(list(_forms(msh, cell_measure(msh, 8))))
    kept.on(np.arange(n_own, dtype=np.int32))  # another set first: on() replaces it
    a, L = kept.on(cells)
    A_ref, A = fpetsc.assemble_matrix(a_ref), fpetsc.assemble_matrix(a)
    A_ref.assemble()
    A.assemble()
    b_ref, b = fpetsc.assemble_vector(L_ref), fpetsc.assemble_vector(L)
    assert np.array_equal(A_ref.getValuesCSR()[2], A.getValuesCSR()[2])
    assert np.array_equal(b_ref.array, b.array)
    if n_cells:
        assert np.abs(b.array).max() > 0  # the cells were integrated


def test_cell_forms_refuse_an_integral_over_every_cell():
    msh = mesh.create_unit_square(MPI.COMM_WORLD, 2, 2)
    V = fem.functionspace(msh, ("Lagrange", 1))
    with pytest.raises(ValueError, match="cell integrals"):
        CellForms([ufl.TestFunction(V) * ufl.dx(domain=msh)])
