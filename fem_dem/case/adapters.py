"""A case's sections as the Python API's parameter objects."""

from __future__ import annotations

import dataclasses

from fem_dem.case.schema import Case, CouplingSection, InjectionSection
from fem_dem.coupling.parameters import CouplingParameters, InjectionParameters
from fem_dem.dem.state import Material
from fem_dem.fluid.parameters import FluidParameters


def fluid_parameters(case: Case) -> FluidParameters:
    fl = case.fluid
    return FluidParameters(
        rho=fl.density,
        mu=fl.viscosity,
        K=fl.permeability,
        eta=fl.penalty_exponent,
        K_f=case.filter.permeability,
        stabilization=fl.stabilization,
        scheme=fl.scheme,
        projection_graddiv={"auto": None, "on": True, "off": False}[fl.projection_graddiv],
    )


def injection_parameters(inj: InjectionSection) -> InjectionParameters:
    """The ``InjectionParameters`` of an [injection] section."""
    names = {f.name for f in dataclasses.fields(InjectionParameters)}
    kw = {k: v for k, v in dataclasses.asdict(inj).items() if k in names}
    kw["lo"], kw["hi"] = tuple(inj.lo), tuple(inj.hi)
    if not isinstance(inj.velocity, str):
        kw["velocity"] = tuple(inj.velocity)
    return InjectionParameters(**kw)


def coupling_values(cs: CouplingSection) -> dict:
    """The CouplingParameters keys of the section (``method`` is the case's own)."""
    values = dataclasses.asdict(cs)
    values.pop("method")
    values.pop("vans_model")
    return values


def coupling_parameters(case: Case) -> CouplingParameters:
    return CouplingParameters(**coupling_values(case.coupling))


def materials(case: Case) -> list[Material]:
    return [Material(**dataclasses.asdict(m)) for m in case.contacts.material]
