"""``unresolved_sink = "one_way"``: the fluid acts on the unresolved particles (their
drag law at the point value ``u(x_i)``, and ``-V_i grad p(x_i)``), they do not act on the
fluid: one-way coupling, for dilute suspensions and tracers whose feedback on the flow
is negligible. Without a reaction the particles disturb no liquid, so their drag sees
the undisturbed slip at any d/h (no self-induced velocity); the third law does not
hold, by design."""

from __future__ import annotations

from fem_dem.coupling.sinks.penalty import Penalty

__all__ = ["OneWay"]


class OneWay(Penalty):
    """The penalty method's forces on the particles (the drag law at ``u(x_i)``, the
    pressure-gradient force), without their penalty in the fluid."""

    name = "one_way"
    penalizes_unresolved = False
