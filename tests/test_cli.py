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


def test_settle_refuses_non_finite_values_and_a_fall_through_the_floor(capsys):
    assert main(["settle", "--n-tau", "inf"]) == 2
    assert "n_tau must be a finite number" in capsys.readouterr().err
    assert main(["settle", "--rho-p", "nan"]) == 2
    assert "rho_p must be a finite number" in capsys.readouterr().err
    # a 1 cm disk falls 0.5 m in 8 response times: the box has no DEM floor
    assert main(["settle", "--d", "0.01"]) == 2
    assert "reaches the floor" in capsys.readouterr().err


def test_settle_stops_when_the_particle_leaves_the_fluid(capsys):
    """The coupled particle falls a little faster than the ODE the check before the run
    uses: at n_tau = 1 it leaves through the floor; no result (exit 3), not a bogus one."""
    assert main(["settle", "--d", "0.01", "--n-tau", "1"]) == 3
    captured = capsys.readouterr()
    assert "left the fluid mesh" in captured.err and "final speed" not in captured.out


def test_check_imports_neither_dolfinx_nor_petsc_nor_mpi():
    """``fem-dem check`` reads the schema and its defaults from light modules: a new
    process checks a case without loading the numerical stack."""
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    probe = (
        "import sys\n"
        "from fem_dem.cli import main\n"
        f"code = main(['check', {str(root / 'demos/cases/filter_small.toml')!r}])\n"
        "heavy = [m for m in ('dolfinx', 'petsc4py', 'mpi4py', 'ufl', 'gmsh', 'basix')"
        " if m in sys.modules]\n"
        "print('heavy:', heavy)\n"
        "sys.exit(code)\n"
    )
    r = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, cwd=root)
    assert r.returncode == 0, r.stderr
    assert "filter_small.toml: ok" in r.stdout and "heavy: []" in r.stdout
