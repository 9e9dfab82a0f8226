"""The case checks of ``[heat]`` and the boundaries' heat keys (``check`` calls
``check_heat``)."""

from __future__ import annotations

from fem_dem.case.check_context import CheckContext, refused
from fem_dem.case.schema import Problem

__all__ = ["check_heat"]


def check_heat(ctx: CheckContext, largest_diameter: float) -> None:
    """Heat keys on boundaries only with ``[heat]``, one condition per boundary (an
    inlet's is its temperature), and no particle the Brinkman method penalizes (resolved
    ones, or every one with the penalty sink: they do not carry heat yet; docs/method.md
    section 6)."""
    case, problems = ctx.case, ctx.problems
    for tag, bc in case.boundary.items():
        given = [k for k in ("temperature", "heat_flux") if f"boundary.{tag}.{k}" in case.given]
        if given and not case.heat.enabled:
            problems.append(
                Problem(
                    f"boundary.{tag}.{given[0]}",
                    "a heat condition without [heat]: add a [heat] section (the liquid's "
                    "and particles' temperatures) or leave the key out",
                )
            )
        if bc.type == "inlet" and bc.heat_flux != 0:
            problems.append(
                Problem(
                    f"boundary.{tag}.heat_flux",
                    "an inlet takes the inflow's temperature (its temperature key, or "
                    "heat.temperature), not a heat flux: leave heat_flux out",
                )
            )
        elif bc.temperature > 0 and bc.heat_flux != 0:
            problems.append(
                Problem(
                    f"boundary.{tag}.heat_flux",
                    "a boundary takes a fixed temperature or a heat flux, not both",
                )
            )
    if not case.heat.enabled:
        return
    c = case.coupling
    if c.method == "brinkman" and c.unresolved_sink == "penalty":
        problems.append(
            Problem(
                "heat.enabled",
                "with coupling.unresolved_sink = 'penalty' every particle is penalized, "
                "and penalized particles do not exchange heat yet: use the drag, averaged "
                "or vans sink",
            )
        )
    elif (
        c.method == "brinkman"
        and largest_diameter > 0
        and ctx.geo
        and not refused(case, "coupling.resolved_ratio", "coupling.method")
    ):
        dh = largest_diameter / ctx.info.h_min
        if dh >= c.resolved_ratio:
            problems.append(
                Problem(
                    "heat.enabled",
                    f"particles here reach d/h = {dh:.3g}, at or above coupling.resolved_ratio "
                    f"= {c.resolved_ratio:g}, where the Brinkman method resolves them, and "
                    "resolved particles do not exchange heat yet (only unresolved ones, "
                    "through the Nusselt closure): use coupling.method = 'vans', or a "
                    "resolved_ratio above the largest d/h",
                )
            )
