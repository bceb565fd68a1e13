"""The command's entry point: ``--version`` without the heavy imports, everything else the CLI's."""

from __future__ import annotations

import subprocess
import sys

import pytest

from firefly_vlp import __version__
from firefly_vlp.cli import main as cli_main
from firefly_vlp.launch import main


def test_version_answers_without_importing_numpy() -> None:
    code = (
        "import sys; from firefly_vlp.launch import main; status = main(['--version']); "
        "assert 'numpy' not in sys.modules, 'numpy imported'; sys.exit(status)"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert run.returncode == 0, run.stderr
    assert run.stdout == f"firefly-vlp {__version__}\n"


def test_version_is_the_clis_own(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as stop:
        cli_main(["--version"])
    assert stop.value.code == 0
    assert capsys.readouterr().out == f"firefly-vlp {__version__}\n"


def test_other_commands_go_to_the_cli(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["locate", "no-such-flight.mat", "--method", "firefly", "--out", "x.csv"]) == 2
    assert "no-such-flight.mat" in capsys.readouterr().err


def test_the_cli_imports_neither_scipy_nor_numba_nor_the_simulator() -> None:
    """Every command pays ``import firefly_vlp.cli``: scipy (calibration, trajectories), numba
    (the kernels) and the simulator's flight package are imported where a command needs them."""
    heavy = ("scipy", "numba", "firefly_vlp.flight", "matplotlib")
    code = (
        "import sys; import firefly_vlp.cli; "
        f"loaded = [m for m in {heavy!r} if m in sys.modules]; "
        "assert not loaded, f'imported: {loaded}'"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert run.returncode == 0, run.stderr
