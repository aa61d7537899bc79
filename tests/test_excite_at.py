"""The summing point of the test excitation (``controller.excite_at``): in our controller or in the plant.

With ``plant`` the plant publishes ``y + e`` on the excited axis and our controller adds nothing; with
``controller`` the plant publishes ``y`` and our controller adds ``e`` before its law. The controller sees the
same double ``fl(y + e)`` either way, so the loop is bit-identical (the commands, the plant's trajectory) and
``grade`` measures the same Gs (its estimate from ``v - e`` differs from the one from ``y`` only by the
rounding of ``fl(y + e) - e``: ~1e-16 relative)."""

from __future__ import annotations

import numpy as np
import pytest

from ntzcb_sil.run import scenario as scen
from ntzcb_sil.run.batch_loop import run_batch
from ntzcb_sil.run.config import validate
from ntzcb_sil.studies import grade as gr
from ntzcb_sim_node.core.config import ConfigError
from ntzcb_sim_node.core.excitation import Excitation

FREQS = [100.0, 270.0, 800.0]  # below, at and above the right loop's 270 Hz mode (paper's PID, 20 kHz)


def _graded() -> gr.RunConfig:
    return gr.graded_config(scen.resolve(scen.load("levitated"), {"rotor.speed_rpm": 10000.0}))


def test_the_loop_is_bit_identical_with_the_excitation_summed_in_the_plant() -> None:
    cfg = _graded()
    runs = {}
    for at in ("controller", "plant"):
        run_cfg = gr.excited(cfg, "xs", FREQS, gr.GradeOptions(excite_at=at), 0.02)
        runs[at] = (run_cfg, run_batch(run_cfg))
    (c_cfg, c), (p_cfg, p) = runs["controller"], runs["plant"]
    assert c_cfg.excitation.excite_at == "controller" and p_cfg.excitation.excite_at == "plant"
    n = len(c.y)
    e = np.array(Excitation(p_cfg.excitation, p_cfg.pid.rate_hz).signal(range(n)))
    assert np.max(np.abs(e)) == pytest.approx(1e-6, rel=1e-6)
    assert np.array_equal(c.u, p.u) and np.array_equal(c.final_state, p.final_state)  # the same loop, bit for bit
    assert np.max(np.abs(c.u[:, 2] - c.u[0, 2])) > 1e-3  # the excitation moved the right AMB's current
    # what the plant published: the controller's input, fl(y + e), on the excited axis; the others unchanged
    assert np.array_equal(p.y[:, 2], c.y[:, 2] + e)
    assert np.array_equal(p.y[:, [0, 1, 3]], c.y[:, [0, 1, 3]])


def test_grade_measures_the_same_sensitivity_at_either_summing_point() -> None:
    cfg = _graded()
    gs = {}
    for at in ("controller", "plant"):
        base = gr.Baseline(cfg, gr.batch_runner)
        gs[at] = gr.measure(cfg, "xs", FREQS, gr.GradeOptions(excite_at=at), 0.05, gr.batch_runner, base, at).gs
    assert np.max(np.abs(gs["controller"])) > 10.0  # the 270 Hz mode is in it (zone D of the paper's PID)
    assert np.max(np.abs(gs["plant"] - gs["controller"]) / np.abs(gs["controller"])) < 1e-12


def test_a_bad_summing_point_is_refused_by_name() -> None:
    with pytest.raises(ConfigError) as e:
        validate({"controller.excite_at": "sensor"})
    assert e.value.key == "controller.excite_at" and "controller, plant" in str(e.value)
