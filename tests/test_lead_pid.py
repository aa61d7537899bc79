"""The example controller (examples/lead_pid: PID + lead at 5 kHz), written only against the contract.

* It imports rclpy, msgs_config, numpy and the standard library only (parsed, every import statement).
* Its law: the code's discrete response is the state space's and the Tustin image of the designed transfer
  function; integral action (a constant input ramps the command at gain ki v); anti-windup at the limit.
* Its design (law.json, model.json): the model is the law's state space; the levitated loop at 5 kHz is
  zone A (predicted), both supports stable with and without one sample of delay.
* End to end with ``--controller``: levitated at 5 kHz it holds the rotor, and the bag's samples and commands
  are those of the batch plant driven by the same law, bit for bit; ``conformance`` passes.
* grade with ``--controller`` (our own controller executable, the excitation summed in the plant) measures the
  batch path's Gs (excitation in the controller).
"""

from __future__ import annotations

import ast
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from amb_controller_node.core.closed_loop import DiscreteLaw, growth_rates
from amb_controller_node.core.stability import GROWTH_TOL
from ntzcb_sil.analysis import sensitivity as sens
from ntzcb_sil.bag.read import read_bag
from ntzcb_sil.cli import main
from ntzcb_sil.run import scenario as scen
from ntzcb_sil.run.graph import run_graph
from ntzcb_sil.studies import grade as gr
from ntzcb_sim_node.core.loop import PlantLoop
from ntzcb_sim_node.core.state import Support
from ntzcb_sim_node.core.statics import bias_currents

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "lead_pid"
sys.path.insert(0, str(EXAMPLE))
from lead_pid_law import AxisLaw, LawParams, LeadPidLaw  # noqa: E402

COMMAND = [sys.executable, str(EXAMPLE / "lead_pid_controller.py")]
OUR_CONTROLLER = str(Path(sys.prefix) / "lib" / "amb_controller_node" / "controller")
LAW = LawParams.from_dict(json.loads((EXAMPLE / "law.json").read_text()))
CONTRACT = {"rclpy", "msgs_config", "numpy"}


