import numpy as np, time, sys
from mpi4py import MPI
from fem_dem.mesh import rectangle, box
from fem_dem.fluid import FluidSolver, FluidParameters
from fem_dem.fluid.verification import mms_steady, errors, convergence_rates
dim = int(sys.argv[1]); stab = sys.argv[2] == "1"; Ns = [int(a) for a in sys.argv[3:]]
case = mms_steady(dim)
mu = 0.1
E = []
for N in Ns:
    tm = rectangle(MPI.COMM_WORLD, (0,0), (1,1), (N,N)) if dim == 2 else box(MPI.COMM_WORLD, (0,0,0), (1,1,1), (N,N,N))
    par = FluidParameters(rho=1.0, mu=mu, K=mu/10, stabilization=stab)
    s = FluidSolver(tm, case.conditions(mu), par, )
    s.source = case.source(s, convection=True)
    s.chi.interpolate(case.chi); s.u_s.interpolate(case.u_s)
    t = time.time(); it = s.solve_steady()
    x = __import__("ufl").SpatialCoordinate(s.mesh)
    e = errors(s, case.u_ufl(x), case.p_ufl(x))
    E.append(e); print(N, it, e, time.time()-t, flush=True)
E = np.array(E); h = 1/np.array(Ns)
for k in range(3): print(convergence_rates(E[:,k], h))
