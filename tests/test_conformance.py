"""``ntzcb-sil conformance COMMAND``: our own controller passes every check; a controller written against the
contract with a deliberate fault (tests/controllers/off_by_one.py) fails the check it breaks, with the reason."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import pytest

from ntzcb_sil.cli import main

pytestmark = pytest.mark.timeout(300)

OUR_CONTROLLER = str(Path(sys.prefix) / "lib" / "amb_controller_node" / "controller")
BROKEN = f"{sys.executable} {Path(__file__).parent / 'controllers' / 'off_by_one.py'}"


def _rows(out: Path) -> dict[tuple[str, str], dict[str, Any]]:
    doc = json.loads((out / "conformance.json").read_text())
    return {(r["check"], r["run"]): r for r in doc["rows"]}


def test_our_controller_passes_every_check(tmp_path: Path, ros_domain: int) -> None:
    # a loaded machine may start the controller slowly: the handshake is not what this test is about
    assert main(["conformance", OUR_CONTROLLER, "--out", str(tmp_path), "--set", "sim.start_timeout=60"]) == 0
    rows = _rows(tmp_path)
    assert len(rows) == 10 and all(r["result"] == "PASS" for r in rows.values()), rows
    doc = json.loads((tmp_path / "conformance.json").read_text())
    for run in ("levitated", "amb_failure"):
        assert doc["runs"][run]["summary"]["steps"] == 2000 and doc["runs"][run]["summary"]["commands"] == 2000
    # physics, not existence: the orbit is micrometres, well inside the 125 um clearance, but not zero
    held = rows[("holds the rotor", "levitated")]["detail"]
    ratio = float(held.split(" = ")[1].split(" of")[0])
    assert 1e-3 < ratio < 0.5, held
    assert "left_active false from the failure on" in rows[("survives an AMB failure", "amb_failure")]["detail"]


def test_an_off_by_one_controller_fails_lockstep_with_the_reason(tmp_path: Path, ros_domain: int,
                                                                 capfd: pytest.CaptureFixture[str]) -> None:
    assert main(["conformance", f"{BROKEN} --fault off_by_one", "--out", str(tmp_path),
                 "--set", "sim.start_timeout=60", "--set", "sim.command_timeout=0.5"]) == 1
    rows = _rows(tmp_path)
    assert rows[("joins", "levitated")]["result"] == "PASS"  # it follows the handshake of the contract
    lock = rows[("lockstep", "levitated")]
    assert lock["result"] == "FAIL"
    assert lock["detail"].startswith("answered sample 0 with seq 1: "), lock
    assert "the contract requires one command per sample with seq = the sample's seq" in lock["detail"]
    assert "no command for sample 0 within 0.5 s (sim.command_timeout): presumed dead" in lock["detail"]
    assert rows[("clean shutdown on SIGTERM", "levitated")]["result"] == "PASS"
    assert "FAIL  answered sample 0 with seq 1" in capfd.readouterr().out


def test_a_controller_that_never_announces_itself_fails_the_handshake(tmp_path: Path, ros_domain: int) -> None:
    assert main(["conformance", f"{BROKEN} --fault never_ready", "--out", str(tmp_path),
                 "--set", "sim.start_timeout=3"]) == 1
    rows = _rows(tmp_path)
    for run in ("levitated", "amb_failure"):
        joined = rows[("joins", run)]
        assert joined["result"] == "FAIL"
        assert joined["detail"].startswith("never announced controller_ready within sim.start_timeout 3 s"), joined
        assert rows[("lockstep", run)]["result"] == "PASS"  # it answers every sample: only the handshake is wrong
    # its law (zero control current) lets the rotor fall: the physics check says so
    assert "touched down" in rows[("holds the rotor", "levitated")]["detail"]
