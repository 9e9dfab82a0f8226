"""One particle settling in a closed, liquid-filled box: the coupled Brinkman method in
the unresolved regime against the drag-law ODE (docs/method.md section 8).

The reference is the particle's own equation of motion in a quiescent liquid,
``m dv/dt = (m - rho_f V) g - beta(|v|) v`` (``beta = 1/2 rho_f A C_D(Re) |v|``, the
same drag law, no added mass: the coupling's default), integrated with RK4 on a fine
step, and its terminal velocity, the root of ``(m - rho_f V) g = beta(v) v``. (With
``coupling.forces`` naming the added mass and the history force, the reference is
tests/coupling/test_unsteady.py's analytic solution.)

The coupled run differs from it only through the fluid's response to the particle:
the drag's reaction sets the liquid around the particle in motion (the self-induced
velocity of unresolved CFD-DEM), so the slip, hence the drag, is smaller and the
particle falls faster. In 3D the excess grows like ``d/h``. In 2D a disk of unit
depth stands for a row of beads across the depth (docs/method.md "2D equivalence") whose
drag per unit depth, ``(9/2) pi mu v`` in the Stokes limit, does not depend on d: the
liquid it sets moving spreads by diffusion and, while its width ``sqrt(nu t)`` is
below the cell size, the excess is about ``(9/2) pi nu t / h^2``. Both are measured by
``demos/settling_unresolved.py``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fem_dem.constants import WATER_DENSITY, WATER_VISCOSITY, G
from fem_dem.coupling.drag import check_law, drag_coefficient, drag_law_ode, terminal_velocity
from fem_dem.coupling.parameters import CouplingParameters
from fem_dem.coupling.sinks import REGISTRY
from fem_dem.dem.state import particle_volume

__all__ = ["SettlingResult", "drag_law_ode", "run_settling", "terminal_velocity"]


@dataclass
class SettlingResult:
    t: np.ndarray  # coupled step times (s)
    v: np.ndarray  # particle's settling speed (m/s, positive down)
    v_ode: np.ndarray  # drag-law ODE at the same times
    v_terminal: float  # drag-law terminal velocity
    d_over_h: float  # the particle's d / (its cell's size h)
    tau: float  # particle response time m / beta(v_terminal)
    fluid_speed: float  # max |u| at the end (m/s): the liquid the particle set moving

    @property
    def error(self) -> float:
        """Relative difference of the final speed from the terminal velocity."""
        return float(self.v[-1] / self.v_terminal - 1)


def run_settling(
    dim: int = 2,
    d: float = 2e-4,
    rho_p: float = 2500.0,
    box_size: float = 0.08,
    n_cells: int = 4,
    n_tau: float = 8.0,
    steps_per_tau: float = 4.0,
    rho_f: float = WATER_DENSITY,
    mu: float = WATER_VISCOSITY,
    coupling: CouplingParameters | None = None,
    comm=None,
) -> SettlingResult:
    """Release one particle at rest at the centre of a closed box of side ``box_size``
    (``n_cells`` per side) and couple for ``n_tau`` response times. These defaults are
    ``fem-dem settle``'s; ``coupling``: CouplingParameters (None: the defaults; with
    ``unresolved_sink="vans"`` the liquid is a ``VANSSolver``).

    Bad values raise ValueError/TypeError naming the argument before anything is
    built, and so does a run long enough for the particle to reach the floor (the box
    has no DEM walls); a particle that leaves the fluid mesh anyway raises
    ``fem_dem.checks.ParticleOutsideFluid`` (a ValueError) at that step. ``comm``: the
    MPI communicator (None: COMM_WORLD). Collective."""
    # imported here: importing this module (fem-dem's command line does) stays light
    from mpi4py import MPI

    from fem_dem.checks import ParticleOutsideFluid, check_particles_in_fluid
    from fem_dem.coupling import Simulation
    from fem_dem.dem import DEM, Material, ParticleState
    from fem_dem.fluid import FluidParameters, FluidSolver, VANSSolver, Wall
    from fem_dem.mesh import Tags, box, rectangle

    comm = MPI.COMM_WORLD if comm is None else comm
    coupling = _checked_arguments(
        dim, d, rho_p, box_size, n_cells, n_tau, steps_per_tau, rho_f, mu, coupling
    )
    drag_law = coupling.drag_law
    vt = terminal_velocity(d, rho_p, rho_f, mu, dim, drag_law)
    m = rho_p * float(particle_volume(d / 2, dim))
    tau = m / drag_coefficient(vt, d / 2, rho_f, mu, dim, drag_law)
    dt = tau / steps_per_tau
    n_steps = int(np.ceil(n_tau * steps_per_tau))
    L = box_size
    x = np.zeros((1, 3))
    # off the mesh's faces and edges: a generic point of a cell
    x[0, :dim] = 0.5 * L + np.array([0.0123, 0.0311, 0.0217])[:dim] * L / n_cells
    _refuse_falling_through(
        x, d, rho_p, rho_f, mu, dim, drag_law, dt, n_steps, tau, n_tau, steps_per_tau
    )
    if dim == 2:
        tm = rectangle(comm, (0, 0), (L, L), (n_cells, n_cells))
    else:
        tm = box(comm, (0, 0, 0), (L, L, L), (n_cells,) * 3)
    walls = {Tags.WALL: Wall(), Tags.INLET: Wall(), Tags.OUTLET: Wall()}
    # the VANS coupling (unresolved_sink = "vans") needs the VANS liquid
    solver = VANSSolver if REGISTRY[coupling.unresolved_sink].volume_averaged else FluidSolver
    fluid = solver(tm, walls, FluidParameters(rho=rho_f, mu=mu))
    state = ParticleState(
        x=x, v=np.zeros((1, 3)), w=np.zeros((1, 3)), r=np.array([d / 2]), rho=rho_p, type=0, dim=dim
    )
    dem = DEM(state, [Material()], gravity=(0, -G, 0), dt=dt, contact="nonsmooth")
    sim = Simulation(fluid, dem, dt, coupling=coupling)
    t, v = np.zeros(n_steps), np.zeros(n_steps)
    check_particles_in_fluid(fluid.mesh, state)
    for k in range(n_steps):
        sim.step()
        try:  # no DEM walls: the coupled particle falls faster than the ODE's
            check_particles_in_fluid(fluid.mesh, state, t=sim.t)
        except ParticleOutsideFluid as e:
            raise ParticleOutsideFluid(
                f"{e} (here: the box has no DEM floor; use a smaller n_tau or a larger box)",
                e.index,
                e.id,
                e.x,
                e.t,
            ) from None
        t[k], v[k] = sim.t, -state.v[0, 1]
    if sim.last_report.resolved.any():
        raise ValueError(f"the particle is resolved (d/h = {sim.last_report.d_over_h[0]:.2f})")
    return SettlingResult(
        t,
        v,
        drag_law_ode(t, d, rho_p, rho_f, mu, dim, drag_law),
        vt,
        float(sim.last_report.d_over_h[0]),
        tau,
        fluid.comm.allreduce(float(np.abs(fluid.velocity_values()).max(initial=0.0)), op=MPI.MAX),
    )


def _checked_arguments(
    dim, d, rho_p, box_size, n_cells, n_tau, steps_per_tau, rho_f, mu, coupling
) -> CouplingParameters:
    """``run_settling``'s arguments checked (ValueError/TypeError naming the argument);
    the coupling parameters (the defaults for None)."""
    if coupling is not None and not isinstance(coupling, CouplingParameters):
        raise TypeError(f"coupling must be CouplingParameters, got {type(coupling).__name__}")
    coupling = coupling or CouplingParameters()
    check_law(coupling.drag_law, allow_dense=False)  # one particle: no void fraction
    if isinstance(dim, bool) or dim not in (2, 3):
        raise ValueError(f"dim must be 2 or 3, got {dim}")
    for name, v, unit in (
        ("d", d, "m"),
        ("rho_p", rho_p, "kg/m^3"),
        ("box_size", box_size, "m"),
        ("n_tau", n_tau, "response times"),
        ("steps_per_tau", steps_per_tau, "steps"),
        ("rho_f", rho_f, "kg/m^3"),
        ("mu", mu, "Pa s"),
    ):
        if isinstance(v, bool) or not isinstance(v, int | float | np.integer | np.floating):
            raise TypeError(f"{name} must be a number ({unit}), got {v!r}")
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be a finite number > 0 ({unit}), got {v!r}")
    if isinstance(n_cells, bool) or not isinstance(n_cells, int | np.integer) or n_cells < 1:
        raise ValueError(f"n_cells must be an integer >= 1 (cells per box side), got {n_cells!r}")
    h_edge = box_size / n_cells  # the cells' longest edge is sqrt(dim) times this
    if d > 2.0 * np.sqrt(dim) * h_edge:
        raise ValueError(
            f"d = {d:g} m is larger than two cells (h = {np.sqrt(dim) * h_edge:g} m): this is "
            "the resolved regime; use fewer cells per side or a smaller particle"
        )
    if d > 0.25 * box_size:
        raise ValueError(f"the box ({box_size:g} m) must be much larger than the particle")
    return coupling


def _refuse_falling_through(
    x, d, rho_p, rho_f, mu, dim, drag_law, dt, n_steps, tau, n_tau, steps_per_tau
) -> None:
    """The box has no DEM floor: refuse a run in which the drag-law particle, starting
    at ``x``, would fall through it (before anything is built; the coupled one falls a
    little faster, and the check after each step catches it)."""
    t_ode = np.linspace(0.0, n_steps * dt, 401)
    v_ode = drag_law_ode(t_ode, d, rho_p, rho_f, mu, dim, drag_law, substeps=20)
    fall = np.concatenate([[0.0], np.cumsum(np.diff(t_ode) * 0.5 * (v_ode[1:] + v_ode[:-1]))])
    room = x[0, 1] - d / 2
    if fall[-1] >= room:
        t_floor = float(np.interp(room, fall, t_ode))
        n_ok = np.floor(t_floor / dt) / steps_per_tau  # the run is a whole number of steps
        raise ValueError(
            f"in n_tau = {n_tau:g} response times ({n_steps} steps, {n_steps * dt:.3g} s) the "
            f"particle would fall {fall[-1]:.3g} m (drag-law ODE) but starts {room:.3g} m above "
            f"the floor of the box, which has no DEM wall: it reaches the floor after "
            f"{t_floor / tau:.3g} response times; use n_tau <= {n_ok:.3g}, or box_size > "
            f"{2 * (fall[-1] + d):.3g} m"
        )
