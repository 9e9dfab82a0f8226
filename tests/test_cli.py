"""The command line: ``fem-dem info`` and ``fem-dem settle`` (a coupled case)."""

from __future__ import annotations

from fem_dem.cli import main


def test_info(capsys):
    assert main(["info"]) == 0
    assert "dolfinx 0.9" in capsys.readouterr().out


def test_settle_runs_a_coupled_case(capsys):
    assert main(["settle", "--dim", "2", "--n-tau", "2"]) == 0
    out = capsys.readouterr().out
    assert "drag-law terminal velocity 0.02295" in out and "final speed" in out


def test_settle_bad_input_is_refused_before_running(capsys):
    assert main(["settle", "--rho-p", "500"]) == 2
    assert "heavier than the liquid" in capsys.readouterr().err
    assert main(["settle", "--d", "0.015", "--cells", "16"]) == 2
    assert "resolved regime" in capsys.readouterr().err
