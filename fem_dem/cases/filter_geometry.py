"""The filter-clogging rig's channel and filter, once (docs/method.md section 7): the
dimensions the mesh, the clean-filter case and the case files take as defaults.
No dolfinx here: the case checker reads it."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["INLET_VELOCITY", "PROBE_DISTANCE", "RAMP_TIME", "FilterGeometry"]

INLET_VELOCITY = 0.885  # the rig's mean inflow (m/s)
RAMP_TIME = 0.02  # the inflow's smooth start (s)
PROBE_DISTANCE = 2e-3  # the pressure drop's sections: this far before and behind the band (m)


@dataclass
class FilterGeometry:
    """Channel and filter dimensions (m) and mesh sizes (m)."""

    length_up: float = 0.150
    length_down: float = 0.050
    height: float = 0.040
    filter_thickness: float = 0.5e-3
    h_filter: float = 0.5e-3
    h_coarse: float = 4e-3
    fine_width: float = 0.010

    @property
    def x_filter(self) -> tuple[float, float]:
        """Upstream and downstream faces of the filter band."""
        return self.length_up, self.length_up + self.filter_thickness