def _top_imports(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            assert node.level == 0, f"{path.name}: a relative import"
            names.add((node.module or "").split(".")[0])
    return names


@pytest.mark.parametrize("name", ["lead_pid_controller.py", "lead_pid_law.py"])
def test_the_example_imports_only_what_the_contract_gives(name: str) -> None:
    names = _top_imports(EXAMPLE / name)
    assert "rclpy" in names or name == "lead_pid_law.py"
    foreign = {n for n in names if n not in CONTRACT and n not in sys.stdlib_module_names and n != "lead_pid_law"}
    assert not foreign, f"{name} imports {sorted(foreign)}: not in the contract (rclpy, msgs_config, numpy, stdlib)"
    assert not {n for n in names if n.startswith(("ntzcb", "amb_controller"))}


def test_the_check_sees_a_project_import(tmp_path: Path) -> None:
    f = tmp_path / "x.py"
    f.write_text("def f():\n    from ntzcb_sim_node.core import plant\n    import amb_controller_node\n")
    assert {"ntzcb_sim_node", "amb_controller_node"} <= _top_imports(f)


def test_the_law_is_the_designed_transfer_function() -> None:
    law = AxisLaw(LAW)
    ss = DiscreteLaw(*law.state_space(), rate_hz=LAW.rate_hz)
    for f in (0.5, 10.0, 108.9, 270.0, 700.0, 1869.0, 2400.0):
        designed = law.designed_response(f)
        assert abs(law.frequency_response(f) - designed) < 1e-9 * abs(designed)
        assert abs(ss.frequency_response(f) - designed) < 1e-9 * abs(designed)
    # the code (update) is the state space: the same impulse response, sample by sample
    ad, bd, cd, dd = law.state_space()
    x = np.zeros((5, 1))
    code = AxisLaw(LAW)
    for k in range(400):
        v = 1e-6 if k == 0 else 0.0
        model = float((cd @ x)[0, 0] + dd[0, 0] * v)
        x = ad @ x + bd * v
        assert code.update(v) == pytest.approx(model, rel=1e-9, abs=1e-15)
    assert abs(code.update(0.0)) > 1e-6  # the integrator holds the impulse: not an all-zero response


def test_integral_action_and_anti_windup() -> None:
    v0 = 1e-6  # [m]
    law = AxisLaw(LAW)
    n = 5000  # 1 s at 5 kHz
    out = [law.update(v0) for _ in range(n)]
    slope = (out[-1] - out[n // 2]) / ((n - 1 - n // 2) / LAW.rate_hz)  # [A/s]
    assert slope == pytest.approx(LAW.gain * LAW.ki * v0, rel=1e-6)  # the lead's DC gain is 1
    # a large offset drives it into the limit: held there, the integrator frozen (it comes back at once)
    sat = AxisLaw(LAW)
    held = [sat.update(1e-3) for _ in range(2000)]
    assert held[-1] == LAW.current_limit
    i_frozen = sat.x[0]
    sat.update(1e-3)
    assert sat.x[0] == i_frozen
    assert sat.update(-1e-4) < LAW.current_limit  # no wound-up integrator to unwind


def test_the_design_files_agree_and_the_loop_is_stable_and_zone_a_at_5_khz() -> None:
    model = gr.load_model(EXAMPLE / "model.json")
    for mine, theirs in zip(AxisLaw(LAW).state_space(), (model.ad, model.bd, model.cd, model.dd), strict=True):
        assert np.allclose(theirs, mine, rtol=1e-12, atol=0)
    assert model.rate_hz == LAW.rate_hz == 5000.0
    cfg = scen.resolve(scen.load("levitated"), {"controller.rate_hz": 5000.0})
    lev = bias_currents(cfg.plant, Support.levitated())
    assert LAW.offsets == pytest.approx(list(lev), rel=1e-12)  # gravity feed-forward: the plant's bias
    for support in (Support.levitated(), Support.ntzcb()):
        for delay in (0, 1):
            g = float(np.max(growth_rates(cfg.plant, support, model, delay, 10000.0).real))
            assert g < GROWTH_TOL, (support, delay, g)  # the engaged pedestal mode is the marginal one
    for ch in range(4):
        peak, f = sens.predicted_peak(cfg.plant, Support.levitated(), model, 0, 10000.0, ch, 1.0, 2499.0)
        assert 1.5 < peak < 3.0, (ch, peak, f)  # zone A, and a real loop (|Gs| = 1 is no loop at all)
    # the paper's PID at this rate is unstable levitated: what the design buys
    pid = cfg.pid
    assert float(np.max(growth_rates(cfg.plant, Support.levitated(), pid, 0, 10000.0).real)) > 100.0


def _batch_with_the_law(cfg: gr.RunConfig, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The batch plant (the plant node's PlantLoop) driven by the example's law, in the lockstep order."""
    loop = PlantLoop(cfg)
    law = LeadPidLaw(LAW)
    y = np.empty((n, 4))
    u = np.empty((n, 4))
    for k in range(n):
        s = loop.sample()
        y[k] = s.y
        u[k] = law.update(s.y.tolist())
        loop.advance(u[k])
        assert not loop.stopped
    return y, u


@pytest.mark.timeout(300)
def test_the_example_holds_the_rotor_at_5_khz_as_the_batch_plant_with_its_law(tmp_path: Path,
                                                                            ros_domain: int) -> None:
    cfg = scen.resolve(scen.load("levitated"), {"controller.rate_hz": 5000.0}, 0.1)
    res = run_graph(cfg, "levitated", tmp_path / "bag", quiet=True, controller=COMMAND)
    assert res.ok, [*res.problems, res.logs.get("controller", "")]
    c = read_bag(tmp_path / "bag", with_states=False)
    n = 500
    assert list(c.sensors.seq) == list(range(n))
    y_b, u_b = _batch_with_the_law(cfg, n)
    assert np.array_equal(np.asarray(c.sensors.y), y_b)  # the same trajectory, bit for bit
    assert np.array_equal(np.asarray(c.commands["u"]), u_b)
    peak = float(np.max(np.abs(y_b)))
    assert 1e-7 < peak < 0.05 * 125e-6  # levitated: micrometres, far inside the catcher's clearance, not zero
    assert all(c.commands["left_active"])


@pytest.mark.timeout(300)
def test_the_example_passes_conformance_at_5_khz(tmp_path: Path, ros_domain: int) -> None:
    command = " ".join(COMMAND)
    assert main(["conformance", command, "--out", str(tmp_path), "--set", "controller.rate_hz=5000",
                 "--set", "sim.start_timeout=60"]) == 0
    doc = json.loads((tmp_path / "conformance.json").read_text())
    assert len(doc["rows"]) == 10 and all(r["result"] == "PASS" for r in doc["rows"]), doc["rows"]


def test_a_rate_the_law_was_not_designed_for_is_refused(monkeypatch: pytest.MonkeyPatch,
                                                        capsys: pytest.CaptureFixture[str]) -> None:
    import lead_pid_controller

    monkeypatch.setenv("NTZCB_RATE_HZ", "20000.0")
    assert lead_pid_controller.main(["lead_pid_controller"]) == 2
    err = capsys.readouterr().err
    assert "NTZCB_RATE_HZ = 20000: must be 5000 Hz" in err and err.count("\n") == 1


@pytest.mark.timeout(600)
def test_grade_with_a_user_controller_measures_what_the_batch_path_measures(tmp_path: Path,
                                                                            ros_domain: int) -> None:
    """Our own controller executable as the user's controller: the plant sums the excitation, our controller
    sees the double it would have computed itself, so the loop is the batch path's bit for bit and Gs agrees to
    the estimator's rounding of (y + e) - e."""
    opts = gr.GradeOptions(axes=("xs",), frequencies=(270.0, 1000.0, 4000.0), settle=0.01)
    sets = {"rotor.speed_rpm": 10000.0}
    ext = gr.grade("levitated", sets, gr.GradeOptions(**{**opts.__dict__, "controller": (OUR_CONTROLLER,)}),
                   tmp_path / "ext", log=lambda _: None)
    batch = gr.grade("levitated", sets, opts, tmp_path / "batch", log=lambda _: None)
    assert ext.opts.path == "ros" and ext.opts.excite_at == "plant"
    g_e, g_b = ext.axes["xs"].gs, batch.axes["xs"].gs
    assert np.max(np.abs(g_e - g_b) / np.abs(g_b)) < 1e-12 and abs(g_b[0]) > 10.0
    s = ext.table()["xs"]
    assert s["predicted_peak"] is None and s["prediction"] == gr.NO_MODEL  # no model of its law was given
    assert math.isfinite(s["peak"])
    from ntzcb_sil.studies.grade_output import write

    write(ext, tmp_path / "ext", ["grade", "levitated", "--controller", OUR_CONTROLLER])
    summary = (tmp_path / "ext" / "summary.md").read_text()
    assert gr.NO_MODEL in summary and "the excitation summed in the plant" in summary
    assert json.loads((tmp_path / "ext" / "settings.json").read_text())["excite_at"] == "plant"
