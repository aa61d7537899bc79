"""``run --controller COMMAND``: a user's controller in place of ours, everything else the same.

Our own controller executable started as an external command gives the bag of the built-in run, bit for bit;
a command that cannot start is refused before anything runs (exit 2, naming ``--controller``, no bag)."""

from __future__ import annotations

import shlex
import sys
from pathlib import Path

import numpy as np
import pytest

from ntzcb_sil.bag.diff import Tolerance, diff_bags, differs, format_diff
from ntzcb_sil.bag.read import read_bag, run_config
from ntzcb_sil.cli import main
from ntzcb_sil.run import scenario as scen
from ntzcb_sil.run.external import controller_argv
from ntzcb_sil.run.graph import run_graph
from ntzcb_sim_node.core.config import ConfigError

pytestmark = pytest.mark.timeout(300)

OUR_CONTROLLER = str(Path(sys.prefix) / "lib" / "amb_controller_node" / "controller")  # EXECUTABLES, ament layout
# Differ between two runs by design, whatever the controller: the run identity, its domain, the recorder's
# flush count (wall-clock batching), the order in which the start-up events reached it (the timeline) and the
# plant's summary (wall-clock figures); and, with a user's controller, the two keys that say so.
METADATA_EXCEPTED = {"run_id", "ros_domain_id", "record_stats", "timeline", "run_summary", "controller",
                     "controller_command"}


def test_our_controller_as_an_external_command_records_the_bag_of_the_built_in_run(tmp_path: Path,
                                                                                      ros_domain: int) -> None:
    # amb_failure, failure at 20 ms: the controller's handover (left_active) is in the compared commands
    cfg = scen.resolve(scen.load("amb_failure"), {"failure.time": 0.02}, 0.05)
    built_in = run_graph(cfg, "amb_failure", tmp_path / "built-in", quiet=True)
    external = run_graph(cfg, "amb_failure", tmp_path / "external", quiet=True, controller=[OUR_CONTROLLER])
    assert built_in.ok, built_in.problems
    assert external.ok, [*external.problems, external.logs.get("controller", "")]
    diffs = diff_bags(tmp_path / "built-in", tmp_path / "external", tol=Tolerance(exact=True))
    assert not differs(diffs), "\n".join(format_diff(diffs))
    paired = {d.topic: d.paired for d in diffs}
    assert paired["/sensors/displacement"] == 1000 and paired["/amb/command"] == 1000, paired
    c = read_bag(tmp_path / "external", with_states=False)
    assert np.max(np.abs(c.sensors.y)) > 1e-7 and np.max(np.abs(c.commands["u"])) > 1e-3  # a real orbit
    assert c.commands["left_active"][0] and not c.commands["left_active"][-1]  # the failure was handed over
    a, b = run_config(tmp_path / "built-in"), run_config(tmp_path / "external")
    assert b["controller"] == "external" and b["controller_command"] == shlex.join([OUR_CONTROLLER])
    assert "controller" not in a
    differing = {k for k in set(a) | set(b) if a.get(k) != b.get(k)}
    assert differing <= METADATA_EXCEPTED | {"parameters"}, differing
    pa, pb = a["parameters"], b["parameters"]
    assert {k for k in pa if pa[k] != pb[k]} == {"sim.run_id"}


@pytest.mark.parametrize(("command", "says"), [
    ("no-such-controller-xyz --fast", "'no-such-controller-xyz' is not found on PATH"),
    ("/nonexistent/ctl", "/nonexistent/ctl does not exist"),
    ("NOT_EXECUTABLE", "is not executable"),
    ("", "it is empty"),
    ("'unclosed", "is not a command line"),
])
def test_a_controller_that_cannot_start_is_refused_before_anything_runs(command: str, says: str, tmp_path: Path,
                                                                        capsys: pytest.CaptureFixture[str]) -> None:
    script = tmp_path / "ctl.py"
    script.write_text("print('hello')\n")  # not chmod +x
    command = command.replace("NOT_EXECUTABLE", str(script))
    with pytest.raises(ConfigError) as e:
        controller_argv(command)
    assert e.value.key == "--controller" and says in str(e.value)
    bag = tmp_path / "bags" / "run"
    assert main(["run", "levitated", "--duration", "0.01", "--bag", str(bag), "--controller", command]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1 and "option '--controller'" in err and says in err, err
    assert not bag.parent.exists()


def test_an_external_controller_is_cross_process_only(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = scen.resolve(scen.load("levitated"), {}, 0.01)
    with pytest.raises(ConfigError, match=r"--controller.*not with --in-process"):
        run_graph(cfg, "levitated", None, in_process=True, controller=[OUR_CONTROLLER], quiet=True)
    assert main(["run", "levitated", "--in-process", "--bag", str(tmp_path / "b"), "--controller",
                 OUR_CONTROLLER]) == 2
    assert "not with --in-process" in capsys.readouterr().err
    assert not (tmp_path / "b").exists()


def test_rerun_refuses_a_bag_of_a_users_controller(tmp_path: Path) -> None:
    from ntzcb_sil.replay.rerun import not_a_reference

    why = not_a_reference(tmp_path, {"controller": "external", "controller_command": "./my_ctl --fast"})
    assert why is not None and "./my_ctl --fast" in why and "--controller" in why
    assert not_a_reference(tmp_path, {}) is None
