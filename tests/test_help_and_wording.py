"""What the command line says: bounds read as requirements, the help of every command and option is plain text,
bare ``ntzcb-sil`` and ``NODE --help`` print their usage, a sweep error names ``--grid``, a sweep with nothing
left to run says so (no NaN)."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

import pytest

from ntzcb_sil.cli import build_parser, main
from ntzcb_sim_node.core.params import ParameterError, RotorParams

pytestmark = pytest.mark.timeout(120)

COMMANDS = ("run", "demo", "scenarios", "check", "replay", "diff", "rerun", "report", "repair", "sweep", "paper",
            "catch-study", "grade", "bench", "conformance")


def _subparsers() -> dict[str, argparse.ArgumentParser]:
    action = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


def test_bare_command_prints_the_usage_and_the_commands(capsys: pytest.CaptureFixture[str]) -> None:
    assert main([]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.startswith("usage: ntzcb-sil ") and "required" not in err
    listed = [line.split()[0] for line in err.splitlines() if line.startswith("    ") and line.split()]
    assert set(COMMANDS) <= set(listed), err
    assert "`ntzcb-sil COMMAND --help`" in err


def test_every_command_and_option_has_plain_help_text() -> None:
    subs = _subparsers()
    assert set(subs) == set(COMMANDS)
    for name, p in subs.items():
        for a in p._actions:
            assert a.help, f"ntzcb-sil {name} {'/'.join(a.option_strings) or a.dest}: no help text"
        text = p.format_help()
        for rst in ("``", ":func:", ":mod:", ":class:", ":meth:"):
            assert rst not in text, f"ntzcb-sil {name} --help shows reStructuredText {rst!r}"
    for name in ("sweep", "paper"):  # their descriptions are the long ones
        assert len(subs[name].description or "") > 400


def test_sweep_help_is_plain_text(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as e:
        main(["sweep", "--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    assert "Resumable: points already in the table" in out and "``" not in out and ":mod:" not in out


@pytest.mark.parametrize(("package", "exe"), [("ntzcb_sim_node", "plant"), ("ntzcb_sim_node", "failure_injector"),
                                              ("amb_controller_node", "controller")])
def test_node_help_prints_usage_and_starts_nothing(package: str, exe: str, ros_domain: int) -> None:
    path = Path(sys.prefix) / "lib" / package / exe  # where the venv's ament layout installs them
    for flag in ("--help", "-h"):
        r = subprocess.run([str(path), flag], capture_output=True, text=True, timeout=60,
                           env={**os.environ, "AMENT_PREFIX_PATH": sys.prefix})
        assert r.returncode == 0, r.stderr
        assert r.stdout.startswith(f"usage: {exe} [--ros-args") and "paper_defaults.yaml" in r.stdout
        assert ":class:" not in r.stdout and "``" not in r.stdout
        assert r.stderr == ""  # no node: no log line, no parameter error


def test_bounds_read_as_requirements() -> None:
    with pytest.raises(ParameterError) as e:
        RotorParams(mass=-1.0)
    assert str(e.value) == "parameter 'rotor.mass' = -1.0: must be > 0"
    with pytest.raises(ParameterError) as e:
        RotorParams(speed_rpm=-5.0)
    assert str(e.value) == "parameter 'rotor.speed_rpm' = -5.0: must be in [0.0, 200000.0]"


@pytest.mark.timeout(600)  # (the first batch point may compile the plant kernel)
def test_sweep_names_grid_values_and_says_when_nothing_is_left(tmp_path: Path,
                                                               capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "sw"
    assert main(["sweep", "paper_ntzcb", "--grid", "rotor.speed_rpm=-5,20000", "--out", str(out)]) == 2
    line = capsys.readouterr().err.strip()
    assert line.startswith("ntzcb-sil: error: --grid: parameter 'rotor.speed_rpm' = -5.0: must be in"), line
    assert not out.exists()
    assert main(["sweep", "paper_ntzcb", "--set", "rotor.mass=-1", "--grid", "rotor.speed_rpm=20000",
                 "--out", str(out)]) == 2
    assert capsys.readouterr().err.startswith("ntzcb-sil: error: --set: parameter 'rotor.mass' = -1.0: must be > 0")
    argv = ["sweep", "paper_ntzcb", "--grid", "rotor.speed_rpm=20000", "--duration", "0.06", "--settle", "0.02",
            "--window", "0.02", "--jobs", "1", "--no-progress", "--out", str(out)]
    assert main(argv) == 0
    first = capsys.readouterr().out
    assert "1/1 ok (0 kept from an earlier run, 1 run)" in first and " s per point run" in first
    assert main(argv) == 0  # everything is in the table already
    again = capsys.readouterr().out
    assert "1/1 ok (1 kept from an earlier run, 0 run)" in again and "no point left to run" in again
    assert "nan" not in again
