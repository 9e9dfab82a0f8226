"""CouplingParameters: the coupling's defaults in one place, refused when wrong."""

from __future__ import annotations

import inspect

import pytest

from fem_dem.cases.settling import run_settling
from fem_dem.cli import main
from fem_dem.coupling.drag import LAWS
from fem_dem.coupling.parameters import CouplingParameters


@pytest.mark.parametrize(
    "field, value, says",
    [
        ("drag_law", "newton", "unknown drag law"),
        ("resolved_ratio", 0.0, "resolved_ratio"),
        ("resolved_ratio", float("nan"), "resolved_ratio"),
        ("unresolved_sink", "both", "unresolved_sink"),
        ("smoothing_length", -1e-3, "smoothing_length"),
        ("kernel_order", 0, "kernel_order"),
        ("ball_order", 17, "ball_order"),
        ("projection_order", 2.5, "projection_order"),
        ("min_void_fraction", 1.0, "min_void_fraction"),
        ("void_fraction_3d", "yes", "void_fraction_3d"),
    ],
)
def test_bad_values_are_refused_with_the_field_named(field, value, says):
    with pytest.raises(ValueError, match=says):
        CouplingParameters(**{field: value})


def test_smoothing_needs_the_drag_sink_and_every_law_is_accepted():
    with pytest.raises(ValueError, match="needs unresolved_sink='drag'"):
        CouplingParameters(unresolved_sink="penalty", smoothing_length=1e-3)
    for name in LAWS:
        assert CouplingParameters(drag_law=name).drag_law == name


def test_the_command_line_shares_the_defaults():
    """fem-dem settle's defaults are run_settling's and CouplingParameters' (parsed from
    the same objects, so they cannot drift apart)."""
    import argparse

    seen = {}
    real = argparse.ArgumentParser.parse_args

    def spy(self, args=None, namespace=None):
        ns = real(self, args, namespace)
        seen.update(vars(ns))
        raise SystemExit(0)  # stop before running the case

    argparse.ArgumentParser.parse_args = spy
    try:
        with pytest.raises(SystemExit):
            main(["settle"])
    finally:
        argparse.ArgumentParser.parse_args = real
    case = {k: v.default for k, v in inspect.signature(run_settling).parameters.items()}
    cp = CouplingParameters()
    assert (seen["dim"], seen["d"], seen["box"], seen["cells"]) == (
        case["dim"],
        case["d"],
        case["box_size"],
        case["n_cells"],
    )
    assert (seen["drag_law"], seen["sink"], seen["smoothing"]) == (
        cp.drag_law,
        cp.unresolved_sink,
        cp.smoothing_length,
    )
