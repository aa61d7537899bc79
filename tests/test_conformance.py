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


def test_nan_currents_and_another_runs_frame_id_fail_lockstep_with_the_reason(tmp_path: Path, ros_domain: int) -> None:
    """Garbage answers (contract §7): NaN currents are never integrated (the plant holds the last valid command);
    commands with another ``header.frame_id`` are another run's, never integrated; lockstep names each, and the
    rotor, left without control, touches down (the physics check says so)."""
    for fault, reason in (("nan", "commands with non-finite or absurd currents (the plant held the last valid one)"),
                          ("foreign_frame", "ignored as another run's: the commands' header.frame_id must be "
                                            "sim.run_id (NTZCB_RUN_ID, here ")):
        out = tmp_path / fault
        assert main(["conformance", f"{BROKEN} --fault {fault}", "--out", str(out), "--set", "sim.start_timeout=60",
                     "--set", "sim.command_timeout=0.5"]) == 1
        rows = _rows(out)
        for run in ("levitated", "amb_failure"):
            assert rows[("joins", run)]["result"] == "PASS"  # the handshake is right: only the answers are wrong
            lock = rows[("lockstep", run)]
            assert lock["result"] == "FAIL" and reason in lock["detail"], lock
            down = rows[("clean shutdown on SIGTERM", run)]
            assert down["result"] == "PASS", down
        assert "touched down" in rows[("holds the rotor", "levitated")]["detail"]
        n = int(rows[("lockstep", "levitated")]["detail"].split()[0].replace(",", ""))
        assert n >= 1  # counted, not just noticed


def test_the_contracts_skeleton_joins_answers_in_lockstep_and_stops_cleanly(tmp_path: Path, ros_domain: int) -> None:
    """The rclpy skeleton of docs/controller-contract.md §9, as printed there: it keeps the contract (joins,
    lockstep, no stale command, exit 0 on SIGTERM); its zero-current law does not hold the rotor."""
    doc = (Path(__file__).parents[1] / "docs" / "controller-contract.md").read_text()
    section = doc[doc.index("## 9. A minimal rclpy controller"):]
    code = section[section.index("```python") + len("```python\n"):]
    script = tmp_path / "skeleton.py"
    script.write_text(code[:code.index("```")])
    assert main(["conformance", f"{sys.executable} {script}", "--out", str(tmp_path / "out"),
                 "--set", "sim.start_timeout=60"]) == 1
    rows = _rows(tmp_path / "out")
    for run in ("levitated", "amb_failure"):
        for check in ("joins", "lockstep", "no stale commands", "clean shutdown on SIGTERM"):
            assert rows[(check, run)]["result"] == "PASS", rows[(check, run)]
    assert rows[("holds the rotor", "levitated")]["result"] == "FAIL"
    assert "touched down" in rows[("holds the rotor", "levitated")]["detail"]
